"""`gear-kinematics rig`: the node end to end in a mock test rig.

It starts the node (subscribe mode, recording) as its own process and, in this process, a
mock actuator that publishes actuator/length as an LVDT would (rate, Gaussian noise,
dropouts) over a retract-then-extend cycle, and a monitor that checks what the node answers.
When the cycle is over it stops the node, analyses the recording, and passes only if every
check held.

The latency is the node's, not the rig's: it runs from the moment the sensor thread
publishes a sample (:mod:`.mock_actuator`, which nothing else in the rig delays) to the
middleware's ``received_timestamp`` of its joint_states answer (set when the rig's reader
got it, before the monitor's executor or any of its Python work touches it; see
:mod:`.monitor`), both on the system clock. The monitor takes raw bytes and decodes them
after the run, so the rig takes little CPU from the node it measures.

A run reports its phases as they happen (:mod:`.progress`). The node's start-up (from its
process start until it answered the first sample) is a figure of its own: the input is STALE
then by design (no sample has come yet), so the run's STALE time counts from the first
answered sample on, and with no dropouts it is 0.
"""

from __future__ import annotations

import bisect
from collections.abc import Sequence
import dataclasses
from dataclasses import dataclass, field
import datetime
import math
from pathlib import Path
import signal
import subprocess
import sys
import tempfile
import time
from typing import Any, TYPE_CHECKING

from gear_kinematics.errors import GearKinematicsError, RigError
from gear_kinematics.model.actuator import StrokeLaw
from gear_kinematics.model.config import default_config_path, load_geometry
from gear_kinematics.model.geometry import Geometry
from gear_kinematics.rig.mock_actuator import (
    match_answers,
    MATCH_TOLERANCE_M,
    MockActuator,
    plan_samples,
    PlannedSample,
    SamplePlan,
)
from gear_kinematics.rig.monitor import Decoded, Monitor
from gear_kinematics.rig.progress import Progress
from gear_kinematics.ros import diagnostics as health
from gear_kinematics.wire import topics
from gear_kinematics.wire.si import M_PER_MM, NS_PER_S

if TYPE_CHECKING:
    from gear_kinematics.offline.recording import DiagnosticSample

NODE_PREFIX = 'gear_kinematics: '
FAULT = health.FAULT
DEFAULT_MAX_LATENCY_MS = 20.0
LATENCY_METHOD = ('from the publish of each actuator/length sample (its own thread) to the '
                  "middleware's received_timestamp of its joint_states answer, system clock")
START_TIMEOUT_S = 60.0       # node start-up and discovery, generous for a slow machine
PRIME_STEP_M = 1e-6          # priming lengths: s0 plus k um, wheel-down, never a plan length
PRIME_RESEND_S = 1.0         # a priming sample unanswered this long is sent again
ANSWER_PATIENCE_S = 10.0     # after the last sample: give up when no answer came for this long
STOP_TIMEOUT_S = 60.0        # SIGINT to exit, the recording finished
STALE_MARGIN_S = 0.5         # after a gap ends, how long its STALE may take to arrive
_NS_PER_MS = 1_000_000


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
    max_latency_ms: float = DEFAULT_MAX_LATENCY_MS   # p99 bound of the latency check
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


@dataclass
class RigRun:
    """What one run left behind for the judge: the plan, what was sent and what came back."""

    plan: SamplePlan
    sent_index: list[int]          # index in the plan of each sample sent (a stalled rig skips)
    sent_ns: list[int]             # system clock at the publish of each sample sent, ns
    primes_m: list[float]          # the priming lengths sent before the plan
    answers: list[Decoded]         # joint_states to the plan's samples (primes left out)
    cartesian: list[Decoded]       # mechanism/joints
    positions: list[Decoded]       # gear/position
    diagnostics: list[Decoded]
    send_lag_s: list[float]
    node_code: int
    node_log: str
    started_ns: int | None = None  # system clock just before the node's process started, ns
    primed_ns: int | None = None   # middleware's receipt of the first answer (a prime's), ns

    @property
    def samples_sent(self) -> list[PlannedSample]:
        """The samples of the plan that were sent, in order."""
        return [self.plan.samples[i] for i in self.sent_index]


