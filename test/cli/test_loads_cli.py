"""`gear-kinematics loads`: the forces along the configured stroke, as text, JSON, CSV and PNG.

The stations are the sweep's (s = s0 + rate t over 0..stroke_time_s, s_dot = rate,
s_ddot = 0); the numbers are the library's :func:`gear_kinematics.model.loads.solve_loads`
on the packaged msg_configs/landing_gear_loads.yaml (Table 2 with the example loads). A
config without loads, and every bad input, is one line on stderr and exit 2.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest

from gear_kinematics.cli import loads as loads_command
from gear_kinematics.cli.main import build_parser, main
from gear_kinematics.model.config import default_config_path, load_config, LOADS_CONFIG_NAME
from gear_kinematics.model.loads import stroke_loads

CLI = Path(sys.executable).with_name('gear-kinematics')
PREFIX = 'gear-kinematics: error: '
LOADS_FILE = default_config_path(LOADS_CONFIG_NAME)
CONFIG = load_config(LOADS_FILE)
assert CONFIG.loads is not None
# The columns and JSON keys, as documented.
CSV_COLUMNS = ['t_s', 's_mm', 'actuator_force_N', 'A_x_N', 'A_y_N', 'C_x_N', 'C_y_N', 'G_x_N',
               'G_y_N']
JSON_KEYS = {'stations', 'actuator_force_N', 'reaction_N', 'power_balance_max_rel',
             'actuator_rated_force_N'}


def run(*args: str) -> subprocess.CompletedProcess[str]:
    """Run the installed console script."""
    return subprocess.run([str(CLI), *args], capture_output=True, text=True, timeout=300,
                          check=False)


def _one_line_error(code: int, capsys: pytest.CaptureFixture[str], *fragments: str) -> str:
    captured = capsys.readouterr()
    assert code == 2
    assert captured.out == ''
    lines = captured.err.splitlines()
    assert len(lines) == 1, captured.err
    assert lines[0].startswith(PREFIX), lines[0]
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])
    return lines[0]


def test_json_is_the_library_on_the_packaged_loads_file(capsys: pytest.CaptureFixture[str]
                                                        ) -> None:
    """`loads --json` (no --config): the extremes of F and |R| over 500 stations of the stroke.

    Each value is the library's at the station where it occurs; the virtual-power residual is
    at rounding level.
    """
    assert main(['loads', '--json']) == 0
    report = json.loads(capsys.readouterr().out)
    assert set(report) == JSON_KEYS
    assert report['stations'] == 500
    _, solution = stroke_loads(CONFIG.geometry, CONFIG.loads, 500)
    s, force = solution.s_mm, solution.actuator_force_N
    assert report['actuator_force_N'] == {
        'min': force.min(), 'max': force.max(), 's_mm_at_min': s[force.argmin()],
        's_mm_at_max': s[force.argmax()]}
    assert set(report['reaction_N']) == {'A', 'C', 'G'}
    for joint, entry in report['reaction_N'].items():
        assert set(entry) == {'max_magnitude', 's_mm_at_max'}
        magnitude = np.hypot(*solution.reaction_N[joint].T)
        assert entry['max_magnitude'] == magnitude.max()
        assert entry['s_mm_at_max'] == s[magnitude.argmax()]
    assert 0.0 <= report['power_balance_max_rel'] <= 1e-12
    assert report['actuator_rated_force_N'] == 20000.0
    # The example: the gear leg is held up by a push, largest at wheel-down.
    assert report['actuator_force_N']['s_mm_at_max'] == CONFIG.geometry.s0_mm
    assert report['actuator_force_N']['min'] > 0.0


def test_csv_has_the_documented_columns_and_the_stroke_law(tmp_path: Path) -> None:
    """--csv: exactly the documented columns, one row per station.

    t_s,s_mm,actuator_force_N,A_x_N,...,G_y_N at the sweep's stations, and the library's
    forces to the printed 6 decimals.
    """
    out = tmp_path / 'loads.csv'
    result = run('loads', '--stations', '41', '--csv', str(out))
    assert result.returncode == 0, result.stderr
    assert result.stderr == f'wrote 41 stations to {out}\n'
    assert result.stdout.startswith('Loads over the stroke: 41 stations')
    with out.open(newline='') as stream:
        rows = list(csv.reader(stream))
    assert rows[0] == CSV_COLUMNS
    table = np.array(rows[1:], dtype=float)
    assert table.shape == (41, 9)
    g = CONFIG.geometry
    np.testing.assert_allclose(table[:, 0], np.linspace(0.0, g.stroke_time_s, 41), atol=5e-7)
    np.testing.assert_allclose(table[:, 1], g.s_at(table[:, 0]), atol=1e-6)
    t_s, solution = stroke_loads(g, CONFIG.loads, 41)
    expected = np.column_stack([t_s, solution.s_mm, solution.actuator_force_N,
                                *(solution.reaction_N[j][:, k] for j in 'ACG' for k in (0, 1))])
    np.testing.assert_allclose(table, expected, rtol=0, atol=5e-7)


def test_text_report_names_the_file_and_the_rating(capsys: pytest.CaptureFixture[str]) -> None:
    """The readable report: the file, F's range, the rated force and each reaction's peak."""
    assert main(['loads', '--stations', '50']) == 0
    text = capsys.readouterr().out
    assert text.splitlines()[0].endswith(f'({LOADS_CONFIG_NAME})')
    assert 'positive in compression' in text
    assert 'rated force 20000 N' in text and 'within the rating' in text
    for joint in 'ACG':
        assert f'reaction at {joint}: max |R|' in text


def test_plot_writes_a_png(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """--plot draws F(s) and |R_A|, |R_C|, |R_G| (s) to a PNG file."""
    out = tmp_path / 'loads.png'
    assert main(['loads', '--stations', '60', '--plot', str(out), '--json']) == 0
    captured = capsys.readouterr()
    assert json.loads(captured.out)['stations'] == 60
    assert out.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


def test_a_config_without_loads_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    """The Table 2 file has no loads section: one line saying so, exit 2."""
    table2 = default_config_path()
    _one_line_error(main(['loads', '--config', str(table2)]), capsys, str(table2),
                    'no loads section')


@pytest.mark.parametrize(('text', 'fragments'), [
    ('loads:\n  block: {mass_kg: -150.0}\n', ('loads.block.mass_kg', 'must be >= 0', '-150.0')),
    ('loads:\n  HI: {inertia_kg_m2: .nan}\n', ('loads.HI.inertia_kg_m2', 'finite', 'nan')),
    ('loads:\n  point_forces_N: {C: [0.0, 1.0]}\n', ('loads.point_forces_N.C', 'fixed joint')),
    ('loads:\n  point_forces_N: {X: [0.0, 1.0]}\n', ("unknown joint 'loads.point_forces_N.X'",)),
    ('loads:\n  mass_kg: 3.0\n', ("unknown key 'loads.mass_kg'",)),
])
def test_bad_loads_are_one_line_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                       text: str, fragments: tuple[str, ...]) -> None:
    """Each error of the loads section: one line naming the file and the key, exit 2."""
    path = tmp_path / 'gear.yaml'
    path.write_text(default_config_path().read_text() + text, encoding='utf-8')
    _one_line_error(main(['loads', '--config', str(path)]), capsys, str(path), *fragments)


def test_bad_options_are_one_line_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                         ) -> None:
    """Too few stations and an unwritable CSV: one line each, exit 2, and no file left."""
    with pytest.raises(SystemExit) as info:
        main(['loads', '--stations', '1'])
    _one_line_error(int(info.value.code or 0), capsys, 'loads:', '--stations')
    out = tmp_path / 'missing' / 'loads.csv'
    _one_line_error(main(['loads', '--csv', str(out)]), capsys, 'cannot write', str(out))
    assert not out.parent.exists()


def test_the_console_script_reports_a_missing_section_in_one_line() -> None:
    """End to end through the installed command: exit 2, one line, nothing on stdout."""
    result = run('loads', '--config', str(default_config_path()))
    assert result.returncode == 2
    assert result.stdout == ''
    assert result.stderr.count('\n') == 1 and result.stderr.startswith(PREFIX)
    assert 'no loads section' in result.stderr


def test_loads_is_a_command_module_with_help() -> None:
    """cli/loads.py registers `loads`; its --help lists every option and exits 0."""
    assert build_parser().parse_args(['loads']).func is loads_command.run
    done = subprocess.run([sys.executable, '-m', 'gear_kinematics.cli', 'loads', '--help'],
                          capture_output=True, text=True, timeout=120, check=False)
    assert done.returncode == 0 and done.stderr == ''
    for option in ('--config', '--stations', '--csv', '--json', '--plot'):
        assert option in done.stdout
