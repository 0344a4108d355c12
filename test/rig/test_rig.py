"""`gear-kinematics rig`: the node end to end with a mock actuator and a monitor.

Each run starts the real node process over Fast DDS, on the test session's own private
domain (`--keep-domain`: the rig's random one could be another xdist worker's). To keep the
suite short the stroke runs at 4x the Table 2 rate (2 s instead of 8 s, same stroke length).

No test here depends on the machine's speed: the passing runs give the latency
check a bound of a minute, which only a node that stopped answering can miss (latency is a
benchmark's business, bench/bench_node.py), and the failing run a bound of 1 ns, which no
answer over DDS can meet. The latency method itself is checked on made-up stamps. The
progress lines are timed against the stroke, which takes its real time on any machine.
"""

from __future__ import annotations

import io
import json
from pathlib import Path
import subprocess
import sys
import threading
import time
from types import SimpleNamespace

import pytest

from gear_kinematics.model.actuator import StrokeLaw
from gear_kinematics.model.config import load_geometry
from gear_kinematics.offline.recording import DiagnosticSample
from gear_kinematics.rig import runner
from gear_kinematics.rig.mock_actuator import (
    LATE_SKIP_S,
    match_answers,
    MockActuator,
    plan_samples,
    TAG_STEP_M,
)
from gear_kinematics.rig.monitor import Decoded, Received
from gear_kinematics.rig.progress import Progress, stroke_phase
from gear_kinematics.ros import diagnostics as health

FAST = """\
fixed_joints_mm: {A: [616.5, -54.0], C: [200.0, -426.5], G: [286.5, -41.5]}
links_mm: {BC: 124.496, CD: 257.003, CI: 223.801, JE: 655.423, EF: 162.990, GH: 190.000,
           HI: 184.996, KL: 200.000}
block_angles_deg: {theta: 69.133, phi: 120.725, psi: 99.949}
actuator: {s0_mm: 443.593, rate_mm_s: 84.3, stroke_time_s: 2.0}
dyad: {gamma_min_deg: 35.0}
"""
FULL_CYCLE = ['DOWN', 'IN_TRANSIT', 'UP', 'IN_TRANSIT', 'DOWN']
UNMISSABLE_MS = '60000'     # a latency bound only a node that stopped answering misses
IMPOSSIBLE_MS = '1e-6'      # 1 ns: no answer over DDS is that fast


def _command(tmp_path: Path, *args: str) -> list[str]:
    config = tmp_path / 'fast.yaml'
    config.write_text(FAST)
    return [sys.executable, '-m', 'gear_kinematics.cli', 'rig', '--config', str(config),
            '--hold-s', '0.6', '--record', str(tmp_path / 'bag'), '--keep-domain', *args]


def _rig(tmp_path: Path, *args: str) -> tuple[int, dict, str]:
    result = subprocess.run(_command(tmp_path, '--json', *args), capture_output=True,
                            text=True, timeout=300)
    report = json.loads(result.stdout) if result.stdout.strip() else {}
    return result.returncode, report, result.stderr


def _checks(report: dict) -> dict[str, dict]:
    return {c['name']: c for c in report['checks']}


def _failed(report: dict, err: str) -> list[dict] | str:
    """What to show when a run should have passed: its failed checks, or its stderr."""
    return [c for c in report.get('checks', []) if not c['passed']] or err


def _assert_latency_reported(report: dict, bound_ms: float) -> None:
    """The JSON report carries the measured p50, p99, max and the bound used."""
    stats = report['stats']
    assert stats['latency_bound_p99_ms'] == bound_ms
    assert 0.0 < stats['latency_p50_ms'] <= stats['latency_p99_ms'] <= stats['latency_max_ms']
    assert stats['latency_samples'] == stats['samples_sent']
    assert 'received_timestamp' in stats['latency_method']
    assert f'p99 <= {bound_ms:g} ms' in _checks(report)['latency']['detail']


