"""`gear-kinematics rig --scenario`: the scenario format, its verdicts and their JUnit XML.

The parser and the judge are checked on files and observations made up here (no node); the
runs start the real node over Fast DDS on the test session's own domain (``--keep-domain``)
and play scenarios on the rig's clock. The shipped scenarios (msg_configs/scenarios) run all
at ``--speed 5`` in one test, and one command-mode and one subscribe-mode scenario run in
real time (marked ``slow``). Every verdict waits on the rig's clock, never on the machine's
speed: a slower machine only makes a run take longer.
"""

from __future__ import annotations

import json
from pathlib import Path
import subprocess
import sys
import textwrap

from junitparser import Error, Failure, JUnitXml
import pytest

from gear_kinematics.cli.main import main
from gear_kinematics.model.config import load_geometry
from gear_kinematics.rig.scenario import load_scenario, load_scenarios
from gear_kinematics.rig.scenario_runner import Lvdt, ros_value
from gear_kinematics.rig.scenario_verdicts import (
    junit_xml,
    Observed,
    ScenarioResult,
    Verdict,
    write_junit,
)

SHIPPED = Path(__file__).resolve().parents[2] / 'msg_configs' / 'scenarios'
GOOD = """\
name: made up
steps:
  - {at_s: 1.0, command: UP}
  - {at_s: 3.0, expect: {position: IN_TRANSIT}}
"""
RUN_TIMEOUT_S = 900     # a whole directory of scenarios on a loaded machine


def _write(tmp_path: Path, text: str, name: str = 'scenario.yaml') -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _rig(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, '-m', 'gear_kinematics.cli', 'rig', '--keep-domain',
                           *args], capture_output=True, text=True, timeout=RUN_TIMEOUT_S)


def _expect_steps(path: Path) -> int:
    return len(load_scenario(path).expectations)


# --- bad files: exit 2, one line naming the file, the step and the key -----------------------

