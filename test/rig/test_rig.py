"""`gear-kinematics rig`: the node end to end with a mock actuator and a monitor (issue 5).

Each run starts the real node process over Fast DDS on a private domain. To keep the suite
short the stroke runs at 4x the Table 2 rate (2 s instead of 8 s, same stroke length).
"""

from __future__ import annotations

import json
from pathlib import Path
import subprocess
import sys

import pytest

FAST = """\
fixed_joints_mm: {A: [616.5, -54.0], C: [200.0, -426.5], G: [286.5, -41.5]}
links_mm: {BC: 124.496, CD: 257.003, CI: 223.801, JE: 655.423, EF: 162.990, GH: 190.000,
           HI: 184.996, KL: 200.000}
block_angles_deg: {theta: 69.133, phi: 120.725, psi: 99.949}
actuator: {s0_mm: 443.593, rate_mm_s: 84.3, stroke_time_s: 2.0}
dyad: {gamma_min_deg: 35.0}
"""
FULL_CYCLE = ['DOWN', 'IN_TRANSIT', 'UP', 'IN_TRANSIT', 'DOWN']


def _rig(tmp_path: Path, *args: str) -> tuple[int, dict, str]:
    config = tmp_path / 'fast.yaml'
    config.write_text(FAST)
    result = subprocess.run(
        [sys.executable, '-m', 'gear_kinematics.cli', 'rig', '--config', str(config),
         '--hold-s', '0.6', '--record', str(tmp_path / 'bag'), '--json', *args],
        capture_output=True, text=True, timeout=120)
    report = json.loads(result.stdout) if result.stdout.strip() else {}
    return result.returncode, report, result.stderr


def _checks(report: dict) -> dict[str, dict]:
    return {c['name']: c for c in report['checks']}


def test_rig_passes_with_noise(tmp_path):
    """With LVDT noise the rig passes every check and sees the full indication cycle."""
    code, report, err = _rig(tmp_path, '--noise-mm', '0.05', '--seed', '1')
    assert code == 0, (report, err)
    assert report['passed'] and report['stats']['full_cycle_seen']
    checks = _checks(report)
    assert set(checks) >= {'indication_sequence', 'all_finite', 'every_sample_answered',
                           'latency', 'dyad_warn_near_wheel_down', 'stale_during_dropouts',
                           'recording_analyzed'}
    assert [p for p in report['stats']['gear_positions'] if p != 'FAULT'][:5] == FULL_CYCLE
    analysis = report['analysis']
    assert analysis['dyad_warn_s'] > 0.0       # wheel-down: mu_H 163.9 > 145 deg
    assert analysis['d2_min_mm'] == pytest.approx(170.80, abs=0.5)  # Section 3.4, noisy s
    assert (tmp_path / 'bag' / 'metadata.yaml').is_file()


def test_rig_passes_with_dropouts(tmp_path):
    """With dropouts longer than input_timeout_s the input goes STALE and the rig passes."""
    code, report, err = _rig(tmp_path, '--noise-mm', '0.02', '--dropout', '0.01',
                             '--seed', '3')
    assert code == 0, (report, err)
    assert report['stats']['dropouts'] >= 1
    stale = _checks(report)['stale_during_dropouts']
    assert stale['passed'] and not stale['detail'].startswith('0 of')
    assert report['analysis']['input_stale_s'] > 0.0
    assert 'FAULT' in report['stats']['gear_positions'][1:]  # stale input shows FAULT


def test_rig_fails_when_a_check_fails(tmp_path):
    """An unmeetable latency bound fails the latency check and the rig exits 1."""
    code, report, _ = _rig(tmp_path, '--max-latency-ms', '0.001', '--duration', '1.5')
    assert code == 1
    assert not report['passed']
    assert not _checks(report)['latency']['passed']


def test_rig_bad_option_is_one_line(tmp_path):
    """A bad option: one line, exit 2."""
    result = subprocess.run([sys.executable, '-m', 'gear_kinematics.cli', 'rig',
                             '--dropout', '1.5'], capture_output=True, text=True, timeout=30)
    assert result.returncode == 2
    assert len(result.stderr.strip().splitlines()) == 1 and '--dropout' in result.stderr