def _assert_startup_apart_from_stale(report: dict) -> None:
    """Start-up is its own figure; the recording's STALE splits at the first answer."""
    stats = report['stats']
    assert stats['startup_s'] > 0.0
    # The recording starts after the node's process did: its start-up STALE lies within.
    assert 0.0 <= stats['input_stale_startup_s'] <= stats['startup_s']
    assert (stats['input_stale_startup_s'] + stats['input_stale_run_s']
            == pytest.approx(report['analysis']['input_stale_s'], abs=1e-6))


def test_rig_passes_with_noise(tmp_path):
    """With LVDT noise the rig passes every check and sees the full indication cycle."""
    code, report, err = _rig(tmp_path, '--noise-mm', '0.05', '--seed', '1',
                             '--max-latency-ms', UNMISSABLE_MS)
    assert code == 0, _failed(report, err)
    assert report['passed'] and report['stats']['full_cycle_seen']
    checks = _checks(report)
    assert set(checks) >= {'indication_sequence', 'all_finite', 'every_sample_answered',
                           'latency', 'dyad_warn_near_wheel_down', 'stale_during_dropouts',
                           'recording_analyzed'}
    _assert_latency_reported(report, float(UNMISSABLE_MS))
    assert [p for p in report['stats']['gear_positions'] if p != 'FAULT'][:5] == FULL_CYCLE
    _assert_startup_apart_from_stale(report)
    stats = report['stats']
    assert stats['dropouts'] == 0 and stats['input_stale_run_s'] < 0.005   # shown as 0.00 s
    assert 'rig: primed after' in err          # the progress is on stderr, stdout the JSON
    analysis = report['analysis']
    assert analysis['dyad_warn_s'] > 0.0       # wheel-down: mu_H 163.9 > 145 deg
    assert analysis['d2_min_mm'] == pytest.approx(170.80, abs=0.5)  # Section 3.4, noisy s
    assert (tmp_path / 'bag' / 'metadata.yaml').is_file()


def test_rig_passes_with_dropouts(tmp_path):
    """With dropouts longer than input_timeout_s the input goes STALE and the rig passes."""
    code, report, err = _rig(tmp_path, '--noise-mm', '0.02', '--dropout', '0.01',
                             '--seed', '3', '--max-latency-ms', UNMISSABLE_MS)
    assert code == 0, _failed(report, err)
    assert report['stats']['dropouts'] >= 1
    stale = _checks(report)['stale_during_dropouts']
    assert stale['passed'] and not stale['detail'].startswith('0 of')
    assert report['analysis']['input_stale_s'] > 0.0
    assert 'FAULT' in report['stats']['gear_positions'][1:]  # stale input shows FAULT
    _assert_startup_apart_from_stale(report)
    # Each dropout is longer than the timeout by 0.3 s: its STALE counts in the run's.
    assert report['stats']['input_stale_run_s'] > 0.2


def _stream_lines(pipe, into: list[tuple[float, bytes]]) -> None:
    for line in iter(pipe.readline, b''):
        into.append((time.monotonic(), line))


