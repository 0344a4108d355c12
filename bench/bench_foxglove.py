"""The live view's cost: per sample in the node's thread, and on the node's latency at 1 kHz.

Part 1, in process: a LiveView serving the node's six topics gets, per sample at 1 kHz, what
the node hands it (joint_states, mechanism/joints and actuator/length as CDR bytes encoded by
rosbags beforehand, markers every 10th sample, diagnostics every 100th, and update() with the
solved state). The time of those calls is measured with no client, with a reading client
subscribed to everything, and with a client that subscribes to everything and never reads
(test/js/live_client.js --stall), interleaved round by round.

Part 2, the real node (subscribe mode) at 1 kHz input, latency from the publish of
actuator/length to the receipt of the matching joint_states in the driver (as
bench/bench_node.py): the server off, on with no client, on with a stalled client and on
with a reading client, interleaved round by round.

    .venv/bin/python bench/bench_foxglove.py [--rate HZ] [--seconds S] [--rounds N]

Needs Node.js and test/js's packages (`make setup`). Verdicts are ratios from this one run.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Iterator
import contextlib
import os
from pathlib import Path
import random
import shutil
import signal
import socket
import statistics
import subprocess
import sys
import threading
import time
from typing import Any, NamedTuple

from calibration import calibration_line
import numpy as np
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosbags.typesys import get_typestore, Stores
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from gear_kinematics.model.config import load_geometry
from gear_kinematics.model.kinematics import solve
from gear_kinematics.model.topology import MOBILE_JOINTS
from gear_kinematics.ros.live import LiveTopic, LiveView
from gear_kinematics.wire.msgdefs import message_definition
from gear_kinematics.wire.si import JOINT_NAMES, state_si

REPO = Path(__file__).resolve().parent.parent
JS_CLIENT = REPO / 'test' / 'js' / 'live_client.js'
S0_M, SPAN_M = 0.45, 0.15        # inside the Table 2 stroke, 443.593 to 612.193 mm
TYPES = {
    '/joint_states': 'sensor_msgs/msg/JointState',
    '/mechanism/joints': 'trajectory_msgs/msg/MultiDOFJointTrajectory',
    '/mechanism/markers': 'visualization_msgs/msg/MarkerArray',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
    '/gear/position': 'std_msgs/msg/String',
    '/actuator/length': 'std_msgs/msg/Float64',
}
CLIENTS = ('no client', 'reading client', 'stalled client')


def _percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(round(q * (len(ordered) - 1))))]


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(('127.0.0.1', 0))
        return int(sock.getsockname()[1])


def _drain(stream: Any) -> None:
    for _ in stream:
        pass


@contextlib.contextmanager
def client(kind: str, url: str) -> Iterator[None]:
    """A test/js client of ``kind`` (one of CLIENTS) connected to ``url`` while inside."""
    if kind == 'no client':
        yield
        return
    node_exe = shutil.which('node')
    if node_exe is None:
        raise SystemExit('bench_foxglove: Node.js is needed (and `make setup`)')
    args = [node_exe, str(JS_CLIENT), url, '--timeout-s', '3600']
    if kind == 'stalled client':
        args.append('--stall')
    proc = subprocess.Popen(args, cwd=JS_CLIENT.parent, stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL)
    try:
        assert proc.stdout is not None
        first = proc.stdout.readline()       # the advertisement: connected
        if not first:
            raise RuntimeError('the JS client could not connect')
        if kind == 'stalled client':
            proc.stdout.readline()           # {"op":"stalled"}: subscribed, reading no more
        else:
            threading.Thread(target=_drain, args=(proc.stdout,), daemon=True).start()
        time.sleep(0.3)                      # let the subscriptions reach the server
        yield
    finally:
        proc.kill()
        proc.wait()


# Part 1 ---------------------------------------------------------------------------------


class Payloads(NamedTuple):
    """Per sample CDR payloads and solved states, made before the timing."""

    joint_states: list[bytes]
    joints: list[bytes]
    length: list[bytes]
    markers: bytes
    diagnostics: bytes
    states: list[Any]


def _payloads(n: int) -> Payloads:
    """What the node hands the live view at n samples along the stroke, encoded beforehand."""
    store = get_typestore(Stores.ROS2_JAZZY)
    t = store.types
    g = load_geometry()
    stamp = t['builtin_interfaces/msg/Time'](sec=1, nanosec=0)
    header = t['std_msgs/msg/Header'](stamp=stamp, frame_id='gear_base')
    zero3 = t['geometry_msgs/msg/Vector3'](x=0.0, y=0.0, z=0.0)
    js, joints, length, states = [], [], [], []
    for i in range(n):
        s_mm = g.s0_mm + (g.s_end_mm - g.s0_mm) * i / n
        state = state_si(solve(g, s_mm, g.rate_mm_s))
        states.append(state)
        js.append(bytes(store.serialize_cdr(t['sensor_msgs/msg/JointState'](
            header=header, name=list(JOINT_NAMES), position=np.array(state.joint_position),
            velocity=np.array(state.joint_velocity), effort=np.array([], dtype=np.float64)),
            'sensor_msgs/msg/JointState')))
        transforms = [t['geometry_msgs/msg/Transform'](
            translation=t['geometry_msgs/msg/Vector3'](x=p[0], y=p[1], z=0.0),
            rotation=t['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0))
            for p in state.position_m]
        twists = [t['geometry_msgs/msg/Twist'](
            linear=t['geometry_msgs/msg/Vector3'](x=v[0], y=v[1], z=0.0), angular=zero3)
            for v in state.velocity_m_s]
        point = t['trajectory_msgs/msg/MultiDOFJointTrajectoryPoint'](
            transforms=transforms, velocities=twists, accelerations=twists,
            time_from_start=t['builtin_interfaces/msg/Duration'](sec=0, nanosec=0))
        joints.append(bytes(store.serialize_cdr(t['trajectory_msgs/msg/MultiDOFJointTrajectory'](
            header=header, joint_names=list(MOBILE_JOINTS), points=[point]),
            'trajectory_msgs/msg/MultiDOFJointTrajectory')))
        length.append(bytes(store.serialize_cdr(t['std_msgs/msg/Float64'](data=s_mm * 1e-3),
                                                'std_msgs/msg/Float64')))
    # Markers and diagnostics: payloads of the node's sizes (their content is not looked at).
    markers = b'\x00\x01\x00\x00' + bytes(2400)
    diagnostics = b'\x00\x01\x00\x00' + bytes(1200)
    return Payloads(js, joints, length, markers, diagnostics, states)


def per_sample_cost(view: LiveView, payloads: Payloads, rate_hz: float) -> list[float]:
    """Feed every sample at ``rate_hz`` (real time); the live view's time per sample, us."""
    costs = []
    period_ns = int(1e9 / rate_hz)
    next_ns = time.perf_counter_ns()
    log_ns = time.time_ns()
    for i, state in enumerate(payloads.states):
        while time.perf_counter_ns() < next_ns:
            time.sleep(0.0002)
        next_ns += period_ns
        log_ns += period_ns
        start = time.perf_counter_ns()
        view.publish('/actuator/length', payloads.length[i], log_ns)
        view.publish('/joint_states', payloads.joint_states[i], log_ns)
        view.publish('/mechanism/joints', payloads.joints[i], log_ns)
        if i % 10 == 0:
            view.publish('/mechanism/markers', payloads.markers, log_ns)
        if i % 100 == 0:
            view.publish('/diagnostics', payloads.diagnostics, log_ns)
        view.update(state, 1, log_ns)   # the node hands over the state it solved
        costs.append((time.perf_counter_ns() - start) * 1e-3)
    return costs


