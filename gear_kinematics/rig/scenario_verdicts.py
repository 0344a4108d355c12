"""The verdicts of a scenario run, and their JUnit XML as Jenkins and GitLab read it.

The run (:mod:`.scenario_runner`) fills an :class:`Observed`: every value the node published,
on the scenario's node time. :func:`judge` turns each ``expect`` step into a :class:`Verdict`:
an ``at_s`` expectation holds when the latest value received at or before that time equals
it, a ``between_s`` one when the value is equal at some moment in the window (the value in
force at its start, or any received within it). A failed one says what was seen instead.
:func:`junit_xml` writes them: one testsuite per scenario (its name), one testcase per
``expect`` step.
"""

from __future__ import annotations

import bisect
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
import os
from pathlib import Path
import tempfile
from typing import Any

from gear_kinematics.errors import RigError
from gear_kinematics.rig.scenario import Expectation, Scenario, Step


@dataclass
class Observed:
    """Every value the node published, as (scenario time s, value), in time order.

    Statuses are keyed by their name without the node's prefix; each value is (level name,
    message).
    """

    position: list[tuple[float, str]] = field(default_factory=list)
    disagree: list[tuple[float, bool]] = field(default_factory=list)
    s_mm: list[tuple[float, float]] = field(default_factory=list)
    statuses: dict[str, list[tuple[float, tuple[str, str]]]] = field(default_factory=dict)

    def timeline(self, expectation: Expectation) -> list[tuple[float, Any]]:
        """The values an expectation is judged on."""
        if expectation.subject == 'diagnostic':
            return self.statuses.get(expectation.diagnostic, [])
        timeline: list[tuple[float, Any]] = getattr(self, expectation.subject)
        return timeline


@dataclass(frozen=True)
class Verdict:
    """One testcase: an expectation judged, or a problem of the run (``error``)."""

    name: str
    passed: bool
    message: str = ''           # 'saw ...' instead (failed), or the problem (error)
    error: bool = False         # not an expectation's failure: the run could not do a step


_TOPIC = {'position': 'gear/position', 'disagree': 'gear/disagree',
          's_mm': 'joint_states (actuator_ab)'}


def judge(scenario: Scenario, observed: Observed) -> list[Verdict]:
    """A verdict per ``expect`` step, in file order."""
    return [judge_step(step, observed) for step in scenario.expectations]


def judge_step(step: Step, observed: Observed) -> Verdict:
    """The verdict of one ``expect`` step on what was observed."""
    expectation = step.expect
    assert expectation is not None
    timeline = observed.timeline(expectation)
    times = [t for t, _ in timeline]
    before = bisect.bisect_right(times, step.at_s)
    in_force = timeline[before - 1] if before else None
    window = [] if step.until_s is None else timeline[before:bisect.bisect_right(
        times, step.until_s)]
    seen = ([in_force] if in_force is not None else []) + window
    name = step.describe()
    if any(expectation.matches(value) for _, value in seen):
        return Verdict(name, True)
    what = (f'status {expectation.diagnostic!r}' if expectation.subject == 'diagnostic'
            else _TOPIC[expectation.subject])
    end_s = step.end_s
    if not seen:
        extra = ''
        if expectation.subject == 'diagnostic' and observed.statuses:
            extra = f' (statuses seen: {", ".join(sorted(observed.statuses))})'
        return Verdict(name, False, f'saw nothing on {what} by {end_s:g} s{extra}')
    if step.until_s is None:
        assert in_force is not None
        return Verdict(name, False, f'saw {_value(expectation, in_force[1])} '
                       f'(received at {in_force[0]:.2f} s)')
    if expectation.subject == 's_mm':
        lengths = [value for _, value in seen]
        near_t, near = min(seen, key=lambda tv: abs(tv[1] - expectation.value))
        return Verdict(name, False, f'saw {min(lengths):.3f} to {max(lengths):.3f} mm in the '
                       f'window, nearest {near:.3f} mm at {near_t:.2f} s')
    shown: list[str] = []
    for _, value in seen:
        text = _value(expectation, value)
        if not shown or shown[-1] != text:
            shown.append(text)
    return Verdict(name, False, 'saw ' + ' then '.join(shown[:6])
                   + (' ...' if len(shown) > 6 else '')
                   + f' in {step.at_s:g}-{step.until_s:g} s')


