"""msg_configs/diagnostic_analyzers.yaml groups every status the node publishes, once.

diagnostic_aggregator is not among the pinned wheels, so this applies the matching of its
GenericAnalyzer (ros/diagnostics ros2-jazzy, diagnostic_aggregator/src/generic_analyzer.cpp,
``match``: ``regex`` by std::regex_match, ``expected``/``name`` equal, ``startswith`` at 0,
``contains`` anywhere) to the status names, as '<node name>: <status>' (diagnostic_updater's
``publish``) for the default node name and for a remapped one.
"""

from pathlib import Path
import re

import yaml

from gear_kinematics.ros import diagnostics, endpoints, updater

CONFIG = Path(__file__).resolve().parents[2] / 'msg_configs' / 'diagnostic_analyzers.yaml'


def generic_match(analyzer: dict, name: str) -> bool:
    return (any(re.fullmatch(r, name) for r in analyzer.get('regex', []))
            or name in analyzer.get('expected', []) or name in analyzer.get('name', [])
            or any(name.startswith(s) for s in analyzer.get('startswith', []))
            or any(c in name for c in analyzer.get('contains', [])))


def status_names(node: str, namespace: str) -> list[str]:
    topics = [f'{namespace}/actuator/length', f'{namespace}/actuator/joint_states']
    return [f'{node}: {name}' for name in (
        diagnostics.DYAD, diagnostics.INPUT, diagnostics.TRANSMISSION_B, diagnostics.RECORDER,
        diagnostics.OVERRUN, endpoints.QOS, *map(updater.topic_status_name, topics))]


def test_the_file_is_an_aggregator_parameter_file():
    """The aggregator's parameter file: its node name, ros__parameters, GenericAnalyzers.

    The top key is the aggregator node's name ('analyzers'); each analyzer has a type, a path
    and a way to match (without one the aggregator logs an error).
    """
    params = yaml.safe_load(CONFIG.read_text())['analyzers']['ros__parameters']
    analyzers = {k: v for k, v in params.items() if isinstance(v, dict)}
    assert params['path'] == 'Landing gear' and len(analyzers) == 4
    for analyzer in analyzers.values():
        assert analyzer['type'] == 'diagnostic_aggregator/GenericAnalyzer'
        assert analyzer['path']
        assert any(analyzer.get(k) for k in ('regex', 'expected', 'name', 'startswith',
                                             'contains'))


def test_every_status_lands_in_exactly_one_group():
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
                'gk_left: Recorder': 'Recording'}
    for name, group in expected.items():
        assert [a['path'] for a in analyzers.values() if generic_match(a, name)] == [group]

