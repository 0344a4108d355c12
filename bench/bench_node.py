"""Latency of the live node at 1 kHz, against a bare rclpy relay measured in the same run.

A driver publishes actuator/length at a fixed rate from a thread and receives joint_states in
the same process, so both ends of every latency use one monotonic clock. The node (subscribe
mode) and the relay (bench/relay.py) run in their own processes and namespaces, one at a time
and interleaved over several rounds, so that they share the machine's noise.

    .venv/bin/python bench/bench_node.py [--rate HZ] [--seconds S] [--rounds N] [--record]

Verdicts are ratios and percentiles from this one run, never a bare time.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
import random
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from typing import NamedTuple

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

REPO = Path(__file__).resolve().parent.parent
S0_M, SPAN_M = 0.45, 0.15        # inside the Table 2 stroke, 443.593 to 612.193 mm


class Round(NamedTuple):
    """One measured run of one target."""

    target: str
    sent: int
    answered: int
    p50_ms: float
    p99_ms: float
    max_ms: float


def _percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(round(q * (len(ordered) - 1))))]


def _start(target: str, ns: str, record_dir: str | None) -> subprocess.Popen[bytes]:
    if target == 'relay':
        cmd = [sys.executable, str(REPO / 'bench' / 'relay.py')]
    else:
        cmd = [sys.executable, '-m', 'gear_kinematics.ros.node']
    cmd += ['--ros-args', '-r', f'__ns:={ns}', '--log-level', 'warn']
    if target != 'relay':
        cmd += ['-p', 'mode:=subscribe', '-p', 'input_timeout_s:=5.0']
        if record_dir:
            cmd += ['-p', f'record_path:={record_dir}']
    return subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.DEVNULL)


def measure(driver: Node, executor: SingleThreadedExecutor, target: str, rate_hz: float,
            seconds: float, record: bool) -> Round:
    """Run one target process and measure every sample's latency."""
    ns = f'/bench_{target}_{random.randrange(1 << 30)}'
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
    record_dir = tempfile.mkdtemp(prefix='bench_rec_') if record else None
    proc = _start(target, ns, record_dir)
    try:
        deadline = time.monotonic() + 30.0
        while pub.get_subscription_count() == 0 or driver.count_publishers(
                f'{ns}/joint_states') == 0:
            executor.spin_once(timeout_sec=0.05)
            if time.monotonic() > deadline or proc.poll() is not None:
                raise RuntimeError(f'{target} did not come up')
        time.sleep(0.5)  # let reliable matching settle both ways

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
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
        driver.destroy_subscription(sub)
        driver.destroy_publisher(pub)
    latencies = [(got_ns[i] - sent_ns[i]) * 1e-6 for i in range(warmup, n + warmup)
                 if i in got_ns]
    return Round(target + (' +rec' if record else ''), n, len(latencies),
                 _percentile(latencies, 0.5), _percentile(latencies, 0.99), max(latencies))


def main() -> int:
    """Run the rounds and print the table and the verdicts."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--rate', type=float, default=1000.0, help='input rate, Hz')
    parser.add_argument('--seconds', type=float, default=4.0, help='per round, s')
    parser.add_argument('--rounds', type=int, default=3)
    parser.add_argument('--record', action='store_true',
                        help='also run the node with recording on (record_path set)')
    args = parser.parse_args()
    os.environ.setdefault('ROS_DOMAIN_ID', str(random.randint(1, 101)))
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    context = Context()
    rclpy.init(context=context)
    driver = Node('bench_driver', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(driver)
    targets = [('relay', False), ('node', False)] + ([('node', True)] if args.record else [])
    rounds: list[Round] = []
    for _ in range(args.rounds):
        for target, record in targets:
            r = measure(driver, executor, target, args.rate, args.seconds, record)
            rounds.append(r)
            print(f'  {r.target:10s} sent {r.sent:5d} answered {r.answered:5d} '
                  f'p50 {r.p50_ms:6.3f} ms p99 {r.p99_ms:6.3f} ms max {r.max_ms:7.3f} ms',
                  flush=True)
    executor.shutdown()
    driver.destroy_node()
    rclpy.try_shutdown(context=context)

    def med(name: str, field: str) -> float:
        return statistics.median(getattr(r, field) for r in rounds if r.target == name)

    print(f'\n{args.rate:g} Hz for {args.seconds:g} s x {args.rounds} rounds (medians of rounds)')
    print('| target | p50 latency (ms) | p99 latency (ms) | answered |')
    print('|---|---|---|---|')
    names = sorted({r.target for r in rounds}, key=[r.target for r in rounds].index)
    for name in names:
        answered = sum(r.answered for r in rounds if r.target == name)
        sent = sum(r.sent for r in rounds if r.target == name)
        print(f'| {name} | {med(name, "p50_ms"):.3f} | {med(name, "p99_ms"):.3f} | '
              f'{answered}/{sent} |')
    ratio = med('node', 'p50_ms') / med('relay', 'p50_ms')
    every = all(r.answered == r.sent for r in rounds if r.target.startswith('node'))
    verdict = 'PASS' if ratio <= 3 else 'FAIL'
    print(f'\nnode p50 / relay p50 = {ratio:.2f}  (target <= 3): {verdict}')
    p99 = med('node', 'p99_ms')
    print(f'node p99 = {p99:.3f} ms  (target <= 5 ms): {"PASS" if p99 <= 5.0 else "FAIL"}')
    print(f'every sample answered: {"PASS" if every else "FAIL"}')
    if args.record:
        rec = med('node +rec', 'p99_ms')
        print(f'node p99 with recording {rec:.3f} ms vs off {p99:.3f} ms: ratio {rec / p99:.2f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
