"""A bare rclpy relay, the latency baseline of bench_node.py.

Float64 in on actuator/length, a seven-name JointState out on joint_states, with the same
QoS as the gear_kinematics node and nothing else: what any rclpy node pays per message.
"""

from __future__ import annotations

import signal
import threading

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

    def _on_input(self, msg: Float64) -> None:
        out = self._msg
        out.header.stamp = self.get_clock().now().to_msg()
        out.position = [msg.data, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
        out.velocity = [0.0] * 7
        self._pub.publish(out)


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
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == '__main__':
    main()
