"""The node's loads over real DDS: F in joint_states' effort, the reactions, Actuator load.

The node runs in its own process (ros_harness); the probe takes joint_states and the three
reaction topics raw, as they came off the wire, and decodes them with rclpy. Every value is
checked against the library's Newton-Euler solve (:func:`~gear_kinematics.model.loads.
solve_loads`, what ``gear-kinematics loads`` prints) at the s and s_dot the same message
carries, in the stroke and in the hold before it (s_dot = 0: the static forces). Without a
``loads`` section the node publishes what it published before: joint_states with an empty
effort, byte for byte, and no reaction topic. The live view's arrows are checked as a
Foxglove client decodes them (test/js/live_client.js, as in test_foxglove.py).
"""

from __future__ import annotations

from collections.abc import Iterator
import contextlib
import json
import math
from pathlib import Path
import signal
import subprocess
import sys
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from mcap.reader import make_reader
import numpy as np
import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from ros_harness import node_process, probe, RELIABLE_INPUT, REPO, START_S, statuses
from rosbags_messages import golden_cdr, joint_state_msg
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from test_foxglove import js_client

import gear_kinematics as gk
from gear_kinematics.model.kinematics import solve_scalar
from gear_kinematics.model.loads import load_constants, loads_scalar, solve_loads
from gear_kinematics.model.topology import FIXED_JOINTS
from gear_kinematics.offline.analyze import analyze, analyze_recording
from gear_kinematics.offline.recording import read_recording
from gear_kinematics.presentation import (
    ACTUATOR_FORCE_COLOR,
    FORCE_ARROW_LENGTH_M,
    REACTION_COLOR,
)
from gear_kinematics.ros import diagnostics as health
from gear_kinematics.ros.live import LiveTopic, LiveView, SCENE_TOPIC
from gear_kinematics.ros.loads import reference_force_N
from gear_kinematics.wire.msgdefs import message_definition
from gear_kinematics.wire.si import JOINT_NAMES, state_si

LOADS_FILE = REPO / 'msg_configs' / 'landing_gear_loads.yaml'
CONFIG = gk.load_config(LOADS_FILE)
GEOMETRY, LOADS = CONFIG.geometry, CONFIG.loads
REACTIONS = {joint: f'/mechanism/reaction_{joint}' for joint in FIXED_JOINTS}
ACTUATOR_LOAD = 'gear_kinematics: Actuator load'
#: The node solves per sample in plain floats, the library in arrays: rounding apart.
REL = 1e-9


def _stamp_ns(header) -> int:
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


def _raw(p, msg_type, topic: str) -> list[bytes]:
    bucket: list[bytes] = []
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    p.node.create_subscription(msg_type, topic, bucket.append, qos, raw=True)
    return bucket


def _recorded(bag: Path) -> tuple[dict[str, list[bytes]], dict[str, str]]:
    """Each recorded topic's payloads, and its schema's name."""
    payloads: dict[str, list[bytes]] = {}
    schemas: dict[str, str] = {}
    for path in sorted(bag.glob('*.mcap')):
        with path.open('rb') as stream:
            for schema, channel, message in make_reader(stream).iter_messages():
                payloads.setdefault(channel.topic, []).append(bytes(message.data))
                schemas[channel.topic] = schema.name
    return payloads, schemas


def _peak(values) -> float:
    return float(np.max(np.abs(values)))