BAD_FILES = [
    # (what is wrong, the steps (or whole file), the line's tail)
    ('malformed YAML', 'name: x\nsteps: [{at_s: 1.0, command: UP\n',
     'malformed YAML at line'),
    ('a step in the past', GOOD + '  - {at_s: 2.0, command: DOWN}\n',
     'step 3: at_s: 2 s is in the past: step 2 is at 3 s (steps are in time order)'),
    ('a negative time', 'name: x\nsteps:\n  - {at_s: -0.5, expect: {disagree: true}}\n',
     "step 1: at_s: -0.5 s is in the past (times count from the scenario's start)"),
    ('a window starting before the step before it',
     GOOD + '  - {between_s: [2.0, 4.0], expect: {disagree: true}}\n',
     'step 3: between_s: 2 s is in the past'),
    ('an unknown step', GOOD + '  - {at_s: 4.0, wait: 1.0}\n',
     'step 3: wait: unknown key (expected one of at_s, between_s, command, set, expect, '
     'sensor)'),
    ('a step with no action', GOOD + '  - {at_s: 4.0}\n',
     'step 3: action: expected exactly one of command, set, expect, sensor, got none'),
    ('two actions in one step', GOOD + '  - {at_s: 4.0, command: UP, set: {a: 1}}\n',
     'step 3: command/set: expected exactly one of'),
    ('an unknown top-level key', 'seed: 3\n' + GOOD, 'seed: unknown key'),
    ('an unknown expectation', GOOD + '  - {at_s: 4.0, expect: {speed: 3}}\n',
     'step 3: expect.speed: unknown key'),
    ('a time of the wrong type', GOOD + "  - {at_s: 'soon', command: UP}\n",
     "step 3: at_s: expected a finite number, got 'soon'"),
    ('a disagree of the wrong type', GOOD + '  - {at_s: 4.0, expect: {disagree: yes}}\n',
     "step 3: expect.disagree: expected true or false, got 'yes'"),
    ('a position that is none', GOOD + '  - {at_s: 4.0, expect: {position: up}}\n',
     "step 3: expect.position: expected DOWN, IN_TRANSIT, UP or FAULT, got 'up'"),
    ('a level that is none',
     GOOD + '  - {at_s: 4.0, expect: {diagnostic: Gear transit, level: BAD}}\n',
     "step 3: expect.level: expected OK, WARN, ERROR or STALE, got 'BAD'"),
    ('s_mm without its tolerance', GOOD + '  - {at_s: 4.0, expect: {s_mm: 500.0}}\n',
     'step 3: expect.tol_mm: missing (s_mm is given with tol_mm)'),
    ('a window for a command', GOOD + '  - {between_s: [4.0, 5.0], command: UP}\n',
     'step 3: between_s: a window is for expect steps, not command'),
    ('a window that ends before it starts',
     GOOD + '  - {between_s: [5.0, 4.0], expect: {disagree: true}}\n',
     'step 3: between_s: the window ends (4 s) before it starts (5 s)'),
    ('a sensor step in command mode', GOOD + '  - {at_s: 4.0, sensor: {stuck: true}}\n',
     'step 3: sensor: the mock LVDT plays the actuator in subscribe mode only'),
    ('a sensor key that is none', 'mode: subscribe\n' + GOOD
     + '  - {at_s: 4.0, sensor: {frozen: true}}\n', 'step 3: sensor.frozen: unknown key'),
    ('a node parameter value the node refuses at start',
     'parameters: {fault.rate_scale: 0}\n' + GOOD,
     'parameters: fault.rate_scale: expected a number in (0, 2], got 0'),
    ('a parameter the rig sets', 'parameters: {use_sim_time: false}\n' + GOOD,
     'parameters.use_sim_time: set by the rig'),
    ('a mode that is none', 'mode: replay\n' + GOOD,
     "mode: expected command or subscribe, got 'replay'"),
    ('a speed of 0', 'speed: 0\n' + GOOD, 'speed: expected a number > 0, got 0'),
    ('no expectation', 'name: x\nsteps:\n  - {at_s: 1.0, command: UP}\n',
     'steps: no expect step: a scenario must judge something'),
    ('no name', 'steps:\n  - {at_s: 1.0, expect: {disagree: true}}\n',
     'name: missing'),
    ('a key given twice', GOOD + '  - {at_s: 4.0, at_s: 5.0, command: UP}\n',
     'duplicate key'),
]


@pytest.mark.parametrize(('what', 'text', 'tail'), BAD_FILES, ids=[c[0] for c in BAD_FILES])
def test_a_bad_file_exits_2_with_one_line(tmp_path, capsys, what, text, tail):
    """Each bad file of the table: exit 2 and one line naming the file, the step, the key."""
    path = _write(tmp_path, text)
    assert main(['rig', '--scenario', str(path), '--keep-domain']) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1, err
    assert err.startswith(f'gear-kinematics: error: {path}: '), err
    assert tail in err, err


def test_a_directory_with_one_bad_file_runs_none(tmp_path, capsys):
    """Every file is parsed before any node starts: the bad one is named, exit 2 at once.

    The one line is all of stderr: no 'node started' line came before it.
    """
    _write(tmp_path, GOOD, 'a.yaml')
    bad = _write(tmp_path, GOOD + '  - {at_s: 0.5, command: DOWN}\n', 'b.yaml')
    assert main(['rig', '--scenario', str(tmp_path), '--keep-domain']) == 2
    err = capsys.readouterr().err
    assert err == (f'gear-kinematics: error: {bad}: step 3: at_s: 0.5 s is in the past: step 2 '
                   'is at 3 s (steps are in time order)\n')


def test_two_files_of_one_name_are_refused(tmp_path, capsys):
    """Two scenarios named alike would be one testsuite to a CI server: exit 2."""
    first = _write(tmp_path, GOOD, 'a.yaml')
    second = _write(tmp_path, GOOD, 'b.yaml')
    assert main(['rig', '--scenario', str(tmp_path), '--keep-domain']) == 2
    assert capsys.readouterr().err == (f"gear-kinematics: error: {second}: name: 'made up' is "
                                       f'also the name of {first}\n')