def expected_indications(geometry: Geometry, law: StrokeLaw, times_s: Sequence[float]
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


def percentile(values: Sequence[float], q: float) -> float:
    """The ``q`` quantile (0 to 1) of ``values``, nearest rank, as bench_node.py takes it."""
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(round(q * (len(ordered) - 1))))]


def run_rig(options: RigOptions, progress: Progress | None = None) -> RigReport:
    """Run the rig and return its report (see the module docstring).

    ``progress`` gets a line per phase of the run as it happens (default: none).
    """
    progress = progress or Progress(None)
    geometry = load_geometry(options.config)
    law = StrokeLaw(geometry, options.hold_s, loop=True)
    # One cycle (hold, retract, hold, extend) ending halfway through the next hold at s0.
    duration_s = options.duration_s if options.duration_s is not None else (
        law.period_s + 0.5 * max(options.hold_s, 0.4))
    plan = plan_samples(law, duration_s=duration_s, rate_hz=options.rate_hz,
                        noise_mm=options.noise_mm, dropout=options.dropout,
                        dropout_s=options.dropout_s, seed=options.seed)
    record_dir = Path(options.record) if options.record else Path('recordings') / (
        'rig-' + datetime.datetime.now().strftime('%Y%m%d-%H%M%S'))
    report = RigReport(options={**options.__dict__, 'duration_s': duration_s,
                                'record': str(record_dir)})
    try:
        run = _run(options, plan, geometry.s0_mm * M_PER_MM, record_dir, law, duration_s,
                   progress)
        _judge(report, geometry, law, options, run, record_dir)
        progress.line(f'done in {progress.elapsed_s():.2f} s: '
                      f'{"PASS" if report.passed else "FAIL"}')
    finally:
        progress.close()
    return report


