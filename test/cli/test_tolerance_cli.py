"""`gear-kinematics sensitivity`, `tolerance` and `dyad --tolerance` at their edges.

The installed console script is run as a user runs it; its JSON is read back and compared
with the library, and every bad input gives one line ``gear-kinematics: error: ...`` and
exit 2. A config with loads adds the peak actuator force to both commands; one without
leaves their output as it was.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import math
from pathlib import Path
import re
import subprocess
import sys
from typing import Any

import pytest
import yaml

import gear_kinematics as gk
from gear_kinematics.cli.tolerance import denoise, format_stations, format_tolerance_report
from gear_kinematics.model.config import config_from_mapping, default_config_path
from gear_kinematics.model.dyad import analyse_dyad
from gear_kinematics.model.sensitivity import (
    PARAMETERS,
    peak_force_sensitivity,
    QUANTITIES,
    sensitivity,
    Station,
    station_sensitivities,
)
from gear_kinematics.model.tolerance import JSON_KEYS, LOADS_JSON_KEYS, tolerance_analysis

CLI = Path(sys.executable).with_name('gear-kinematics')
PREFIX = 'gear-kinematics: error: '
TABLE2 = gk.load_geometry()
TOLERANCES_FILE = default_config_path('landing_gear_tolerances.yaml')
TOLERANCES_MAPPING: dict[str, Any] = yaml.safe_load(TOLERANCES_FILE.read_text())

# The keys of `tolerance --json`, as documented.
ISSUE_KEYS = ['samples', 'seed', 'assembly_failure_fraction', 'dead_centre_fraction',
              'criterion_violation_fraction', 'violation_time_s', 'stretch_margin_mm',
              'fold_margin_mm', 'mu_H_max_deg', 'mu_H_min_deg', 'H_x_mm_at_up',
              'F_y_mm_at_up', 'worst_case', 'contributions']
SUMMARY_KEYS = ['nominal', 'mean', 'std', 'p0_1', 'p99_9', 'min', 'max']


def run(*args: str) -> subprocess.CompletedProcess[str]:
    """Run the installed console script."""
    return subprocess.run([str(CLI), *args], capture_output=True, text=True, timeout=300,
                          check=False)


def one_line_error(result: subprocess.CompletedProcess[str]) -> str:
    assert result.returncode == 2, result.stderr
    assert result.stdout == ''
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith(PREFIX), result.stderr
    return lines[0]


def test_sensitivity_json_at_one_length_is_the_library() -> None:
    """`--s-mm S --json`: {"s_mm", "quantities": {Q: {"value", "d": {PARAM: ...}}}}."""
    result = run('sensitivity', '--s-mm', '500', '--json')
    assert result.returncode == 0, result.stderr
    out = json.loads(result.stdout)
    assert list(out) == ['s_mm', 'quantities'] and out['s_mm'] == 500.0
    assert list(out['quantities']) == list(QUANTITIES)
    lib = sensitivity(TABLE2, 500.0)
    for q, body in out['quantities'].items():
        assert list(body) == ['value', 'd'] and list(body['d']) == list(PARAMETERS)
        assert body['value'] == lib.value[q]
        assert body['d'] == lib.d[q]


def test_sensitivity_without_a_length_reports_the_critical_stations() -> None:
    """Wheel-down, the minimum of d2 and the extremes of mu_H, as the dyad analysis finds them.

    Section 3.4: mu_H spans 54.2 to 163.9 deg, its extremes at the extremes of d2.
    """
    result = run('sensitivity', '--json')
    assert result.returncode == 0, result.stderr
    stations = json.loads(result.stdout)['stations']
    assert [st['name'] for st in stations] == ['wheel_down', 'd2_min', 'mu_H_max', 'mu_H_min']
    report = analyse_dyad(TABLE2)
    by_name = {st['name']: st for st in stations}
    assert by_name['wheel_down']['s_mm'] == TABLE2.s0_mm
    assert by_name['mu_H_max']['quantities']['mu_H_deg']['value'] == pytest.approx(
        report.mu_H_max_deg, abs=1e-9)
    assert by_name['mu_H_min']['quantities']['mu_H_deg']['value'] == pytest.approx(
        report.mu_H_min_deg, abs=1e-9)
    assert by_name['d2_min']['quantities']['d2_mm']['value'] == pytest.approx(
        report.d2_min_mm, abs=1e-9)
    text = run('sensitivity')
    assert text.returncode == 0 and 'station wheel_down' in text.stdout
    assert 'd/d s0_mm' in text.stdout


def test_tolerance_json_has_exactly_the_issue_keys_and_is_reproducible() -> None:
    """Same seed, same JSON (byte for byte); another seed, other samples."""
    args = ('tolerance', '--samples', '400', '--stations', '40', '--json')
    a, b = run(*args, '--seed', '3'), run(*args, '--seed', '3')
    c = run(*args, '--seed', '4')
    assert a.returncode == b.returncode == c.returncode == 0, a.stderr
    assert a.stdout == b.stdout != c.stdout
    out = json.loads(a.stdout)
    assert list(out) == ISSUE_KEYS == list(JSON_KEYS)
    assert (out['samples'], out['seed']) == (400, 3)
    assert list(out['violation_time_s']) == ['mean', 'p50', 'p99', 'max']
    for key in ISSUE_KEYS[6:12]:
        assert list(out[key]) == SUMMARY_KEYS, key
        assert list(out['worst_case'][key]) == ['low', 'high']
    assert list(out['contributions']) == list(PARAMETERS)
    assert sum(out['contributions'].values()) == pytest.approx(1.0)
    # Section 3.4, from the model: the nominal wheel-down margin (3.70 mm).
    assert out['stretch_margin_mm']['nominal'] == pytest.approx(
        analyse_dyad(TABLE2).stretch_margin_mm, abs=1e-12)


def _write(tmp_path: Path, tolerances: dict[str, Any] | None) -> str:
    data = copy.deepcopy(TOLERANCES_MAPPING)
    if tolerances is None:
        del data['tolerances']
    else:
        data['tolerances'] = tolerances
    path = tmp_path / 'gear.yaml'
    path.write_text(yaml.safe_dump(data))
    return str(path)


@pytest.mark.parametrize(('tolerances', 'needle'), [
    ({'distribution': 'uniform', 'links_mm': {'GH': -0.5}}, 'a tolerance must be >= 0'),
    ({'distribution': 'uniform', 'links_mm': {'HI': 200.0}},
     'is not smaller than the length HI_mm'),
    ({'distribution': 'uniform', 'links_mm': {'GI': 0.1}}, "unknown parameter 'tolerances"),
    ({'distribution': 'uniform', 'actuator': {'rate_mm_s': 0.1}},
     "unknown parameter 'tolerances.actuator.rate_mm_s'"),
])
def test_bad_tolerances_are_one_line_and_exit_2(tmp_path: Path, tolerances: dict[str, Any],
                                                needle: str) -> None:
    """A negative tolerance, one larger than its length, an unknown parameter name."""
    config = _write(tmp_path, tolerances)
    for args in (('tolerance', '--config', config), ('dyad', '--tolerance', '--config', config),
                 ('sensitivity', '--config', config)):
        line = one_line_error(run(*args))
        assert needle in line and config in line


@pytest.mark.parametrize('args', [
    ('tolerance', '--samples', '1'), ('tolerance', '--samples', 'many'),
    ('tolerance', '--stations', '1'), ('tolerance', '--seed', '-1'),
    ('dyad', '--tolerance', '--yield', '1'), ('dyad', '--tolerance', '--samples', '1'),
    ('sensitivity', '--s-mm', '0'), ('sensitivity', '--s-mm', '300'), ('dyad', '--yield', '0.9'),
])
def test_bad_arguments_are_one_line_and_exit_2(args: tuple[str, ...]) -> None:
    """N < 2, a yield of 1, a length where the linkage cannot assemble (ABC open at 300 mm)."""
    one_line_error(run(*args))


def test_tolerance_needs_a_tolerances_section(tmp_path: Path) -> None:
    """The plain Table 2 file has none: the command says so in one line."""
    line = one_line_error(run('tolerance', '--config', _write(tmp_path, None)))
    assert 'no tolerances section' in line


def test_dyad_tolerance_reports_the_pair_its_yield_and_the_nominal_pair() -> None:
    """Eq. (38) with g - h held, sized for a yield, beside the nominal Eq. (38) pair.

    The nominal pair (197.16, 192.15) mm of Section 3.4 sits on the boundary, so under
    tolerances about half its mechanisms fail; the sized pair reaches the yield within
    4 of its standard errors.
    """
    result = run('dyad', '--tolerance', '--yield', '0.99', '--samples', '20000', '--json')
    assert result.returncode == 0, result.stderr
    out = json.loads(result.stdout)
    tol = out['tolerance']
    assert out['corrective_g_mm'] == pytest.approx(tol['nominal_g_mm'], abs=1e-9)
    assert round(tol['nominal_g_mm'], 2) == 197.16 and round(tol['nominal_h_mm'], 2) == 192.15
    assert abs(tol['yield'] - 0.99) <= 4 * tol['yield_se']
    assert abs(tol['nominal_yield'] - 0.5) <= 4 * tol['nominal_yield_se']
    assert tol['g_mm'] - tol['h_mm'] == pytest.approx(TABLE2.GH_mm - TABLE2.HI_mm)
    assert tol['span_mm'] > tol['nominal_span_mm']
    text = run('dyad', '--tolerance', '--samples', '2000')
    assert text.returncode == 0, text.stderr
    assert 'pair for yield 0.9973' in text.stdout and 'nominal pair' in text.stdout


def test_plots_are_written_and_matplotlib_stays_out_otherwise(tmp_path: Path) -> None:
    """--plot writes PNGs; without it the command never imports matplotlib."""
    out = tmp_path / 'plots'
    result = run('tolerance', '--samples', '300', '--stations', '20', '--plot', str(out))
    assert result.returncode == 0, result.stderr
    names = sorted(p.name for p in out.iterdir())
    assert names == ['tolerance_mu_H_extremes.png', 'tolerance_stretch_margin.png',
                     'tolerance_tornado.png']
    tornado = tmp_path / 'tornado.png'
    assert run('sensitivity', '--plot', str(tornado), '--config',
               str(TOLERANCES_FILE)).returncode == 0
    for png in [*out.iterdir(), tornado]:
        assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n' and png.stat().st_size > 10_000
    probe = ('import sys\nfrom gear_kinematics.cli.main import main\n'
             "code = main(['tolerance', '--samples', '20', '--stations', '5', '--json'])\n"
             "code |= main(['sensitivity', '--json'])\n"
             "sys.exit(code or 3 * ('matplotlib' in sys.modules))\n")
    check = subprocess.run([sys.executable, '-c', probe], capture_output=True, text=True,
                           timeout=300, check=False)
    assert check.returncode == 0, check.stderr


# --- the readable text -------------------------------------------------------------------------

NOISE = re.compile(r'e-1[3-9]')              # rounding noise of an exact zero, printed
NEGATIVE_ZERO = re.compile(r'(?<!\S)-0(?!\S)')


def test_sensitivity_text_prints_each_station_once_without_float_noise() -> None:
    """Wheel-down is also the max of mu_H, the min of d2 also the min of mu_H: two tables.

    Each repeat is said once; no value prints as 1e-15-style noise or as -0, while the JSON
    keeps every station and the exact numbers (data, not text).
    """
    text = run('sensitivity')
    assert text.returncode == 0, text.stderr
    lines = text.stdout.splitlines()
    assert [line.split(':')[0] for line in lines if line.startswith('station ')] == [
        'station wheel_down', 'station d2_min']
    same = [line for line in lines if 'is the same station as' in line]
    assert [line.split(' (')[0] for line in same] == [
        'mu_H_max is the same station as wheel_down', 'mu_H_min is the same station as d2_min']
    assert sum(line.startswith('value') for line in lines) == 2
    assert sum(line.startswith('d/d ') for line in lines) == 2 * len(PARAMETERS)
    assert not NOISE.search(text.stdout) and not NEGATIVE_ZERO.search(text.stdout)
    # d2 is stationary at its minimum: the actuator's pivot A does not move it there.
    d2_min_table = text.stdout.split('station d2_min')[1]
    (row,) = [line for line in d2_min_table.splitlines() if line.startswith('d/d A_x_mm')]
    assert row.split()[2] == '0'
    stations = json.loads(run('sensitivity', '--json').stdout)['stations']
    assert len(stations) == 4
    exact = stations[1]['quantities']['d2_mm']['d']['A_x_mm']
    assert exact != 0.0 and abs(exact) < 1e-12          # the JSON number is left as computed


def test_denoise_zeroes_what_is_below_1e_12_of_the_row() -> None:
    """Below 1e-12 of the row's largest magnitude is 0 (never -0); the rest is kept as is."""
    out = denoise([2.5, -1.6e-15, -0.0, 5e-12, -4.0, math.nan])
    assert out[:5] == [2.5, 0.0, 0.0, 5e-12, -4.0] and math.isnan(out[5])
    assert math.copysign(1.0, out[1]) == math.copysign(1.0, out[2]) == 1.0
    assert denoise([-0.0, -0.0]) == [0.0, 0.0]
    assert [math.copysign(1.0, v) for v in denoise([-0.0, -0.0])] == [1.0, 1.0]


