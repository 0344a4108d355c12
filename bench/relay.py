"""A bare rclpy relay, the latency baseline of bench_node.py.

Float64 in on actuator/length, a seven-name JointState out on joint_states, with the same
QoS as the gear_kinematics node and nothing else: what any rclpy node pays per message.
At exit it prints its callback path's median (callback entry to the return of publish,
``callback_path_p50_us=...``), which bench_node.py sets beside the node's.
"""

from __future__ import annotations

import signal
import statistics
import threading
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from gear_kinematics.wire.si import JOINT_NAMES


class Relay(Node):
    """Float64 -> JointState with no computation."""

    def __init__(self) -> None:
        super().__init__('relay')
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self._pub = self.create_publisher(JointState, 'joint_states', qos)
        self._msg = JointState(name=list(JOINT_NAMES))
        self.create_subscription(Float64, 'actuator/length', self._on_input, qos)
        self.paths_ns: list[int] = []

    def _on_input(self, msg: Float64) -> None:
        entry_ns = time.perf_counter_ns()
        out = self._msg
        out.header.stamp = self.get_clock().now().to_msg()
        out.position = [msg.data, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
        out.velocity = [0.0] * 7
        self._pub.publish(out)
        self.paths_ns.append(time.perf_counter_ns() - entry_ns)


def print_callback_path(paths_ns: list[int]) -> None:
    """Print the callback path's median after a warm-up tenth, as bench_node.py reads it."""
    paths = paths_ns[len(paths_ns) // 10:]
    if paths:
        print(f'callback_path_p50_us={statistics.median(paths) * 1e-3:.1f}', flush=True)


def main() -> None:
    """Spin until SIGINT or SIGTERM."""
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stop.set())
    node = Relay()
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    while not stop.is_set():
        executor.spin_once(timeout_sec=0.1)
    executor.shutdown()
    print_callback_path(node.paths_ns)
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == '__main__':
    main()
