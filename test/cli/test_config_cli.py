"""The geometry loader and the `gear-kinematics` command line, at their edges.

Every bad geometry file gives one line on stderr, ``gear-kinematics: error: ...``, that
names the file and the offending key, value or station, and exit code 2;
the library raises the same message as a ConfigError. The file is read as YAML 1.2, strictly:
a key given twice is an error naming both lines, ``1e308`` is a number and ``1e400`` (an
overflow to inf) an error naming its key, for a file and a recording's attached geometry
alike. The good paths reproduce the paper: the sweep CSV of Section 3.1 and the dyad
analysis of Section 3.4.
"""

from __future__ import annotations

import copy
import csv
import io
import json
from pathlib import Path
import re
import subprocess
import sys
from typing import Any

import numpy as np
import pytest
import yaml

import gear_kinematics as gk
from gear_kinematics.bag import provenance
from gear_kinematics.bag.writer import Recorder, TopicSpec
from gear_kinematics.model.config import default_config_path
from gear_kinematics.model.sweep import stroke_sweep
from gear_kinematics.offline.geometry_source import choose_geometry
from gear_kinematics.wire import msgdefs
from gear_kinematics.wire.encode import float64_cdr

CLI = Path(sys.executable).with_name('gear-kinematics')
PREFIX = 'gear-kinematics: error: '
TABLE2 = gk.load_geometry()
TABLE2_TEXT = default_config_path().read_text()
TABLE2_MAPPING: dict[str, Any] = yaml.safe_load(TABLE2_TEXT)

# The columns of the sweep CSV, as documented.
ISSUE_COLUMNS = (
    ['t_s', 's_mm', 's_dot_mm_s', 's_ddot_mm_s2']
    + [f'{p}_{q}' for p in 'BDEFHIJKL'
       for q in ('x_mm', 'y_mm', 'vx_mm_s', 'vy_mm_s', 'ax_mm_s2', 'ay_mm_s2')]
    + [f'{a}_deg' for a in ('alpha', 'beta', 'delta', 'epsilon', 'nu', 'lambda', 'gamma',
                            'tau', 'sigma')]
    + ['d2_mm', 'mu_H_deg', 'mu_B_deg'])

# The keys of `dyad --json`, as documented.
ISSUE_JSON_KEYS = [
    'd2_max_mm', 'd2_min_mm', 't_d2_min_s', 'stretch_margin_mm', 'fold_margin_mm',
    'mu_H_max_deg', 'mu_H_min_deg', 'gamma_min_deg', 'criterion_met', 'violation_fraction',
    'corrective_g_mm', 'corrective_h_mm', 'min_span_mm']


def run(*args: str) -> subprocess.CompletedProcess[str]:
    """Run the installed console script."""
    return subprocess.run([str(CLI), *args], capture_output=True, text=True, timeout=120,
                          check=False)


def table2_with(**changes: Any) -> dict[str, Any]:
    """The Table 2 mapping with ``section__key=value`` changes (value None deletes)."""
    data = copy.deepcopy(TABLE2_MAPPING)
    for dotted, value in changes.items():
        section, _, key = dotted.partition('__')
        target = data if not key else data.setdefault(section, {})
        name = section if not key else key
        if value is None:
            del target[name]
        else:
            target[name] = value
    return data


def write_yaml(path: Path, data: Any) -> Path:
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding='utf-8')
    return path


def assert_one_line_error(result: subprocess.CompletedProcess[str], *fragments: str) -> str:
    """Exit code 2, nothing on stdout, exactly one stderr line naming every fragment."""
    assert result.returncode == 2, result.stderr
    assert result.stdout == ''
    assert 'Traceback' not in result.stderr
    lines = result.stderr.splitlines()
    assert len(lines) == 1, result.stderr
    line = lines[0]
    assert line.startswith(PREFIX), line
    for fragment in fragments:
        assert fragment in line, (fragment, line)
    return line