def test_no_such_path_and_options_that_do_not_go_together(tmp_path, capsys):
    """A missing path, --junit without --scenario, a cycle option with it: exit 2, one line."""
    cases = [
        (['--scenario', str(tmp_path / 'none.yaml')], 'no such scenario file or directory'),
        (['--scenario', str(tmp_path)], 'no *.yaml scenario in this directory'),
        (['--junit', str(tmp_path / 'j.xml')], 'rig: --junit goes with --scenario'),
        (['--speed', '5'], 'rig: --speed goes with --scenario'),
        (['--scenario', str(_write(tmp_path, GOOD, 'x.yml')), '--rate', '50'],
         'rig: --rate: not with --scenario'),
        (['--scenario', str(tmp_path / 'x.yml'), '--speed', '0'], 'must lie in (0, 50]'),
    ]
    for args, tail in cases:
        try:
            code = main(['rig', '--keep-domain', *args])
        except SystemExit as exc:           # argparse's own errors end the parse
            code = exc.code
        assert code == 2, args
        err = capsys.readouterr().err
        assert err.count('\n') == 1 and tail in err, (args, err)


def _format_example() -> str:
    """The example scenario of gear_kinematics/rig/scenario.py's docstring, as a file."""
    from gear_kinematics.rig import scenario
    doc = scenario.__doc__ or ''
    block = doc.split('::\n\n', 1)[1].split('\n\n', 1)[0]
    return textwrap.dedent(block) + '\n'


def test_the_format_parses_into_what_it_says(tmp_path, monkeypatch):
    """The format's example (the module's docstring) parses into what it says.

    Its config is relative to the current directory (the repository's root here).
    """
    monkeypatch.chdir(SHIPPED.parents[1])
    scenario = load_scenario(_write(tmp_path, _format_example()))
    assert scenario.name == 'jam at mid-stroke' and scenario.mode == 'command'
    assert scenario.speed == 1.0 and scenario.parameters == (('transit_timeout_s', 9.0),)
    assert scenario.config == Path('msg_configs/landing_gear.yaml')
    actions = [step.action for step in scenario.steps]
    assert actions == ['command', 'set', 'expect', 'expect', 'expect', 'expect']
    assert scenario.steps[1].set == (('fault.jam_at_mm', 500.0),)
    window = scenario.steps[3]
    assert (window.at_s, window.until_s, window.expect.value) == (9.0, 12.0, True)
    assert scenario.steps[4].expect.diagnostic == 'Gear transit'
    assert scenario.steps[4].expect.value == 'ERROR'
    assert scenario.steps[5].expect.tol_mm == 0.5
    assert scenario.end_s == 12.0 and len(scenario.expectations) == 4


def test_a_sensor_step_parses_in_subscribe_mode(tmp_path):
    """sensor: stuck, bias_mm, noise_mm and dropout_s, in the order given."""
    scenario = load_scenario(_write(tmp_path, (
        'name: sensor\nmode: subscribe\nsteps:\n'
        '  - {at_s: 1.0, command: UP}\n'
        '  - {at_s: 4.0, sensor: {stuck: true, bias_mm: 0.2, noise_mm: 0.05, '
        'dropout_s: 1.0}}\n'
        '  - {at_s: 5.0, expect: {position: IN_TRANSIT}}\n')))
    assert scenario.mode == 'subscribe'
    assert [step.action for step in scenario.steps] == ['command', 'sensor', 'expect']
    assert scenario.steps[1].sensor == (('stuck', True), ('bias_mm', 0.2), ('noise_mm', 0.05),
                                        ('dropout_s', 1.0))


def test_parameter_values_keep_their_type_on_the_node_command_line():
    """-p name:=value reads YAML: strings are quoted, floats keep their point."""
    assert [ros_value(v) for v in (True, 3, 9.0, 1e-5, 'UP', "it's")] == [
        'true', '3', '9.0', '1e-05', "'UP'", "'it''s'"]


# --- the judge, on made-up observations -------------------------------------------------------


