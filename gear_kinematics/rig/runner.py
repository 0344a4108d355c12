"""`gear-kinematics rig`: the node end to end in a mock test rig.

It starts the node (subscribe mode, recording) as its own process, and in this process a
mock actuator that publishes actuator/length as an LVDT would (rate, Gaussian noise,
dropouts) over a retract-then-extend cycle, and a monitor that checks what the node answers.
When the cycle is over it stops the node, analyses the recording, and passes only if every
check held. The rig runs on its own DDS domain (random unless ROS_DOMAIN_ID is set with
--keep-domain) so that it neither disturbs nor hears another ROS graph.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
import datetime
import json
import math
import os
from pathlib import Path
import random
import signal
import subprocess
import sys
import tempfile
import time
from typing import Any

from gear_kinematics.cli.argtypes import bounded
from gear_kinematics.errors import GearKinematicsError
from gear_kinematics.model.actuator import StrokeLaw
from gear_kinematics.model.config import default_config_path, load_geometry
from gear_kinematics.model.geometry import Geometry
from gear_kinematics.ros import diagnostics as health
from gear_kinematics.wire import topics
from gear_kinematics.wire.si import M_PER_MM

NODE_PREFIX = 'gear_kinematics: '
FAULT = health.FAULT


class RigError(GearKinematicsError):
    """The rig could not run (the node did not start, bad options)."""


@dataclass(frozen=True)
class RigOptions:
    """What the rig runs: the cycle, the mock sensor and the bounds it checks."""

    duration_s: float | None = None      # default: one full cycle plus a margin
    rate_hz: float = 100.0
    noise_mm: float = 0.0
    dropout: float = 0.0                 # probability per sample that a dropout starts
    dropout_s: float = 0.8               # length of a dropout, longer than the input timeout
    hold_s: float = 1.0
    input_timeout_s: float = 0.5
    max_latency_ms: float = 20.0         # p99 bound of the latency check
    record: str | None = None
    config: str | None = None
    seed: int | None = None


@dataclass
class Check:
    """One verdict of the monitor."""

    name: str
    passed: bool
    detail: str


@dataclass
class RigReport:
    """Everything the rig measured; :attr:`passed` only if every check held."""

    options: dict[str, Any]
    checks: list[Check] = field(default_factory=list)
    stats: dict[str, Any] = field(default_factory=dict)
    analysis: dict[str, Any] = field(default_factory=dict)

    @property
    def passed(self) -> bool:
        """True only if every check held."""
        return bool(self.checks) and all(c.passed for c in self.checks)

    def json_dict(self) -> dict[str, Any]:
        """The object `gear-kinematics rig --json` prints."""
        return {'passed': self.passed, 'options': self.options,
                'checks': [c.__dict__ for c in self.checks], 'stats': self.stats,
                'analysis': self.analysis}


def expected_indications(geometry: Geometry, law: StrokeLaw, times_s: list[float]
                         ) -> list[str]:
    """The DOWN / IN_TRANSIT / UP sequence of the noise-free law at the samples delivered.

    A dropout that swallows a whole hold also swallows its indication, so the expectation is
    built from the law times of the samples actually sent.
    """
    sequence: list[str] = []
    previous: str | None = None
    for t_s in times_s:
        previous = health.gear_position(geometry, law.sample(t_s).s_mm, previous)
        if not sequence or sequence[-1] != previous:
            sequence.append(previous)
    return sequence


def _collapse(values: list[str]) -> list[str]:
    out: list[str] = []
    for v in values:
        if v != FAULT and (not out or out[-1] != v):
            out.append(v)
    return out


def _percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(round(q * (len(ordered) - 1))))]


def run_rig(options: RigOptions) -> RigReport:
    """Run the rig and return its report (see the module docstring)."""
    from diagnostic_msgs.msg import DiagnosticArray
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64, String
    from trajectory_msgs.msg import MultiDOFJointTrajectory

    geometry = load_geometry(options.config)
    law = StrokeLaw(geometry, options.hold_s, loop=True)
    # One cycle (hold, retract, hold, extend) ending halfway through the next hold at s0.
    duration_s = options.duration_s if options.duration_s is not None else (
        law.period_s + 0.5 * max(options.hold_s, 0.4))
    rng = random.Random(options.seed)
    record_dir = Path(options.record) if options.record else Path('recordings') / (
        'rig-' + datetime.datetime.now().strftime('%Y%m%d-%H%M%S'))
    report = RigReport(options={**options.__dict__, 'duration_s': duration_s,
                                'record': str(record_dir)})

    context = Context()
    rclpy.init(context=context)
    rig = Node('gear_rig', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(rig)
    reliable = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    sent: list[tuple[float, float, float]] = []          # (send time, law time, s_m)
    dropouts: list[tuple[float, float]] = []              # send-clock intervals without input
    answers: list[tuple[float, Any]] = []
    cartesian: list[Any] = []
    positions: list[tuple[float, str]] = []
    diagnostics: list[tuple[float, dict[str, int]]] = []
    pub = rig.create_publisher(Float64, topics.INPUT, reliable)
    rig.create_subscription(JointState, topics.JOINT_STATES,
                            lambda m: answers.append((time.monotonic(), m)), reliable)
    rig.create_subscription(MultiDOFJointTrajectory, topics.JOINTS, cartesian.append,
                            reliable)
    rig.create_subscription(String, topics.GEAR_POSITION,
                            lambda m: positions.append((time.monotonic(), m.data)), latched)

    def on_diagnostics(msg: Any) -> None:
        levels = {s.name[len(NODE_PREFIX):]: s.level[0] if isinstance(s.level, bytes)
                  else int(s.level) for s in msg.status if s.name.startswith(NODE_PREFIX)}
        diagnostics.append((time.monotonic(), levels))

    rig.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, on_diagnostics, 100)

    command = [sys.executable, '-m', 'gear_kinematics.ros.node', '--ros-args',
               '-p', 'mode:=subscribe', '-p', f'record_path:={record_dir}',
               '-p', f'input_timeout_s:={float(options.input_timeout_s)}',
               '-p', f'config:={options.config or default_config_path()}']
    log = tempfile.TemporaryFile()
    node = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 30.0
        while pub.get_subscription_count() == 0 or rig.count_publishers(topics.JOINT_STATES) == 0:
            executor.spin_once(timeout_sec=0.05)
            if node.poll() is not None or time.monotonic() > deadline:
                log.seek(0)
                raise RigError('the node did not start: '
                               + log.read().decode(errors='replace').strip()[-500:])
        time.sleep(0.3)
        executor.spin_once(timeout_sec=0.05)

        period = 1.0 / options.rate_hz
        start = time.monotonic()
        next_at = start
        dropout_until = -1.0
        while True:
            now = time.monotonic()
            t_law = now - start
            if t_law > duration_s:
                break
            if now >= next_at:
                next_at += period
                if now >= dropout_until and options.dropout > 0.0 \
                        and rng.random() < options.dropout:
                    dropout_until = now + options.dropout_s
                    dropouts.append((now, dropout_until))
                if now >= dropout_until:
                    s_mm = law.sample(t_law).s_mm + rng.gauss(0.0, options.noise_mm)
                    s_m = s_mm * M_PER_MM
                    sent.append((time.monotonic(), t_law, s_m))
                    pub.publish(Float64(data=s_m))
            executor.spin_once(timeout_sec=max(0.0, min(next_at - time.monotonic(), 0.01)))
        end = time.monotonic() + 1.0
        while time.monotonic() < end and len(answers) < len(sent):
            executor.spin_once(timeout_sec=0.01)
    finally:
        if node.poll() is None:
            node.send_signal(signal.SIGINT)
        try:
            node_code = node.wait(timeout=10)
        except subprocess.TimeoutExpired:
            node.kill()
            node_code = node.wait()
        executor.shutdown()
        rig.destroy_node()
        rclpy.try_shutdown(context=context)
    log.seek(0)
    node_log = log.read().decode(errors='replace')
    _judge(report, geometry, law, options, duration_s, sent, dropouts, answers, cartesian,
           positions, diagnostics, node_code, node_log, record_dir)
    return report


def _judge(report: RigReport, geometry: Geometry, law: StrokeLaw, options: RigOptions,
           duration_s: float, sent: list[tuple[float, float, float]],
           dropouts: list[tuple[float, float]], answers: list[tuple[float, Any]],
           cartesian: list[Any], positions: list[tuple[float, str]],
           diagnostics: list[tuple[float, dict[str, int]]], node_code: int, node_log: str,
           record_dir: Path) -> None:
    checks = report.checks

    # The indication sequence, FAULTs (dropouts, start-up) aside.
    seen = _collapse([p for _, p in positions])
    expected = expected_indications(geometry, law, [t_law for _, t_law, _ in sent])
    full_cycle = ['DOWN', 'IN_TRANSIT', 'UP', 'IN_TRANSIT', 'DOWN']
    report.stats['full_cycle_seen'] = seen[:5] == full_cycle
    checks.append(Check('indication_sequence', seen == expected,
                        f'{" -> ".join(seen)} (expected {" -> ".join(expected)})'))

    # No non-finite value anywhere in the outputs.
    bad = sum(1 for _, m in answers
              if not all(map(math.isfinite, list(m.position) + list(m.velocity))))
    for m in cartesian:
        point = m.points[0]
        for group in (point.transforms, point.velocities, point.accelerations):
            for item in group:
                vector = item.translation if hasattr(item, 'translation') else item.linear
                if not (math.isfinite(vector.x) and math.isfinite(vector.y)):
                    bad += 1
    checks.append(Check('all_finite', bad == 0,
                        f'{len(answers)} joint_states, {len(cartesian)} mechanism/joints, '
                        f'{bad} non-finite'))

    # joint_states answers every valid sample, in order, at the sample's length.
    matched = sum(1 for (_, _, s_m), (_, m) in zip(sent, answers, strict=False)
                  if abs(m.position[0] - s_m) <= 1e-12)
    answered = len(answers) == len(sent) == matched
    checks.append(Check('every_sample_answered', answered,
                        f'{len(sent)} samples sent, {len(answers)} answered, '
                        f'{matched} matching in order'))

    # Latency from publish to receipt, on this process's monotonic clock.
    latencies = [(recv - sent_at) * 1e3 for (sent_at, _, _), (recv, _) in
                 zip(sent, answers, strict=False)]
    if latencies:
        p50, p99, worst = (_percentile(latencies, 0.5), _percentile(latencies, 0.99),
                           max(latencies))
        checks.append(Check('latency', p99 <= options.max_latency_ms,
                            f'p50 {p50:.2f} ms, p99 {p99:.2f} ms, max {worst:.2f} ms '
                            f'(bound: p99 <= {options.max_latency_ms:g} ms)'))
        report.stats.update(latency_p50_ms=p50, latency_p99_ms=p99, latency_max_ms=worst)
    else:
        checks.append(Check('latency', False, 'no answer received'))

    # Diagnostics: WARN near wheel-down (mu_H > 180 - gamma_min), STALE in long dropouts.
    def levels(name: str, t0: float, t1: float) -> set[int]:
        """The levels of status ``name`` in effect at some time in [t0, t1]."""
        carrying = [(t, lv[name]) for t, lv in diagnostics if name in lv]
        before = [level for t, level in carrying if t < t0]
        return set(before[-1:]) | {level for t, level in carrying if t0 <= t <= t1}

    warn_seen = health.WARN in levels(health.DYAD, -math.inf, math.inf)
    checks.append(Check('dyad_warn_near_wheel_down', warn_seen,
                        'guiding dyad WARN seen' if warn_seen else 'no guiding dyad WARN'))
    run_end = sent[-1][0] if sent else math.inf
    clipped = [(a, min(b, run_end)) for a, b in dropouts]    # the last may outlast the run
    long_dropouts = [(a, b) for a, b in clipped if b - a > options.input_timeout_s + 0.1]
    stale_in = [health.STALE in levels(health.INPUT, a + options.input_timeout_s, b + 0.3)
                for a, b in long_dropouts]
    checks.append(Check('stale_during_dropouts', all(stale_in),
                        f'{sum(stale_in)} of {len(long_dropouts)} dropouts longer than '
                        f'input_timeout_s showed STALE ({len(dropouts)} dropouts in all)'))

    checks.append(Check('node_exit', node_code == 0 and 'Traceback' not in node_log,
                        f'node exit status {node_code}'))
    report.stats.update(samples_sent=len(sent), joint_states=len(answers),
                        dropouts=len(dropouts), gear_positions=[p for _, p in positions])

    # The recording, read back offline.
    from gear_kinematics.offline.analyze import analyze
    try:
        analysis = analyze(record_dir, geometry)
    except GearKinematicsError as exc:
        checks.append(Check('recording_analyzed', False, str(exc)))
        return
    summary = analysis.json_dict()
    report.analysis = summary
    deviations = [d.max_abs_error for group in (analysis.joint_states_deviation,
                                                analysis.joints_deviation)
                  for d in group.values() if d.max_abs_error is not None]
    worst_dev = max(deviations, default=math.inf)
    recorded_inputs = analysis.messages_per_topic.get('/' + topics.INPUT, 0)
    checks.append(Check('recording_analyzed',
                        analysis.complete and worst_dev < 1e-9 and recorded_inputs == len(sent),
                        f'{sum(analysis.messages_per_topic.values())} messages, '
                        f'{recorded_inputs} inputs recorded, largest deviation from the model '
                        f'{worst_dev:.3g} (m or rad)'))


def format_report(report: RigReport) -> str:
    """The readable summary."""
    lines = [f'gear-kinematics rig: {"PASS" if report.passed else "FAIL"}']
    for check in report.checks:
        lines.append(f'  [{"ok" if check.passed else "FAIL"}] {check.name}: {check.detail}')
    a = report.analysis
    if a:
        lines.append(f'  recording {report.options["record"]}: {a.get("message_count")} '
                     f'messages over {a.get("duration_s", 0):.2f} s; stroke '
                     f'{a.get("s_min_mm") or 0:.3f} to {a.get("s_max_mm") or 0:.3f} mm; d2 '
                     f'{a.get("d2_min_mm") or 0:.2f} to {a.get("d2_max_mm") or 0:.2f} mm; '
                     f'mu_H {a.get("mu_H_min_deg") or 0:.1f} to '
                     f'{a.get("mu_H_max_deg") or 0:.1f} deg; dyad WARN '
                     f'{a.get("dyad_warn_s") or 0:.2f} s, ERROR {a.get("dyad_error_s") or 0:.2f}'
                     f' s; input STALE {a.get("input_stale_s") or 0:.2f} s')
    return '\n'.join(lines)


_POSITIVE = bounded(float, low=0.0, low_open=True)
_NON_NEGATIVE = bounded(float, low=0.0)
_PROBABILITY = bounded(float, low=0.0, high=1.0, high_open=True, what='a probability')


def add_rig_parser(sub: Any, config_help: str) -> None:
    """Register `gear-kinematics rig`."""
    rig = sub.add_parser('rig', help='run the node end to end with a mock actuator and monitor',
                         description=__doc__.splitlines()[0] + ' Exit 0 only if every check '
                         'held.')
    rig.add_argument('--duration', metavar='S', type=_POSITIVE, default=None,
                     help='run time (default: one retract-extend cycle with its holds)')
    rig.add_argument('--rate', metavar='HZ', type=_POSITIVE, default=100.0,
                     help='mock sensor rate (default 100)')
    rig.add_argument('--noise-mm', metavar='SIGMA', type=_NON_NEGATIVE, default=0.0,
                     help='Gaussian noise on the length, mm (default 0)')
    rig.add_argument('--dropout', metavar='P', type=_PROBABILITY, default=0.0,
                     help='probability per sample that a dropout starts (default 0)')
    rig.add_argument('--dropout-s', metavar='S', type=_POSITIVE, default=0.8,
                     help='length of a dropout, s (default 0.8, beyond the 0.5 s timeout)')
    rig.add_argument('--hold-s', metavar='S', type=_NON_NEGATIVE, default=1.0,
                     help='hold at each end of the stroke, s (default 1)')
    rig.add_argument('--max-latency-ms', metavar='MS', type=_POSITIVE, default=20.0,
                     help='p99 latency bound (default 20 ms)')
    rig.add_argument('--record', metavar='DIR',
                     help='recording directory (default recordings/rig-<timestamp>)')
    rig.add_argument('--config', metavar='F', help=config_help)
    rig.add_argument('--seed', type=int, default=None, help='seed of the noise and dropouts')
    rig.add_argument('--keep-domain', action='store_true',
                     help='use the current ROS_DOMAIN_ID instead of a private random one')
    rig.add_argument('--json', action='store_true', help='print the summary as JSON')
    rig.set_defaults(func=_cmd_rig)


def _cmd_rig(args: argparse.Namespace) -> int:
    if not args.keep_domain:
        os.environ['ROS_DOMAIN_ID'] = str(random.SystemRandom().randint(1, 101))
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    if args.record and Path(args.record).exists() and any(Path(args.record).iterdir()):
        raise RigError(f'--record {args.record}: directory exists and is not empty')
    options = RigOptions(duration_s=args.duration, rate_hz=args.rate, noise_mm=args.noise_mm,
                         dropout=args.dropout, dropout_s=args.dropout_s, hold_s=args.hold_s,
                         max_latency_ms=args.max_latency_ms, record=args.record,
                         config=args.config, seed=args.seed)
    report = run_rig(options)
    if args.json:
        print(json.dumps(report.json_dict()))
    else:
        print(format_report(report))
    return 0 if report.passed else 1
