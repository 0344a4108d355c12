"""Real-ROS test harness: node processes and an in-process probe on its own rclpy context.

Tests wait for the content they need, never for a time: a wait ends as soon as
its condition holds, and its deadline is generous, so that a slow or loaded machine only
makes a passing test take longer. :data:`START_S` covers a node process's start-up and
discovery, :data:`WAIT_S` any one answer after that.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
import contextlib
import os
from pathlib import Path
import signal
import subprocess
import sys
import time
from typing import Any

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

REPO = Path(__file__).resolve().parent.parent
#: Node parameters for a reliable input (the default is best effort, which matches sensor
#: drivers but may lose a sample sent before the node's reader has matched, or in a flood).
RELIABLE_INPUT = {'qos_overrides./actuator/length.subscription.reliability': 'reliable'}
START_S = 60.0    # deadline: a node process starts, discovers the probe, answers
WAIT_S = 30.0     # deadline: one more answer from a node that is up
STOP_S = 60.0     # deadline: a signalled node exits (a recording finished)


class NodeProcess:
    """The gear_kinematics node in a child process, with its output captured to files."""

    def __init__(self, tmp_path: Path, params: dict[str, Any] | None = None,
                 command: list[str] | None = None, env: dict[str, str] | None = None) -> None:
        args = command or [sys.executable, '-m', 'gear_kinematics.ros.node']
        args = list(args) + ['--ros-args']
        for key, value in (params or {}).items():
            text = str(value).lower() if isinstance(value, bool) else str(value)
            args += ['-p', f'{key}:={text}']
        self.stdout_path = tmp_path / 'node.stdout'
        self.stderr_path = tmp_path / 'node.stderr'
        self._out = self.stdout_path.open('wb')
        self._err = self.stderr_path.open('wb')
        self.started = time.monotonic()   # for bounds relative to this node's own start-up
        self.process = subprocess.Popen(args, stdout=self._out, stderr=self._err, cwd=REPO,
                                        env={**os.environ, **(env or {})})

    def alive(self) -> bool:
        return self.process.poll() is None

    def stop(self, sig: int = signal.SIGINT, timeout_s: float = STOP_S) -> tuple[int, float]:
        """Send ``sig`` and wait; returns (exit code, seconds it took)."""
        start = time.monotonic()
        if self.alive():
            self.process.send_signal(sig)
        try:
            code = self.process.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.process.kill()
            code = self.process.wait()
        return code, time.monotonic() - start

    def output(self) -> str:
        return self.stdout_path.read_text() + self.stderr_path.read_text()

    def close(self) -> None:
        """Stop the node if it still runs: SIGINT first, SIGKILL only if that fails.

        A node killed outright leaves its DDS participant and shared-memory ports behind for
        its peers to time out; the probe destroyed just after once crashed (SIGSEGV in
        ``destroy_node``, a loaded CI run of the overload test).
        """
        if self.alive():
            self.stop(signal.SIGINT)
        self._out.close()
        self._err.close()


@contextlib.contextmanager
def node_process(tmp_path: Path, params: dict[str, Any] | None = None,
                 **kwargs: Any) -> Iterator[NodeProcess]:
    proc = NodeProcess(tmp_path, params, **kwargs)
    try:
        yield proc
    finally:
        proc.close()


class Probe:
    """An rclpy node on a private context that records what it receives."""

    def __init__(self, name: str = 'probe') -> None:
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = Node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.received: dict[str, list[tuple[float, Any]]] = {}

    def subscribe(self, msg_type: Any, topic: str, depth: int = 1000,
                  best_effort: bool = False) -> list[tuple[float, Any]]:
        bucket: list[tuple[float, Any]] = self.received.setdefault(topic, [])
        qos = QoSProfile(depth=depth, reliability=(
            ReliabilityPolicy.BEST_EFFORT if best_effort else ReliabilityPolicy.RELIABLE))
        self.node.create_subscription(
            msg_type, topic, lambda msg: bucket.append((time.monotonic(), msg)), qos)
        return bucket

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=min(0.01, max(end - time.monotonic(), 0.0)))

    def spin_until(self, condition: Callable[[], bool], timeout_s: float) -> bool:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if condition():
                return True
            self.executor.spin_once(timeout_sec=0.01)
        return condition()

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


@contextlib.contextmanager
def probe(name: str = 'probe') -> Iterator[Probe]:
    p = Probe(name)
    try:
        yield p
    finally:
        p.close()


def statuses(diagnostic_array: Any) -> dict[str, tuple[int, str, dict[str, str]]]:
    """Map each status name of a DiagnosticArray to (level, message, values)."""
    out = {}
    for status in diagnostic_array.status:
        level = status.level[0] if isinstance(status.level, bytes) else int(status.level)
        out[status.name] = (level, status.message, {kv.key: kv.value for kv in status.values})
    return out


def answered(p: Probe, call: Callable[[], Any], attempts: int = 6,
             timeout_s: float = 60.0) -> Any:
    """The result of an idempotent service call, asked again until it is answered.

    ``wait_for_service`` sees the server's request reader; its response writer may not have
    matched the client's reader yet, and a response sent before that is lost (seen on a
    loaded machine: a first call never answered). Asking again is safe only for calls that
    may run twice (get_state, get/list_parameters, a set to the same value).
    """
    for _ in range(attempts):
        future = call()
        if p.spin_until(future.done, timeout_s / attempts):
            return future.result()
    raise AssertionError(f'no answer in {attempts} attempts')