# id -> (mapping or raw text, fragments the one error line must contain)
BAD_FILES: dict[str, tuple[Any, tuple[str, ...]]] = {
    'missing key': (table2_with(links_mm__GH=None), ('missing key', 'links_mm.GH')),
    'missing section': (table2_with(actuator=None), ("missing key 'actuator'",)),
    'unknown key': (table2_with(links_mm__XY=3.0), ('unknown key', 'links_mm.XY')),
    'unknown section': (table2_with(extras={'a': 1}), ('unknown key', 'extras')),
    'unknown key with a newline': ({**TABLE2_MAPPING, 'links_mm': {
        **TABLE2_MAPPING['links_mm'], 'X\nY': 1.0}}, ('unknown key', 'links_mm.X\\nY')),
    'string': (table2_with(links_mm__GH='abc'), ('links_mm.GH', 'expected a number',
                                                 "'abc'")),
    'bool': (table2_with(links_mm__GH=True), ('links_mm.GH', 'expected a number', 'True')),
    'bool in a point': (table2_with(fixed_joints_mm__A=[True, 0.0]),
                        ('fixed_joints_mm.A[0]', 'True')),
    'not a point': (table2_with(fixed_joints_mm__C=5), ('fixed_joints_mm.C', 'point', '5')),
    'negative length': (table2_with(links_mm__CD=-2.0), ('links_mm.CD', 'positive', '-2')),
    'zero length': (table2_with(links_mm__KL=0), ('links_mm.KL', 'positive', '0')),
    'infinite length': (table2_with(links_mm__GH=float('inf')), ('links_mm.GH', 'finite')),
    'zero rate': (table2_with(actuator__rate_mm_s=0), ('actuator.rate_mm_s', '0')),
    'gamma_min out of range': (table2_with(dyad__gamma_min_deg=95),
                               ('dyad.gamma_min_deg', '95')),
    'unknown branch': (table2_with(assembly__B='up'), ('assembly.B', "'up'")),
    'coincident fixed joints': (table2_with(fixed_joints_mm__C=[616.5, -54.0]),
                                ('A and C coincide',)),
    's0 too short for triangle ABC': (
        table2_with(actuator__s0_mm=100.0),
        ('actuator', 's = 100.000 mm', 't = 0 s', 'triangle ABC does not close')),
    'stroke end beyond triangle ABC': (
        table2_with(actuator__rate_mm_s=40.0),
        ('actuator', 's = 763.593 mm', 't = 8 s', 'triangle ABC does not close')),
    'dyad shorter than max d2': (
        table2_with(links_mm__GH=180.0),
        ('dyad', 'd2 = 371.296 mm', 't = 0.000 s', 's = 443.593 mm', 'g + h = 364.996',
         'cannot close')),
    'dyad folds mid-stroke': (
        table2_with(links_mm__GH=400.0, links_mm__HI=200.0),
        ('dyad', 'below |g - h| = 200.000 mm', 'cannot close')),
    'B on its other branch with the Table 2 dyad': (
        table2_with(assembly__B='left'), ('dyad', 't = 0.000 s', 'beyond g + h', 'cannot close')),
    'not a mapping': ('- 1\n- 2\n', ('expected a mapping', 'list')),
    'section not a mapping': (table2_with(links_mm=5), ('links_mm', 'expected a mapping')),
    'empty file': ('', ('expected a mapping',)),
    'malformed YAML': ('links_mm: {BC: [1, 2\n', ('malformed YAML', 'line 2')),
    'tab indentation': ('links_mm:\n\tBC: 1\n', ('malformed YAML', 'line 2')),
    'branch not a string': (table2_with(assembly__B=['right']), ('assembly.B', "['right']")),
    'integer beyond the float range': (
        TABLE2_TEXT.replace('KL: 200.000', 'KL: 1' + '0' * 400),
        ('links_mm.KL', 'expected a finite number', '(401 characters)', 'overflows to inf')),
    'anchor defined twice': (
        TABLE2_TEXT.replace('GH: 190.000', 'GH: &g 190.000').replace('KL: 200.000',
                                                                    'KL: &g 200.000'),
        ("duplicate anchor 'g' at line 4",)),
    'not a date': (TABLE2_TEXT + 'extras: 2026-13-01\n', ('malformed YAML', 'month')),
}


def _bad_file(tmp_path: Path, case: str) -> Path:
    content, _ = BAD_FILES[case]
    path = tmp_path / 'geometry.yaml'
    if isinstance(content, str):
        path.write_text(content, encoding='utf-8')
        return path
    return write_yaml(path, content)


