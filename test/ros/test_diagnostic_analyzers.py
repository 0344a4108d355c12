"""msg_configs/diagnostic_analyzers.yaml groups every status the node publishes, once.

diagnostic_aggregator is not among the pinned wheels, so this applies the matching of its
GenericAnalyzer (ros/diagnostics ros2-jazzy, diagnostic_aggregator/src/generic_analyzer.cpp,
``match``: ``regex`` by std::regex_match, ``expected``/``name`` equal, ``startswith`` at 0,
``contains`` anywhere) to the status names, as '<node name>: <status>' (diagnostic_updater's
``publish``) for the default node name and for a remapped one.

The names are the ones the node's code builds its statuses with: every ``Status(name, ...)``
in gear_kinematics/ros, its name read from the constant it names, so a status added there
without a group fails here.
"""

import ast
import importlib
from pathlib import Path
import re
from typing import Any

import yaml

from gear_kinematics.ros import diagnostics, endpoints, updater

CONFIG = Path(__file__).resolve().parents[2] / 'msg_configs' / 'diagnostic_analyzers.yaml'
ROS = Path(diagnostics.__file__).resolve().parent
# The one status named at run time: the input's topic status (updater.TopicStatus.name, from
# updater.topic_status_name), which the node puts as 'Node starting up' first.
TOPIC_STATUS_NAMES = {('updater', 'self.name'), ('node', 'self._topic_status.name')}


def generic_match(analyzer: dict, name: str) -> bool:
    return (any(re.fullmatch(r, name) for r in analyzer.get('regex', []))
            or name in analyzer.get('expected', []) or name in analyzer.get('name', [])
            or any(name.startswith(s) for s in analyzer.get('startswith', []))
            or any(c in name for c in analyzer.get('contains', [])))


def _value(module: Any, expression: ast.expr) -> object:
    """The value of a name or dotted name (``QOS``, ``health.RECORDER``) in ``module``."""
    if isinstance(expression, ast.Attribute):
        return getattr(_value(module, expression.value), expression.attr)
    assert isinstance(expression, ast.Name), ast.unparse(expression)
    return getattr(module, expression.id)


def built_status_names() -> tuple[set[str], set[tuple[str, str]]]:
    """The names of every ``Status(...)`` built in gear_kinematics/ros.

    Returns the constants' values, and (module, expression) of each name that is no constant
    (an attribute of ``self``).
    """
    constants: set[str] = set()
    at_run_time: set[tuple[str, str]] = set()
    for path in sorted(ROS.glob('*.py')):
        calls = [node for node in ast.walk(ast.parse(path.read_text(), str(path)))
                 if isinstance(node, ast.Call) and (
                     isinstance(node.func, ast.Name) and node.func.id == 'Status'
                     or isinstance(node.func, ast.Attribute) and node.func.attr == 'Status')]
        if not calls:
            continue
        module = importlib.import_module(f'gear_kinematics.ros.{path.stem}')
        for call in calls:
            names = [k.value for k in call.keywords if k.arg == 'name']
            name = call.args[0] if call.args else names[0]
            root = name
            while isinstance(root, ast.Attribute):
                root = root.value
            if isinstance(root, ast.Name) and root.id == 'self':
                at_run_time.add((path.stem, ast.unparse(name)))
                continue
            value = _value(module, name)
            assert isinstance(value, str), (path.name, ast.unparse(name), value)
            constants.add(value)
    return constants, at_run_time


def status_names(node: str, namespace: str) -> list[str]:
    """Every status name the node can publish, as '<node name>: <status>'."""
    constants, at_run_time = built_status_names()
    assert at_run_time == TOPIC_STATUS_NAMES
    topics = [f'{namespace}/actuator/length', f'{namespace}/actuator/joint_states']
    return [f'{node}: {name}'
            for name in (*sorted(constants), *map(updater.topic_status_name, topics))]


def test_the_status_names_are_read_from_the_code():
    """The scan finds the statuses of diagnostics.py, endpoints.py and sinks.py."""
    constants, _ = built_status_names()
    assert {diagnostics.DYAD, diagnostics.GEAR_TRANSIT, diagnostics.FAULT_INJECTION,
            diagnostics.ACTUATOR_LOAD, diagnostics.RECORDER, endpoints.QOS} <= constants


def test_the_file_is_an_aggregator_parameter_file():
    """The aggregator's parameter file: its node name, ros__parameters, GenericAnalyzers.

    The top key is the aggregator node's name ('analyzers'); each analyzer has a type, a path
    and a way to match (without one the aggregator logs an error).
    """
    params = yaml.safe_load(CONFIG.read_text())['analyzers']['ros__parameters']
    analyzers = {k: v for k, v in params.items() if isinstance(v, dict)}
    assert params['path'] == 'Landing gear' and len(analyzers) == 6
    for analyzer in analyzers.values():
        assert analyzer['type'] == 'diagnostic_aggregator/GenericAnalyzer'
        assert analyzer['path']
        assert any(analyzer.get(k) for k in ('regex', 'expected', 'name', 'startswith',
                                             'contains'))


def test_every_status_lands_in_exactly_one_group():
    """Each name the node can publish, under either node name, is matched by one analyzer."""
    params = yaml.safe_load(CONFIG.read_text())['analyzers']['ros__parameters']
    analyzers = {k: v for k, v in params.items() if isinstance(v, dict)}
    for node, namespace in (('gear_kinematics', ''), ('gk_left', '/left_gear')):
        for name in status_names(node, namespace):
            groups = [analyzer['path'] for analyzer in analyzers.values()
                      if generic_match(analyzer, name)]
            assert len(groups) == 1, (name, groups)
    expected = {'gear_kinematics: Guiding dyad': 'Mechanism',
                'gear_kinematics: Transmission angle at B': 'Mechanism',
                'gear_kinematics: Actuator input': 'Actuator input',
                'gear_kinematics: Input overrun': 'Actuator input',
                'gear_kinematics: actuator/length topic status': 'Actuator input',
                'gk_left: left_gear/actuator/joint_states topic status': 'Actuator input',
                'gear_kinematics: QoS compatibility': 'Communication',
                'gk_left: Recorder': 'Recording',
                'gear_kinematics: Gear command': 'Gear lever',
                'gear_kinematics: Gear transit': 'Gear lever',
                'gk_left: Fault injection': 'Gear lever',
                'gear_kinematics: Actuator load': 'Loads'}
    for name, group in expected.items():
        assert [a['path'] for a in analyzers.values() if generic_match(a, name)] == [group]