def _judged(tmp_path: Path, steps: str, observed: Observed) -> list[Verdict]:
    from gear_kinematics.rig.scenario_verdicts import judge
    return judge(load_scenario(_write(tmp_path, 'name: j\nsteps:\n' + steps)), observed)


def test_at_s_is_the_latest_value_at_or_before_that_time(tmp_path):
    """at_s: the value received last at or before t; one received after t does not count."""
    seen = Observed(position=[(-0.5, 'DOWN'), (1.03, 'IN_TRANSIT'), (8.98, 'UP')])
    verdicts = _judged(tmp_path, '\n'.join([
        '  - {at_s: 0.0, expect: {position: DOWN}}',
        '  - {at_s: 1.03, expect: {position: IN_TRANSIT}}',
        '  - {at_s: 8.97, expect: {position: UP}}',
        '  - {at_s: 9.0, expect: {position: UP}}']), seen)
    assert [v.passed for v in verdicts] == [True, True, False, True]
    assert verdicts[2].message == 'saw IN_TRANSIT (received at 1.03 s)'
    assert verdicts[2].name == 'step 3: at 8.97 s: position UP'


def test_between_s_holds_when_equal_at_some_moment_of_the_window(tmp_path):
    """between_s: the value in force at the window's start, or any received within it."""
    seen = Observed(disagree=[(1.0, False), (10.61, True), (16.5, False)])
    verdicts = _judged(tmp_path, '\n'.join([
        '  - {between_s: [10.4, 11.6], expect: {disagree: true}}',   # received within
        '  - {between_s: [12.0, 13.0], expect: {disagree: true}}',   # in force at its start
        '  - {between_s: [16.6, 20.0], expect: {disagree: true}}',   # over before it
        '  - {between_s: [17.0, 18.0], expect: {disagree: false}}']), seen)
    assert [v.passed for v in verdicts] == [True, True, False, True]
    assert verdicts[2].message == 'saw false in 16.6-20 s'


def test_lengths_diagnostics_and_nothing_seen(tmp_path):
    """s_mm within tol_mm; a status by its name and level; nothing received is a failure."""
    seen = Observed(s_mm=[(4.99, 527.0), (5.0, 527.9), (5.01, 527.7)],
                    statuses={'Gear transit': [(1.0, ('OK', 'commanded UP')),
                                               (10.6, ('ERROR', 'disagree: commanded UP'))]})
    verdicts = _judged(tmp_path, '\n'.join([
        '  - {at_s: 5.0, expect: {s_mm: 527.893, tol_mm: 0.5}}',
        '  - {between_s: [5.0, 6.0], expect: {s_mm: 530.0, tol_mm: 0.5}}',
        '  - {at_s: 10.0, expect: {diagnostic: Gear transit, level: ERROR}}',
        '  - {at_s: 11.0, expect: {diagnostic: Gear transit, level: ERROR}}',
        '  - {at_s: 11.0, expect: {diagnostic: Fault injection, level: OK}}',
        '  - {at_s: 11.0, expect: {position: UP}}']), seen)
    assert [v.passed for v in verdicts] == [True, False, False, True, False, False]
    assert verdicts[1].message == ('saw 527.700 to 527.900 mm in the window, nearest '
                                   '527.900 mm at 5.00 s')
    assert verdicts[2].message == "saw OK 'commanded UP' (received at 1.00 s)"
    assert verdicts[4].message == ("saw nothing on status 'Fault injection' by 11 s (statuses "
                                   'seen: Gear transit)')
    assert verdicts[5].message == 'saw nothing on gear/position by 11 s'