def _value(expectation: Expectation, value: Any) -> str:
    if expectation.subject == 'diagnostic':
        return f'{value[0]} {value[1]!r}'
    if expectation.subject == 's_mm':
        return f'{value:.3f} mm'
    if expectation.subject == 'disagree':
        return str(value).lower()
    return str(value)


# --- results, JUnit --------------------------------------------------------------------------


@dataclass
class ScenarioResult:
    """A scenario's run: its verdicts (one per expect step) and the problems of the run."""

    scenario: Scenario
    speed: float
    verdicts: list[Verdict] = field(default_factory=list)
    errors: list[Verdict] = field(default_factory=list)     # a refused set, a node failure
    duration_s: float = 0.0                                 # real time of the run
    node_exit: int | None = None

    @property
    def passed(self) -> bool:
        """Every expectation held and nothing went wrong."""
        return all(v.passed for v in self.verdicts) and not self.errors

    def json_dict(self) -> dict[str, Any]:
        """This scenario in the object `gear-kinematics rig --scenario --json` prints."""
        return {'name': self.scenario.name, 'file': str(self.scenario.path),
                'mode': self.scenario.mode, 'speed': self.speed, 'passed': self.passed,
                'duration_s': self.duration_s, 'node_exit': self.node_exit,
                'cases': [asdict(v) for v in self.verdicts],
                'errors': [asdict(v) for v in self.errors]}


def junit_xml(results: Sequence[ScenarioResult]) -> Any:
    """One testsuite per scenario (its name), one testcase per expect step (a JUnitXml).

    A failed expectation is a ``<failure>`` whose message says what was seen instead; a step
    the run could not play (a parameter the node refused) or a node that failed is an
    ``<error>`` testcase of its own. A suite's time is its run's, start-up included.
    """
    from junitparser import Error, Failure, JUnitXml, TestCase, TestSuite
    xml = JUnitXml()
    suites = []
    for result in results:
        scenario = result.scenario
        suite = TestSuite(scenario.name)
        suite.add_property('file', str(scenario.path))
        suite.add_property('mode', scenario.mode)
        suite.add_property('speed', f'{result.speed:g}')
        classname = scenario.path.stem
        for verdict in result.verdicts + result.errors:
            case = TestCase(verdict.name, classname, 0.0)
            if not verdict.passed:
                outcome = (Error(verdict.message, 'rig') if verdict.error
                           else Failure(verdict.message, 'expectation'))
                case.result = [outcome]
            suite.add_testcase(case)
        xml.add_testsuite(suite)
        suites.append(suite)
    xml.update_statistics()  # type: ignore[no-untyped-call]
    for suite, result in zip(suites, results, strict=True):
        suite.time = round(result.duration_s, 3)
    xml.time = round(sum(result.duration_s for result in results), 3)
    return xml


def write_junit(results: Sequence[ScenarioResult], path: str | os.PathLike[str]) -> None:
    """Write :func:`junit_xml` to ``path`` through a temporary file (no torn report).

    Raises
    ------
    RigError
        If the file cannot be written.
    """
    target = Path(path)
    xml = junit_xml(results)
    try:
        fd, tmp = tempfile.mkstemp(dir=target.parent if str(target.parent) else '.',
                                   prefix=f'.{target.name}.', suffix='.tmp')
        os.close(fd)
        xml.write(tmp, pretty=True)
        os.replace(tmp, target)
    except OSError as exc:
        raise RigError(f'--junit {target}: cannot write: {exc.strerror or exc}') from None


def format_results(results: Sequence[ScenarioResult]) -> str:
    """The readable summary: a line per scenario, one per testcase under it."""
    cases = sum(len(r.verdicts) for r in results)
    held = sum(v.passed for r in results for v in r.verdicts)
    passed = all(r.passed for r in results)
    lines = [f'gear-kinematics rig: {"PASS" if passed else "FAIL"}: {len(results)} '
             f'scenario{"s" if len(results) != 1 else ""}, {held} of {cases} expectations held']
    for result in results:
        lines.append(f'  {result.scenario.name} ({result.scenario.path}, speed '
                     f'{result.speed:g}): {"PASS" if result.passed else "FAIL"}')
        for verdict in result.verdicts + result.errors:
            tag = 'ok' if verdict.passed else 'ERROR' if verdict.error else 'FAIL'
            text = f'    [{tag}] {verdict.name}'
            lines.append(text if verdict.passed else f'{text}: {verdict.message}')
    return '\n'.join(lines)
