<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>gear_kinematics</name>
  <version>0.1.0</version>
  <description>Closed-form kinematics of a landing-gear retraction linkage (Ciubotariu et al.,
    Appl. Sci. 2026, 16, 8831) as a ROS 2 node: joint states, dyad diagnostics, MCAP recording.</description>
  <maintainer email="maintainers@gear-kinematics.invalid">gear_kinematics maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- The geometry file's strict YAML 1.2 loader (model/config.py). -->
  <exec_depend>python3-ruamel.yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- The progress bar of long offline commands on a terminal (cli/progress.py). -->
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-mcap</exec_depend>
  <!-- mcap decompresses the recordings' chunks with these (pip's mcap installs both too). -->
  <exec_depend>python3-zstandard</exec_depend>
  <exec_depend>python3-lz4</exec_depend>
  <!-- rosbags serializes message objects for the recorder and decodes the payloads the
       offline reader cannot read in bulk: a run-time dependency. It has no rosdep key yet;
       install it with pip (pinned in requirements.txt) until one exists. -->
  <exec_depend>python3-rosbags</exec_depend>
  <!-- foxglove-sdk serves the live view (foxglove_port; off by default, imported only when
       on). No rosdep key either: pip, pinned in requirements.txt. -->
  <exec_depend>python3-foxglove-sdk</exec_depend>
  <!-- JUnit XML of the rig's scenarios (rig --junit); no rosdep key yet: pip. -->
  <exec_depend>python3-junitparser</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
