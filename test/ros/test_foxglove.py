"""The live view: the embedded Foxglove server, seen by a client nobody here wrote.

The client is test/js/live_client.js: @foxglove/ws-protocol's FoxgloveClient over the `ws`
package (Node.js), subprotocol foxglove.sdk.v1, decoding CDR with
@foxglove/rosmsg2-serialization and the scene with protobufjs from the schema the server
sends. The first tests drive :class:`LiveView` directly with CDR bytes encoded by rosbags;
the last ones run the real node (`python -m gear_kinematics.ros.node`) with the server on and
compare what the client decodes with what a DDS subscriber receives.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
import contextlib
import json
import logging
from pathlib import Path
import shutil
import signal
import socket
import subprocess
import threading
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
import pytest
from ros_harness import node_process, probe, REPO
from rosbags.typesys import get_typestore, Stores
from sensor_msgs.msg import JointState

import gear_kinematics as gk
from gear_kinematics.errors import LiveViewError
from gear_kinematics.model.topology import ALL_JOINTS, FIXED_JOINTS, LINKS, MOBILE_JOINTS
from gear_kinematics.presentation import DYAD_LEVEL_COLORS, GROUP_COLORS
from gear_kinematics.ros.live import (
    DYAD_TOPIC,
    LiveTopic,
    LiveView,
    SCENE_TOPIC,
    SDK_LOG_PERIOD_S,
    SDK_LOGGER,
    TRANSFORMS_TOPIC,
)
from gear_kinematics.wire.msgdefs import message_definition
from gear_kinematics.wire.si import JOINT_NAMES, state_si

JS_DIR = REPO / 'test' / 'js'
JS_CLIENT = JS_DIR / 'live_client.js'
GEOMETRY = gk.load_geometry()
STORE = get_typestore(Stores.ROS2_JAZZY)
DEADLINE_S = 60.0
OK, WARN, ERROR = 0, 1, 2

NODE_TYPES = {
    '/joint_states': 'sensor_msgs/msg/JointState',
    '/mechanism/joints': 'trajectory_msgs/msg/MultiDOFJointTrajectory',
    '/mechanism/markers': 'visualization_msgs/msg/MarkerArray',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
    '/gear/position': 'std_msgs/msg/String',
    '/actuator/length': 'std_msgs/msg/Float64',
}


def _nodejs() -> str:
    exe = shutil.which('node')
    if exe is None or not (JS_DIR / 'node_modules' / '@foxglove' / 'ws-protocol').is_dir():
        pytest.fail('the live-view tests need Node.js and the npm packages of test/js: '
                    'run `make setup`')
    return exe


class JsClient:
    """test/js/live_client.js in a child process, its JSON lines captured to a file."""

    def __init__(self, tmp_path: Path, url: str, until: dict[str, int] | None = None,
                 stall: bool = False, name: str = 'client') -> None:
        args = [_nodejs(), str(JS_CLIENT), url, '--timeout-s', str(DEADLINE_S)]
        for topic, count in (until or {}).items():
            args += ['--until', f'{topic}={count}']
        if stall:
            args.append('--stall')
        self.out_path = tmp_path / f'{name}.jsonl'
        self.err_path = tmp_path / f'{name}.stderr'
        with self.out_path.open('wb') as out, self.err_path.open('wb') as err:
            self.process = subprocess.Popen(args, stdout=out, stderr=err, cwd=JS_DIR)

    def records(self) -> list[dict[str, Any]]:
        lines = self.out_path.read_text().split('\n')
        return [json.loads(line) for line in lines[:-1]]  # the last one may be half written

    def messages(self, topic: str) -> list[dict[str, Any]]:
        return [r for r in self.records() if r['op'] == 'message' and r['topic'] == topic]

    def stderr(self) -> str:
        return self.err_path.read_text()

    def wait(self, timeout_s: float = DEADLINE_S + 10.0) -> int:
        return self.process.wait(timeout=timeout_s)

    def close(self) -> None:
        if self.process.poll() is None:
            self.process.kill()
            self.process.wait()


@contextlib.contextmanager
def js_client(*args: Any, **kwargs: Any) -> Iterator[JsClient]:
    client = JsClient(*args, **kwargs)
    try:
        yield client
    finally:
        client.close()


def _wait_for(condition: Callable[[], bool], timeout_s: float = DEADLINE_S,
              step: Callable[[], None] | None = None) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if condition():
            return True
        if step is None:
            time.sleep(0.01)
        else:
            step()
    return condition()


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(('127.0.0.1', 0))
        return int(sock.getsockname()[1])


def _live_topics() -> list[LiveTopic]:
    return [LiveTopic(topic, type_name, message_definition(type_name),
                      latched=(topic == '/gear/position'))
            for topic, type_name in NODE_TYPES.items()]


def _joint_states_cdr(state: Any, stamp_ns: int) -> bytes:
    types = STORE.types
    msg = types['sensor_msgs/msg/JointState'](
        header=types['std_msgs/msg/Header'](
            stamp=types['builtin_interfaces/msg/Time'](sec=stamp_ns // 10**9,
                                                       nanosec=stamp_ns % 10**9),
            frame_id='gear_base'),
        name=list(JOINT_NAMES), position=np.array(state.joint_position),
        velocity=np.array(state.joint_velocity), effort=np.array([], dtype=np.float64))
    return bytes(STORE.serialize_cdr(msg, 'sensor_msgs/msg/JointState'))


def _string_cdr(text: str) -> bytes:
    msg = STORE.types['std_msgs/msg/String'](data=text)
    return bytes(STORE.serialize_cdr(msg, 'std_msgs/msg/String'))


class Feeder:
    """Feeds a LiveView samples along the stroke, as the node does, until told to stop."""

    def __init__(self, view: LiveView, dyad_level: int = OK, period_s: float = 0.005) -> None:
        self.view = view
        self.dyad_level = dyad_level
        self.period_s = period_s
        self.sent: dict[int, tuple[float, bytes]] = {}   # stamp ns -> (s_mm, CDR)
        self.stamp_ns = 1_700_000_000_000_000_000
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def step(self) -> None:
        i = len(self.sent)
        s_mm = GEOMETRY.s0_mm + (0.05 * i) % (GEOMETRY.s_end_mm - GEOMETRY.s0_mm)
        state = state_si(gk.solve(GEOMETRY, s_mm, GEOMETRY.rate_mm_s))
        self.stamp_ns += 10_000_000  # 100 Hz of a clock of its own: stamps are exact
        data = _joint_states_cdr(state, self.stamp_ns)
        self.sent[self.stamp_ns] = (s_mm, data)
        self.view.publish('/joint_states', data, self.stamp_ns)
        self.view.update(state, self.dyad_level, self.stamp_ns)

    def _run(self) -> None:
        while not self._stop.wait(self.period_s):
            self.step()

    def __enter__(self) -> Feeder:
        self._thread.start()
        return self

    def __exit__(self, *_: object) -> None:
        self._stop.set()
        self._thread.join()


@pytest.fixture
def view() -> Iterator[LiveView]:
    live = LiveView(host='127.0.0.1', port=0, topics=_live_topics(), frame_id='gear_base',
                    geometry=GEOMETRY)
    try:
        yield live
    finally:
        live.close()


def _positions_mm(s_mm: float) -> dict[str, np.ndarray]:
    """Every joint at s by the library (Section 2.1): fixed joints from Table 2."""
    solution = gk.solve(GEOMETRY, s_mm, 0.0)
    where = {name: np.asarray(xy, dtype=float) for name, xy in
             zip(FIXED_JOINTS, (GEOMETRY.A_mm, GEOMETRY.C_mm, GEOMETRY.G_mm), strict=True)}
    for name in MOBILE_JOINTS:
        where[name] = np.asarray(solution.position[name], dtype=float)
    return where


def _stamp_ns(stamp: dict[str, Any]) -> int:
    """A builtin_interfaces/Time or google.protobuf.Timestamp decoded by the client, in ns."""
    if 'nanosec' in stamp:
        return int(stamp['sec']) * 10**9 + int(stamp['nanosec'])
    return int(stamp['seconds']) * 10**9 + int(stamp['nanos'])


def _check_scene(scene: dict[str, Any], s_mm: float) -> None:
    """One entity per link and per joint; every joint where the kinematics puts it."""
    entities = {e['id']: e for e in scene['entities']}
    assert sorted(entities) == sorted([f'link/{link.a}{link.b}' for link in LINKS]
                                      + [f'joint/{name}' for name in ALL_JOINTS])
    where = _positions_mm(s_mm)
    for name in ALL_JOINTS:
        entity = entities[f'joint/{name}']
        (sphere,) = entity['spheres']
        position = sphere['pose']['position']
        assert position['x'] * 1e3 == pytest.approx(where[name][0], abs=1e-9), name
        assert position['y'] * 1e3 == pytest.approx(where[name][1], abs=1e-9), name
        assert [t['text'] for t in entity['texts']] == [name]
    for link in LINKS:
        (line,) = entities[f'link/{link.a}{link.b}']['lines']
        ends = [(p['x'] * 1e3, p['y'] * 1e3) for p in line['points']]
        for end, name in zip(ends, (link.a, link.b), strict=True):
            assert end == pytest.approx(tuple(where[name]), abs=1e-9), (link, name)


# LiveView driven directly ----------------------------------------------------------------


def test_cdr_bytes_scene_and_time_reach_a_foxglove_client(view, tmp_path):
    """The client decodes the served CDR to what was encoded, and the scene is the kinematics.

    Every node topic is advertised as cdr/ros2msg under its ROS type name, and its schema (the
    recorder's concatenated definition) parses in @foxglove/rosmsg. Scene: one entity per
    link of topology.LINKS and per joint, the joints at gk.solve's positions (Section 2.1) at
    the s of the joint_states with the scene's stamp. The server's clock is the fed stamps.
    """
    until = {'/joint_states': 30, SCENE_TOPIC: 3, TRANSFORMS_TOPIC: 3, DYAD_TOPIC: 10}
    with js_client(tmp_path, view.url, until=until) as client, Feeder(view) as feeder:
        assert client.wait() == 0, client.stderr()
    records = client.records()
    (advertise,) = [r for r in records if r['op'] == 'advertise']
    channels = {c['topic']: c for c in advertise['channels']}
    for topic, type_name in NODE_TYPES.items():
        assert channels[topic]['encoding'] == 'cdr'
        assert channels[topic]['schemaEncoding'] == 'ros2msg'
        assert channels[topic]['schemaName'] == type_name
    assert channels[SCENE_TOPIC]['schemaName'] == 'foxglove.SceneUpdate'
    assert channels[TRANSFORMS_TOPIC]['schemaName'] == 'foxglove.FrameTransforms'

    sent = feeder.sent
    for record in client.messages('/joint_states'):
        msg = record['message']
        stamp = _stamp_ns(msg['header']['stamp'])
        assert int(record['logTimeNs']) == stamp
        s_mm, data = sent[stamp]
        state = state_si(gk.solve(GEOMETRY, s_mm, GEOMETRY.rate_mm_s))
        assert msg['name'] == list(JOINT_NAMES)
        assert msg['position'] == state.joint_position      # exact: the same bytes
        assert msg['velocity'] == state.joint_velocity
        assert msg['effort'] == []
    scenes = client.messages(SCENE_TOPIC)
    for record in scenes:
        stamps = {_stamp_ns(e['timestamp']) for e in record['message']['entities']}
        (stamp,) = stamps
        _check_scene(record['message'], sent[stamp][0])
    # Decimated to 10 Hz of the fed clock (100 Hz here): scene stamps 0.1 s apart.
    scene_stamps = [int(r['logTimeNs']) for r in scenes]
    assert all(b - a >= 100_000_000 for a, b in zip(scene_stamps[:-1], scene_stamps[1:],
                                                     strict=True))
    for record in client.messages(TRANSFORMS_TOPIC):
        transforms = record['message']['transforms']
        assert [t['childFrameId'] for t in transforms] == [f'gear_base/{n}'
                                                           for n in MOBILE_JOINTS]
        where = _positions_mm(sent[int(record['logTimeNs'])][0])
        for t in transforms:
            name = t['childFrameId'].split('/')[1]
            assert t['parentFrameId'] == 'gear_base'
            assert t['translation']['x'] * 1e3 == pytest.approx(where[name][0], abs=1e-9)
    dyad = client.messages(DYAD_TOPIC)[-1]['message']
    g = GEOMETRY
    assert dyad['gamma_min_deg'] == g.gamma_min_deg                 # Table 2: 35 deg
    assert dyad['gamma_max_deg'] == 180.0 - g.gamma_min_deg
    assert dyad['stretch_margin_mm'] == pytest.approx(g.GH_mm + g.HI_mm - dyad['d2_mm'])
    times = [int(r['timestampNs']) for r in records if r['op'] == 'time']
    assert times and set(times) <= set(sent)


@pytest.mark.parametrize('level', [OK, WARN, ERROR])
def test_dyad_coloured_by_its_diagnostic_level(view, tmp_path, level):
    """The dyad's links take the colour of its level; actuator and block keep their group's."""
    with js_client(tmp_path, view.url, until={SCENE_TOPIC: 1}) as client, \
            Feeder(view, dyad_level=level):
        assert client.wait() == 0, client.stderr()
    record = client.messages(SCENE_TOPIC)[0]
    for entity in record['message']['entities']:
        if not entity['id'].startswith('link/'):
            continue
        group = {kv['key']: kv['value'] for kv in entity['metadata']}['group']
        expected = DYAD_LEVEL_COLORS[level] if group == 'dyad' else GROUP_COLORS[group]
        color = entity['lines'][0]['color']
        assert (color['r'], color['g'], color['b'], color['a']) == pytest.approx(expected)


def test_latched_gear_position_reaches_a_late_client(view, tmp_path):
    """gear/position is published on change only: a client that joins later still gets it."""
    view.publish('/gear/position', _string_cdr('DOWN'), 1_700_000_000_000_000_000)
    with js_client(tmp_path, view.url, until={'/gear/position': 1}) as client, Feeder(view):
        assert client.wait() == 0, client.stderr()
    assert [r['message']['data'] for r in client.messages('/gear/position')] == ['DOWN']


def test_sdk_messages_go_to_the_given_log(tmp_path):
    """A client killed without closing: the SDK's message reaches ``log``, with its level."""
    records: list[tuple[int, str]] = []
    live = LiveView(host='127.0.0.1', port=0, topics=_live_topics(), frame_id='gear_base',
                    geometry=GEOMETRY, log=lambda level, text: records.append((level, text)))
    try:
        with js_client(tmp_path, live.url) as client, Feeder(live):
            assert _wait_for(lambda: len(client.messages('/joint_states')) >= 3), \
                client.stderr()
            client.process.kill()
            client.wait()
            assert _wait_for(lambda: bool(records))
    finally:
        live.close()
    level, text = records[0]
    assert text.startswith('live view: ') and '127.0.0.1' in text
    assert level >= 30  # logging.WARNING: what Python would have printed to stderr


def test_sdk_log_is_throttled():
    """A burst of SDK messages reaches the log at most once a second.

    (A client that dies with a full queue makes the SDK log one failed send per queued
    message.) The next line forwarded counts what was left out.
    """
    records: list[tuple[int, str]] = []
    live = LiveView(host='127.0.0.1', port=0, topics=_live_topics(), frame_id='gear_base',
                    geometry=GEOMETRY, log=lambda level, text: records.append((level, text)))
    sdk = logging.getLogger(SDK_LOGGER)
    try:
        start = time.monotonic()
        sent = 0
        while len(records) < 2 and time.monotonic() - start < DEADLINE_S:
            sdk.error('Error sending message to client 127.0.0.1:1: Broken pipe')
            sent += 1
        elapsed = time.monotonic() - start
    finally:
        live.close()
    assert len(records) == 2 and sent > 2
    assert len(records) <= 1 + elapsed / SDK_LOG_PERIOD_S
    assert records[1][1].endswith(f'({sent - 2} more messages of the SDK left out)')
    assert not sdk.handlers and sdk.propagate  # closed: the SDK's logger as it was


def test_only_the_sdk_subprotocol_is_accepted(view, tmp_path):
    """The server accepts foxglove.sdk.v1 only, as foxglove-sdk 0.30 does.

    A client offering only the older foxglove.websocket.v1 (Foxglove Studio 1.x, Lichtblick
    before it added the new name) is refused at the handshake, HTTP 400.
    """
    args = [_nodejs(), str(JS_CLIENT), view.url, '--subprotocol', 'foxglove.websocket.v1',
            '--timeout-s', str(DEADLINE_S)]
    result = subprocess.run(args, cwd=JS_DIR, capture_output=True, text=True,
                            timeout=DEADLINE_S + 10)
    assert result.returncode == 1
    assert '400' in result.stderr, result.stderr
    assert result.stdout == ''


def test_port_in_use_is_one_clear_error(tmp_path):
    """A port someone else holds: LiveViewError naming host, port and the reason."""
    with socket.socket() as holder:
        holder.bind(('127.0.0.1', 0))
        holder.listen()
        port = holder.getsockname()[1]
        with pytest.raises(LiveViewError) as raised:
            LiveView(host='127.0.0.1', port=port, topics=_live_topics(), frame_id='gear_base',
                     geometry=GEOMETRY)
    text = str(raised.value)
    assert f'127.0.0.1:{port}' in text and 'in use' in text and '\n' not in text


def test_a_client_that_never_reads_neither_blocks_nor_starves_the_others(view, tmp_path):
    """A hung client loses messages; publishing goes on and a reading client keeps up.

    The stalled client subscribes to everything and then never reads its socket again, so
    the kernel buffers and the SDK's queue for it fill up. 20 000 messages of 10 kB
    (200 MB, far beyond any buffer) must all be handed over, and a second client must still
    receive messages published after them.
    """
    payload = b'\x00\x01\x00\x00' + bytes(10_000)
    with js_client(tmp_path, view.url, stall=True, name='stalled') as stalled:
        assert _wait_for(lambda: any(r['op'] == 'stalled' for r in stalled.records())), \
            stalled.stderr()
        stamp = 1_700_000_000_000_000_000
        done = threading.Event()

        def flood() -> None:
            for i in range(20_000):
                view.publish('/mechanism/markers', payload, stamp + i)
            done.set()

        threading.Thread(target=flood, daemon=True).start()
        assert done.wait(DEADLINE_S), 'publish blocked behind a client that does not read'
        assert stalled.process.poll() is None  # it is still connected, only not reading
        with js_client(tmp_path, view.url, until={'/joint_states': 5}, name='reader') as reader, \
                Feeder(view):
            assert reader.wait() == 0, reader.stderr()


def _panels(tree: Any) -> list[str]:
    if isinstance(tree, str):
        return [tree]
    return _panels(tree['first']) + _panels(tree['second'])


def test_layout_refers_to_what_the_server_serves(view, tmp_path):
    """msg_configs/foxglove_layout.json: 3D, the mu_H and margin plots, gear position, diagnostics.

    Every panel of the layout tree is configured, and every topic and field it reads is one
    the live view serves (checked on the messages a client receives, not on our own lists).
    """
    layout = json.loads((REPO / 'msg_configs' / 'foxglove_layout.json').read_text())
    panels = _panels(layout['layout'])
    assert sorted(panels) == sorted(layout['configById'])
    kinds = {panel.split('!')[0] for panel in panels}
    assert kinds == {'3D', 'Plot', 'Indicator', 'DiagnosticSummary'}
    view.publish('/gear/position', _string_cdr('DOWN'), 1_700_000_000_000_000_000)
    until = {DYAD_TOPIC: 1, '/gear/position': 1, SCENE_TOPIC: 1}
    with js_client(tmp_path, view.url, until=until) as client, Feeder(view, dyad_level=WARN):
        assert client.wait() == 0, client.stderr()
    latest = {r['topic']: r['message'] for r in client.records() if r['op'] == 'message'}
    config = layout['configById']
    (three_d,) = [config[p] for p in panels if p.startswith('3D!')]
    assert three_d['topics'][SCENE_TOPIC]['visible'] is True
    assert three_d['followTf'] == latest[SCENE_TOPIC]['entities'][0]['frameId']
    paths = [path['value'] for p in panels if p.startswith('Plot!')
             for path in config[p]['paths']]
    paths += [config[p]['path'] for p in panels if p.startswith('Indicator!')]
    fields = set()
    for path in paths:
        if path.lstrip('-').replace('.', '').isdigit():
            continue  # a reference line: the dead centres at 0 and 180 deg
        topic, field = path.split('.', 1)
        assert field in latest[topic], path
        fields.add(field)
    assert {'mu_H_deg', 'gamma_min_deg', 'gamma_max_deg', 'stretch_margin_mm',
            'fold_margin_mm', 'data'} <= fields
    assert [config[p]['topicToRender'] for p in panels
            if p.startswith('DiagnosticSummary!')] == ['/diagnostics']


# The real node ------------------------------------------------------------------------------


def _stamp_key(stamp: Any) -> int:
    return int(stamp.sec) * 10**9 + int(stamp.nanosec)


def test_node_serves_what_dds_receives(tmp_path):
    """The node with foxglove_port: joint_states as decoded by the client equal DDS's.

    The client subscribes to every advertised channel; it must receive joint_states,
    mechanism/scene and /diagnostics. At every stamp both received, the decoded joint_states
    equal the DDS message field by field (names, positions, velocities: the same bytes), and
    each scene sits where gk.solve puts the joints at that stamp's s.
    """
    port = _free_port()
    params = {'foxglove_port': port, 'rate_hz': 50.0, 'hold_s': 0.5}
    with probe() as p, node_process(tmp_path, params) as node:
        js = p.subscribe(JointState, 'joint_states')
        assert p.spin_until(lambda: len(js) > 0, DEADLINE_S), node.output()
        until = {'/joint_states': 60, SCENE_TOPIC: 5, '/diagnostics': 2}
        with js_client(tmp_path, f'ws://127.0.0.1:{port}', until=until) as client:
            assert _wait_for(lambda: client.process.poll() is not None,
                             step=lambda: p.spin_for(0.05)), client.stderr()
            assert client.wait() == 0, client.stderr()
        # The probe's DDS copy of the client's last joint_states, waited for by content.
        client_stamps = [_stamp_ns(r['message']['header']['stamp'])
                         for r in client.messages('/joint_states')]
        assert p.spin_until(lambda: client_stamps[-1] in {_stamp_key(m.header.stamp)
                                                          for _, m in js}, DEADLINE_S)
        assert node.alive(), node.output()
    (advertise,) = [r for r in client.records() if r['op'] == 'advertise']
    advertised = {c['topic'] for c in advertise['channels']}
    assert set(NODE_TYPES) <= advertised, advertised
    assert {SCENE_TOPIC, TRANSFORMS_TOPIC}.issubset(advertised)

    dds = {_stamp_key(msg.header.stamp): msg for _, msg in js}
    matched = 0
    for record in client.messages('/joint_states'):
        msg = record['message']
        stamp = _stamp_ns(msg['header']['stamp'])
        if stamp not in dds:
            continue
        expected = dds[stamp]
        assert msg['header']['frame_id'] == expected.header.frame_id
        assert msg['name'] == list(expected.name)
        assert msg['position'] == list(expected.position)
        assert msg['velocity'] == list(expected.velocity)
        matched += 1
    assert matched >= 50, matched
    s_by_stamp = {stamp: msg.position[0] * 1e3 for stamp, msg in dds.items()}
    checked = 0
    for record in client.messages(SCENE_TOPIC):
        (stamp,) = {_stamp_ns(e['timestamp']) for e in record['message']['entities']}
        if stamp in s_by_stamp:
            _check_scene(record['message'], s_by_stamp[stamp])
            checked += 1
    assert checked >= 3, checked
    names = {status['name'] for r in client.messages('/diagnostics')
             for status in r['message']['status']}
    assert 'gear_kinematics: Guiding dyad' in names


def test_killing_the_client_leaves_the_node_running(tmp_path):
    """SIGKILL of a subscribed client mid-stream: the node goes on publishing over DDS."""
    port = _free_port()
    with probe() as p, node_process(tmp_path, {'foxglove_port': port, 'loop': True}) as node:
        js = p.subscribe(JointState, 'joint_states')
        # The server listens before the node's first sample: wait for that, then connect.
        assert p.spin_until(lambda: len(js) > 0, DEADLINE_S), node.output()
        with js_client(tmp_path, f'ws://127.0.0.1:{port}') as client:
            assert _wait_for(lambda: len(client.messages('/joint_states')) >= 10,
                             step=lambda: p.spin_for(0.05)), client.stderr() + node.output()
            client.process.send_signal(signal.SIGKILL)
            client.wait()
        after = len(js)
        assert p.spin_until(lambda: len(js) >= after + 20, DEADLINE_S), node.output()
        assert node.alive()
        # And a new client is served as before.
        with js_client(tmp_path, f'ws://127.0.0.1:{port}', until={'/joint_states': 5},
                       name='second') as second:
            assert second.wait() == 0, second.stderr()
        code, _ = node.stop()
    assert code == 0, node.output()


def test_port_in_use_one_log_line_and_the_node_goes_on(tmp_path):
    """foxglove_port taken: exactly one log line naming it, and the node publishes anyway."""
    with socket.socket() as holder:
        holder.bind(('127.0.0.1', 0))
        holder.listen()
        port = holder.getsockname()[1]
        with probe() as p, node_process(tmp_path, {'foxglove_port': port}) as node:
            diagnostics = p.subscribe(DiagnosticArray, '/diagnostics')
            js = p.subscribe(JointState, 'joint_states')
            assert p.spin_until(lambda: len(js) >= 20 and diagnostics, DEADLINE_S), \
                node.output()
            assert node.alive()
            code, _ = node.stop()
    assert code == 0
    lines = [line for line in node.output().splitlines() if str(port) in line]
    assert len(lines) == 1, node.output()
    assert 'live view' in lines[0] and 'in use' in lines[0]


@pytest.mark.parametrize('params', [{}, {'foxglove_port': 0}, {'foxglove_port': "''"}])
def test_server_off_by_default(tmp_path, params):
    """Without foxglove_port (the `ros2 run` default), or 0, or empty: no live view."""
    with probe() as p, node_process(tmp_path, params) as node:
        js = p.subscribe(JointState, 'joint_states')
        assert p.spin_until(lambda: len(js) >= 5, DEADLINE_S), node.output()
        code, _ = node.stop()
    assert code == 0
    assert 'live view' not in node.output()


@pytest.mark.parametrize('port', ['70000', 'abc', 'true'])
def test_bad_port_is_a_start_error(tmp_path, port):
    """foxglove_port not a port: one line naming the parameter, exit status 2."""
    with node_process(tmp_path, {'foxglove_port': port}) as node:
        code = node.process.wait(timeout=DEADLINE_S)
    assert code == 2, node.output()
    lines = node.output().strip().splitlines()
    assert len(lines) == 1 and 'foxglove_port' in lines[0], lines