def test_distinct_stations_each_get_their_table() -> None:
    """Stations at different lengths are never merged; each has its own table."""
    stations = (Station('a', 1.0, TABLE2.s_at(1.0)), Station('b', 2.0, TABLE2.s_at(2.0)))
    text = format_stations(station_sensitivities(TABLE2, stations))
    assert text.count('station a:') == text.count('station b:') == 1
    assert 'same station' not in text


def test_tolerance_text_says_what_worst_low_is() -> None:
    """The first-order worst low (-0.80 mm) beside 0 sampled dead centres is explained.

    The fractions and distributions are of the samples; worst low/high is the first-order
    bound from the sensitivities, said between the fractions and the table, and where the
    bound is past a dead centre that no sample reached a note says why both hold.
    """
    result = run('tolerance', '--samples', '400', '--stations', '40')
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    dead = next(i for i, line in enumerate(lines) if 'dyad at or past a dead centre: 0' in line)
    header = next(i for i, line in enumerate(lines) if line.split()[:1] == ['quantity'])
    between = ' '.join(lines[dead:header])
    assert 'worst low/high is a first-order bound, not a sample' in between
    assert 'sum over the parameters of |dQ/dP| x tolerance of P' in between
    low = json.loads(run('tolerance', '--samples', '400', '--stations', '40', '--json').stdout
                     )['worst_case']['stretch_margin_mm']['low']
    assert low < 0.0
    (note,) = [line for line in lines if line.strip().startswith('note:')]
    assert f'{low:.3f} mm' in note and 'no sampled geometry reaches it' in note
    assert 'every parameter at its tolerance limit at once' in note