def test_generate_mode_forces_are_the_models_in_the_stroke_and_the_hold(tmp_path):
    """Generate mode with landing_gear_loads.yaml: effort and reactions equal solve_loads.

    At the s and s_dot of each joint_states (a hold, s_dot = 0, and the stroke at the
    configured rate): effort[actuator_ab] is F and every pin's effort 0; the
    WrenchStamped of the same stamp on mechanism/reaction_A, _C and _G carry R_A, R_C and
    R_G (torque and z zero, frame gear_base). Everything published is recorded, byte for
    byte, under geometry_msgs/msg/WrenchStamped, and the Actuator load status reports a
    recent F against the rated 20000 N, OK. ``gear-kinematics analyze --json`` of the
    recording (its attached geometry, with the loads) gives the recorded F's range and
    every effort equal to the model at the recorded s, s_dot and s_ddot.
    """
    bag = tmp_path / 'bag'
    # Looping, so that a probe matched late still sees a hold (at s0 or at the stroke end).
    params = {'config': str(LOADS_FILE), 'rate_hz': 100.0, 'hold_s': 1.0, 'loop': True,
              'record_path': str(bag), 'console_status': False}
    with probe() as p, node_process(tmp_path, params) as node:
        js = _raw(p, JointState, 'joint_states')
        reactions = {j: _raw(p, WrenchStamped, topic) for j, topic in REACTIONS.items()}
        arrays = p.subscribe(DiagnosticArray, '/diagnostics')
        rates: dict[int, float] = {}                       # stamp -> s_dot, m/s
        stamps: dict[str, set[int]] = {j: set() for j in REACTIONS}

        def held_and_moving() -> bool:
            """At least 10 samples of a hold and 20 of the stroke with all three reactions."""
            for data in js[len(rates):]:
                msg = deserialize_message(data, JointState)
                rates[_stamp_ns(msg.header)] = msg.velocity[0]
            for joint, got in reactions.items():
                for data in got[len(stamps[joint]):]:
                    stamps[joint].add(_stamp_ns(deserialize_message(data, WrenchStamped).header))
            paired = [r for stamp, r in rates.items() if all(stamp in s for s in stamps.values())]
            return (sum(r == 0.0 for r in paired) >= 10 and sum(r != 0.0 for r in paired) >= 20
                    and any(ACTUATOR_LOAD in statuses(a) for _, a in arrays))

        assert p.spin_until(held_and_moving, START_S), node.output()
        code, _ = node.stop(signal.SIGINT)
    assert code == 0, node.output()

    messages = [deserialize_message(d, JointState) for d in js]
    s_mm = np.array([m.position[0] * 1e3 for m in messages])
    s_dot = np.array([m.velocity[0] * 1e3 for m in messages])
    model = solve_loads(GEOMETRY, LOADS, s_mm, s_dot, 0.0)
    scale = {'F': _peak(model.actuator_force_N)}
    scale.update({j: _peak(model.reaction_N[j]) for j in FIXED_JOINTS})
    by_stamp = {j: {_stamp_ns(w.header): w for w in (deserialize_message(d, WrenchStamped)
                                                    for d in got)}
                for j, got in reactions.items()}
    held = moving = 0
    for i, msg in enumerate(messages):
        assert list(msg.name) == list(JOINT_NAMES) and len(msg.effort) == len(JOINT_NAMES)
        assert msg.effort[0] == pytest.approx(model.actuator_force_N[i], abs=REL * scale['F'])
        assert list(msg.effort[1:]) == [0.0] * (len(JOINT_NAMES) - 1)
        stamp = _stamp_ns(msg.header)
        for joint in FIXED_JOINTS:
            wrench = by_stamp[joint].get(stamp)
            if wrench is None:     # taken before the probe's reader matched that topic
                continue
            assert wrench.header.frame_id == 'gear_base'
            force, torque = wrench.wrench.force, wrench.wrench.torque
            assert (force.x, force.y) == pytest.approx(tuple(model.reaction_N[joint][i]),
                                                       abs=REL * scale[joint])
            assert (force.z, torque.x, torque.y, torque.z) == (0.0, 0.0, 0.0, 0.0)
            if joint == 'C':
                held += s_dot[i] == 0.0
                moving += s_dot[i] != 0.0
    assert held >= 10 and moving >= 20, (held, moving)
    # A hold is static: F at its s with s_dot = s_ddot = 0, the library's default rates.
    holds = s_dot == 0.0
    static = solve_loads(GEOMETRY, LOADS, s_mm[holds]).actuator_force_N
    assert [m.effort[0] for m, h in zip(messages, holds, strict=True) if h] == pytest.approx(
        list(static), abs=REL * scale['F'])

    recorded, schemas = _recorded(bag)
    for joint, topic in REACTIONS.items():
        assert schemas[topic] == 'geometry_msgs/msg/WrenchStamped'
        on_disk = set(recorded[topic])
        assert all(d in on_disk for d in reactions[joint]), topic
    on_disk = set(recorded['/joint_states'])
    assert all(d in on_disk for d in js)

    level, message, values = [statuses(a)[ACTUATOR_LOAD] for _, a in arrays
                              if ACTUATOR_LOAD in statuses(a)][-1]
    assert level == health.OK and '% of the rated 20000 N' in message, message
    assert values['rated_force_N'] == '20000'
    force = float(values['force_N'])
    assert min(model.actuator_force_N) - 1.0 <= force <= max(model.actuator_force_N) + 1.0

    out = subprocess.run([sys.executable, '-m', 'gear_kinematics.cli', 'analyze', str(bag),
                          '--json'], capture_output=True, text=True, cwd=REPO, timeout=300)
    assert out.returncode == 0, out.stderr
    report = json.loads(out.stdout)['actuator_force_N']
    efforts = [deserialize_message(d, JointState).effort[0] for d in recorded['/joint_states']]
    assert report['samples'] == report['samples_compared'] == len(efforts)
    assert (report['min'], report['max']) == (min(efforts), max(efforts))
    assert report['max_abs_error_N'] <= REL * scale['F'], report
    assert report['rated_force_N'] == 20000.0 and report['load_warn_s'] == 0.0


