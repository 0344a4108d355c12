"""The least a Python rclpy process can do per sample: the CPU floor of bench_node.py.

Raw std_msgs/Float64 CDR taken from a wait set (rclpy's ``take_message`` on the subscription
handle with raw=True, as gear_kinematics/ros/input_loop.py takes the node's input), its value
patched into a fixed sensor_msgs/JointState template (gear_kinematics/wire/encode.py) and the
bytes published raw on joint_states. No executor, no message objects, no computation; the
node's QoS (best-effort input, reliable keep-last-1000 output). At exit it prints its callback
path's median (samples taken to the last publish returned, per sample,
``callback_path_p50_us=...``), which bench_node.py sets beside the others.

With ``--solve`` it is the solve relay: the same loop doing the node's own per-sample work
and nothing else. Each length is solved (``solve_scalar`` on the default geometry, then
``state_si``), and joint_states and mechanism/joints are filled from the state and published.
There is no rate estimate, no diagnostics, no recording and no executor. What it costs over
the raw relay is the least the node can add.
"""

from __future__ import annotations

import argparse
import signal
import struct
import threading
import time

import rclpy
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from relay import print_callback_path  # bench/, beside this script
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from trajectory_msgs.msg import MultiDOFJointTrajectory

from gear_kinematics.model.config import load_config
from gear_kinematics.model.kinematics import solve_scalar
from gear_kinematics.model.topology import MOBILE_JOINTS
from gear_kinematics.ros.qos import input_qos, RELIABLE_OUTPUT
from gear_kinematics.wire.encode import JointStateTemplate, JointTrajectoryTemplate
from gear_kinematics.wire.si import JOINT_NAMES, M_PER_MM, state_si

_FLOAT64 = struct.Struct('<4xd').unpack_from
_WAIT_NS = 100_000_000  # how soon a stop request is noticed
_BATCH = 1000


def main() -> None:
    """Relay until SIGINT or SIGTERM."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--solve', action='store_true',
                        help="solve each sample and publish both of the node's messages")
    solve = parser.parse_known_args()[0].solve  # the rest are the ROS arguments
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stop.set())
    node = Node('raw_relay')
    pub = node.create_publisher(JointState, 'joint_states', RELIABLE_OUTPUT)
    sub = node.create_subscription(Float64, 'actuator/length', lambda _: None, input_qos(),
                                   raw=True)
    template = JointStateTemplate(JOINT_NAMES, 'gear_base')
    if solve:  # the node's second message; the raw relay itself has no other endpoint
        geometry = load_config().geometry
        joints_pub = node.create_publisher(MultiDOFJointTrajectory, 'mechanism/joints',
                                           RELIABLE_OUTPUT)
        publish_joints = joints_pub.publish
        encode_joints = JointTrajectoryTemplate(MOBILE_JOINTS, 'gear_base').encode
    mm_per_m = 1.0 / M_PER_MM
    zeros = [0.0] * (len(JOINT_NAMES) - 1)
    velocity = [0.0] * len(JOINT_NAMES)
    wait_set = _rclpy.WaitSet(1, 0, 0, 0, 0, 0, node.context.handle)
    take, msg_type, handle = sub.handle.take_message, sub.msg_type, sub.handle
    publish, encode, clock = pub.publish, template.encode, time.perf_counter_ns
    paths_ns: list[int] = []
    while not stop.is_set():
        wait_set.clear_entities()
        wait_set.add_subscription(handle)
        wait_set.wait(_WAIT_NS)
        entry_ns = clock()
        taken = 0
        while taken < _BATCH:
            got = take(msg_type, True)
            if got is None:
                break
            if solve:
                stamp_ns = time.time_ns()
                state = state_si(solve_scalar(geometry, _FLOAT64(got[0])[0] * mm_per_m))
                publish(encode(stamp_ns, state.joint_position, state.joint_velocity))
                publish_joints(encode_joints(stamp_ns, state.position_xy_m,
                                             state.velocity_xy_m_s, state.acceleration_xy_m_s2))
            else:
                publish(encode(time.time_ns(), [_FLOAT64(got[0])[0], *zeros], velocity))
            taken += 1
        if taken:
            paths_ns.append((clock() - entry_ns) // taken)
    print_callback_path(paths_ns)
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == '__main__':
    main()
