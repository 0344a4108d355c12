"""ROS 2 conventions a test rig expects, over real rclpy and Fast DDS.

The node runs in its own process (`python -m gear_kinematics.ros.node`); an in-process probe
on its own rclpy context publishes its input and reads its outputs. Covered: QoS overrides
(seen in the graph and in the bag), the shipped parameter file, namespaces and node-name
remaps (two gears on one domain), the sensor-data (best-effort) input, incompatible QoS in
/diagnostics, stamped JointState input, the diagnostic_updater frequency status, and a
recording that carries its own geometry.
"""

from __future__ import annotations

import json
from pathlib import Path
import subprocess
import sys
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.srv import GetParameters, ListParameters
from rclpy.parameter import parameter_value_to_python
from rclpy.qos import qos_profile_sensor_data, QoSProfile, ReliabilityPolicy
from ros_harness import answered, node_process, probe, REPO, statuses
from rosbags.rosbag2 import Reader
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
import yaml

from gear_kinematics.model.config import default_config_path

PARAMS_FILE = REPO / 'msg_configs' / 'params.yaml'
OK, WARN, ERROR = 0, 1, 2


NODE = [sys.executable, '-m', 'gear_kinematics.ros.node']


def gear(tmp_path: Path, params: dict[str, Any] | None = None,
         command: list[str] | None = None) -> Any:
    """The node in its own process (ros_harness.node_process)."""
    return node_process(tmp_path, params, command=command or NODE)


def ros_args(*extra: str) -> list[str]:
    """The node's command with extra ROS arguments after --ros-args (see NodeProcess)."""
    return [*NODE, '--ros-args', *extra]