def test_without_loads_effort_is_empty_byte_for_byte_and_no_reaction_topic(tmp_path):
    """The packaged Table 2 file (no loads): joint_states as before, nothing of the loads.

    Each joint_states payload is, byte for byte, rosbags' message of its values with an empty
    effort (padded as DDS pads it); the graph and the recording hold no reaction topic,
    /diagnostics no Actuator load status, and analyze's report no actuator force.
    """
    bag = tmp_path / 'bag'
    params = {'rate_hz': 100.0, 'hold_s': 0.2, 'record_path': str(bag),
              'console_status': False}
    with probe() as p, node_process(tmp_path, params) as node:
        js = _raw(p, JointState, 'joint_states')
        arrays = p.subscribe(DiagnosticArray, '/diagnostics')
        assert p.spin_until(lambda: len(js) >= 30 and len(arrays) >= 2, START_S), node.output()
        names = {name for name, _ in p.node.get_topic_names_and_types()}
        code, _ = node.stop(signal.SIGINT)
    assert code == 0, node.output()
    assert '/joint_states' in names and not names & set(REACTIONS.values()), names
    for data in js:
        msg = deserialize_message(data, JointState)
        assert len(msg.effort) == 0
        assert data == golden_cdr(joint_state_msg(_stamp_ns(msg.header), list(msg.position),
                                                  list(msg.velocity)),
                                  'sensor_msgs/msg/JointState')
    recorded, _ = _recorded(bag)
    assert '/joint_states' in recorded and not set(recorded) & set(REACTIONS.values())
    assert all(ACTUATOR_LOAD not in statuses(a) for _, a in arrays)
    analysis = analyze(bag, GEOMETRY)   # nothing of the loads in its report either
    assert analysis.actuator_force is None and 'actuator_force_N' not in analysis.json_dict()