@pytest.mark.parametrize('case', list(BAD_FILES))
def test_bad_geometry_file_is_one_line_exit_2(tmp_path, case):
    """Fail loudly at the edge: each kind of bad geometry is one clear line and exit code 2.

    The line names the file and the key, value or station (Table 2 keys; for the stroke,
    the instant and actuator length where triangle ABC or the dyad stops closing).
    """
    path = _bad_file(tmp_path, case)
    line = assert_one_line_error(run('dyad', '--config', str(path)), *BAD_FILES[case][1])
    assert str(path) in line


@pytest.mark.parametrize('case', list(BAD_FILES))
def test_loader_raises_the_same_config_error(tmp_path, case):
    """The library edge: load_geometry raises ConfigError with that same one-line message."""
    path = _bad_file(tmp_path, case)
    with pytest.raises(gk.ConfigError) as info:
        gk.load_geometry(path)
    message = str(info.value)
    assert '\n' not in message and str(path) in message
    for fragment in BAD_FILES[case][1]:
        assert fragment in message


def _line(text: str, start: str) -> int:
    """The 1-based number of the first line of ``text`` that starts with ``start``."""
    return next(n for n, line in enumerate(text.splitlines(), 1) if line.startswith(start))


_DYAD_40 = 'dyad: {gamma_min_deg: 40.0}\n'
_BLOCK_DYAD = TABLE2_TEXT.replace('dyad: {gamma_min_deg: 35.0}',
                                  'dyad:\n  gamma_min_deg: 35.0\n  gamma_min_deg: 40.0')
_FLOW_KL = TABLE2_TEXT.replace('KL: 200.000}', 'KL: 200.000, KL: 201.0}')
# id -> (file text, the error after '<file>: '): each exactly one line.
STRICT_FILES: dict[str, tuple[str, str]] = {
    'section given twice': (
        TABLE2_TEXT + _DYAD_40,
        f"duplicate key 'dyad' at line {len(TABLE2_TEXT.splitlines()) + 1} "
        f"(first at line {_line(TABLE2_TEXT, 'dyad:')})"),
    'key given twice in a section': (
        _BLOCK_DYAD,
        f"duplicate key 'dyad.gamma_min_deg' at line {_line(_BLOCK_DYAD, 'dyad:') + 2} "
        f"(first at line {_line(_BLOCK_DYAD, 'dyad:') + 1})"),
    'key given twice on one line': (
        _FLOW_KL,
        f"duplicate key 'links_mm.KL' at line {_line(_FLOW_KL, 'links_mm:')}, column "
        f"{_FLOW_KL.splitlines()[_line(_FLOW_KL, 'links_mm:') - 1].rindex('KL') + 1} "
        f"(first at line {_line(_FLOW_KL, 'links_mm:')}, column "
        f"{_FLOW_KL.splitlines()[_line(_FLOW_KL, 'links_mm:') - 1].index('KL:') + 1})"),
    'merge key given twice': (
        TABLE2_TEXT.replace('dyad: {gamma_min_deg: 35.0}',
                            'dyad:\n  <<: &d {gamma_min_deg: 35.0}\n  <<: *d'),
        f"duplicate key 'dyad.<<' at line {_line(TABLE2_TEXT, 'dyad:') + 2} "
        f"(first at line {_line(TABLE2_TEXT, 'dyad:') + 1})"),
    '1e308, a number': (
        TABLE2_TEXT.replace('rate_mm_s: 21.075', 'rate_mm_s: 1e308'),
        'actuator: s = inf mm at t = 8 s is outside (434.278, 683.270) mm, where triangle '
        'ABC does not close (actuator length out of reach of BC)'),
    '1e400, an overflow': (
        TABLE2_TEXT.replace('rate_mm_s: 21.075', 'rate_mm_s: 1e400'),
        'actuator.rate_mm_s: expected a finite number, got 1e400 (overflows to inf)'),
    '-1e400 in a point': (
        TABLE2_TEXT.replace('A: [616.5, -54.0]', 'A: [616.5, -1e400]'),
        'fixed_joints_mm.A[1]: expected a finite number, got -1e400 (overflows to inf)'),
    'key typo': (
        TABLE2_TEXT.replace('gamma_min_deg:', 'gamma_min_dge:'),
        "unknown key 'dyad.gamma_min_dge' (expected gamma_min_deg)"),
}