def part1(rate_hz: float, seconds: float, rounds: int) -> None:
    """The live view's per-sample cost with no, a reading and a stalled client."""
    n = int(rate_hz * seconds)
    payloads = _payloads(n)
    topics = [LiveTopic(topic, type_name, message_definition(type_name),
                        latched=topic == '/gear/position') for topic, type_name in TYPES.items()]
    results: dict[str, list[tuple[float, float, float]]] = {kind: [] for kind in CLIENTS}
    for r in range(rounds):
        for kind in CLIENTS:
            view = LiveView(host='127.0.0.1', port=0, topics=topics, frame_id='gear_base',
                            geometry=load_geometry(), log=lambda level, text: None)
            try:
                with client(kind, view.url):
                    costs = per_sample_cost(view, payloads, rate_hz)
            finally:
                view.close()
            p50, p99 = _percentile(costs, 0.5), _percentile(costs, 0.99)
            mean = statistics.fmean(costs)
            results[kind].append((p50, p99, mean))
            print(f'  round {r + 1} {kind:15s} per sample p50 {p50:7.1f} us p99 {p99:7.1f} us '
                  f'mean {mean:7.1f} us max {max(costs):8.1f} us', flush=True)
    budget_us = 1e6 / rate_hz
    print(f'\nPart 1: live view calls per sample at {rate_hz:g} Hz, {n} samples x {rounds} '
          f'rounds (medians of rounds); budget {budget_us:.0f} us per sample')
    print('| client | p50 per sample (us) | p99 per sample (us) | mean per sample (us) '
          '| mean / budget |')
    print('|---|---|---|---|---|')
    for kind in CLIENTS:
        p50, p99, mean = (statistics.median(x[i] for x in results[kind]) for i in range(3))
        print(f'| {kind} | {p50:.1f} | {p99:.1f} | {mean:.1f} | '
              f'{100 * mean / budget_us:.1f} % |')
    print('(the scene is built at 10 Hz, every 100th sample at 1 kHz: it sets the p99)')