def test_subscribe_mode_forces_take_the_estimators_rates_and_analyze_checks_them(tmp_path):
    """Subscribe mode, an accelerating input: F carries the estimator's s_ddot, checked offline.

    The probe publishes s = 460 mm + 20 mm/s^2 t^2 for 1.5 s, about every 2 ms; the node's
    s_dot and s_ddot are its rate estimator's. The recorded efforts differ from the model at s
    and s_dot alone (s_ddot = 0) by the inertial term, hundreds of N, and equal the model at the
    recorded rates (s_ddot from the recorded acceleration of B): analyze, streaming and on
    the whole recording read at once, finds them equal to rounding, every message compared.
    """
    bag = tmp_path / 'bag'
    params = {'config': str(LOADS_FILE), 'mode': 'subscribe', 'record_path': str(bag),
              'console_status': False, **RELIABLE_INPUT}
    with probe() as p, node_process(tmp_path, params) as node:
        js = p.subscribe(JointState, 'joint_states')
        pub = p.node.create_publisher(Float64, 'actuator/length',
                                      QoSProfile(depth=1000,
                                                 reliability=ReliabilityPolicy.RELIABLE))
        assert p.spin_until(lambda: pub.get_subscription_count() > 0, START_S), node.output()
        start, last = time.monotonic(), 0.0
        while (elapsed := time.monotonic() - start) < 1.5:
            last = 0.46 + 0.02 * elapsed * elapsed
            pub.publish(Float64(data=last))
            p.spin_for(0.002)
        # The newest sample is always solved: its joint_states ends the input.
        assert p.spin_until(lambda: any(m.position[0] == last for _, m in js), START_S), \
            node.output()
        code, _ = node.stop(signal.SIGINT)
    assert code == 0, node.output()

    recording = read_recording(bag, motion=True)
    states = recording.joint_states.columns
    s_mm, s_dot = states['position'][:, 0] * 1e3, states['s_dot'][:, 0] * 1e3
    effort = states['effort'][:, 0]
    without_s_ddot = solve_loads(GEOMETRY, LOADS, s_mm, s_dot, 0.0).actuator_force_N
    assert np.max(np.abs(effort - without_s_ddot)) > 100.0     # the estimator's s_ddot is in F
    streamed = analyze(bag, GEOMETRY, loads=LOADS).actuator_force
    whole = analyze_recording(recording, GEOMETRY, LOADS).actuator_force
    assert streamed == whole
    assert streamed.samples == streamed.deviation.samples == recording.joint_states.size > 100
    assert streamed.deviation.max_abs_error <= REL * _peak(effort)
    assert (streamed.min_N, streamed.max_N) == (float(np.min(effort)), float(np.max(effort)))
    # Without the loads, the range alone: the model is not asked.
    unloaded = analyze(bag, GEOMETRY).actuator_force
    assert unloaded.deviation is None and unloaded.max_N == streamed.max_N
    assert unloaded.not_compared == 'the geometry has no loads section'


def _rated_config(tmp_path: Path, rated_N: float) -> Path:
    text = LOADS_FILE.read_text().replace('actuator_rated_force_N: 20000.0',
                                          f'actuator_rated_force_N: {rated_N}')
    assert f'actuator_rated_force_N: {rated_N}' in text
    path = tmp_path / 'rated.yaml'
    path.write_text(text)
    return path


def test_actuator_load_warns_above_the_rated_force(tmp_path):
    """A rated force below F at wheel-down: Actuator load WARN in the hold, naming both.

    Static F at s0 is 9770.7 N (9443.3 N at the stroke rate); rated 5000 N: WARN, ``force_N`` the
    static F, ``rated_force_N`` 5000.
    """
    config = _rated_config(tmp_path, 5000.0)
    static = solve_loads(GEOMETRY, LOADS, GEOMETRY.s0_mm).actuator_force_N[0]
    with probe() as p, node_process(tmp_path, {'config': str(config), 'hold_s': 30.0,
                                               'console_status': False}) as node:
        arrays = p.subscribe(DiagnosticArray, '/diagnostics')
        assert p.spin_until(lambda: any(ACTUATOR_LOAD in statuses(a) for _, a in arrays),
                            START_S), node.output()
    level, message, values = next(statuses(a)[ACTUATOR_LOAD] for _, a in arrays
                                  if ACTUATOR_LOAD in statuses(a))
    assert level == health.WARN, message
    assert message.startswith(f'actuator force {static:.1f} N (compression) above the rated '
                              '5000 N'), message
    assert float(values['force_N']) == pytest.approx(static, rel=1e-5)
    assert values['rated_force_N'] == '5000'