@pytest.mark.parametrize('case', list(STRICT_FILES))
def test_strict_yaml_error_is_exactly_one_line(tmp_path, case):
    """YAML 1.2, strictly: a key given twice, 1e308, 1e400 and a key typo.

    Through `dyad --config` (exit 2) and load_geometry alike the error is exactly
    ``<file>: <what>``: a duplicate names the key's dotted path and both lines (and both
    columns when they share a line), an overflow the key and the number as written, and
    1e308 is read as the number it is (so the stroke check says why it cannot be).
    """
    text, expected = STRICT_FILES[case]
    path = tmp_path / 'geometry.yaml'
    path.write_text(text, encoding='utf-8')
    line = assert_one_line_error(run('dyad', '--config', str(path)))
    assert line == f'{PREFIX}{path}: {expected}'
    with pytest.raises(gk.ConfigError) as info:
        gk.load_geometry(path)
    assert str(info.value) == f'{path}: {expected}'


def test_exponents_without_a_point_are_numbers(tmp_path):
    """YAML 1.2: 2e2 and 1e308 are numbers (YAML 1.1 read them as strings)."""
    path = tmp_path / 'geometry.yaml'
    path.write_text(TABLE2_TEXT.replace('KL: 200.000', 'KL: 2e2').replace(
        'down_tolerance_mm: 0.5', 'down_tolerance_mm: 1e308'), encoding='utf-8')
    geometry = gk.load_geometry(path)
    assert geometry.KL_mm == 200.0 and geometry.down_tolerance_mm == 1e308
    assert geometry.GH_mm == TABLE2.GH_mm


def test_attached_geometry_is_read_by_the_same_strict_loader(tmp_path):
    """A recording's attached geometry file: a key given twice is the same one line.

    The attachment is parsed as a file is, and the error names the recording and the
    attachment, the key and both lines, and asks for --config.
    """
    bag = tmp_path / 'run'
    with Recorder(bag, topics=[TopicSpec('/actuator/length', msgdefs.FLOAT64)],
                  attachments=[provenance.geometry_attachment(
                      (TABLE2_TEXT + _DYAD_40).encode(), 1)]) as recorder:
        recorder.write('/actuator/length', float64_cdr(0.45), 1)
    source = provenance.read_provenance(bag).geometry_source
    with pytest.raises(gk.ConfigError) as info:
        choose_geometry(bag, None)
    assert str(info.value) == (f'the geometry attached to {bag} ({source}): '
                               f'{STRICT_FILES["section given twice"][1]}; pass --config')
    good = tmp_path / 'good'
    with Recorder(good, topics=[TopicSpec('/actuator/length', msgdefs.FLOAT64)],
                  attachments=[provenance.geometry_attachment(TABLE2_TEXT.encode(), 1)]
                  ) as recorder:
        recorder.write('/actuator/length', float64_cdr(0.45), 1)
    assert choose_geometry(good, None).geometry == TABLE2


def test_dyad_fold_error_names_the_station(tmp_path):
    """Section 3.4, Eq. (35): the fold dead centre is reported where d2 reaches |g - h|.

    With g = 400, h = 200 mm, d2 falls through 200 mm during the stroke; the error names an
    instant and actuator length within 0.01 s of the exact crossing.
    """
    path = write_yaml(tmp_path / 'fold.yaml', BAD_FILES['dyad folds mid-stroke'][0])
    line = assert_one_line_error(run('sweep', '--config', str(path)))
    t_s, s_mm = (float(v) for v in re.search(r't = ([\d.]+) s \(s = ([\d.]+) mm\)',
                                             line).groups())
    lo, hi = 0.0, TABLE2.stroke_time_s
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if gk.d2_mm(TABLE2, TABLE2.s_at(mid)) > 200.0:
            lo = mid
        else:
            hi = mid
    assert abs(t_s - lo) <= 0.01
    assert s_mm == pytest.approx(float(TABLE2.s_at(t_s)), abs=5e-4)