def _run(options: RigOptions, plan: SamplePlan, s0_m: float, record_dir: Path,
         law: StrokeLaw, duration_s: float, progress: Progress) -> RigRun:
    """Start the node, prime it, send the plan, collect the answers, stop the node."""
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.utilities import try_shutdown
    from std_msgs.msg import Float64

    context = Context()
    rclpy.init(context=context)
    # No parameter services nor rosout: fewer entities in the monitor's wait set.
    rig = Node('gear_rig', context=context, start_parameter_services=False,
               enable_rosout=False)
    reliable = QoSProfile(  # type: ignore[no-untyped-call]
        depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    publisher = rig.create_publisher(Float64, topics.INPUT, reliable)
    monitor = Monitor(rig)
    actuator = MockActuator(publisher, plan.samples)
    # A reliable input (the node's default is best effort, as for a sensor): every sample the
    # rig sends is delivered, so every_sample_answered is about the node, not about the wire.
    command = [sys.executable, '-m', 'gear_kinematics.ros.node', '--ros-args',
               '-p', f'qos_overrides./{topics.INPUT}.subscription.reliability:=reliable',
               '-p', 'mode:=subscribe', '-p', f'record_path:={record_dir}',
               '-p', f'input_timeout_s:={float(options.input_timeout_s)}',
               '-p', f'config:={options.config or default_config_path()}']
    log = tempfile.TemporaryFile()
    started_ns = time.time_ns()
    node = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT)
    progress.line(f'node started (pid {node.pid})')
    monitor.start()
    primes: list[float] = []
    answers = _Answers(monitor, primes)
    primed_ns = None
    try:
        _wait_until_connected(monitor, publisher, node, log)
        progress.line(f'connected after {(time.time_ns() - started_ns) / NS_PER_S:.2f} s')
        _prime(answers, primes, publisher, s0_m, node, log)
        primed_ns = answers.to_primes[0].received.received_ns
        progress.line(f'primed after {(primed_ns - started_ns) / NS_PER_S:.2f} s '
                      '(first sample answered)')
        progress.line(f'stroke running: {len(plan.samples)} samples over {duration_s:.2f} s '
                      f'at {options.rate_hz:g} Hz')
        sent_in_s = progress.stroke(actuator, law, duration_s)
        _wait_for_answers(monitor, answers, len(actuator.sent_index), node)
        progress.line(f'stroke sent: {len(actuator.sent_index)} samples in {sent_in_s:.2f} s, '
                      f'{len(answers.to_plan)} answers; stopping the node')
    finally:
        if node.poll() is None:
            node.send_signal(signal.SIGINT)
        try:
            node_code = node.wait(timeout=STOP_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            node.kill()
            node_code = node.wait()
        monitor.stop()
        rig.destroy_node()  # type: ignore[no-untyped-call]
        try_shutdown(context=context)
    progress.line(f'node stopped (exit {node_code}); reading the recording')
    log.seek(0)
    answers.update()
    return RigRun(plan, list(actuator.sent_index), list(actuator.sent_ns), primes,
                  answers.to_plan, monitor.decoded(topics.JOINTS),
                  monitor.decoded(topics.GEAR_POSITION), monitor.decoded(topics.DIAGNOSTICS),
                  list(actuator.lag_s), node_code, log.read().decode(errors='replace'),
                  started_ns, primed_ns)


def _wait_until_connected(monitor: Monitor, publisher: Any, node: subprocess.Popen[bytes],
                          log: Any) -> None:
    """Until every endpoint has matched and a diagnostics array arrived after that.

    The array shows the node's writers have matched the monitor's readers too; the node
    publishes one a second.
    """
    deadline = time.monotonic() + START_TIMEOUT_S
    matched_at = None
    while True:
        if matched_at is None and monitor.matched() and publisher.get_subscription_count() > 0:
            matched_at = monitor.count(topics.DIAGNOSTICS)
        if matched_at is not None and monitor.count(topics.DIAGNOSTICS) > matched_at:
            return
        if node.poll() is not None or time.monotonic() > deadline:
            log.seek(0)
            raise RigError('the node did not start: '
                           + log.read().decode(errors='replace').strip()[-500:])
        time.sleep(0.02)


class _Answers:
    """The joint_states received so far, decoded as they come, priming answers set apart."""

    def __init__(self, monitor: Monitor, primes_m: list[float]) -> None:
        self._monitor = monitor
        self._primes_m = primes_m
        self.to_primes: list[Decoded] = []
        self.to_plan: list[Decoded] = []

    def update(self) -> None:
        """Decode what arrived since the last call."""
        seen = len(self.to_primes) + len(self.to_plan)
        for d in self._monitor.decoded(topics.JOINT_STATES, start=seen):
            s_m = d.msg.position[0]
            primed = any(abs(s_m - p) <= MATCH_TOLERANCE_M for p in self._primes_m)
            (self.to_primes if primed else self.to_plan).append(d)


def _prime(answers: _Answers, primes_m: list[float], publisher: Any, s0_m: float,
           node: subprocess.Popen[bytes], log: Any) -> None:
    """Send priming lengths at wheel-down until the node answers one.

    The answer shows the path works both ways (the first samples can precede the match), and
    the node's first-sample costs are paid before the timed run. Each priming length is new,
    so that its answer is told from the plan's.
    """
    from std_msgs.msg import Float64
    deadline = time.monotonic() + START_TIMEOUT_S
    while not answers.to_primes:
        primes_m.append(s0_m + (len(primes_m) + 1) * PRIME_STEP_M)
        publisher.publish(Float64(data=primes_m[-1]))
        resend_at = time.monotonic() + PRIME_RESEND_S
        while not answers.to_primes and time.monotonic() < resend_at:
            if node.poll() is not None or time.monotonic() > deadline:
                log.seek(0)
                raise RigError('the node did not answer: '
                               + log.read().decode(errors='replace').strip()[-500:])
            time.sleep(0.02)
            answers.update()


def _wait_for_answers(monitor: Monitor, answers: _Answers, expected: int,
                      node: subprocess.Popen[bytes]) -> None:
    """Until every sample has its answers, or none came for :data:`ANSWER_PATIENCE_S`."""
    def progress() -> tuple[int, int]:
        answers.update()
        return len(answers.to_plan), monitor.count(topics.JOINTS)

    def done(now: tuple[int, int]) -> bool:
        return now[0] >= expected and now[1] >= now[0] + len(answers.to_primes)

    last, last_change = progress(), time.monotonic()
    while not done(last) and node.poll() is None:
        time.sleep(0.02)
        now = progress()
        if now != last:
            last, last_change = now, time.monotonic()
        elif time.monotonic() - last_change > ANSWER_PATIENCE_S:
            return


def _levels(msg: Any) -> dict[str, int]:
    return {s.name[len(NODE_PREFIX):]: s.level[0] if isinstance(s.level, bytes)
            else int(s.level) for s in msg.status if s.name.startswith(NODE_PREFIX)}


def _judge(report: RigReport, geometry: Geometry, law: StrokeLaw, options: RigOptions,
           run: RigRun, record_dir: Path) -> None:
    checks = report.checks
    samples = run.samples_sent

    # The indication sequence, FAULTs (dropouts, start-up) aside.
    seen = _collapse([d.msg.data for d in run.positions])
    expected = expected_indications(geometry, law, [s.t_law_s for s in samples])
    full_cycle = ['DOWN', 'IN_TRANSIT', 'UP', 'IN_TRANSIT', 'DOWN']
    report.stats['full_cycle_seen'] = seen[:5] == full_cycle
    checks.append(Check('indication_sequence', seen == expected,
                        f'{" -> ".join(seen)} (expected {" -> ".join(expected)})'))

    # No non-finite value anywhere in the outputs.
    bad = sum(1 for d in run.answers
              if not all(map(math.isfinite, list(d.msg.position) + list(d.msg.velocity))))
    for d in run.cartesian:
        point = d.msg.points[0]
        for group in (point.transforms, point.velocities, point.accelerations):
            for item in group:
                vector = item.translation if hasattr(item, 'translation') else item.linear
                if not (math.isfinite(vector.x) and math.isfinite(vector.y)):
                    bad += 1
    checks.append(Check('all_finite', bad == 0,
                        f'{len(run.answers)} joint_states, {len(run.cartesian)} '
                        f'mechanism/joints, {bad} non-finite'))

    # joint_states answers every sample, in order, at the sample's length.
    which = match_answers(samples, [d.msg.position[0] for d in run.answers])
    matched = sum(1 for i in which if i is not None)
    answered = len(run.answers) == len(samples) == matched
    checks.append(Check('every_sample_answered', answered,
                        f'{len(samples)} samples sent, {len(run.answers)} answered, '
                        f'{matched} matching in order'))

    judge_latency(report, options, run)

    # Diagnostics: WARN near wheel-down (mu_H > 180 - gamma_min), STALE in long input gaps.
    diagnostics = [(d.received.received_ns, _levels(d.msg)) for d in run.diagnostics]

    def levels(name: str, t0_ns: float, t1_ns: float) -> set[int]:
        """The levels of status ``name`` in effect at some time in [t0, t1]."""
        carrying = [(t, lv[name]) for t, lv in diagnostics if name in lv]
        before = [level for t, level in carrying if t < t0_ns]
        return set(before[-1:]) | {level for t, level in carrying if t0_ns <= t <= t1_ns}

    warn_seen = health.WARN in levels(health.DYAD, -math.inf, math.inf)
    checks.append(Check('dyad_warn_near_wheel_down', warn_seen,
                        'guiding dyad WARN seen' if warn_seen else 'no guiding dyad WARN'))
    # Each dropout of the plan as sent: from the last sample before it to the first after it
    # (a dropout at the end of the run has no end, and no STALE is asked of it).
    t_law = [sample.t_law_s for sample in samples]
    timeout_ns = options.input_timeout_s * NS_PER_S
    gaps = []
    for a_s, b_s in run.plan.dropouts_s:
        before, after = bisect.bisect_left(t_law, a_s) - 1, bisect.bisect_left(t_law, b_s)
        if 0 <= before and after < len(samples):
            gaps.append((run.sent_ns[before], run.sent_ns[after]))
    gaps = [(a, b) for a, b in gaps if b - a > timeout_ns + 0.1 * NS_PER_S]
    stale_in = [health.STALE in levels(health.INPUT, a + timeout_ns,
                                       b + STALE_MARGIN_S * NS_PER_S) for a, b in gaps]
    checks.append(Check('stale_during_dropouts', all(stale_in),
                        f'{sum(stale_in)} of {len(gaps)} dropouts longer than input_timeout_s '
                        f'showed STALE ({len(run.plan.dropouts_s)} dropouts in all)'))

    checks.append(Check('node_exit', run.node_code == 0 and 'Traceback' not in run.node_log,
                        f'node exit status {run.node_code}'))
    report.stats.update(samples_planned=len(run.plan.samples), samples_sent=len(samples),
                        samples_skipped_by_rig=len(run.plan.samples) - len(samples),
                        joint_states=len(run.answers), dropouts=len(run.plan.dropouts_s),
                        gear_positions=[d.msg.data for d in run.positions],
                        priming_samples=len(run.primes_m),
                        samples_unanswered=len(samples) - matched,
                        startup_s=None if run.started_ns is None or run.primed_ns is None
                        else (run.primed_ns - run.started_ns) / NS_PER_S)
    _judge_recording(report, geometry, run, record_dir)


def judge_latency(report: RigReport, options: RigOptions, run: RigRun) -> None:
    """Add the latency check and its figures to ``report``.

    Per sample: the middleware's ``received_timestamp`` of its joint_states answer less the
    system clock at its publish (:attr:`RigRun.sent_ns`), in ms. The check is its p99
    (nearest rank) against ``options.max_latency_ms``; the stats carry p50, p99, max and the
    bound, with the node's part and the monitor's own dispatch delay beside them.
    """
    bound = options.max_latency_ms
    which = match_answers(run.samples_sent, [d.msg.position[0] for d in run.answers])
    pairs = [(run.sent_ns[i], answer) for i, answer in zip(which, run.answers, strict=True)
             if i is not None and i < len(run.sent_ns)]
    latency_ms = [(a.received.received_ns - sent) / _NS_PER_MS for sent, a in pairs]
    node_ms = [(a.received.source_ns - sent) / _NS_PER_MS for sent, a in pairs]
    dispatch_ms = [(d.received.dispatched_ns - d.received.received_ns) / _NS_PER_MS
                   for d in run.answers]
    stats: dict[str, Any] = {'latency_method': LATENCY_METHOD, 'latency_bound_p99_ms': bound,
                             'latency_samples': len(latency_ms)}
    if not latency_ms:
        report.stats.update(stats, latency_p50_ms=None, latency_p99_ms=None,
                            latency_max_ms=None)
        report.checks.append(Check('latency', False, 'no answer matched a sample sent'))
        return
    p50, p99, worst = (percentile(latency_ms, 0.5), percentile(latency_ms, 0.99),
                       max(latency_ms))
    # For the reader, beside the latency: the node's part (input written to answer written),
    # the monitor's own dispatch delay (what an in-callback stamp would have added) and how
    # late the sensor thread sent its samples against the plan.
    stats.update(latency_p50_ms=p50, latency_p99_ms=p99, latency_max_ms=worst,
                 node_publish_p99_ms=percentile(node_ms, 0.99),
                 monitor_dispatch_p99_ms=percentile(dispatch_ms, 0.99),
                 send_lag_p99_ms=percentile(run.send_lag_s, 0.99) * 1e3,
                 send_lag_max_ms=max(run.send_lag_s) * 1e3)
    report.stats.update(stats)
    report.checks.append(Check(
        'latency', p99 <= bound,
        f'p50 {p50:.2f} ms, p99 {p99:.2f} ms, max {worst:.2f} ms over {len(latency_ms)} '
        f"samples (bound: p99 <= {bound:g} ms; middleware stamps, the monitor's own "
        f'dispatch, p99 {stats["monitor_dispatch_p99_ms"]:.2f} ms, excluded)'))


def _judge_recording(report: RigReport, geometry: Geometry, run: RigRun, record_dir: Path
                     ) -> None:
    """The recording, read back offline: the inputs as sent, the outputs as the model."""
    from gear_kinematics.offline.analyze import analyze_recording
    from gear_kinematics.offline.recording import read_recording
    try:
        recording = read_recording(record_dir)
        # As `gear-kinematics analyze` gives it, from the one reading of the file.
        analysis = dataclasses.replace(analyze_recording(recording, geometry),
                                       namespace=recording.namespace)
    except GearKinematicsError as exc:
        report.checks.append(Check('recording_analyzed', False, str(exc)))
        return
    lengths = recording.lengths
    report.analysis = analysis.json_dict()
    # The first input recorded is the first the node answered (it records what it solved).
    first_ns = None if lengths is None or not lengths.size else int(lengths.log_time_ns[0])
    startup_stale_s, run_stale_s = split_input_stale_s(recording.diagnostics, first_ns,
                                                       recording.end_time_ns)
    report.stats.update(input_stale_startup_s=startup_stale_s, input_stale_run_s=run_stale_s)
    # Every output against the model at the input it was logged after (the node logs each
    # solved input at a time of its own, just before its outputs).
    deviations = [d.max_abs_error for group in (analysis.joint_states_deviation,
                                                analysis.joints_deviation)
                  for d in group.values() if d.max_abs_error is not None]
    worst_dev = max(deviations, default=math.inf)
    recorded = [] if lengths is None else [float(v) for v in lengths.columns['data'][:, 0]]
    primed = 0
    while primed < len(recorded) and recorded[primed] in run.primes_m:
        primed += 1
    as_sent = recorded[primed:] == [sample.s_m for sample in run.samples_sent]
    report.checks.append(Check(
        'recording_analyzed', analysis.complete and worst_dev < 1e-9 and as_sent,
        f'{sum(analysis.messages_per_topic.values())} messages; {len(recorded)} inputs '
        f'recorded ({primed} priming), {"exactly" if as_sent else "NOT"} as sent; largest '
        f'deviation of the outputs from the model {worst_dev:.3g} (m or rad)'))


def split_input_stale_s(diagnostics: Sequence[DiagnosticSample], first_answer_ns: int | None,
                        end_ns: int) -> tuple[float | None, float | None]:
    """The input's STALE time before the node's first answer, and from it on, s.

    Until the first sample is answered the input is STALE by design (none has come); that
    is start-up, not a fault of the run. The node publishes the input's new level with that
    first answer, so the run's part starts at the first status logged at or after
    ``first_answer_ns``, the start-up's part ends there, and together they are the
    recording's STALE time as :func:`~gear_kinematics.offline.analyze.level_times_s` gives
    it. Both are None without an input status; the run's is None with no answer at all.
    """
    from gear_kinematics.offline.analyze import level_times_s
    suffix = f': {health.INPUT}'
    statuses = [d for d in diagnostics if d.name == health.INPUT or d.name.endswith(suffix)]
    if not statuses:
        return None, None
    if first_answer_ns is None:
        return level_times_s(statuses, end_ns).stale_s, None
    split = next((i for i, d in enumerate(statuses) if d.log_time_ns >= first_answer_ns),
                 len(statuses))
    start_ns = statuses[split].log_time_ns if split < len(statuses) else end_ns
    before = level_times_s(statuses[:split], start_ns).stale_s if split else 0.0
    after = level_times_s(statuses[split:], end_ns).stale_s if split < len(statuses) else 0.0
    return before, after


def format_report(report: RigReport) -> str:
    """The readable summary."""
    lines = [f'gear-kinematics rig: {"PASS" if report.passed else "FAIL"}']
    for check in report.checks:
        lines.append(f'  [{"ok" if check.passed else "FAIL"}] {check.name}: {check.detail}')
    skipped = report.stats.get('samples_skipped_by_rig', 0)
    if skipped:
        lines.append(f'  note: the rig itself fell behind (sensor late by up to '
                     f'{report.stats.get("send_lag_max_ms", 0):.0f} ms) and skipped {skipped} '
                     f'of {report.stats.get("samples_planned")} planned samples; the checks are '
                     f'on the {report.stats.get("samples_sent")} it sent')
    startup_s = report.stats.get('startup_s')
    if startup_s is not None:
        lines.append(f'  start-up: {startup_s:.2f} s from the node process start to its first '
                     'answer (the input is STALE until then by design; not counted below)')
    a = report.analysis
    if a:
        lines.append(f'  recording {report.options["record"]}: {a.get("message_count")} '
                     f'messages over {a.get("duration_s", 0):.2f} s; stroke '
                     f'{a.get("s_min_mm") or 0:.3f} to {a.get("s_max_mm") or 0:.3f} mm; d2 '
                     f'{a.get("d2_min_mm") or 0:.2f} to {a.get("d2_max_mm") or 0:.2f} mm; '
                     f'mu_H {a.get("mu_H_min_deg") or 0:.1f} to '
                     f'{a.get("mu_H_max_deg") or 0:.1f} deg; dyad WARN '
                     f'{a.get("dyad_warn_s") or 0:.2f} s, ERROR {a.get("dyad_error_s") or 0:.2f}'
                     f' s; input STALE {_seconds(report.stats.get("input_stale_run_s"))} '
                     'from the first answer on')
    return '\n'.join(lines)


def _seconds(value: float | None) -> str:
    return 'unknown' if value is None else f'{value:.2f} s'

