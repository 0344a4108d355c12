"""Latency, capacity and CPU of the live node, against two rclpy relays in the same run.

A driver publishes actuator/length at a fixed rate from a thread (pre-serialized Float64) and
takes joint_states raw in a WaitSet loop in the same process, so both ends of every latency
use one monotonic clock and the driver stays cheap at high rates. The targets run in their
own processes and namespaces, one at a time and interleaved, so that they share the machine's
noise: the raw relay (bench/raw_relay.py: raw bytes from a wait set, a patched JointState
template published raw; the least a Python rclpy process can do), the solve relay (the same
loop with the node's own per-sample work: each length solved and both of the node's messages
published; the least the node can cost), the bare relay
(bench/relay.py: SingleThreadedExecutor, JointState built from Python objects), the node
(subscribe mode) and the node recording, its bag split every ``--split-s`` seconds. Each
process's CPU time (all its threads, from /proc/<pid>/task/*/schedstat) over the round gives
its CPU per input sample; the node's own callback-path median (input taken to last publish)
comes from its ``Input overrun`` diagnostic.

    .venv/bin/python bench/bench_node.py [--rate HZ] [--seconds S] [--rounds N] [--split-s S]
    .venv/bin/python bench/bench_node.py --capacity [--seconds S] [--max-rate HZ]
    .venv/bin/python bench/bench_node.py --hot CALLS

Default mode (1 kHz): every sample answered, node p50 <= 1.5 x relay p50, node CPU per sample
<= the relay's, node recording (and splitting) at most 1.5 x the raw relay's CPU per sample,
as the median of the rounds' ratios (each round's targets run back to back), with the solve
relay's ratio beside it: the part of that ratio the model and the second message take before
any of the node's other work; node callback path beside the relays' (which print theirs at
exit).
``--capacity`` steps the rate 250, 500, 1000, 2000, 4000 Hz and upward (doubling) until no
target keeps up, and reports for each target the highest rate with >= 99.9 % answered and
p99 <= 10 ms, and the p99 at about twice that rate.
Verdicts are ratios and percentiles from this one run; the calibration line comes first.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
import random
import shutil
import signal
import statistics
import struct
import subprocess
import sys
import tempfile
import threading
import time
from typing import Any, NamedTuple

import rclpy
from rclpy.context import Context
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

sys.path.insert(0, str(Path(__file__).resolve().parent))
from calibration import calibration_line  # noqa: E402

from gear_kinematics.wire.encode import float64_cdr  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
S0_M, SPAN_M = 0.45, 0.15        # inside the Table 2 stroke, 443.593 to 612.193 mm
OVERRUN = 'Input overrun'
RECORDER = 'Recorder'
ANSWERED_MIN = 0.999
P99_MAX_MS = 10.0
RAW_CPU_MAX = 1.5           # node +rec CPU per sample / raw relay's
CAPACITY_RATES = (250, 500, 1000, 2000, 4000)
HOT_CALLS_MAX = 3000


class Round(NamedTuple):
    """One measured run of one target."""

    target: str
    rate_hz: float
    sent: int
    answered: int
    p50_ms: float
    p99_ms: float
    max_ms: float
    cpu_us_per_sample: float
    callback_p50_us: float | None
    files: int = 0          # .mcap files the node's recording ended with
    writer_us_per_sample: float | None = None  # the recording's writer thread, node +rec


def _percentile(values: list[float], q: float) -> float:
    if not values:
        return float('nan')
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(round(q * (len(ordered) - 1))))]


def _cpu_ns(pid: int) -> int:
    """CPU time of every thread of process ``pid`` so far, ns (scheduler statistics)."""
    total = 0
    for task in Path(f'/proc/{pid}/task').iterdir():
        try:
            total += int((task / 'schedstat').read_text().split()[0])
        except (OSError, IndexError, ValueError):
            continue  # a thread that just ended
    return total


def _first_position(data: bytes) -> float:
    """position[0] of a little-endian sensor_msgs/JointState CDR payload."""
    u32 = struct.Struct('<I').unpack_from
    pos = 4 + 8                                  # encapsulation, stamp
    pos += 4 + u32(data, pos)[0]                 # frame_id
    pos += -(pos - 4) % 4
    count = u32(data, pos)[0]
    pos += 4
    for _ in range(count):                       # names
        pos += 4 + u32(data, pos)[0]
        pos += -(pos - 4) % 4
    pos += 4                                     # position's length
    pos += -(pos - 4) % 8
    return float(struct.unpack_from('<d', data, pos)[0])


RELAYS = {'relay': ['relay.py'], 'raw relay': ['raw_relay.py'],
          'solve relay': ['raw_relay.py', '--solve']}
#: Parameters every node target gets besides the bench's own (--config sets its geometry).
NODE_PARAMS: list[str] = []


def _start(target: str, ns: str, record_dir: str | None, split_s: float
           ) -> subprocess.Popen[str]:
    relay = target in RELAYS
    if relay:
        script, *options = RELAYS[target]
        cmd = [sys.executable, str(REPO / 'bench' / script), *options]
    else:
        cmd = [sys.executable, '-m', 'gear_kinematics.ros.node']
    # /diagnostics is absolute: remapped into the namespace, so that only this node's counts.
    cmd += ['--ros-args', '-r', f'__ns:={ns}', '-r', f'/diagnostics:={ns}/diagnostics',
            '--log-level', 'warn']
    if not relay:
        cmd += ['-p', 'mode:=subscribe', '-p', 'input_timeout_s:=5.0', *NODE_PARAMS]
        if record_dir:
            cmd += ['-p', f'record_path:={record_dir}', '-p', f'max_bag_duration_s:={split_s}']
    # The relays print their callback path at exit; the node reports its own in /diagnostics.
    return subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE if relay
                            else subprocess.DEVNULL, text=True)


class Driver:
    """The bench's rclpy side: one node, a raw joint_states taker and a diagnostics taker."""

    def __init__(self) -> None:
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = Node('bench_driver', context=self.context)

    def close(self) -> None:
        """Destroy the node and shut its context down."""
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)

    def _take_until(self, subs: list[Any], handlers: list[Any], done: Any,
                    timeout_s: float) -> None:
        """Take every ready message of ``subs`` until ``done()`` or ``timeout_s`` passes."""
        wait_set = _rclpy.WaitSet(len(subs), 0, 0, 0, 0, 0, self.context.handle)
        end = time.monotonic() + timeout_s
        while not done() and time.monotonic() < end:
            wait_set.clear_entities()
            for sub in subs:
                wait_set.add_subscription(sub.handle)
            wait_set.wait(10_000_000)
            for sub, handle in zip(subs, handlers, strict=True):
                while True:
                    taken = sub.handle.take_message(sub.msg_type, sub.raw)
                    if taken is None:
                        break
                    handle(taken[0])

    def measure(self, target: str, rate_hz: float, seconds: float, record: bool,
                split_s: float = 0.0) -> Round:
        """Run one target process at ``rate_hz`` and measure every sample's latency."""
        node = self.node
        ns = f'/bench_{target.replace(" ", "_")}_{random.randrange(1 << 30)}'
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        pub = node.create_publisher(Float64, f'{ns}/actuator/length', qos)
        n = int(rate_hz * seconds)
        warmup = int(rate_hz * 0.2)
        step = SPAN_M / (n + warmup)
        payloads = [float64_cdr(S0_M + i * step) for i in range(n + warmup)]
        sent_ns = [0] * (n + warmup)
        got_ns: dict[int, int] = {}
        paths_us: list[float] = []
        writer_cpu: list[tuple[float, float]] = []  # (received s, writer thread CPU s)

        def on_state(data: bytes) -> None:
            i = round((_first_position(data) - S0_M) / step)
            got_ns.setdefault(i, time.perf_counter_ns())

        def on_diagnostics(msg: Any) -> None:
            for status in msg.status:
                if status.name.endswith(RECORDER) and publishing.is_set():
                    cpu_s = dict((kv.key, kv.value) for kv in status.values).get('writer_cpu_s')
                    if cpu_s is not None:
                        writer_cpu.append((time.perf_counter(), float(cpu_s)))
                if status.name.endswith(OVERRUN):
                    value = dict((kv.key, kv.value) for kv in status.values).get(
                        'callback_path_p50_us', 'nan')
                    if value != 'nan' and publishing.is_set():
                        paths_us.append(float(value))

        from diagnostic_msgs.msg import DiagnosticArray
        sub = node.create_subscription(JointState, f'{ns}/joint_states', lambda _: None, qos,
                                       raw=True)
        diag = node.create_subscription(DiagnosticArray, f'{ns}/diagnostics', lambda _: None,
                                        100)
        subs, handlers = [sub, diag], [on_state, on_diagnostics]
        record_dir = tempfile.mkdtemp(prefix='bench_rec_') if record else None
        proc = _start(target, ns, record_dir, split_s)
        files = 0
        publishing = threading.Event()
        try:
            deadline = time.monotonic() + 60.0
            while pub.get_subscription_count() == 0 or node.count_publishers(
                    f'{ns}/joint_states') == 0:
                self._take_until(subs, handlers, lambda: False, 0.05)
                if time.monotonic() > deadline or proc.poll() is not None:
                    raise RuntimeError(f'{target} did not come up')
            self._take_until(subs, handlers, lambda: False, 0.5)  # let matching settle

            def publish_all() -> None:
                period_ns = int(1e9 / rate_hz)
                next_ns = time.perf_counter_ns()
                for i in range(n + warmup):
                    now = time.perf_counter_ns()
                    if next_ns > now:
                        time.sleep((next_ns - now) * 1e-9)
                    sent_ns[i] = time.perf_counter_ns()
                    pub.publish(payloads[i])
                    next_ns += period_ns

            cpu0 = _cpu_ns(proc.pid)
            publishing.set()
            thread = threading.Thread(target=publish_all, daemon=True)
            thread.start()
            self._take_until(subs, handlers, lambda: not thread.is_alive(), seconds + 60.0)
            thread.join()
            self._take_until(subs, handlers, lambda: len(got_ns) >= n + warmup, 1.0)
            cpu1 = _cpu_ns(proc.pid)
            publishing.clear()
        finally:
            proc.send_signal(signal.SIGINT)
            try:
                out, _ = proc.communicate(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
                out, _ = proc.communicate()
            for line in (out or '').splitlines():
                if line.startswith('callback_path_p50_us='):
                    paths_us.append(float(line.split('=', 1)[1]))
            node.destroy_subscription(sub)
            node.destroy_subscription(diag)
            node.destroy_publisher(pub)
            if record_dir:
                files = len(list(Path(record_dir).glob('*.mcap')))
                shutil.rmtree(record_dir, ignore_errors=True)
        latencies = [(got_ns[i] - sent_ns[i]) * 1e-6 for i in range(warmup, n + warmup)
                     if i in got_ns]
        writer_us = None
        if len(writer_cpu) >= 2:  # its CPU per second over the samples per second
            (t0, c0), (t1, c1) = writer_cpu[0], writer_cpu[-1]
            writer_us = (c1 - c0) / (t1 - t0) / rate_hz * 1e6
        return Round(target + (' +rec' if record else ''), rate_hz, n, len(latencies),
                     _percentile(latencies, 0.5), _percentile(latencies, 0.99),
                     max(latencies, default=float('nan')), (cpu1 - cpu0) * 1e-3 / (n + warmup),
                     statistics.median(paths_us) if paths_us else None, files, writer_us)


TARGETS = (('raw relay', False), ('solve relay', False), ('relay', False), ('node', False),
           ('node', True))
NAMES = tuple(t + (' +rec' if rec else '') for t, rec in TARGETS)


def _print_round(r: Round) -> None:
    path = '' if r.callback_p50_us is None else f' callback path p50 {r.callback_p50_us:6.1f} us'
    files = f' {r.files} files' if r.files else ''
    if r.writer_us_per_sample is not None:
        files += f', writer thread {r.writer_us_per_sample:.1f} us/sample'
    print(f'  {r.rate_hz:6.0f} Hz {r.target:10s} answered {r.answered:6d}/{r.sent:6d} '
          f'p50 {r.p50_ms:7.3f} ms p99 {r.p99_ms:8.3f} ms max {r.max_ms:8.3f} ms '
          f'CPU {r.cpu_us_per_sample:6.1f} us/sample{path}{files}', flush=True)


def _keeps_up(r: Round) -> bool:
    return r.answered >= ANSWERED_MIN * r.sent and r.p99_ms <= P99_MAX_MS


def run_default(driver: Driver, rate_hz: float, seconds: float, rounds: int,
                split_s: float) -> list[Round]:
    """Interleaved rounds at one rate; prints the table and the verdicts."""
    results: list[Round] = []
    per_round: list[dict[str, Round]] = []
    for i in range(rounds):
        order = TARGETS if i % 2 == 0 else TARGETS[::-1]  # neither end always first
        this: dict[str, Round] = {}
        for target, record in order:
            r = driver.measure(target, rate_hz, seconds, record, split_s)
            results.append(r)
            this[r.target] = r
            _print_round(r)
        per_round.append(this)

    def med(name: str, field: str) -> float:
        values = [getattr(r, field) for r in results if r.target == name]
        values = [v for v in values if v is not None]
        return statistics.median(values) if values else float('nan')

    def raw_ratios(name: str) -> list[float]:
        """The target's CPU per sample over the raw relay's of the same round, per round."""
        return [r[name].cpu_us_per_sample / r['raw relay'].cpu_us_per_sample
                for r in per_round]

    split = f', recording split every {split_s:g} s' if split_s else ''
    print(f'\n{rate_hz:g} Hz for {seconds:g} s x {rounds} rounds (medians of rounds{split})')
    print('| target | p50 latency (ms) | p99 latency (ms) | answered | CPU per sample (us) |'
          ' CPU / raw relay (median, range of rounds) | callback path p50 (us) |')
    print('|---|---|---|---|---|---|---|')
    for name in NAMES:
        answered = sum(r.answered for r in results if r.target == name)
        sent = sum(r.sent for r in results if r.target == name)
        path = med(name, 'callback_p50_us')
        ratios = raw_ratios(name)
        print(f'| {name} | {med(name, "p50_ms"):.3f} | {med(name, "p99_ms"):.3f} | '
              f'{answered}/{sent} | {med(name, "cpu_us_per_sample"):.1f} | '
              f'{statistics.median(ratios):.2f} ({min(ratios):.2f}-{max(ratios):.2f}) | '
              f'{"-" if path != path else f"{path:.1f}"} |')
    files = [r.files for r in results if r.target == 'node +rec']
    writer = med('node +rec', 'writer_us_per_sample')
    print(f'\nnode +rec recordings: {min(files)}-{max(files)} files each; their writer thread '
          f'{writer:.1f} us of CPU per sample (median of rounds), of '
          f'{med("node +rec", "cpu_us_per_sample"):.1f} us for the whole process')
    relay_p50 = med('relay', 'p50_ms')
    every = all(r.answered == r.sent for r in results if r.target.startswith('node'))
    print(f'\nevery sample answered by the node: {"PASS" if every else "FAIL"}')
    for name in ('node', 'node +rec'):
        ratio = med(name, 'p50_ms') / relay_p50
        print(f'{name} p50 / relay p50 = {ratio:.2f} (target <= 1.5): '
              f'{"PASS" if ratio <= 1.5 else "FAIL"}')
        cpu = med(name, 'cpu_us_per_sample') / med('relay', 'cpu_us_per_sample')
        print(f'{name} CPU per sample / relay CPU per sample = {cpu:.2f} (target <= 1): '
              f'{"PASS" if cpu <= 1.0 else "FAIL"}')
    raw = statistics.median(raw_ratios('node +rec'))
    print(f'node +rec CPU per sample / raw relay CPU per sample = {raw:.2f} (median of '
          f'rounds; target <= {RAW_CPU_MAX:g}): {"PASS" if raw <= RAW_CPU_MAX else "FAIL"}')
    floor = statistics.median(raw_ratios('solve relay'))
    print(f'solve relay CPU per sample / raw relay CPU per sample = {floor:.2f} (median of '
          "rounds): the model's solve and the second message alone, before the node's other "
          'work and its recording')
    relay_path = med('relay', 'callback_p50_us')
    raw_path = med('raw relay', 'callback_p50_us')
    for name in ('node', 'node +rec'):
        path = med(name, 'callback_p50_us')
        print(f'{name} callback path p50 {path:.1f} us, relay {relay_path:.1f} us: '
              f'{path / relay_path:.2f} of it, raw relay {raw_path:.1f} us (node: input taken '
              'to last publish; relay: callback entry to publish returned; raw relay: taken '
              'to last publish, per sample)')
    print(calibration_line(relay_p50))
    return results


def run_capacity(driver: Driver, seconds: float, max_rate_hz: float, split_s: float
                 ) -> list[Round]:
    """Step the rate up, interleaving the targets; print each one's capacity."""
    results: list[Round] = []
    rate = CAPACITY_RATES[0]
    rates = list(CAPACITY_RATES)
    while rates[-1] * 2 <= max_rate_hz:
        rates.append(rates[-1] * 2)
    failed_twice: set[str] = set()
    for rate in rates:
        for target, record in TARGETS:
            name = target + (' +rec' if record else '')
            if name in failed_twice:
                continue
            r = driver.measure(target, rate, seconds, record, split_s)
            results.append(r)
            _print_round(r)
        for name in NAMES:
            mine = [r for r in results if r.target == name]
            if len(mine) >= 2 and not _keeps_up(mine[-1]) and not _keeps_up(mine[-2]):
                failed_twice.add(name)  # two rates in a row past capacity: enough
        if len(failed_twice) == len(TARGETS):
            break
    print(f'\ncapacity: highest rate with >= {100 * ANSWERED_MIN:g} % answered and '
          f'p99 <= {P99_MAX_MS:g} ms ({seconds:g} s per step)')
    print('| target | capacity (Hz) | CPU per sample at capacity (us) | p99 at 2x capacity (ms) |'
          ' answered at 2x capacity |')
    print('|---|---|---|---|---|')
    capacity: dict[str, float] = {}
    for name in NAMES:
        mine = [r for r in results if r.target == name]
        ok = [r for r in mine if _keeps_up(r)]
        best = max(ok, key=lambda r: r.rate_hz) if ok else None
        capacity[name] = best.rate_hz if best else 0.0
        over = [r for r in mine if best and r.rate_hz >= 2 * best.rate_hz]
        twice = min(over, key=lambda r: r.rate_hz) if over else None
        print(f'| {name} | {capacity[name]:.0f} | '
              f'{best.cpu_us_per_sample if best else float("nan"):.1f} | '
              f'{twice.p99_ms if twice else float("nan"):.3f} | '
              f'{f"{twice.answered}/{twice.sent}" if twice else "-"} |')
    verdict = capacity['node +rec'] >= capacity['relay']
    print(f'\nnode +rec capacity >= relay capacity: {"PASS" if verdict else "FAIL"}')
    relay_1k = [r.p50_ms for r in results if r.target == 'relay' and r.rate_hz == 1000]
    print(calibration_line(relay_1k[0] if relay_1k else None))
    return results


def run_hot(calls: int) -> None:
    """The node's ``take_inputs`` called ``calls`` times in a loop, in this process.

    The per-call method (about 820 us over 1000 calls of the callback, no
    subscribers): the same node class, in subscribe mode, one sample per call, with recording
    off and on. The node has an rclpy context of its own; nothing subscribes to its outputs.
    """
    from rclpy.parameter import Parameter

    from gear_kinematics.ros.node import GearKinematicsNode
    print(f'\nhot loop: take_inputs called {calls} times per target, one sample each, '
          'no subscribers')
    print('| target | median per call (us) | p90 (us) |')
    print('|---|---|---|')
    step = SPAN_M / calls
    payloads = [float64_cdr(S0_M + i * step) for i in range(calls)]
    for record in (False, True):
        record_dir = tempfile.mkdtemp(prefix='bench_hot_') if record else ''
        context = Context()
        rclpy.init(context=context)
        node = GearKinematicsNode(context=context, parameter_overrides=[
            Parameter('mode', value='subscribe'), Parameter('input_timeout_s', value=5.0),
            Parameter('record_path', value=record_dir)])
        took_us: list[float] = []
        try:
            clock = time.perf_counter_ns
            for data in payloads:
                entry_ns = clock()
                node.take_inputs([data], entry_ns)
                took_us.append((clock() - entry_ns) * 1e-3)
            took_us = took_us[len(took_us) // 10:]   # after a warm-up tenth
        finally:
            node.close()
            node.destroy_node()
            rclpy.try_shutdown(context=context)
            if record_dir:
                shutil.rmtree(record_dir, ignore_errors=True)
        print(f'| {"node +rec" if record else "node"} | {statistics.median(took_us):.1f} | '
              f'{_percentile(took_us, 0.9):.1f} |')
    print(calibration_line())


def main() -> int:
    """Run the benchmark chosen by the arguments."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--rate', type=float, default=1000.0, help='input rate, Hz')
    parser.add_argument('--seconds', type=float, default=None,
                        help='per round, s (default 4; 2 with --capacity)')
    parser.add_argument('--rounds', type=int, default=3)
    parser.add_argument('--split-s', type=float, default=2.0,
                        help='node +rec: max_bag_duration_s of its recording (0: one file)')
    parser.add_argument('--capacity', action='store_true',
                        help="step the rate up and report each target's capacity")
    parser.add_argument('--max-rate', type=float, default=64000.0,
                        help='--capacity: highest rate to try, Hz')
    parser.add_argument('--config', default=None,
                        help="the node's geometry file, e.g. msg_configs/landing_gear_loads.yaml")
    parser.add_argument('--hot', type=int, metavar='CALLS', default=0,
                        help="call the node's take_inputs CALLS times in process instead")
    args = parser.parse_args()
    if args.config:
        NODE_PARAMS.extend(['-p', f'config:={Path(args.config).resolve()}'])
    print(calibration_line(), flush=True)
    os.environ.setdefault('ROS_DOMAIN_ID', str(random.randint(1, 101)))
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    if args.hot:
        if not 10 <= args.hot <= HOT_CALLS_MAX:
            parser.error(f'--hot: CALLS must be 10 to {HOT_CALLS_MAX} (three records a call '
                         "must fit the recorder's queue of 10 000, or some are dropped)")
        run_hot(args.hot)
        return 0
    driver = Driver()
    try:
        if args.capacity:
            run_capacity(driver, args.seconds or 2.0, args.max_rate, args.split_s)
        else:
            run_default(driver, args.rate, args.seconds or 4.0, args.rounds, args.split_s)
    finally:
        driver.close()
    return 0


if __name__ == '__main__':
    sys.exit(main())