@pytest.mark.parametrize('command', ['sweep', 'dyad'])
@pytest.mark.parametrize('where', ['missing', 'directory', 'not UTF-8'])
def test_unreadable_file_is_one_line_exit_2(tmp_path, command, where):
    """A missing file, a directory or undecodable bytes: one line, exit 2."""
    path = tmp_path / 'geometry.yaml'
    if where == 'directory':
        path.mkdir()
    elif where == 'not UTF-8':
        path.write_bytes(b'links_mm: {BC: \xff\xfe}\n')
    assert_one_line_error(run(command, '--config', str(path)), str(path), 'cannot read')


@pytest.mark.parametrize('args', [['--help'], ['sweep', '--help'], ['dyad', '--help']],
                         ids=['top', 'sweep', 'dyad'])
def test_help_exits_0(args):
    """The command line: --help of the program and of every subcommand exits 0."""
    result = run(*args)
    assert result.returncode == 0
    assert result.stdout.startswith('usage: gear-kinematics')
    assert result.stderr == ''


def _read_csv(text: str) -> tuple[list[str], np.ndarray]:
    rows = list(csv.reader(io.StringIO(text)))
    return rows[0], np.array(rows[1:], dtype=float)


@pytest.fixture(scope='module')
def default_sweep() -> subprocess.CompletedProcess[str]:
    return run('sweep')


def test_sweep_csv_columns_and_stations(default_sweep):
    """Section 3.1 and Table 2: the documented columns, in order, and 500 stations over 0-8 s.

    Both ends are included and the stations are evenly spaced in time.
    """
    assert default_sweep.returncode == 0, default_sweep.stderr
    header, table = _read_csv(default_sweep.stdout)
    assert header == ISSUE_COLUMNS
    assert table.shape == (500, len(ISSUE_COLUMNS))       # Table 2, 500 points
    t = table[:, 0]
    assert t[0] == 0.0 and t[-1] == 8.0                   # Table 2, T = 8.000 s
    np.testing.assert_allclose(np.diff(t), 8.0 / 499, atol=2e-6)  # Table 2, dt = 16.03 ms
    assert np.all(np.isfinite(table))


def test_sweep_csv_values_are_the_model(default_sweep):
    """The CSV holds the model's state (to its 6 decimals) and Table 2 at its first row."""
    header, table = _read_csv(default_sweep.stdout)
    np.testing.assert_allclose(table, stroke_sweep(TABLE2, 500).table(), rtol=0, atol=1e-6)
    first = dict(zip(header, table[0], strict=True))
    assert first['H_x_mm'] == pytest.approx(378.88, abs=0.02)   # Table 2, H at t = 0
    assert first['H_y_mm'] == pytest.approx(-207.53, abs=0.02)  # Table 2, H at t = 0
    assert first['d2_mm'] == pytest.approx(371.30, abs=0.02)    # Table 2, d2 at t = 0


def test_sweep_angles_are_continuous(default_sweep):
    """Section 3.1: the angles are unwrapped, no jump above 5 deg between stations.

    lambda ends at -4.97 deg (Section 4), not at Table 2's 355.03.
    """
    header, table = _read_csv(default_sweep.stdout)
    angles = [header.index(name) for name in header if name.endswith('_deg')]
    assert len(angles) == 11
    assert np.max(np.abs(np.diff(table[:, angles], axis=0))) < 5.0
    assert table[-1, header.index('lambda_deg')] == pytest.approx(-4.97, abs=0.02)  # Sec. 4


def test_sweep_out_writes_the_file(tmp_path, default_sweep):
    """`sweep --out F` writes the same CSV to F and nothing to stdout."""
    out = tmp_path / 'sweep.csv'
    result = run('sweep', '--out', str(out))
    assert result.returncode == 0, result.stderr
    assert result.stdout == ''
    assert out.read_text() == default_sweep.stdout
    assert str(out) in result.stderr