def test_rig_progress_arrives_during_the_run(tmp_path):
    """Piped, each phase line arrives as it happens, and the report sets start-up apart.

    The stroke is sent in real time (its last sample is due 3 s after its first), so lines
    written at the end would all arrive together: the first must arrive at least half the
    stroke before the process exits, and the stroke's first line as long before its last.
    Piped output is plain lines, with no carriage return. With no dropout the text report
    gives the start-up on a line of its own and 0.00 s of STALE for the run.
    """
    duration_s = 3.0
    process = subprocess.Popen(
        _command(tmp_path, '--duration', str(duration_s), '--max-latency-ms', UNMISSABLE_MS),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    err: list[tuple[float, bytes]] = []
    reader = threading.Thread(target=_stream_lines, args=(process.stderr, err))
    reader.start()
    out = process.stdout.read().decode()
    code = process.wait(timeout=300)
    exited_s = time.monotonic()
    reader.join(60.0)
    text = b''.join(line for _, line in err).decode()
    assert code == 0, text + out
    assert b'\r' not in b''.join(line for _, line in err)
    lines = [(t, line.decode().rstrip('\n')) for t, line in err]
    assert all(line.startswith('rig: ') for _, line in lines), text

    def arrival(start: str) -> float:
        return next(t for t, line in lines if line.startswith('rig: ' + start))

    assert lines[0][1].startswith('rig: node started (pid ')
    assert arrival('node started') < arrival('primed after') <= arrival('stroke running')
    assert exited_s - arrival('node started') > duration_s / 2
    assert arrival('stroke sent') - arrival('stroke running') > duration_s / 2
    elapsed = [line for _, line in lines if line.startswith('rig: stroke 1.0 of 3.0 s')]
    assert elapsed, text                          # the elapsed time, once a second
    assert lines[-1][1].startswith('rig: done in ') and lines[-1][1].endswith(': PASS')

    report = out.splitlines()
    assert report[0] == 'gear-kinematics rig: PASS'
    startup = [line for line in report if line.startswith('  start-up: ')]
    assert len(startup) == 1 and float(startup[0].split()[1]) > 0.0
    assert report[-1].endswith('; input STALE 0.00 s from the first answer on'), report[-1]


def test_input_stale_split_at_the_first_answer():
    """STALE before the first answer is start-up; from the first answer on it is the run's.

    Made-up input statuses: STALE from 0 s (no sample yet), the first answer at 2 s with its
    OK status 0.1 ms later, a dropout's STALE from 3 s to 3.5 s, the recording ending at 5 s.
    Statuses of another name do not count.
    """
    name = f'gear_kinematics: {health.INPUT}'
    ns = 1_000_000_000
    statuses = [DiagnosticSample(0, name, health.STALE),
                DiagnosticSample(ns // 2, 'gear_kinematics: Guiding dyad', health.STALE),
                DiagnosticSample(1 * ns, name, health.STALE),
                DiagnosticSample(2 * ns + 100_000, name, health.OK),
                DiagnosticSample(3 * ns, name, health.STALE),
                DiagnosticSample(3 * ns + ns // 2, name, health.OK)]
    before, after = runner.split_input_stale_s(statuses, 2 * ns, 5 * ns)
    assert before == pytest.approx(2.0001) and after == pytest.approx(0.5)
    quiet = statuses[:4]
    assert runner.split_input_stale_s(quiet, 2 * ns, 5 * ns)[1] == 0.0
    assert runner.split_input_stale_s(quiet, None, 5 * ns) == (pytest.approx(2.0001), None)
    assert runner.split_input_stale_s(statuses[1:2], 2 * ns, 5 * ns) == (None, None)


def test_progress_in_place_on_a_terminal_plain_when_piped():
    """On a terminal the stroke line is rewritten in place; piped, every line is plain."""
    piped = io.StringIO()
    progress = Progress(piped)            # a StringIO is no terminal
    progress.line('node started (pid 7)')
    progress.update('stroke 1.0 of 3.0 s (holding down)')
    progress.update('stroke 2.0 of 3.0 s (retracting)')
    progress.line('stroke sent')
    progress.close()
    assert piped.getvalue() == ('rig: node started (pid 7)\n'
                                'rig: stroke 1.0 of 3.0 s (holding down)\n'
                                'rig: stroke 2.0 of 3.0 s (retracting)\n'
                                'rig: stroke sent\n')
    tty = io.StringIO()
    progress = Progress(tty, in_place=True)
    progress.update('stroke 1.0 of 3.0 s')
    progress.update('stroke 2.0 of 3.0 s')
    progress.close()                      # an error message after it starts a line of its own
    progress.update('stroke 3.0 of 3.0 s')
    progress.line('stroke sent')
    assert tty.getvalue() == ('\rrig: stroke 1.0 of 3.0 s\x1b[K'
                              '\rrig: stroke 2.0 of 3.0 s\x1b[K\n'
                              '\rrig: stroke 3.0 of 3.0 s\x1b[K'
                              '\rrig: stroke sent\x1b[K\n')
    Progress(None).line('nowhere')        # no stream: nothing written, nothing raised


def test_stroke_phase_follows_the_law():
    """The phase named beside the elapsed time is the law's segment (Section 2.2)."""
    law = StrokeLaw(load_geometry(), 1.0, loop=True)     # hold 1 s, stroke 8 s
    assert [stroke_phase(law, t) for t in (0.5, 1.5, 9.5, 10.5, 18.5)] == [
        'holding down', 'retracting', 'holding up', 'extending', 'holding down']


def test_rig_fails_when_a_check_fails(tmp_path):
    """An impossible latency bound fails the latency check, and the rig exits 1."""
    code, report, _ = _rig(tmp_path, '--max-latency-ms', IMPOSSIBLE_MS, '--duration', '1.5')
    assert code == 1
    assert not report['passed']
    checks = _checks(report)
    assert not checks['latency']['passed']
    assert checks['every_sample_answered']['passed']     # only the bound failed
    _assert_latency_reported(report, float(IMPOSSIBLE_MS))


def test_rig_bad_option_is_one_line(tmp_path):
    """A bad option: one line, exit 2."""
    result = subprocess.run([sys.executable, '-m', 'gear_kinematics.cli', 'rig',
                             '--dropout', '1.5'], capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert len(result.stderr.strip().splitlines()) == 1 and '--dropout' in result.stderr


def _answer(s_m: float, source_ns: int, received_ns: int, dispatched_ns: int) -> Decoded:
    msg = SimpleNamespace(position=[s_m], velocity=[0.0])
    return Decoded(Received(source_ns, received_ns, dispatched_ns, b''), msg)


def test_latency_runs_from_publish_to_middleware_receipt():
    """The latency is receipt (middleware stamp) minus publish, not the monitor's dispatch.

    Made-up stamps: sample i is published at i ms; the node writes its answer 0.2 ms later
    and the middleware receives it at 0.5 ms (10.5 ms for the last sample); the monitor's
    callback runs 300 ms after that, which must not show in any figure.
    """
    law = StrokeLaw(load_geometry(), 0.1, loop=True)
    plan = plan_samples(law, duration_s=0.99, rate_hz=100.0, noise_mm=0.0, dropout=0.0,
                        dropout_s=0.8, seed=0)
    assert len(plan.samples) == 100
    sent_ns = [1_000_000 * i for i in range(100)]
    delay_ns = [500_000] * 99 + [10_500_000]
    answers = [_answer(s.s_m, t + 200_000, t + d, t + d + 300_000_000)
               for s, t, d in zip(plan.samples, sent_ns, delay_ns, strict=True)]
    run = runner.RigRun(plan=plan, sent_index=list(range(100)), sent_ns=sent_ns, primes_m=[],
                        answers=answers, cartesian=[], positions=[], diagnostics=[],
                        send_lag_s=[0.0] * 100, node_code=0, node_log='')
    report = runner.RigReport(options={})
    runner.judge_latency(report, runner.RigOptions(max_latency_ms=1.0), run)
    stats = report.stats
    assert stats['latency_p50_ms'] == pytest.approx(0.5)
    assert stats['latency_p99_ms'] == pytest.approx(0.5)     # nearest rank 98 of 0..99
    assert stats['latency_max_ms'] == pytest.approx(10.5)
    assert stats['node_publish_p99_ms'] == pytest.approx(0.2)
    assert stats['monitor_dispatch_p99_ms'] == pytest.approx(300.0)
    assert report.checks[-1].name == 'latency' and report.checks[-1].passed


def test_sample_plan_is_drawn_from_the_seed():
    """The plan (noise, dropouts) depends on the seed only, never on the machine's speed."""
    law = StrokeLaw(load_geometry(), 1.0, loop=True)
    kwargs = dict(duration_s=4.0, rate_hz=100.0, noise_mm=0.05, dropout=0.01, dropout_s=0.8)
    first = plan_samples(law, seed=3, **kwargs)
    assert first == plan_samples(law, seed=3, **kwargs)
    assert first != plan_samples(law, seed=4, **kwargs)
    assert first.dropouts_s
    for a, b in first.dropouts_s:
        assert b == pytest.approx(a + 0.8)
        assert not [s for s in first.samples if a <= s.t_law_s < b]
    kept = len(first.samples)
    lost = sum(1 for i in range(401) if any(a <= i / 100 < b for a, b in first.dropouts_s))
    assert kept + lost == 401                      # 4 s at 100 Hz, both ends included
    quiet = plan_samples(law, duration_s=4.0, rate_hz=100.0, noise_mm=0.0, dropout=0.0,
                         dropout_s=0.8, seed=None)
    # Section 2.2: hold at s0 for 1 s, then s0 + rate (t - 1 s); plus the tag i * 10 pm.
    g = load_geometry()
    for i, sample in enumerate(quiet.samples):
        expected_mm = g.s0_mm + g.rate_mm_s * max(0.0, sample.t_law_s - 1.0)
        assert sample.s_m * 1e3 == pytest.approx(expected_mm + i * TAG_STEP_M * 1e3, abs=1e-9)
    assert len({s.s_m for s in quiet.samples}) == len(quiet.samples)   # distinct, holds too


def test_answers_matched_to_their_samples_in_a_hold():
    """A node behind answers only some samples: each answer still names its own sample."""
    law = StrokeLaw(load_geometry(), 1.0, loop=True)
    plan = plan_samples(law, duration_s=0.5, rate_hz=100.0, noise_mm=0.0, dropout=0.0,
                        dropout_s=0.8, seed=None)          # all in the hold at s0
    answered = [3, 4, 9, 10, 11, 40]                          # the others skipped
    values = [plan.samples[i].s_m for i in answered] + [0.7]  # and one that fits none
    assert match_answers(plan.samples, values) == answered + [None]
    # Answers never come back reordered: after sample 40, the earlier ones fit nothing.
    assert match_answers(plan.samples, values[::-1]) == [None, 40] + [None] * 5


class _StallingPublisher:
    """Stands in for the Float64 publisher; its 5th publish stalls the sensor thread 0.3 s."""

    def __init__(self) -> None:
        self.published = []

    def publish(self, msg) -> None:
        self.published.append(msg.data)
        if len(self.published) == 5:
            time.sleep(0.3)


def test_a_stalled_sensor_skips_instead_of_bursting():
    """After a stall of the rig's own sensor thread it sends the newest sample due, not all.

    The stall (0.3 s) is a lower bound whatever the machine: the sample sent after it is at
    least 0.3 s of plan later, and every sample sent is one of the plan's, in order.
    """
    assert LATE_SKIP_S < 0.3
    law = StrokeLaw(load_geometry(), 0.0, loop=True)
    plan = plan_samples(law, duration_s=0.6, rate_hz=100.0, noise_mm=0.0, dropout=0.0,
                        dropout_s=0.8, seed=None)
    publisher = _StallingPublisher()
    actuator = MockActuator(publisher, plan.samples)
    actuator.start()
    assert actuator.join(60.0)
    sent = actuator.sent_index
    assert sent == sorted(set(sent)) and sent[:5] == [0, 1, 2, 3, 4]
    assert sent[5] >= 4 + 30                          # 0.3 s at 100 Hz past sample 4
    assert len(sent) < len(plan.samples)              # the stall's samples were skipped
    assert publisher.published == [plan.samples[i].s_m for i in sent]
    assert len(actuator.sent_ns) == len(actuator.lag_s) == len(sent)
