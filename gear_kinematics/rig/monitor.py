"""The rig's monitor: what the node answers, stamped by the middleware, decoded after the run.

Every subscription is raw (the serialized CDR bytes) and its callback takes the message info
the middleware fills in: ``source_timestamp`` (set by the writer when it wrote the sample)
and ``received_timestamp`` (set by this process's reader when the sample arrived), both in
ns on the machine's system clock. A latency taken from those two is the node's and the
transport's, whatever the monitor's executor was busy with when the callback ran; the
callback itself only appends, so the monitor takes little CPU from the node it measures.
The messages are deserialised once the run is over.
"""

from __future__ import annotations

import threading
import time
from typing import Any, NamedTuple

from gear_kinematics.wire import topics


class Received(NamedTuple):
    """One sample as the monitor received it."""

    source_ns: int          # middleware: when the writer wrote it (system clock, ns)
    received_ns: int        # middleware: when this process's reader got it (system clock, ns)
    dispatched_ns: int      # when the monitor's callback ran (system clock, ns)
    data: bytes             # the serialized message


class Decoded(NamedTuple):
    """A received sample and its message, deserialised after the run."""

    received: Received
    msg: Any


class SpinThread:
    """One node's callbacks run by an executor in a thread of its own, until :meth:`stop`.

    Parameters
    ----------
    node : rclpy.node.Node
        The node to spin (its context must be initialised).
    name : str
        The thread's name.
    """

    def __init__(self, node: Any, name: str) -> None:
        from rclpy.executors import SingleThreadedExecutor

        self._executor = SingleThreadedExecutor(context=node.context)
        self._executor.add_node(node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, name=name, daemon=True)

    def start(self) -> None:
        """Start spinning."""
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop.is_set():
            self._executor.spin_once(timeout_sec=0.05)

    def stop(self) -> None:
        """Stop spinning and shut the executor down (waits for a callback in progress)."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join()
        self._executor.shutdown()


class Monitor:
    """Raw, middleware-stamped subscriptions on the rig's node, spun in their own thread.

    Parameters
    ----------
    node : rclpy.node.Node
        The rig's node (its context must be initialised).
    """

    def __init__(self, node: Any) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState
        from std_msgs.msg import String
        from trajectory_msgs.msg import MultiDOFJointTrajectory

        # rclpy's QoSProfile takes **kwargs untyped.
        reliable = QoSProfile(  # type: ignore[no-untyped-call]
            depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        latched = QoSProfile(  # type: ignore[no-untyped-call]
            depth=1, reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL)
        diagnostics = QoSProfile(  # type: ignore[no-untyped-call]
            depth=100, reliability=ReliabilityPolicy.RELIABLE)
        self.types: dict[str, Any] = {
            topics.JOINT_STATES: JointState, topics.JOINTS: MultiDOFJointTrajectory,
            topics.GEAR_POSITION: String, topics.DIAGNOSTICS: DiagnosticArray}
        qos = {topics.JOINT_STATES: reliable, topics.JOINTS: reliable,
               topics.GEAR_POSITION: latched, topics.DIAGNOSTICS: diagnostics}
        self.streams: dict[str, list[Received]] = {topic: [] for topic in self.types}
        self._subscriptions = [
            node.create_subscription(msg_type, topic, self._appender(self.streams[topic]),
                                     qos[topic], raw=True)
            for topic, msg_type in self.types.items()]
        self._spinner = SpinThread(node, 'rig_monitor')

    @staticmethod
    def _appender(bucket: list[Received]) -> Any:
        def on_message(data: bytes, info: dict[str, Any]) -> None:
            bucket.append(Received(info['source_timestamp'], info['received_timestamp'],
                                   time.time_ns(), data))
        return on_message

    def start(self) -> None:
        """Spin the subscriptions in the monitor's thread."""
        self._spinner.start()

    def stop(self) -> None:
        """Stop spinning; what was received stays in :attr:`streams`."""
        self._spinner.stop()

    def matched(self) -> bool:
        """True once every subscription has matched the node's publisher."""
        return all(int(sub.get_publisher_count()) > 0 for sub in self._subscriptions)

    def count(self, topic: str) -> int:
        """Samples received so far on ``topic``."""
        return len(self.streams[topic])

    def decoded(self, topic: str, start: int = 0) -> list[Decoded]:
        """The samples received on ``topic`` from the ``start``-th on, deserialised, in order."""
        from rclpy.serialization import deserialize_message
        msg_type = self.types[topic]
        return [Decoded(r, deserialize_message(r.data, msg_type))
                for r in self.streams[topic][start:]]