@pytest.mark.parametrize('section, line', [
    ('loads:\n  block: {mass_kg: -1.0}\n', 'loads.block.mass_kg: must be >= 0, got -1.0'),
    ('loads:\n  point_forces_N: {A: [1.0, 0.0]}\n', 'loads.point_forces_N.A: A is a fixed joint'),
])
def test_bad_loads_section_is_a_one_line_start_error(tmp_path, section, line):
    """A bad loads section: one `cannot start: <file>: <key>: ...` line and exit code 2."""
    base = (REPO / 'msg_configs' / 'landing_gear.yaml').read_text()
    config = tmp_path / 'bad_loads.yaml'
    config.write_text(base + section)
    with node_process(tmp_path, {'config': str(config)}) as node:
        code = node.process.wait(timeout=START_S)
        out = node.output()
    assert code == 2, out
    fatal = [text for text in out.splitlines() if 'cannot start' in text]
    assert len(fatal) == 1, out
    assert fatal[0].split('cannot start: ', 1)[1].startswith(f'{config}: {line}'), out


# The live view's arrows -------------------------------------------------------------------


def _yaw(orientation: dict[str, float]) -> float:
    return 2.0 * math.atan2(orientation.get('z', 0.0), orientation.get('w', 0.0))


@contextlib.contextmanager
def _fed_view(stop: threading.Event) -> Iterator[tuple[LiveView, dict[int, float]]]:
    """A LiveView fed samples of the stroke with their forces until ``stop`` is set."""
    view = LiveView(host='127.0.0.1', port=0, frame_id='gear_base', geometry=GEOMETRY,
                    topics=[LiveTopic('/joint_states', 'sensor_msgs/msg/JointState',
                                      message_definition('sensor_msgs/msg/JointState'))])
    view.reference_force_N = reference_force_N(GEOMETRY, LOADS)
    sent: dict[int, float] = {}
    constants = load_constants(GEOMETRY, LOADS)

    def feed() -> None:
        stamp_ns = 1_700_000_000_000_000_000
        while not stop.wait(0.005):
            s_mm = GEOMETRY.s0_mm + (0.5 * len(sent)) % (GEOMETRY.s_end_mm - GEOMETRY.s0_mm)
            solution = solve_scalar(GEOMETRY, s_mm, GEOMETRY.rate_mm_s, 0.0)
            stamp_ns += 10_000_000
            sent[stamp_ns] = s_mm
            view.update(state_si(solution), health.OK, stamp_ns, stamp_ns,
                        loads_scalar(constants, solution))

    thread = threading.Thread(target=feed, daemon=True)
    thread.start()
    try:
        yield view, sent
    finally:
        stop.set()
        thread.join()
        view.close()


def test_live_view_draws_the_reactions_and_the_actuator_force_as_arrows(tmp_path):
    """mechanism/scene, as a Foxglove client decodes it: one arrow per force, to scale.

    reaction/A, /C, /G start at their fixed joint, force/actuator at B; each points along
    its force (R from solve_loads at the scene's s; F u, u = (B - A)/|B - A|) and is
    FORCE_ARROW_LENGTH_M long per reference force (the largest of the stroke), its metadata
    fx_N and fy_N the force. The joints and links are those of the scene without loads.
    """
    stop = threading.Event()
    with _fed_view(stop) as (view, sent), \
            js_client(tmp_path, view.url, until={SCENE_TOPIC: 3}) as client:
        assert client.wait() == 0, client.stderr()
    reference = reference_force_N(GEOMETRY, LOADS)
    assert reference == pytest.approx(10982.6, abs=0.1)      # R_C at wheel-down, docs/loads.md
    scenes = client.messages(SCENE_TOPIC)
    assert len(scenes) >= 3
    for record in scenes:
        entities = {e['id']: e for e in record['message']['entities']}
        (stamp,) = {int(e['timestamp']['seconds']) * 10**9 + int(e['timestamp']['nanos'])
                    for e in entities.values()}
        s_mm = sent[stamp]
        forces = solve_loads(GEOMETRY, LOADS, s_mm, GEOMETRY.rate_mm_s)
        where = gk.solve(GEOMETRY, s_mm, 0.0)
        b = np.asarray(where.position['B'], dtype=float)
        a = np.asarray(GEOMETRY.A_mm, dtype=float)
        u = (b - a) / np.linalg.norm(b - a)
        expected = {f'reaction/{j}': (np.asarray(xy, dtype=float), forces.reaction_N[j][0],
                                      REACTION_COLOR)
                    for j, xy in zip(FIXED_JOINTS, (GEOMETRY.A_mm, GEOMETRY.C_mm,
                                                     GEOMETRY.G_mm), strict=True)}
        expected['force/actuator'] = (b, forces.actuator_force_N[0] * u, ACTUATOR_FORCE_COLOR)
        assert {f'joint/{j}' for j in FIXED_JOINTS} <= set(entities)
        for entity_id, (at_mm, force, color) in expected.items():
            (arrow,) = entities[entity_id]['arrows']
            position = arrow['pose']['position']
            assert (position['x'] * 1e3, position['y'] * 1e3) == pytest.approx(
                tuple(at_mm), abs=1e-9), entity_id
            length = arrow.get('shaftLength', 0.0) + arrow.get('headLength', 0.0)
            magnitude = float(np.hypot(*force))
            assert length == pytest.approx(FORCE_ARROW_LENGTH_M * magnitude / reference,
                                           abs=1e-9), entity_id
            yaw = _yaw(arrow['pose']['orientation'])
            assert math.remainder(yaw - math.atan2(force[1], force[0]), 2 * math.pi) == \
                pytest.approx(0.0, abs=1e-9), entity_id
            rgba = arrow['color']
            assert (rgba['r'], rgba['g'], rgba['b'], rgba['a']) == pytest.approx(color)
            meta = {kv['key']: float(kv['value']) for kv in entities[entity_id]['metadata']}
            assert (meta['fx_N'], meta['fy_N']) == pytest.approx(tuple(force), rel=1e-5)