# Part 2 ---------------------------------------------------------------------------------


class Round(NamedTuple):
    """One measured run of the node."""

    target: str
    sent: int
    answered: int
    p50_ms: float
    p99_ms: float


def _start_node(ns: str, port: int | None) -> subprocess.Popen[bytes]:
    cmd = [sys.executable, '-m', 'gear_kinematics.ros.node', '--ros-args', '-r',
           f'__ns:={ns}', '--log-level', 'warn', '-p', 'mode:=subscribe',
           '-p', 'input_timeout_s:=5.0', '-p', 'console_status:=false']
    if port is not None:
        cmd += ['-p', f'foxglove_port:={port}']
    return subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.DEVNULL)


def node_latency(driver: Node, executor: SingleThreadedExecutor, target: str, rate_hz: float,
                 seconds: float) -> Round:
    """One run of the node with the server and client of ``target``."""
    ns = f'/bench_fox_{random.randrange(1 << 30)}'
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    pub = driver.create_publisher(Float64, f'{ns}/actuator/length', qos)
    n = int(rate_hz * seconds)
    warmup = int(rate_hz * 0.2)
    step = SPAN_M / (n + warmup)
    sent_ns = [0] * (n + warmup)
    got_ns: dict[int, int] = {}

    def on_state(msg: JointState) -> None:
        i = round((msg.position[0] - S0_M) / step)
        got_ns.setdefault(i, time.perf_counter_ns())

    sub = driver.create_subscription(JointState, f'{ns}/joint_states', on_state, qos)
    port = None if target == 'server off' else _free_port()
    proc = _start_node(ns, port)
    kind = 'no client' if target in ('server off', 'no client') else target
    try:
        deadline = time.monotonic() + 30.0
        while pub.get_subscription_count() == 0 or driver.count_publishers(
                f'{ns}/joint_states') == 0:
            executor.spin_once(timeout_sec=0.05)
            if time.monotonic() > deadline or proc.poll() is not None:
                raise RuntimeError(f'the node ({target}) did not come up')
        with client(kind, f'ws://127.0.0.1:{port}'):
            time.sleep(0.3)

            def publish_all() -> None:
                period_ns = int(1e9 / rate_hz)
                next_ns = time.perf_counter_ns()
                for i in range(n + warmup):
                    while True:
                        now = time.perf_counter_ns()
                        if now >= next_ns:
                            break
                        if next_ns - now > 200_000:
                            time.sleep((next_ns - now - 150_000) * 1e-9)
                    sent_ns[i] = time.perf_counter_ns()
                    pub.publish(Float64(data=S0_M + i * step))
                    next_ns += period_ns

            thread = threading.Thread(target=publish_all, daemon=True)
            thread.start()
            while thread.is_alive():
                executor.spin_once(timeout_sec=0.001)
            end = time.monotonic() + 1.0
            while time.monotonic() < end and len(got_ns) < n + warmup:
                executor.spin_once(timeout_sec=0.01)
            alive = proc.poll() is None
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
        driver.destroy_subscription(sub)
        driver.destroy_publisher(pub)
    if not alive:
        raise RuntimeError(f'the node ({target}) died during the run')
    latencies = [(got_ns[i] - sent_ns[i]) * 1e-6 for i in range(warmup, n + warmup)
                 if i in got_ns]
    return Round(target, n, len(latencies), _percentile(latencies, 0.5),
                 _percentile(latencies, 0.99))


