"""Scripted rig scenarios: the file format and its strict parser.

A scenario is a YAML file, read by the geometry file's strict YAML 1.2 loader::

    name: jam at mid-stroke              # the testsuite name
    mode: command                        # command (default) or subscribe
    speed: 1.0                           # optional; --speed overrides
    config: msg_configs/landing_gear.yaml  # optional geometry file
    parameters: {transit_timeout_s: 9.0} # optional node parameters at start
    steps:                               # times in s of node time from the scenario's start
      - {at_s: 1.0, command: UP}                          # publish gear/command
      - {at_s: 3.0, set: {fault.jam_at_mm: 500.0}}        # set node parameters at run time
      - {at_s: 3.5, expect: {position: IN_TRANSIT}}       # the latest value at that time
      - {between_s: [9.0, 12.0], expect: {disagree: true}}  # reached at some time in the window
      - {at_s: 12.0, expect: {diagnostic: Gear transit, level: ERROR}}
      - {at_s: 12.0, expect: {s_mm: 500.0, tol_mm: 0.5}}  # the actuator length published
      # subscribe mode only: the rig's mock LVDT plays the actuator, moving on the commands
      # - {at_s: 4.0, sensor: {stuck: true}}   # also bias_mm, noise_mm, dropout_s, stuck: false

Anything else is a bad file: an unknown key or step, times out of order, a value of the wrong
type. :func:`load_scenarios` refuses it with one line naming the file, the step and the key
(:class:`~gear_kinematics.errors.RigError`, exit 2), before any node starts.

A scenario is played by :mod:`.scenario_runner` and judged by :mod:`.scenario_verdicts`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import math
import os
from pathlib import Path
import re
from typing import Any

from gear_kinematics.errors import ConfigError, RigError
from gear_kinematics.presentation import LEVEL_NAMES
from gear_kinematics.ros import diagnostics as health

COMMAND, SUBSCRIBE = 'command', 'subscribe'
MODES = (COMMAND, SUBSCRIBE)
POSITIONS = (health.DOWN, health.IN_TRANSIT, health.UP, health.FAULT)
LEVELS = LEVEL_NAMES                            # diagnostic_msgs/DiagnosticStatus 0-3
MAX_SPEED = 50.0
#: Parameters the rig sets itself: the scenario's mode and config keys, and the sim clock.
RIG_PARAMETERS = ('mode', 'config', 'use_sim_time')
SENSOR_KEYS = ('stuck', 'bias_mm', 'noise_mm', 'dropout_s')
ACTIONS = ('command', 'set', 'expect', 'sensor')
_TOP_KEYS = ('name', 'mode', 'speed', 'config', 'parameters', 'steps')
# expect: the subject key and the keys that go with it.
_EXPECT_KEYS = {'position': (), 'disagree': (), 'diagnostic': ('level',), 's_mm': ('tol_mm',)}

Scalar = bool | int | float | str


@dataclass(frozen=True)
class Expectation:
    """What an ``expect`` step asks: a subject (position, disagree, diagnostic, s_mm)."""

    subject: str
    value: Any                  # 'UP'; True; a level name; s in mm
    diagnostic: str = ''        # the status name, without the node's prefix
    tol_mm: float = 0.0

    def matches(self, seen: Any) -> bool:
        """Whether a value seen is the one expected."""
        if self.subject == 's_mm':
            return bool(abs(seen - self.value) <= self.tol_mm)
        if self.subject == 'diagnostic':
            return bool(seen[0] == self.value)
        return bool(seen == self.value)

    def describe(self) -> str:
        """As a testcase names it: ``position IN_TRANSIT``, ``s_mm 500 +- 0.5``."""
        if self.subject == 's_mm':
            return f's_mm {self.value:g} +- {self.tol_mm:g}'
        if self.subject == 'diagnostic':
            return f'{self.diagnostic} {self.value}'
        if self.subject == 'disagree':
            return f'disagree {str(self.value).lower()}'
        return f'position {self.value}'


@dataclass(frozen=True)
class Step:
    """One step; ``at_s`` is its time (a window's start), ``until_s`` a window's end."""

    number: int                             # 1-based, as errors and testcases name it
    at_s: float
    until_s: float | None = None            # between_s only
    command: str | None = None
    set: tuple[tuple[str, Scalar], ...] = ()
    sensor: tuple[tuple[str, Any], ...] = ()
    expect: Expectation | None = None

    @property
    def action(self) -> str:
        """command, set, sensor or expect."""
        if self.expect is not None:
            return 'expect'
        if self.command is not None:
            return 'command'
        return 'set' if self.set else 'sensor'

    @property
    def end_s(self) -> float:
        """The last time the step needs watching."""
        return self.at_s if self.until_s is None else self.until_s

    def describe(self) -> str:
        """``step 4: at 3.5 s: position IN_TRANSIT``."""
        when = (f'at {self.at_s:g} s' if self.until_s is None
                else f'between {self.at_s:g} and {self.until_s:g} s')
        if self.expect is not None:
            what = self.expect.describe()
        elif self.command is not None:
            what = f'command {self.command}'
        else:
            pairs = self.set or self.sensor
            what = f'{self.action} ' + ', '.join(f'{k}={_shown(v)}' for k, v in pairs)
        return f'step {self.number}: {when}: {what}'


@dataclass(frozen=True)
class Scenario:
    """A parsed scenario file."""

    path: Path
    name: str
    mode: str
    speed: float | None
    config: Path | None
    parameters: tuple[tuple[str, Scalar], ...]
    steps: tuple[Step, ...]

    @property
    def expectations(self) -> list[Step]:
        """The ``expect`` steps, in file order."""
        return [step for step in self.steps if step.expect is not None]

    @property
    def end_s(self) -> float:
        """Node time the scenario runs for: its last step or window end, s."""
        return max(step.end_s for step in self.steps)

    @property
    def subjects(self) -> set[str]:
        """What its expectations look at (the rig subscribes to those only)."""
        return {step.expect.subject for step in self.expectations if step.expect}


# --- parsing --------------------------------------------------------------------------------


def scenario_files(path: str | os.PathLike[str]) -> list[Path]:
    """A file, or every ``*.yaml`` of a directory in name order.

    Raises
    ------
    RigError
        If the path does not exist or the directory holds no ``*.yaml``.
    """
    where = Path(path)
    if where.is_dir():
        files = sorted(p for p in where.glob('*.yaml') if p.is_file())
        if not files:
            raise RigError(f'{where}: no *.yaml scenario in this directory')
        return files
    if not where.is_file():
        raise RigError(f'{where}: no such scenario file or directory')
    return [where]


def load_scenarios(path: str | os.PathLike[str]) -> list[Scenario]:
    """Every scenario of :func:`scenario_files`, all parsed before any runs.

    Raises
    ------
    RigError
        For the first bad file, or a name two files share (a CI server would merge their
        testsuites).
    """
    scenarios: list[Scenario] = []
    for file in scenario_files(path):
        scenario = load_scenario(file)
        twin = next((s for s in scenarios if s.name == scenario.name), None)
        if twin is not None:
            raise RigError(f'{file}: name: {scenario.name!r} is also the name of {twin.path}')
        scenarios.append(scenario)
    return scenarios


def load_scenario(path: str | os.PathLike[str]) -> Scenario:
    """Parse one scenario file strictly.

    Raises
    ------
    RigError
        One line: ``<file>: step <n>: <key>: <what is wrong>`` (``<file>: <key>: ...`` for a
        top-level key, ``<file>: malformed YAML at line L, column C: ...`` for bad YAML).
    """
    file = Path(path)
    try:
        text = file.read_text(encoding='utf-8')
    except (OSError, UnicodeDecodeError) as exc:
        raise RigError(f'{file}: cannot read: {exc}') from None
    # The package's one YAML 1.2 reader (duplicate keys, anchors and overflows refused).
    from gear_kinematics.model.config import parse_yaml
    try:
        data = parse_yaml(text)
        return _scenario(file, data)
    except (ConfigError, RigError) as exc:
        raise RigError(f'{file}: {exc}') from None


def _bad(where: str, problem: str) -> RigError:
    """A bad value: where it is (``step 3: at_s``) and why (the caller adds the file)."""
    return RigError(f'{where}: {problem}')


def _shown(value: Any) -> str:
    """A value as the file spells it (YAML's null and true/false), cut short."""
    if value is None:
        text = 'null'
    elif isinstance(value, bool):
        text = str(value).lower()
    else:
        text = repr(value)
    return text if len(text) <= 40 else text[:32] + '...'


def _key(where: str, key: str) -> str:
    """``step 3: expect.level``: a step's own keys after a colon, nested ones after a dot."""
    if not where:
        return key
    return f'{where}: {key}' if re.fullmatch(r'step \d+', where) else f'{where}.{key}'


def _mapping(where: str, value: Any, allowed: Sequence[str] | None = None) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise _bad(where, f'expected a mapping, got {_shown(value)}')
    for key in value:
        if not isinstance(key, str):
            raise _bad(where, f'expected names as keys, got {_shown(key)}')
        if allowed is not None and key not in allowed:
            raise _bad(_key(where, key), f'unknown key (expected one of {", ".join(allowed)})')
    return value


def _number(where: str, value: Any, *, low: float | None = None, low_open: bool = False,
            high: float | None = None) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or not math.isfinite(value):
        raise _bad(where, f'expected a finite number, got {_shown(value)}')
    number = float(value)
    if low is not None and (number < low or (low_open and number == low)):
        raise _bad(where, f'expected a number {">" if low_open else ">="} {low:g}, '
                   f'got {_shown(value)}')
    if high is not None and number > high:
        raise _bad(where, f'expected a number <= {high:g}, got {_shown(value)}')
    return number


def _string(where: str, value: Any, choices: Sequence[str] | None = None) -> str:
    if choices is not None and value not in choices:
        raise _bad(where, f'expected {", ".join(choices[:-1])} or {choices[-1]}, '
                   f'got {_shown(value)}')
    if not isinstance(value, str) or not value.strip():
        raise _bad(where, f'expected a non-empty string, got {_shown(value)}')
    return value


def _bool(where: str, value: Any) -> bool:
    if not isinstance(value, bool):
        raise _bad(where, f'expected true or false, got {_shown(value)}')
    return value


def _parameters(where: str, value: Any) -> tuple[tuple[str, Scalar], ...]:
    mapping = _mapping(where, value)
    if not mapping:
        raise _bad(where, 'expected at least one parameter')
    out = []
    for name, item in mapping.items():
        key = f'{where}.{name}'
        if name in RIG_PARAMETERS:
            raise _bad(key, 'set by the rig (the scenario gives mode and config as keys of '
                       'their own; the rig drives the clock)')
        if isinstance(item, float) and not math.isfinite(item):
            raise _bad(key, f'expected a finite number, got {_shown(item)}')
        if not isinstance(item, (bool, int, float, str)):
            raise _bad(key, f'expected a number, a string or true/false, got {_shown(item)}')
        out.append((name, item))
    return tuple(out)


def _scenario(file: Path, data: Any) -> Scenario:
    if data is not None and not isinstance(data, dict):
        raise _bad('scenario', f'expected a mapping of {", ".join(_TOP_KEYS)}, got '
                   f'{_shown(data)}')
    top = _mapping('', data, _TOP_KEYS) if data is not None else {}
    for key in ('name', 'steps'):
        if key not in top:
            raise _bad(key, 'missing (a scenario has a name and steps)')
    name = _string('name', top['name'])
    mode = _string('mode', top.get('mode', COMMAND), MODES)
    speed = None if top.get('speed') is None else _number(
        'speed', top['speed'], low=0.0, low_open=True, high=MAX_SPEED)
    config = None if top.get('config') is None else _config(file, top['config'])
    parameters = () if 'parameters' not in top else _parameters('parameters',
                                                                  top['parameters'])
    if parameters:
        # A value the node would refuse at start is the file's fault: said before any run.
        from gear_kinematics.errors import ParameterError
        from gear_kinematics.ros.parameters import check_start_values
        try:
            check_start_values(dict(parameters))
        except ParameterError as exc:
            raise _bad('parameters', str(exc)) from None
    raw_steps = top['steps']
    if not isinstance(raw_steps, list) or not raw_steps:
        raise _bad('steps', f'expected a list of steps, got {_shown(raw_steps)}')
    steps: list[Step] = []
    for index, raw in enumerate(raw_steps):
        step = _step(index + 1, raw, mode)
        if steps and step.at_s < steps[-1].at_s:
            key = 'at_s' if step.until_s is None else 'between_s'
            raise _bad(f'step {step.number}: {key}', f'{step.at_s:g} s is in the past: step '
                       f'{steps[-1].number} is at {steps[-1].at_s:g} s (steps are in time '
                       'order)')
        steps.append(step)
    if not any(step.expect is not None for step in steps):
        raise _bad('steps', 'no expect step: a scenario must judge something')
    return Scenario(file, name, mode, speed, config, parameters, tuple(steps))


def _config(file: Path, value: Any) -> Path:
    """The geometry file: as given, else beside the scenario; a bad one is a bad scenario.

    A relative path is taken from the current directory first, then from the scenario's.
    """
    given = Path(_string('config', value)).expanduser()
    path = given
    if not given.is_absolute() and not given.exists() and (file.parent / given).exists():
        path = file.parent / given
    from gear_kinematics.model.config import load_geometry
    try:
        load_geometry(path)
    except ConfigError as exc:
        raise _bad('config', str(exc)) from None
    return path


def _step(number: int, raw: Any, mode: str) -> Step:
    where = f'step {number}'
    step = _mapping(where, raw, ('at_s', 'between_s') + ACTIONS)
    times = [key for key in ('at_s', 'between_s') if key in step]
    actions = [key for key in ACTIONS if key in step]
    if len(times) != 1:
        raise _bad(f'{where}: {"/".join(times) or "at_s"}',
                   'expected exactly one of at_s or between_s')
    if len(actions) != 1:
        raise _bad(f'{where}: {"/".join(actions) or "action"}',
                   f'expected exactly one of {", ".join(ACTIONS)}, got '
                   f'{len(actions) or "none"}')
    action, value = actions[0], step[actions[0]]
    key = f'{where}: {action}'
    if 'between_s' in step:
        window = step['between_s']
        if action != 'expect':
            raise _bad(f'{where}: between_s', f'a window is for expect steps, not {action}')
        if not isinstance(window, list) or len(window) != 2:
            raise _bad(f'{where}: between_s', f'expected [start, end] in s, got '
                       f'{_shown(window)}')
        at_s = _number(f'{where}: between_s[0]', window[0], low=0.0)
        until_s: float | None = _number(f'{where}: between_s[1]', window[1], low=0.0)
        if until_s is not None and until_s <= at_s:
            raise _bad(f'{where}: between_s', f'the window ends ({until_s:g} s) before it '
                       f'starts ({at_s:g} s)')
    else:
        at_s, until_s = _number(f'{where}: at_s', step['at_s']), None
        if at_s < 0.0:
            raise _bad(f'{where}: at_s', f'{at_s:g} s is in the past (times count from the '
                       "scenario's start)")
    if action == 'command':
        return Step(number, at_s, command=_string(key, value))
    if action == 'set':
        return Step(number, at_s, set=_parameters(key, value))
    if action == 'sensor':
        if mode != SUBSCRIBE:
            raise _bad(key, "the mock LVDT plays the actuator in subscribe mode only (this "
                       f"scenario's mode is {mode})")
        return Step(number, at_s, sensor=_sensor(key, value))
    return Step(number, at_s, until_s, expect=_expectation(key, value))


def _sensor(where: str, value: Any) -> tuple[tuple[str, Any], ...]:
    mapping = _mapping(where, value, SENSOR_KEYS)
    if not mapping:
        raise _bad(where, f'expected one or more of {", ".join(SENSOR_KEYS)}')
    out: list[tuple[str, Any]] = []
    for key, item in mapping.items():
        at = f'{where}.{key}'
        if key == 'stuck':
            out.append((key, _bool(at, item)))
        elif key == 'bias_mm':
            out.append((key, _number(at, item)))
        elif key == 'noise_mm':
            out.append((key, _number(at, item, low=0.0)))
        else:
            out.append((key, _number(at, item, low=0.0, low_open=True)))
    return tuple(out)


def _expectation(where: str, value: Any) -> Expectation:
    allowed = tuple(k for subject, extra in _EXPECT_KEYS.items() for k in (subject, *extra))
    mapping = _mapping(where, value, allowed)
    subjects = [key for key in _EXPECT_KEYS if key in mapping]
    if len(subjects) != 1:
        raise _bad(f'{where}.{"/".join(subjects)}' if subjects else where,
                   f'expected exactly one of {", ".join(_EXPECT_KEYS)}, got '
                   f'{len(subjects) or "none"}')
    subject = subjects[0]
    for key in mapping:
        if key != subject and key not in _EXPECT_KEYS[subject]:
            raise _bad(f'{where}.{key}', f'does not go with {subject}')
    for key in _EXPECT_KEYS[subject]:
        if key not in mapping:
            raise _bad(f'{where}.{key}', f'missing ({subject} is given with {key})')
    at = f'{where}.{subject}'
    if subject == 'position':
        return Expectation(subject, _string(at, mapping[subject], POSITIONS))
    if subject == 'disagree':
        return Expectation(subject, _bool(at, mapping[subject]))
    if subject == 'diagnostic':
        return Expectation(subject, _string(f'{where}.level', mapping['level'], LEVELS),
                           diagnostic=_string(at, mapping[subject]))
    return Expectation(subject, _number(at, mapping[subject]),
                       tol_mm=_number(f'{where}.tol_mm', mapping['tol_mm'], low=0.0,
                                      low_open=True))