def test_forces_only_add_entities_to_the_scene():
    """LiveView.scene with forces: the scene without them, then the arrows (appended).

    The SDK's messages are opaque, so the check is on their protobuf bytes: the entities
    without loads, unchanged, are a prefix of those with loads (repeated fields encode in
    order), and no loads at all gives the same bytes as the scene of before.
    """
    view = LiveView(host='127.0.0.1', port=0, topics=[], frame_id='gear_base',
                    geometry=GEOMETRY)
    try:
        solution = solve_scalar(GEOMETRY, GEOMETRY.s0_mm, 0.0, 0.0)
        positions = {**{j: (x * 1e-3, y * 1e-3) for j, (x, y) in zip(
            FIXED_JOINTS, (GEOMETRY.A_mm, GEOMETRY.C_mm, GEOMETRY.G_mm), strict=True)},
            **{j: tuple(xy) for j, xy in zip(gk.MOBILE_JOINTS, state_si(solution).position_m,
                                             strict=True)}}
        bare = view.scene(positions, health.OK, 5).encode()
        none = view.scene(positions, health.OK, 5, None).encode()
        loaded = view.scene(positions, health.OK, 5,
                            loads_scalar(load_constants(GEOMETRY, LOADS), solution)).encode()
    finally:
        view.close()
    assert none == bare
    assert len(loaded) > len(bare) and loaded.startswith(bare)
    for entity_id in ('reaction/A', 'reaction/C', 'reaction/G', 'force/actuator'):
        assert entity_id.encode() in loaded and entity_id.encode() not in bare


# The status, without DDS ------------------------------------------------------------------


def test_actuator_load_status_levels_and_values():
    """OK within the rating or with none, WARN above it in compression or tension."""
    ok = health.actuator_load_status(9443.29, 20000.0)
    assert (ok.name, ok.level) == ('Actuator load', health.OK)
    assert ok.message == 'actuator force 9443.3 N (compression), 47.2 % of the rated 20000 N'
    assert dict(ok.values) == {'force_N': '9443.29', 'rated_force_N': '20000'}
    warn = health.actuator_load_status(-25000.0, 20000.0)
    assert warn.level == health.WARN
    assert warn.message == ('actuator force -25000.0 N (tension) above the rated 20000 N '
                            '(125.0 % of it)')
    unrated = health.actuator_load_status(1e6, None)
    assert unrated.level == health.OK and dict(unrated.values)['rated_force_N'] == 'nan'
    assert unrated.message.endswith('no rated force set')
    assert health.actuator_load_level(20000.0, 20000.0) == health.OK
    assert health.actuator_load_level(20000.1, 20000.0) == health.WARN