def test_no_worst_low_note_when_samples_do_reach_a_dead_centre() -> None:
    """With sampled dead centres the two lines agree: no note is added."""
    config = config_from_mapping(TOLERANCES_MAPPING)
    report = tolerance_analysis(config.geometry, config.tolerances, samples=200, seed=0,
                                stations=20)
    assert 'note:' in format_tolerance_report(report, 'gear.yaml')
    reached = dataclasses.replace(report, dead_centres=1)
    assert 'note:' not in format_tolerance_report(reached, 'gear.yaml')


# --- the peak actuator force (a config with loads) ---------------------------------------------

LOADS_TOLERANCES_FILE = default_config_path('landing_gear_loads_tolerances.yaml')
LOADS_FILE = default_config_path('landing_gear_loads.yaml')


def test_sensitivity_reports_the_peak_force_with_loads_only() -> None:
    """A config with loads adds actuator_force_peak_N; without loads there is no trace of it.

    The JSON object is the library's peak_force_sensitivity over the loads command's 500
    stations, with the critical stations and with --s-mm alike; the text table shows the
    value and one derivative per parameter, without float noise.
    """
    lib = peak_force_sensitivity(TABLE2, gk.load_config(LOADS_FILE).loads, 500)
    for extra in ((), ('--s-mm', '500')):
        out = json.loads(run('sensitivity', '--config', str(LOADS_FILE), '--json',
                             *extra).stdout)
        assert list(out)[-1] == 'actuator_force_peak_N'
        assert out['actuator_force_peak_N'] == json.loads(json.dumps(lib.json_dict()))
        plain = json.loads(run('sensitivity', '--json', *extra).stdout)
        assert 'actuator_force_peak_N' not in plain
        assert {k: v for k, v in out.items() if k != 'actuator_force_peak_N'} == plain
    text = run('sensitivity', '--config', str(LOADS_FILE)).stdout
    table = text.split('\n\nactuator_force_peak_N: ')[1].splitlines()
    assert 'max |F| over the stroke at 500 stations' in table[0]
    assert 's = 443.593 mm' in table[0]                       # wheel-down holds the peak
    assert table[2].split() == ['value', '9443.3']
    assert [row.split()[1] for row in table[3:]] == list(PARAMETERS)
    assert not NOISE.search(text) and not NEGATIVE_ZERO.search(text)
    assert 'actuator' not in run('sensitivity').stdout


