# diagnostic_aggregator groups for gear_kinematics nodes (diagnostic_aggregator, ROS 2 Jazzy):
#   ros2 run diagnostic_aggregator aggregator_node --ros-args \
#     --params-file $(ros2 pkg prefix gear_kinematics)/share/gear_kinematics/msg_configs/diagnostic_analyzers.yaml
# The node names its statuses '<node name>: <status>' (diagnostic_updater's convention), so the
# matches below hold for any node name and namespace (gear_kinematics, gk_left, gk_right...).
# The input's topic status is named for the resolved input topic; if you remap the input away
# from actuator/length or actuator/joint_states, add its '<topic> topic status' under input.
analyzers:
  ros__parameters:
    path: Landing gear
    mechanism:
      type: diagnostic_aggregator/GenericAnalyzer
      path: Mechanism
      contains: [': Guiding dyad', ': Transmission angle at B']
    input:
      type: diagnostic_aggregator/GenericAnalyzer
      path: Actuator input
      contains: [': Actuator input', ': Input overrun', 'actuator/length topic status',
                 'actuator/joint_states topic status']
    communication:
      type: diagnostic_aggregator/GenericAnalyzer
      path: Communication
      contains: [': QoS compatibility']
    recording:
      type: diagnostic_aggregator/GenericAnalyzer
      path: Recording
      contains: [': Recorder']
    lever:
      type: diagnostic_aggregator/GenericAnalyzer
      path: Gear lever
      contains: [': Gear command', ': Gear transit', ': Fault injection']
    loads:
      type: diagnostic_aggregator/GenericAnalyzer
      path: Loads
      contains: [': Actuator load']