def feed_until(p: Any, publisher: Any, value: float, done: Any, timeout_s: float = 60.0,
               period_s: float = 0.02) -> bool:
    """Publish ``value`` (m) every ``period_s`` until ``done()`` (a reply may need discovery)."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        publisher.publish(Float64(data=value))
        p.spin_for(period_s)
        if done():
            return True
    return done()


def latest_status(diags: list, name: str) -> tuple[int, str, dict[str, str]] | None:
    for _, msg in reversed(diags):
        found = statuses(msg).get(name)
        if found is not None:
            return found
    return None


def cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, '-m', 'gear_kinematics.cli', *args],
                          capture_output=True, text=True, cwd=REPO, timeout=300)


def node_parameters(p: Any, node: str) -> dict[str, Any]:
    """Every parameter of a running node and its value, over its parameter services."""
    lister = p.node.create_client(ListParameters, f'{node}/list_parameters')
    getter = p.node.create_client(GetParameters, f'{node}/get_parameters')
    assert lister.wait_for_service(timeout_sec=60.0) and getter.wait_for_service(60.0)
    names = list(answered(p, lambda: lister.call_async(ListParameters.Request())).result.names)
    values = answered(p, lambda: getter.call_async(GetParameters.Request(names=names))).values
    return {name: parameter_value_to_python(value)
            for name, value in zip(names, values, strict=True)}


def flatten(tree: dict[str, Any], prefix: str = '') -> dict[str, Any]:
    out = {}
    for key, value in tree.items():
        name = f'{prefix}{key}'
        if isinstance(value, dict):
            out.update(flatten(value, name + '.'))
        else:
            out[name] = value
    return out


def test_qos_override_in_force_in_the_graph_and_in_the_bag(tmp_path):
    """A QoS override is in force: in the graph and in the bag.

    qos_overrides./joint_states.publisher.*: the graph shows the reliability in force (DDS
    discovery does not carry the depth), the bag's offered_qos_profiles all of it; a
    reliable subscriber it cannot serve raises the QoS compatibility status (WARN).
    """
    bag = tmp_path / 'bag'
    overrides = ['-p', 'qos_overrides./joint_states.publisher.reliability:=best_effort',
                 '-p', 'qos_overrides./joint_states.publisher.depth:=7',
                 '-p', 'mode:=generate', '-p', 'rate_hz:=50.0', '-p', f'record_path:={bag}']
    with probe() as p, gear(tmp_path, command=ros_args(*overrides)) as node:
        js = p.subscribe(JointState, 'joint_states', best_effort=True)
        assert p.spin_until(lambda: len(js) > 5, 60.0), node.output()
        infos = p.node.get_publishers_info_by_topic('/joint_states')
        assert [i.qos_profile.reliability for i in infos] == [ReliabilityPolicy.BEST_EFFORT]
        joints = p.node.get_publishers_info_by_topic('/mechanism/joints')
        assert [i.qos_profile.reliability for i in joints] == [ReliabilityPolicy.RELIABLE]
        # a reliable subscriber cannot be served by the best-effort publisher: WARN
        diags = p.subscribe(DiagnosticArray, '/diagnostics')
        p.subscribe(JointState, 'joint_states')
        name = 'gear_kinematics: QoS compatibility'
        assert p.spin_until(lambda: (latest_status(diags, name) or (0,))[0] == WARN, 60.0), \
            node.output()
        _, message, values = latest_status(diags, name)
        assert message.startswith('/joint_states: a subscriber requests an incompatible QoS '
                                  '(RELIABILITY)')
        assert values['/joint_states publisher'].endswith('last policy RELIABILITY')
        code, _ = node.stop()
    assert code == 0, node.output()
    with Reader(bag) as reader:
        offered = {c.topic: c.ext.offered_qos_profiles for c in reader.connections}
    (profile,) = offered['/joint_states']
    assert profile.reliability.name.lower() == 'best_effort' and profile.depth == 7
    (other,) = offered['/mechanism/joints']
    assert other.reliability.name.lower() == 'reliable' and other.depth == 1000


def test_params_file_has_every_parameter_at_its_default(tmp_path):
    """msg_configs/params.yaml holds every parameter at the node's own default.

    Under /**: every parameter the node declares (QoS overrides aside), each commented.
    """
    document = yaml.safe_load(PARAMS_FILE.read_text())
    assert list(document) == ['/**']
    shipped = flatten(document['/**']['ros__parameters'])
    with probe() as p, gear(tmp_path) as plain:
        defaults = node_parameters(p, '/gear_kinematics')
        plain.stop()
    declared = {k: v for k, v in defaults.items() if not k.startswith('qos_overrides.')}
    assert set(shipped) == set(declared)
    for name, value in shipped.items():
        assert value == declared[name] and type(value) is type(declared[name]), name
    lines = PARAMS_FILE.read_text().splitlines()
    for i, line in enumerate(lines):  # every parameter (and group) has its comment above
        if line.strip() and not line.lstrip().startswith('#') and i > 0 and ':' in line \
                and line.strip() not in ('/**:', 'ros__parameters:'):
            assert lines[i - 1].lstrip().startswith('#'), line


def test_params_file_with_overrides(tmp_path):
    """A rig's own file, in the shipped file's form: values and a QoS override apply."""
    custom = tmp_path / 'rig.yaml'
    custom.write_text(yaml.safe_dump({'/**': {'ros__parameters': {
        'mode': 'generate', 'rate_hz': 40.0, 'frame_id': 'rig_base', 'hold_s': 0.0,
        'qos_overrides': {'/joint_states': {'publisher': {'depth': 3}}}}}}))
    with probe() as p, gear(tmp_path, command=ros_args(
            '--params-file', str(PARAMS_FILE), '--params-file', str(custom))) as node:
        js = p.subscribe(JointState, 'joint_states')
        assert p.spin_until(lambda: len(js) > 3, 60.0), node.output()
        values = node_parameters(p, '/gear_kinematics')
        node.stop()
    assert values['rate_hz'] == 40.0 and values['frame_id'] == 'rig_base'
    assert values['qos_overrides./joint_states.publisher.depth'] == 3
    assert js[-1][1].header.frame_id == 'rig_base'


def test_two_namespaced_gears_answer_their_own_input_and_record_apart(tmp_path):
    """Two namespaced gears on one domain answer their own input and record apart.

    -r __ns:=/left_gear -r __node:=gk_left (and right): every topic, the statuses and the
    recording follow; each answers its own input, and each bag analyses alone.
    """
    gears = {'left': 0.4500, 'right': 0.5200}  # m, inside the Table 2 stroke
    procs = {}
    with probe() as p:
        for side in gears:
            (tmp_path / side).mkdir()
            procs[side] = gear(tmp_path / side, command=ros_args(
                '-r', f'__ns:=/{side}_gear', '-r', f'__node:=gk_{side}',
                '-p', 'mode:=subscribe', '-p', f'record_path:={tmp_path / side / "bag"}'))
        nodes = {side: cm.__enter__() for side, cm in procs.items()}
        try:
            diags = p.subscribe(DiagnosticArray, '/diagnostics')
            for side, s_m in gears.items():
                js = p.subscribe(JointState, f'/{side}_gear/joint_states')
                pub = p.node.create_publisher(Float64, f'/{side}_gear/actuator/length', 10)
                assert feed_until(p, pub, s_m, lambda js=js: len(js) >= 5), \
                    nodes[side].output()
                assert all(abs(m.position[0] - s_m) < 1e-12 for _, m in js)
            wanted = {'gk_left: Actuator input', 'gk_right: Actuator input',
                      'gk_left: left_gear/actuator/length topic status'}
            assert p.spin_until(lambda: wanted <= {
                name for _, m in diags for name in statuses(m)}, 30.0)
            assert not p.node.get_publishers_info_by_topic('/joint_states')
            for side in gears:
                code, _ = nodes[side].stop()
                assert code == 0, nodes[side].output()
        finally:
            for cm in procs.values():
                cm.__exit__(None, None, None)
    for side, s_m in gears.items():
        out = cli('analyze', str(tmp_path / side / 'bag'), '--json')
        assert out.returncode == 0, out.stderr
        report = json.loads(out.stdout)
        assert report['namespace'] == f'/{side}_gear'
        assert abs(report['s_min_mm'] - s_m * 1e3) < 1e-9
        assert abs(report['s_max_mm'] - s_m * 1e3) < 1e-9
        assert f'/{side}_gear/actuator/length' in report['messages_per_topic']


def test_a_best_effort_sensor_publisher_drives_the_node(tmp_path):
    """The default input QoS (best effort) matches a sensor-data publisher.

    And a reliable one: a best-effort request matches both offers.
    """
    with probe() as p, gear(tmp_path, {'mode': 'subscribe'}) as node:
        js = p.subscribe(JointState, 'joint_states')
        sensor = p.node.create_publisher(Float64, 'actuator/length', qos_profile_sensor_data)
        assert feed_until(p, sensor, 0.46, lambda: len(js) >= 3), node.output()
        reliable = p.node.create_publisher(Float64, 'actuator/length', QoSProfile(depth=10))
        assert feed_until(p, reliable, 0.47, lambda: any(
            abs(m.position[0] - 0.47) < 1e-12 for _, m in js)), node.output()
        infos = p.node.get_subscriptions_info_by_topic('/actuator/length')
        assert [i.qos_profile.reliability for i in infos] == [ReliabilityPolicy.BEST_EFFORT]
        node.stop()


def test_reliable_input_option_and_incompatible_qos_in_diagnostics(tmp_path):
    """Reliable input (an override) and a best-effort publisher: told in /diagnostics.

    They do not match: the node says so in /diagnostics (ERROR, naming the policy) and in its
    log.
    """
    with probe() as p, gear(tmp_path, command=ros_args(
            '-p', 'mode:=subscribe',
            '-p', 'qos_overrides./actuator/length.subscription.reliability:=reliable')) as node:
        diags = p.subscribe(DiagnosticArray, '/diagnostics')
        sensor = p.node.create_publisher(Float64, 'actuator/length', qos_profile_sensor_data)
        name = 'gear_kinematics: QoS compatibility'

        def raised() -> bool:
            found = latest_status(diags, name)
            return found is not None and found[0] == ERROR

        assert feed_until(p, sensor, 0.46, raised), node.output()
        level, message, values = latest_status(diags, name)
        assert 'input /actuator/length' in message and 'RELIABILITY' in message
        assert values['/actuator/length subscription'].endswith('last policy RELIABILITY')
        assert p.spin_until(lambda: 'incompatible QoS' in node.output(), 30.0)
        node.stop()


def test_stamped_joint_state_input_stamps_the_outputs(tmp_path):
    """Stamped input (input_type:=joint_state): the outputs carry the sample's stamp.

    s_dot is the message's velocity, and the topic status reports the data age (receipt
    minus stamp).
    """
    age_s = 0.25
    with probe() as p, gear(tmp_path, {'mode': 'subscribe',
                                               'input_type': 'joint_state'}) as node:
        js = p.subscribe(JointState, 'joint_states')
        diags = p.subscribe(DiagnosticArray, '/diagnostics')
        pub = p.node.create_publisher(JointState, 'actuator/joint_states',
                                      qos_profile_sensor_data)
        sent = []
        end = time.monotonic() + 60.0
        while time.monotonic() < end and len(js) < 5:
            msg = JointState(name=['other', 'actuator_ab'], position=[9.0, 0.48],
                             velocity=[0.0, 0.021075])
            msg.header.stamp = (p.node.get_clock().now()
                                - rclpy_duration(age_s)).to_msg()
            sent.append((msg.header.stamp.sec, msg.header.stamp.nanosec))
            pub.publish(msg)
            p.spin_for(0.02)
        assert len(js) >= 5, node.output()
        for _, out in js:
            assert (out.header.stamp.sec, out.header.stamp.nanosec) in sent
            assert out.position[0] == 0.48 and out.velocity[0] == 0.021075
        name = 'gear_kinematics: actuator/joint_states topic status'
        assert p.spin_until(lambda: (latest_status(diags, name) or (0, '', {}))[2].get(
            'Events in window', '0') != '0', 30.0), node.output()
        _, _, values = latest_status(diags, name)
        assert float(values['Latest timestamp delay:']) >= age_s
        assert float(values['Earliest timestamp delay:']) >= age_s
        node.stop()


def rclpy_duration(seconds: float) -> Any:
    from rclpy.duration import Duration
    return Duration(nanoseconds=int(seconds * 1e9))


def test_frequency_status_ok_then_too_low_then_no_events(tmp_path):
    """The input's FrequencyStatus as the input slows and stops.

    With a window of two periods: 'Desired frequency met', then 'Frequency too low.', then
    ERROR 'No events recorded.' (diagnostic_updater's messages).
    """
    name = 'gear_kinematics: actuator/length topic status'
    with probe() as p, gear(tmp_path, {
            'mode': 'subscribe', 'input_rate.min_hz': 20.0, 'input_rate.window_size': 2,
            'diagnostic_updater.period': 0.5}) as node:
        diags = p.subscribe(DiagnosticArray, '/diagnostics')
        pub = p.node.create_publisher(Float64, 'actuator/length', 10)

        def message_is(text: str) -> Any:
            return lambda: (latest_status(diags, name) or (0, '', {}))[1] == text

        assert feed_until(p, pub, 0.46, message_is('Desired frequency met'),
                          period_s=0.01), node.output()
        level, _, values = latest_status(diags, name)
        assert level == OK and values['Minimum acceptable frequency (Hz)'] == '18.000000'
        assert feed_until(p, pub, 0.46, message_is('Frequency too low.'), period_s=0.25)
        assert latest_status(diags, name)[0] == WARN
        assert p.spin_until(message_is('No events recorded.'), 60.0)
        level, _, values = latest_status(diags, name)
        assert level == ERROR and values['Events in window'] == '0'
        node.stop()


def test_node_recording_describes_itself_and_analyze_uses_its_geometry(tmp_path):
    """A node recording describes itself, and analyze uses its geometry.

    Run with a modified geometry, the node records custom_data (version, sha256 of the file,
    parameters) and attaches the file; analyze uses it without --config.
    """
    data = yaml.safe_load(default_config_path().read_text())
    data['links_mm']['GH'], data['links_mm']['HI'] = 197.16, 192.15  # Eq. 38's pair
    geometry = tmp_path / 'corrective.yaml'
    geometry.write_text(yaml.safe_dump(data))
    bag = tmp_path / 'bag'
    with probe() as p, gear(tmp_path, {'config': str(geometry), 'rate_hz': 50.0,
                                               'hold_s': 0.0, 'record_path': str(bag)}) as node:
        js = p.subscribe(JointState, 'joint_states')
        assert p.spin_until(lambda: len(js) > 20, 60.0), node.output()
        code, _ = node.stop()
    assert code == 0, node.output()
    import hashlib
    with Reader(bag) as reader:
        custom = reader.storage.metadata.custom
    assert custom['gear_kinematics.geometry_sha256'] == hashlib.sha256(
        geometry.read_bytes()).hexdigest()
    parameters = json.loads(custom['gear_kinematics.parameters'])
    assert parameters['config'] == str(geometry) and parameters['rate_hz'] == 50.0
    from mcap.reader import make_reader
    with open(next(Path(bag).glob('*.mcap')), 'rb') as stream:
        (attachment,) = list(make_reader(stream).iter_attachments())
    assert attachment.name == 'landing_gear.yaml' and attachment.data == geometry.read_bytes()
    out = cli('analyze', str(bag), '--json')
    assert out.returncode == 0, out.stderr
    report = json.loads(out.stdout)
    assert 'attached' in report['geometry']
    worst = max(d['max_abs_error_rad'] for k, d in
                report['max_deviation']['joint_states'].items() if k != 'actuator_ab')
    assert worst < 1e-9


def test_bad_qos_override_is_a_one_line_start_error(tmp_path):
    """An unknown policy value: exit status 2 and one line naming the endpoint."""
    result = subprocess.run(ros_args(
        '-p', 'qos_overrides./joint_states.publisher.reliability:=sometimes'),
        capture_output=True, text=True, cwd=REPO, timeout=120)
    assert result.returncode == 2
    lines = [line for line in (result.stdout + result.stderr).splitlines() if line.strip()]
    assert len(lines) == 1, lines
    assert 'cannot start: QoS override for publisher /joint_states' in lines[0]
    assert 'sometimes' in lines[0]