def part2(rate_hz: float, seconds: float, rounds: int) -> None:
    """The node's latency: server off, on with no, a reading and a stalled client."""
    os.environ.setdefault('ROS_DOMAIN_ID', str(random.randint(1, 101)))
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    context = Context()
    rclpy.init(context=context)
    driver = Node('bench_foxglove_driver', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(driver)
    targets = ('server off',) + CLIENTS
    results: list[Round] = []
    try:
        for r in range(rounds):
            for target in targets:
                result = node_latency(driver, executor, target, rate_hz, seconds)
                results.append(result)
                print(f'  round {r + 1} {target:15s} answered {result.answered:5d}/'
                      f'{result.sent} p50 {result.p50_ms:6.3f} ms p99 {result.p99_ms:6.3f} ms',
                      flush=True)
    finally:
        executor.shutdown()
        driver.destroy_node()
        rclpy.try_shutdown(context=context)

    def med(target: str, field: Callable[[Round], float]) -> float:
        return statistics.median(field(x) for x in results if x.target == target)

    print(f'\nPart 2: the node at {rate_hz:g} Hz input for {seconds:g} s x {rounds} rounds '
          '(medians of rounds)')
    print('| node | p50 latency (ms) | p99 latency (ms) | answered |')
    print('|---|---|---|---|')
    for target in targets:
        answered = sum(x.answered for x in results if x.target == target)
        sent = sum(x.sent for x in results if x.target == target)
        label = target if target == 'server off' else f'server on, {target}'
        print(f'| {label} | {med(target, lambda x: x.p50_ms):.3f} | '
              f'{med(target, lambda x: x.p99_ms):.3f} | {answered}/{sent} |')
    base = med('no client', lambda x: x.p99_ms)
    stalled = med('stalled client', lambda x: x.p99_ms)
    off = med('server off', lambda x: x.p99_ms)
    print(f'\np99 stalled client / no client = {stalled / base:.2f}; '
          f'server on, no client / server off = {base / off:.2f}')


def main() -> int:
    """Print the calibration line, then both parts."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--rate', type=float, default=1000.0, help='sample rate, Hz')
    parser.add_argument('--seconds', type=float, default=4.0, help='per round, s')
    parser.add_argument('--rounds', type=int, default=3)
    parser.add_argument('--part', choices=('1', '2', 'both'), default='both')
    args = parser.parse_args()
    print(calibration_line(), flush=True)
    if args.part in ('1', 'both'):
        part1(args.rate, args.seconds, args.rounds)
    if args.part in ('2', 'both'):
        part2(args.rate, args.seconds, args.rounds)
    return 0


if __name__ == '__main__':
    sys.exit(main())
