# Every parameter of the gear_kinematics node (and of managed_node), at its default.
#   ros2 run gear_kinematics node --ros-args --params-file msg_configs/params.yaml
# Copy it, change what you need, and pass your copy (later --params-file files win).
# '/**' applies it to the node whatever its name or namespace (-r __ns:=/left_gear
# -r __node:=gk_left); name the node instead ('/left_gear/gk_left') to target one gear.
/**:
  ros__parameters:
    # generate: the node runs the stroke law itself; subscribe: it follows its input topic;
    # command: it moves the actuator on the lever (std_msgs/String UP or DOWN on gear/command)
    mode: generate
    # geometry YAML file (mm, deg); empty: the installed msg_configs/landing_gear.yaml (Table 2)
    config: ''
    # generate and command modes: publish rate, Hz (0.1-10000)
    rate_hz: 100.0
    # time held at each end of the stroke before moving, s (0-3600)
    hold_s: 1.0
    # generate mode: repeat retract/extend cycles instead of one stroke and hold
    loop: false
    # frame of the Cartesian outputs and markers (the plane XOY of the paper)
    frame_id: gear_base
    # directory to record to (rosbag2 MCAP); empty: no recording. managed_node: one bag per
    # activation, in <record_path>/1, <record_path>/2, ...
    record_path: ''
    # recording: start a new <name>_<n>.mcap file when the open one spans more than this, s
    # (rosbag2's --max-bag-duration); 0: off
    max_bag_duration_s: 0.0
    # recording: start a new file when the open one reaches this size, bytes
    # (rosbag2's --max-bag-size); 0: off
    max_bag_size_bytes: 0
    # subscribe mode: input older than this is STALE, s (0.001-3600)
    input_timeout_s: 0.5
    # subscribe mode: window of the least-squares rate estimator, s (0.001-10)
    rate_window_s: 0.05
    # subscribe mode: length = std_msgs/Float64 on actuator/length (m); joint_state =
    # sensor_msgs/JointState on actuator/joint_states, joint actuator_ab (position m, velocity
    # m/s optional), whose stamp the outputs carry (remap the topic to your driver's)
    input_type: length
    # subscribe mode: the input's topic status (diagnostic_updater FrequencyStatus)
    input_rate:
      # minimum acceptable rate, Hz (WARN 'Frequency too low.' below min_hz * (1 - tolerance))
      min_hz: 1.0
      # maximum acceptable rate, Hz; 0: no upper bound
      max_hz: 0.0
      # relative tolerance on both bounds (0 <= tolerance < 1)
      tolerance: 0.1
      # the rate is measured over the last window_size diagnostic periods
      window_size: 5
    # joint_state input: acceptable data age (receipt minus stamp), s (TimeStampStatus)
    input_delay:
      # earliest: a negative bound allows stamps that far in the future
      min_s: -1.0
      # latest
      max_s: 5.0
    # diagnostic_updater's own parameter
    diagnostic_updater:
      # period of /diagnostics (and of the input rate windows), s
      period: 1.0
    # live view: port of the embedded Foxglove WebSocket server (ws://<foxglove_host>:<port>,
    # e.g. 8765 as make run sets it); 0 or empty: off
    foxglove_port: 0
    # live view: address the server binds; loopback only, as it has no authentication
    foxglove_host: 127.0.0.1
    # status line on stdout about once a second: true, false or auto (when stdout is a TTY)
    console_status: auto
    # command mode: where the actuator rests at start, DOWN (s0) or UP (the stroke end)
    initial_position: DOWN
    # command and subscribe modes: time from a lever command to the commanded gear/position
    # before gear/disagree, s (0-3600); 0: 1.2 x the geometry's stroke_time_s
    transit_timeout_s: 0.0
    # command mode: faults injected into the actuator, settable at run time
    fault:
      # the actuator stops on reaching this length, mm, in either direction, until set back
      # to 0 (no jam); within the stroke
      jam_at_mm: 0.0
      # the actuator moves at this fraction of its rate, (0, 2]
      rate_scale: 1.0
    # an unknown parameter given at start (a typo) is a start error, not only a warning
    strict_parameters: false
    # the standard parameter: follow /clock; every stamp is then sim time
    use_sim_time: false
    # rclpy's standard parameter (every node): serve ~/get_type_description
    start_type_description_service: true
    # QoS overrides (read at start; standard rclpy QoSOverridingOptions), e.g.:
    # qos_overrides:
    #   /actuator/length:
    #     subscription:
    #       reliability: reliable   # default best_effort: matches reliable and best-effort
    #       depth: 1000             # publishers alike; reliable matches reliable ones only
    #   /joint_states:
    #     publisher:
    #       reliability: reliable   # reliable | best_effort
    #       durability: volatile    # volatile | transient_local
    #       history: keep_last      # keep_last | keep_all
    #       depth: 1000
    # Each of /joint_states, /mechanism/joints, /mechanism/markers, /gear/position,
    # /diagnostics, /actuator/length (publisher in generate and command modes, subscription in
    # subscribe mode), /gear/disagree (publisher) and /gear/command (subscription), both in
    # command and subscribe modes, takes these four; names are fully qualified
    # (/left_gear/joint_states under a namespace).