def test_sweep_stations_option():
    """Table 2, GIM: `sweep --stations 121` gives 121 stations, dt = 66.67 ms."""
    result = run('sweep', '--stations', '121')
    assert result.returncode == 0, result.stderr
    _, table = _read_csv(result.stdout)
    assert table.shape[0] == 121
    assert 1000.0 * (table[1, 0] - table[0, 0]) == pytest.approx(66.67, abs=0.005)


def _dyad_json(*args: str) -> dict[str, Any]:
    result = run('dyad', '--json', *args)
    assert result.returncode == 0, result.stderr
    assert result.stdout.count('\n') == 1
    return json.loads(result.stdout)


def test_dyad_json_keys_and_section_3_4_values():
    """Section 3.4: `dyad --json` has exactly its 13 documented keys and the paper's values.

    The violation fraction is the exact 2.10 %, within one station step (1/499) of the
    paper's 500-station 2.2 %.
    """
    report = _dyad_json()
    assert list(report) == ISSUE_JSON_KEYS
    assert report['d2_max_mm'] == pytest.approx(371.30, abs=0.005)       # Eq. (34)
    assert report['d2_min_mm'] == pytest.approx(170.80, abs=0.005)       # Eq. (35)
    assert report['t_d2_min_s'] == pytest.approx(5.82, abs=8.0 / 499)    # Section 3.1
    assert report['stretch_margin_mm'] == pytest.approx(3.70, abs=0.005)  # Section 3.4
    assert report['fold_margin_mm'] == pytest.approx(
        report['d2_min_mm'] - (TABLE2.GH_mm - TABLE2.HI_mm))
    assert report['mu_H_max_deg'] == pytest.approx(163.9, abs=0.05)      # Section 3.1
    assert report['mu_H_min_deg'] == pytest.approx(54.2, abs=0.05)       # Section 3.1
    assert report['gamma_min_deg'] == 35.0                               # Section 3.4
    assert report['criterion_met'] is False                              # Section 3.4
    assert report['violation_fraction'] == pytest.approx(0.022, abs=1.0 / 499)  # Sec. 3.4
    assert report['corrective_g_mm'] == pytest.approx(197.16, abs=0.005)  # Section 3.4
    assert report['corrective_h_mm'] == pytest.approx(192.15, abs=0.005)  # Section 3.4
    assert report['min_span_mm'] == pytest.approx(389.31, abs=0.005)     # Eq. (38), 35 deg


def test_dyad_gamma_min_40():
    """Section 3.4, Eq. (38) at gamma_min = 40 deg: span 395.13 mm, g = 200.07, h = 195.06.

    The model gives 395.121 mm (and g = 200.063): 0.009 mm below the paper's figure, which
    is checked to one unit of its last digit (see test_paper_figures.py).
    """
    report = _dyad_json('--gamma-min', '40')
    assert report['gamma_min_deg'] == 40.0
    assert report['min_span_mm'] == pytest.approx(395.13, abs=0.01)      # Section 3.4
    assert report['corrective_g_mm'] == pytest.approx(200.07, abs=0.01)  # Section 3.4
    assert report['corrective_h_mm'] == pytest.approx(195.06, abs=0.01)  # Section 3.4
    assert report['criterion_met'] is False


def test_dyad_plot_writes_a_png(tmp_path):
    """Section 3.4: `dyad --plot F.png` draws the admissible (g, h) domain to a PNG."""
    out = tmp_path / 'domain.png'
    result = run('dyad', '--plot', str(out))
    assert result.returncode == 0, result.stderr
    assert out.stat().st_size > 1000
    assert out.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    assert str(out) in result.stdout


def test_dyad_human_report():
    """Section 3.4: the readable report states the margin, the verdict and the pair."""
    result = run('dyad')
    assert result.returncode == 0, result.stderr
    assert 'margin 3.70 mm' in result.stdout                     # Section 3.4, 3.70 mm
    assert 'NOT met for 0.168 s' in result.stdout                # exact, vs 0.176 on 500
    assert 'g = 197.16 mm, h = 192.15 mm' in result.stdout       # Section 3.4