def test_tolerance_reports_the_peak_force_with_loads_only() -> None:
    """The packaged loads-and-tolerances file adds the peak's row, worst case and shares.

    Its JSON has LOADS_JSON_KEYS and the library's numbers; the plain tolerances file keeps
    its documented keys and never mentions the actuator.
    """
    args = ('tolerance', '--samples', '400', '--stations', '40', '--seed', '3')
    result = run(*args, '--config', str(LOADS_TOLERANCES_FILE), '--json')
    assert result.returncode == 0, result.stderr
    out = json.loads(result.stdout)
    assert list(out) == list(LOADS_JSON_KEYS)
    assert list(out['actuator_force_peak_N']) == SUMMARY_KEYS
    assert list(out['worst_case']['actuator_force_peak_N']) == ['low', 'high']
    assert list(out['actuator_force_peak_N_contributions']) == list(PARAMETERS)
    config = gk.load_config(LOADS_TOLERANCES_FILE)
    assert config.tolerances is not None
    lib = tolerance_analysis(config.geometry, config.tolerances, samples=400, seed=3,
                             stations=40, loads=config.loads)
    assert out == json.loads(json.dumps(lib.json_dict()))
    text = run(*args, '--config', str(LOADS_TOLERANCES_FILE)).stdout.splitlines()
    (row,) = [line for line in text if line.strip().startswith('peak actuator force')]
    assert row.split()[6] == f'{out["actuator_force_peak_N"]["nominal"]:.3f}'   # after [N]
    assert any(line.strip().startswith('variance of the peak actuator force') for line in text)
    plain = run(*args)
    assert 'actuator' not in plain.stdout
    assert list(json.loads(run(*args, '--json').stdout)) == ISSUE_KEYS