def test_the_mock_lvdt_moves_on_the_lever_and_breaks_on_its_steps():
    """Rate toward the commanded end, stuck holds its reading, bias adds, dropout sends none."""
    g = load_geometry()
    lvdt = Lvdt(g)
    period_ns = 10_000_000
    assert lvdt.sample_m(0) == pytest.approx(g.s0_mm * 1e-3)
    lvdt.command('UP')
    assert lvdt.sample_m(period_ns // 2) is None          # between samples
    assert lvdt.sample_m(2_000_000_000) == pytest.approx((g.s0_mm + 2 * g.rate_mm_s) * 1e-3)
    lvdt.sensor([('stuck', True), ('bias_mm', 1.0)], 2_000_000_000)
    stuck_m = (g.s0_mm + 2 * g.rate_mm_s + 1.0) * 1e-3
    assert lvdt.sample_m(3_000_000_000) == pytest.approx(stuck_m)
    lvdt.sensor([('stuck', False), ('bias_mm', 0.0), ('dropout_s', 1.0)], 3_000_000_000)
    assert lvdt.sample_m(3_500_000_000) is None
    assert lvdt.sample_m(20_000_000_000) == pytest.approx(g.s_end_mm * 1e-3)   # at the end
    lvdt.command('SIDEWAYS')                               # no command: it stays
    assert lvdt.sample_m(21_000_000_000) == pytest.approx(g.s_end_mm * 1e-3)


# --- JUnit ------------------------------------------------------------------------------------


def test_junit_has_a_suite_per_scenario_and_a_case_per_expectation(tmp_path):
    """Failure and error outcomes as Jenkins and GitLab read them; the file parses back."""
    scenario = load_scenario(_write(tmp_path, GOOD + '  - {at_s: 4.0, expect: {disagree: '
                                    'false}}\n'))
    verdicts = [Verdict('step 2: at 3 s: position IN_TRANSIT', True),
                Verdict('step 3: at 4 s: disagree false', False, 'saw true (received at 3.50 s)')]
    errors = [Verdict('step 9: at 5 s: set fault.rate_scale=0', False, 'refused: no', True)]
    result = ScenarioResult(scenario, 5.0, verdicts, errors, duration_s=3.25)
    out = tmp_path / 'report.xml'
    write_junit([result], out)
    xml = JUnitXml.fromfile(str(out))
    suites = list(xml)
    assert [s.name for s in suites] == ['made up']
    suite = suites[0]
    assert (suite.tests, suite.failures, suite.errors, suite.time) == (3, 1, 1, 3.25)
    cases = list(suite)
    assert [c.name for c in cases] == [v.name for v in verdicts + errors]
    assert cases[0].is_passed
    (failure,) = cases[1].result
    assert isinstance(failure, Failure) and failure.message == 'saw true (received at 3.50 s)'
    (error,) = cases[2].result
    assert isinstance(error, Error) and error.message == 'refused: no'
    assert {p.name: p.value for p in suite.properties()}['speed'] == '5'
    assert junit_xml([result]).tests == 3


def test_an_unwritable_junit_file_is_one_line(tmp_path):
    """--junit into a directory that does not exist: RigError naming it."""
    from gear_kinematics.errors import RigError
    scenario = load_scenario(_write(tmp_path, GOOD))
    with pytest.raises(RigError, match='--junit .*cannot write'):
        write_junit([ScenarioResult(scenario, 1.0)], tmp_path / 'none' / 'report.xml')


# --- runs against the node --------------------------------------------------------------------


def test_a_wrong_expectation_fails_with_a_junit_failure(tmp_path):
    """UP expected long before the stroke can end: exit 1, a <failure> saying IN_TRANSIT.

    The file's own speed (5) is used without --speed; the right expectation beside it holds.
    """
    path = _write(tmp_path, 'name: too early\nspeed: 5\nsteps:\n'
                  '  - {at_s: 1.0, command: UP}\n'
                  '  - {at_s: 3.0, expect: {position: UP}}\n'          # 8.98 s at the earliest
                  '  - {at_s: 3.0, expect: {position: IN_TRANSIT}}\n')
    report = tmp_path / 'report.xml'
    result = _rig('--scenario', str(path), '--junit', str(report), '--json')
    assert result.returncode == 1, result.stderr
    summary = json.loads(result.stdout)
    assert not summary['passed'] and summary['scenarios'][0]['speed'] == 5.0
    (suite,) = JUnitXml.fromfile(str(report))
    assert (suite.name, suite.tests, suite.failures, suite.errors) == ('too early', 2, 1, 0)
    wrong, right = list(suite)
    (failure,) = wrong.result
    assert isinstance(failure, Failure)
    assert failure.message.startswith('saw IN_TRANSIT (received at 1.'), failure.message
    assert right.is_passed


def test_a_refused_set_is_an_error_and_the_node_goes_on(tmp_path):
    """Bad faults at run time are refused with a reason; the node keeps running and judging.

    A rate scale of 0 and a jam outside the stroke: each an <error> naming the node's reason;
    the actuator then retracts at its full rate, as the expectations after them show.
    """
    path = _write(tmp_path, 'name: refused\nsteps:\n'
                  '  - {at_s: 0.5, set: {fault.rate_scale: 0.0}}\n'
                  '  - {at_s: 0.6, set: {fault.jam_at_mm: 700.0}}\n'
                  '  - {at_s: 1.0, command: UP}\n'
                  '  - {at_s: 8.776, expect: {position: IN_TRANSIT}}\n'
                  '  - {between_s: [8.776, 9.976], expect: {position: UP}}\n'
                  '  - {at_s: 10.0, expect: {diagnostic: Fault injection, level: OK}}\n')
    report = tmp_path / 'report.xml'
    result = _rig('--scenario', str(path), '--junit', str(report), '--speed', '5')
    assert result.returncode == 1, result.stderr
    (suite,) = JUnitXml.fromfile(str(report))
    assert (suite.tests, suite.failures, suite.errors) == (5, 0, 2)
    errors = {case.name: case.result[0].message for case in suite if not case.is_passed}
    assert 'fault.rate_scale' in errors['step 1: at 0.5 s: set fault.rate_scale=0.0']
    assert 'stroke' in errors['step 2: at 0.6 s: set fault.jam_at_mm=700.0']
    assert '[ERROR] step 1' in result.stdout and 'node exit' not in result.stdout


def test_every_shipped_scenario_passes_at_speed_5(tmp_path):
    """The whole directory in name order at --speed 5: exit 0, every testcase passed."""
    report = tmp_path / 'report.xml'
    result = _rig('--scenario', str(SHIPPED), '--speed', '5', '--junit', str(report),
                  '--json')
    summary = json.loads(result.stdout) if result.stdout.strip() else {}
    failed = [(s['name'], c) for s in summary.get('scenarios', []) for c in
              s['cases'] + s['errors'] if not c['passed']]
    assert result.returncode == 0, failed or result.stderr
    files = sorted(SHIPPED.glob('*.yaml'))
    assert len(files) == 7
    xml = JUnitXml.fromfile(str(report))
    suites = list(xml)
    assert [s.name for s in suites] == [load_scenario(f).name for f in files]
    assert [s.tests for s in suites] == [_expect_steps(f) for f in files]
    assert (xml.failures, xml.errors) == (0, 0)
    assert all(s['speed'] == 5.0 and s['node_exit'] == 0 for s in summary['scenarios'])


@pytest.mark.slow
@pytest.mark.parametrize('name', ['05_slow_actuator_0.9_rate.yaml',
                                  '07_subscribe_sensor_dropout.yaml'])
def test_a_shipped_scenario_passes_in_real_time(tmp_path, name):
    """At the default speed (1: the shipped files give none) a scenario passes as well."""
    report = tmp_path / 'report.xml'
    result = _rig('--scenario', str(SHIPPED / name), '--junit', str(report), '--json')
    assert result.returncode == 0, result.stdout + result.stderr
    assert json.loads(result.stdout)['scenarios'][0]['speed'] == 1.0
    (suite,) = JUnitXml.fromfile(str(report))
    assert suite.tests == _expect_steps(SHIPPED / name) and suite.failures == 0


def test_shipped_scenarios_load_and_give_no_speed():
    """Every shipped file parses; none sets a speed, so a CI run is in real time by default."""
    scenarios = load_scenarios(SHIPPED)
    assert [s.mode for s in scenarios].count('subscribe') == 2
    assert all(s.speed is None and s.config is None for s in scenarios)