def test_corrective_pair_file_meets_the_criterion(tmp_path):
    """Section 3.4: a geometry file with the corrective pair meets the 35 deg criterion.

    With the pair `dyad --json` reports (full precision) and with the paper's pair rounded
    outward to 0.01 mm (g = 197.16, h = 192.16), criterion_met is true and both dead
    centres stay unattainable. The pair as printed, h = 192.15, rounds the boundary inward:
    its mu_H peaks at 145.0017 deg (test_paper_figures.py shows this lies within the
    rounding of Table 2's inputs), so the verdict is not asserted for it; its violation is
    below 1e-5 of the stroke, the boundary to the paper's precision.
    """
    exact = _dyad_json()
    pairs = {'exact': (exact['corrective_g_mm'], exact['corrective_h_mm'], True),
             'outward': (197.16, 192.16, True),       # Section 3.4, g; h rounded up
             'printed': (197.16, 192.15, None)}        # Section 3.4, g and h as printed
    for name, (g, h, met) in pairs.items():
        path = write_yaml(tmp_path / f'{name}.yaml',
                          table2_with(links_mm__GH=g, links_mm__HI=h))
        report = _dyad_json('--config', str(path))
        assert report['stretch_margin_mm'] > 0.0 and report['fold_margin_mm'] > 0.0
        if met is None:
            assert report['violation_fraction'] < 1e-5
            assert report['mu_H_max_deg'] == pytest.approx(145.0, abs=0.005)
        else:
            assert report['criterion_met'] is met, name
            assert report['violation_fraction'] == 0.0


def _constraints_hold(geometry: gk.Geometry, table: np.ndarray, header: list[str]) -> None:
    col = {name: table[:, i] for i, name in enumerate(header)}

    def point(name: str) -> np.ndarray:
        if name in 'ACG':
            return np.asarray(getattr(geometry, f'{name}_mm'))
        return np.column_stack([col[f'{name}_x_mm'], col[f'{name}_y_mm']])

    def dist(a: str, b: str) -> np.ndarray:
        return np.linalg.norm(point(b) - point(a), axis=-1)

    tol = 1e-5  # the CSV's 6 decimals
    np.testing.assert_allclose(dist('A', 'B'), col['s_mm'], atol=tol)
    for (a, b), length in {('C', 'B'): geometry.BC_mm, ('C', 'D'): geometry.CD_mm,
                           ('C', 'I'): geometry.CI_mm, ('J', 'E'): geometry.JE_mm,
                           ('E', 'F'): geometry.EF_mm, ('K', 'L'): geometry.KL_mm,
                           ('G', 'H'): geometry.GH_mm, ('H', 'I'): geometry.HI_mm}.items():
        np.testing.assert_allclose(dist(a, b), length, atol=tol, err_msg=a + b)


@pytest.mark.parametrize(('assembly', 'links'), [
    ({'H': 'right'}, {}),
    ({'B': 'left'}, {'links_mm__GH': 330.0, 'links_mm__HI': 320.0}),
], ids=['H-right', 'B-left'])
def test_other_assembly_branch_loads_and_solves(tmp_path, assembly, links):
    """Section 2.1: the other assembly branch of H (or of B) loads, sweeps and solves.

    Its positions differ from the default branch's (only H moves for H on the right; the
    whole block for B on the left, which needs a longer dyad than Table 2's to close) and
    every link length still holds.
    """
    data = table2_with(**links)
    data['assembly'] = assembly
    path = write_yaml(tmp_path / 'branch.yaml', data)
    geometry = gk.load_geometry(path)
    assert (geometry.branch_B, geometry.branch_H) == (assembly.get('B', 'right'),
                                                      assembly.get('H', 'left'))
    result = run('sweep', '--config', str(path))
    assert result.returncode == 0, result.stderr
    header, table = _read_csv(result.stdout)
    _constraints_hold(geometry, table, header)

    default = gk.load_geometry(write_yaml(tmp_path / 'default.yaml', table2_with(**links)))
    s = geometry.s_at(np.linspace(0.0, geometry.stroke_time_s, 50))
    mine, theirs = gk.solve(geometry, s, 21.075), gk.solve(default, s, 21.075)
    moved = {j for j in gk.MOBILE_JOINTS
             if np.max(np.abs(mine.position[j] - theirs.position[j])) > 1.0}
    assert moved == ({'H'} if 'H' in assembly else set(gk.MOBILE_JOINTS))
