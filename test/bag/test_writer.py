"""The recorder writes bags that independent readers accept, survives kills, and never raises.

Every bag here is a real file read back by readers that share no code with the writer:
rosbags' AnyReader (strict CDR, checks the RIHS01 hash against the schema text),
mcap's streaming and indexed readers with mcap_ros2's decoder, and rclpy's own
deserializer. The format rules come from rosbag2 Jazzy (rosbag2_cpp's
LocalMessageDefinitionSource, rosbag2_storage's yaml.hpp and qos.cpp, rosbag2_storage_mcap).
"""

import importlib
import json
import logging
import math
import os
from pathlib import Path
import signal
import subprocess
import sys
import threading
import time

from builtin_interfaces.msg import Duration, Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, Quaternion, Transform, Twist, Vector3
from mcap.reader import make_reader
from mcap.records import Channel, Footer, Message
from mcap.stream_reader import StreamReader
from mcap.writer import Writer as McapWriter
from mcap_ros2.decoder import DecoderFactory
import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import Reader as Rosbag2Reader
from sensor_msgs.msg import JointState
from std_msgs.msg import ColorRGBA, Float64, String
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint
from visualization_msgs.msg import Marker, MarkerArray
import yaml

from gear_kinematics.bag import metadata
from gear_kinematics.bag.recover import recover
from gear_kinematics.bag.writer import Attachment, Recorder, TopicSpec
from gear_kinematics.errors import RecorderError
from gear_kinematics.wire.msgdefs import message_definition

HERE = Path(__file__).resolve().parent
VENV_BIN = Path(sys.executable).parent
CLI = VENV_BIN / 'gear-kinematics'
T0_NS = 1_760_000_000_000_000_000
JOINTS = 'ABCDEFG'  # the seven mobile joints

LATCHED = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                     reliability=ReliabilityPolicy.RELIABLE)
TOPICS = [
    TopicSpec('actuator/length', 'std_msgs/msg/Float64'),
    TopicSpec('joint_states', 'sensor_msgs/msg/JointState'),
    TopicSpec('mechanism/joints', 'trajectory_msgs/msg/MultiDOFJointTrajectory'),
    TopicSpec('mechanism/markers', 'visualization_msgs/msg/MarkerArray'),
    TopicSpec('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray'),
    TopicSpec('gear/position', 'std_msgs/msg/String', LATCHED),
]


# --- messages with content in every field kind ------------------------------------------

def _stamp(k):
    return Time(sec=1_760_000_000 + k // 1000, nanosec=(k % 1000) * 1_000_000)


def joint_state(k):
    msg = JointState()
    msg.header.stamp = _stamp(k)
    msg.header.frame_id = 'gear_base'
    msg.name = [f'joint_{c}' for c in JOINTS]
    msg.position = [0.1 * i + 1e-3 * k for i in range(7)]
    msg.velocity = [-0.01 * i * k for i in range(7)]
    # Empty effort is what made rclpy's CDR 4 bytes too long; also record a filled one.
    msg.effort = [] if k % 2 == 0 else [float(i) for i in range(7)]
    return msg


def trajectory(k):
    point = MultiDOFJointTrajectoryPoint()
    for i in range(7):
        angle = 0.01 * k + 0.1 * i
        point.transforms.append(Transform(
            translation=Vector3(x=0.1 * i, y=0.0, z=-0.05 * i),
            rotation=Quaternion(x=0.0, y=math.sin(angle / 2), z=0.0, w=math.cos(angle / 2))))
        point.velocities.append(Twist(linear=Vector3(x=0.01 * i), angular=Vector3(y=0.2 * i)))
    point.time_from_start = Duration(sec=k // 1000, nanosec=(k % 1000) * 1_000_000)
    msg = MultiDOFJointTrajectory()
    msg.header.stamp = _stamp(k)
    msg.header.frame_id = 'gear_base'
    msg.joint_names = list(JOINTS)
    msg.points = [point]
    return msg


def markers(k):
    array = MarkerArray()
    for i in range(5):
        marker = Marker()
        marker.header.stamp = _stamp(k)
        marker.header.frame_id = 'gear_base'
        marker.ns = 'links'
        marker.id = i
        marker.type = Marker.LINE_STRIP
        marker.pose.orientation.w = 1.0
        marker.scale.x = 0.01
        marker.color = ColorRGBA(r=1.0, g=0.5 * i / 5, b=0.0, a=1.0)
        marker.points = [Point(x=0.1 * j, y=0.01 * k, z=0.05 * j) for j in range(i + 2)]
        marker.lifetime = Duration(sec=0, nanosec=200_000_000)
        array.markers.append(marker)
    text = Marker()
    text.header.frame_id = 'gear_base'
    text.ns = 'labels'
    text.id = 100
    text.type = Marker.TEXT_VIEW_FACING
    text.text = f'mu_H = {47.3 + k:.1f} deg, Höhe'
    text.pose.position.z = 0.3
    text.pose.orientation.w = 1.0
    text.scale.z = 0.05
    text.color = ColorRGBA(r=1.0, g=1.0, b=1.0, a=1.0)
    text.texture.format = 'png'
    text.texture.data = bytes(range(7 + k % 5))  # uint8[]: array.array in rclpy
    text.mesh_file.filename = 'gear.stl'
    text.mesh_file.data = b'solid gear\n'
    array.markers.append(text)
    return array


def diagnostics(k):
    dyad = DiagnosticStatus(level=DiagnosticStatus.WARN, name='gear_kinematics: Guiding dyad',
                            message='transmission angle low', hardware_id='left_main_gear')
    dyad.values = [KeyValue(key='mu_H_rad', value=f'{0.72 + 1e-3 * k:.6g}'),
                   KeyValue(key='gamma_min_rad', value='0.698132'),
                   KeyValue(key='d2_m', value='0.5123')]
    recorder = DiagnosticStatus(level=DiagnosticStatus.OK, name='gear_kinematics: recorder',
                                message='')
    msg = DiagnosticArray()
    msg.header.stamp = _stamp(k)
    msg.status = [dyad, recorder]
    return msg


def length(k):
    return Float64(data=0.4125 + 1e-6 * k)


def position(k):
    return String(data=('down and locked', 'in transit', 'up and locked')[k % 3])


MAKERS = {'actuator/length': length, 'joint_states': joint_state,
          'mechanism/joints': trajectory, 'mechanism/markers': markers,
          '/diagnostics': diagnostics, 'gear/position': position}
TYPES = {spec.name: spec.type_name for spec in TOPICS}


def message_class(type_name):
    package, _, name = type_name.split('/')
    return getattr(importlib.import_module(f'{package}.msg'), name)


def record(directory, count=6, **options):
    """Write ``count`` messages per topic, 1 ms apart; return them by topic."""
    sent = {name: [] for name in MAKERS}
    with Recorder(directory, topics=TOPICS, **options) as recorder:
        assert recorder.error is None
        for k in range(count):
            for name, make in MAKERS.items():
                msg = make(k)
                assert recorder.write(name, msg, T0_NS + k * 1_000_000 + len(sent[name]))
                sent[name].append(msg)
    assert recorder.error is None
    return recorder, sent


def assert_same(expected, got, where='msg'):
    """Compare an rclpy message field by field with a decoded one (rosbags or mcap_ros2)."""
    for field, kind in expected.get_fields_and_field_types().items():
        want, have = getattr(expected, field), getattr(got, field)
        at = f'{where}.{field}'
        if hasattr(want, 'get_fields_and_field_types'):
            assert_same(want, have, at)
        elif kind.startswith('sequence<') and '/' in kind:
            assert len(want) == len(have), at
            for i, (w, h) in enumerate(zip(want, have, strict=True)):
                assert_same(w, h, f'{at}[{i}]')
        elif kind == 'octet':
            assert _byte(want) == _byte(have), at
        elif kind.startswith(('sequence<', 'array<')) or '[' in kind:
            assert _as_list(want) == _as_list(have), at
        elif kind == 'float':  # float32: rclpy keeps the Python float it was given
            assert np.float32(want) == np.float32(have), at
        else:
            assert want == have, f'{at}: {want!r} != {have!r}'


def _byte(value):
    return value[0] if isinstance(value, bytes) else int(value) & 0xFF  # rosbags: signed


def _as_list(values):
    if isinstance(values, (bytes, bytearray)):  # mcap_ros2 decodes uint8[] as bytes
        return list(values)
    return np.asarray(values).tolist()


@pytest.fixture
def strict(recwarn, caplog):
    """Fail on any warning or logged warning while reading back."""
    caplog.set_level(logging.WARNING)
    yield
    assert [str(w.message) for w in recwarn] == []
    assert [r.getMessage() for r in caplog.records] == []


def stream_messages(path):
    """Messages the streaming reader gets from a (possibly cut) file, by topic, in order."""
    topics, out = {}, []
    with open(path, 'rb') as stream:
        try:
            for record_ in StreamReader(stream, validate_crcs=True).records:
                if isinstance(record_, Channel):
                    topics[record_.id] = record_.topic
                elif isinstance(record_, Message):
                    out.append((topics[record_.channel_id], record_))
        except Exception:  # the cut: everything before it is what a reader can have
            pass
    return out


# --- the format ---------------------------------------------------------------------------

def test_round_trip_every_type_through_rosbags_and_mcap_ros2(tmp_path, strict):
    """Each message type comes back field for field from two independent readers."""
    bag = tmp_path / 'bag'
    _, sent = record(bag)
    got = {name: [] for name in MAKERS}
    with AnyReader([bag]) as reader:
        for connection, _, raw in reader.messages():
            got[connection.topic].append(reader.deserialize(raw, connection.msgtype))
    for name, messages in sent.items():
        assert len(got[name]) == len(messages), name
        for i, (want, have) in enumerate(zip(messages, got[name], strict=True)):
            assert_same(want, have, f'{name}[{i}]')

    decoded = {name: [] for name in MAKERS}
    with open(bag / 'bag_0.mcap', 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for _, channel, _, msg in reader.iter_decoded_messages(log_time_order=True):
            decoded[channel.topic].append(msg)
    for name, messages in sent.items():
        for i, (want, have) in enumerate(zip(messages, decoded[name], strict=True)):
            assert_same(want, have, f'{name}[{i}]')


def test_cdr_is_exactly_as_long_as_its_content(tmp_path):
    """No stray bytes: rclpy reads every record back, and re-serializing changes nothing."""
    bag = tmp_path / 'bag'
    _, sent = record(bag, count=4)
    with AnyReader([bag]) as reader:
        by_topic = {name: [] for name in MAKERS}
        for connection, _, raw in reader.messages():
            by_topic[connection.topic].append((connection.msgtype, raw))
        for name, records in by_topic.items():
            for (type_name, raw), want in zip(records, sent[name], strict=True):
                # Strict: the CDR ends where the content ends (rosbags allows 3 more bytes).
                store = reader.typestore
                again = store.serialize_cdr(store.deserialize_cdr(raw, type_name), type_name)
                assert bytes(again) == raw, name
                assert_same(want, deserialize_message(raw, message_class(type_name)), name)
                # rclpy's own bytes hold the same content; only their length (and the
                # uninitialised padding) was wrong.
                theirs = bytes(serialize_message(want))
                assert len(theirs) >= len(raw)


def test_rclpy_serialize_message_appends_stray_bytes_and_raw_bytes_are_written_as_given(
        tmp_path):
    """The finding: rclpy's JointState CDR with an empty sequence is 4 bytes too long.

    So the recorder serializes objects itself, exactly; raw CDR given to write() is recorded
    unchanged (the caller owns its length).
    """
    msg = joint_state(0)  # effort = []
    raw = bytes(serialize_message(msg))
    with AnyReader([_bag_of(tmp_path / 'a', 'joint_states', msg)]) as reader:
        (connection, _, ours), = reader.messages()
        exact = len(ours)
        with pytest.raises(Exception, match='size mismatch'):
            reader.typestore.deserialize_cdr(raw, connection.msgtype)
    assert len(raw) == exact + 4  # the rmw's estimate, not the serialized length
    # Exact bytes, as a memoryview of a buffer the caller then reuses: recorded as they were.
    buffer = bytearray(ours)
    with AnyReader([_bag_of(tmp_path / 'b', 'joint_states', memoryview(buffer))]) as reader:
        buffer[:] = bytes(len(buffer))
        (connection, _, recorded), = reader.messages()
        assert recorded == ours
        assert_same(msg, reader.deserialize(recorded, connection.msgtype))
    # The too-long bytes too: written unchanged, not cut (mcap's reader returns them whole).
    with open(_bag_of(tmp_path / 'c', 'joint_states', raw) / 'c_0.mcap', 'rb') as stream:
        (_, _, message), = make_reader(stream).iter_messages()
    assert message.data == raw
    # Bytes without a CDR encapsulation header are refused, counted and named.
    with Recorder(tmp_path / 'd', topics=[TOPICS[1]]) as recorder:
        assert recorder.write('joint_states', b'\xff\xff\x00\x00', T0_NS) is False
    assert 'not CDR' in recorder.error and recorder.stats.dropped == 1


def _bag_of(directory, topic, message):
    with Recorder(directory, topics=[t for t in TOPICS if t.name == topic]) as recorder:
        assert recorder.write(topic, message, T0_NS)
    assert recorder.error is None
    return directory


def test_schema_is_rosbag2s_complete_definition():
    """The schema text is the .msg file, then each dependency behind 80 '=' and 'MSG: '."""
    def msg_text(package, name):
        return (Path(sys.prefix) / 'share' / package / 'msg' / f'{name}.msg').read_text()

    rule = '\n' + '=' * 80 + '\n'
    expected = (msg_text('sensor_msgs', 'JointState')
                + rule + 'MSG: std_msgs/Header\n' + msg_text('std_msgs', 'Header')
                + rule + 'MSG: builtin_interfaces/Time\n' + msg_text('builtin_interfaces', 'Time'))
    assert message_definition('sensor_msgs/msg/JointState') == expected
    # MarkerArray: depth first, each dependency once, in sorted order per level.
    sections = [line[5:] for line in
                message_definition('visualization_msgs/msg/MarkerArray').splitlines()
                if line.startswith('MSG: ')]
    assert sections == [
        'visualization_msgs/Marker', 'builtin_interfaces/Duration', 'geometry_msgs/Point',
        'geometry_msgs/Pose', 'geometry_msgs/Quaternion', 'geometry_msgs/Vector3',
        'sensor_msgs/CompressedImage', 'std_msgs/Header', 'builtin_interfaces/Time',
        'std_msgs/ColorRGBA', 'visualization_msgs/MeshFile', 'visualization_msgs/UVCoordinate']


def test_metadata_and_mcap_records_are_what_rosbag2_jazzy_writes(tmp_path, strict):
    """metadata.yaml (version 9) matches the file; profile, encodings, QoS, hashes, chunks."""
    bag = tmp_path / 'bag'
    recorder, sent = record(bag, count=5)
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert list(info) == ['version', 'storage_identifier', 'duration', 'starting_time',
                          'message_count', 'topics_with_message_count', 'compression_format',
                          'compression_mode', 'relative_file_paths', 'files', 'custom_data',
                          'ros_distro']
    assert info['version'] == 9 and info['storage_identifier'] == 'mcap'
    assert info['ros_distro'] == 'jazzy' and info['custom_data'] is None
    assert info['compression_format'] == '' and info['compression_mode'] == ''
    assert info['relative_file_paths'] == ['bag_0.mcap']
    total = sum(len(m) for m in sent.values())
    assert info['message_count'] == total == sum(recorder.stats.written.values())
    assert info['starting_time']['nanoseconds_since_epoch'] == T0_NS
    last = T0_NS + 4 * 1_000_000 + 4
    assert info['duration']['nanoseconds'] == last - T0_NS
    assert info['files'] == [{'path': 'bag_0.mcap',
                              'starting_time': {'nanoseconds_since_epoch': T0_NS},
                              'duration': {'nanoseconds': last - T0_NS},
                              'message_count': total}]
    topics = {t['topic_metadata']['name']: t for t in info['topics_with_message_count']}
    assert list(topics) == [spec.name for spec in TOPICS]
    for spec in TOPICS:
        meta = topics[spec.name]['topic_metadata']
        assert topics[spec.name]['message_count'] == len(sent[spec.name])
        assert meta['type'] == spec.type_name and meta['serialization_format'] == 'cdr'
        hashes = json.loads((Path(sys.prefix) / 'share' / spec.type_name.split('/')[0] / 'msg'
                             / f'{spec.type_name.split("/")[2]}.json').read_text())
        assert meta['type_description_hash'] == hashes['type_hashes'][0]['hash_string']
        (qos,) = meta['offered_qos_profiles']
        assert set(qos) == {'history', 'depth', 'reliability', 'durability', 'deadline',
                            'lifespan', 'liveliness', 'liveliness_lease_duration',
                            'avoid_ros_namespace_conventions'}
        assert qos['deadline'] == {'sec': 9223372036, 'nsec': 854775807}  # infinite
    latched = topics['gear/position']['topic_metadata']['offered_qos_profiles'][0]
    assert (latched['durability'], latched['depth']) == ('transient_local', 1)
    assert topics['joint_states']['topic_metadata']['offered_qos_profiles'][0][
        'durability'] == 'volatile'

    with open(bag / 'bag_0.mcap', 'rb') as stream:
        reader = make_reader(stream)
        assert reader.get_header().profile == 'ros2'
        summary = reader.get_summary()
        assert summary.statistics.message_count == total
        assert {s.encoding for s in summary.schemas.values()} == {'ros2msg'}
        assert {c.message_encoding for c in summary.channels.values()} == {'cdr'}
        assert summary.chunk_indexes and {c.compression for c in summary.chunk_indexes} == {
            'zstd'}
        for channel in summary.channels.values():
            meta = topics[channel.topic]['topic_metadata']
            assert yaml.safe_load(channel.metadata['offered_qos_profiles']) == meta[
                'offered_qos_profiles']
            assert channel.metadata['topic_type_hash'] == meta['type_description_hash']
        for schema in summary.schemas.values():
            assert schema.data.decode() == message_definition(schema.name)
        (record_,) = [m for m in reader.iter_metadata() if m.name == 'rosbag2'][-1:]
        inner = yaml.safe_load(record_.metadata['serialized_metadata'])
        assert inner['version'] == 9 and inner['message_count'] == total

    with Rosbag2Reader(bag) as reader:  # rosbags' own metadata checks
        assert reader.message_count == total
        assert {c.topic: c.msgcount for c in reader.connections} == {
            name: len(m) for name, m in sent.items()}
        assert sum(1 for _ in reader.messages()) == total  # QoS in file == QoS in yaml


def test_lz4_chunks_read_back(tmp_path, strict):
    """lz4 is the other chunk compression rosbag2's MCAP plugin reads."""
    bag = tmp_path / 'bag'
    _, sent = record(bag, count=3, compression='lz4')
    with open(bag / 'bag_0.mcap', 'rb') as stream:
        summary = make_reader(stream).get_summary()
        assert {c.compression for c in summary.chunk_indexes} == {'lz4'}
    with AnyReader([bag]) as reader:
        assert sum(1 for _ in reader.messages()) == sum(len(m) for m in sent.values())


# --- splitting -------------------------------------------------------------------------------

GEOMETRY = Attachment('landing_gear.yaml', 'application/yaml', b'joints: {A: [0, 0]}\n', T0_NS)
CUSTOM = {'gear_kinematics.version': '0.1.0', 'rig': 'left main gear'}


def _bag_info(bag):
    return yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']


def _file_records(path):
    """An indexed file's messages (topic, log time, sequence, data) in file order, and more.

    Read through the summary (mcap's SeekingReader): a file that is not complete fails here.
    """
    with open(path, 'rb') as stream:
        reader = make_reader(stream)
        assert reader.get_header().profile == 'ros2'
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None, path
        messages = [(c.topic, m.log_time, m.sequence, m.data)
                    for _, c, m in reader.iter_messages(log_time_order=False)]
        attachments = {a.name: a.data for a in reader.iter_attachments()}
        records = [yaml.safe_load(m.metadata['serialized_metadata'])
                   for m in reader.iter_metadata() if m.name == 'rosbag2']
    with open(path, 'rb') as stream:
        (footer,) = [r for r in StreamReader(stream).records if isinstance(r, Footer)]
    return messages, summary, attachments, records, footer.summary_start


def _assert_self_described(path, messages, summary, attachments, records):
    """The file alone: every schema and channel (with its QoS), the geometry, custom_data."""
    assert summary.statistics.message_count == len(messages)
    assert sorted(c.topic for c in summary.channels.values()) == sorted(TYPES)
    for channel in summary.channels.values():
        assert metadata.QOS_KEY in channel.metadata and metadata.TYPE_HASH_KEY in channel.metadata
        schema = summary.schemas[channel.schema_id]
        assert schema.name == TYPES[channel.topic]
        assert schema.data.decode() == message_definition(schema.name)
    assert attachments == {GEOMETRY.name: GEOMETRY.data}
    assert len(records) == 2 and all(r['custom_data'] == CUSTOM for r in records)
    own = records[-1]  # written as the file was finished: the file's own
    assert own['relative_file_paths'] == [path.name]
    assert own['message_count'] == len(messages)
    assert {t['topic_metadata']['name']: t['message_count'] for t in
            own['topics_with_message_count']} == {
        name: sum(1 for m in messages if m[0] == name) for name in TYPES}


def _assert_one_recording(bag, files, sent):
    """The files in order hold what was sent, each message once; metadata.yaml says so."""
    info = _bag_info(bag)
    assert info['relative_file_paths'] == [f'{bag.name}_{n}.mcap' for n in range(len(files))]
    joined = [m for messages in files for m in messages]
    assert [(t, log_ns, data) for t, log_ns, _, data in joined] == sent
    for name in TYPES:  # the sequence counts every write: no gap, no repeat at a boundary
        sequences = [seq for t, _, seq, _ in joined if t == name]
        assert sequences == list(range(1, len(sequences) + 1)), name
    for entry, messages in zip(info['files'], files, strict=True):
        times = [log_ns for _, log_ns, _, _ in messages]
        assert entry['message_count'] == len(messages) > 0
        assert entry['starting_time']['nanoseconds_since_epoch'] == min(times)
        assert entry['duration']['nanoseconds'] == max(times) - min(times)
    assert info['message_count'] == len(sent) and info['custom_data'] == CUSTOM
    with Rosbag2Reader(bag) as reader:  # the whole bag, as rosbags reads a split one
        assert reader.message_count == len(sent)
        assert sorted((c.topic, t, bytes(d)) for c, t, d in reader.messages()) == sorted(sent)


def _write_tick(recorder, k, log_ns, sent):
    for name, make in MAKERS.items():
        data = bytes(recorder._topics[name].encode(make(k)))  # the CDR the recorder writes
        assert recorder.write(name, data, log_ns)
        sent.append((name, log_ns, data))


def test_split_by_duration_each_file_complete_and_self_described(tmp_path, strict):
    """max_bag_duration_s: a message logged more than the duration after the file's first.

    rosbag2's rule (now - file start > max): ticks 10 ms apart and 0.5 s make files of 51
    ticks, the message at exactly 0.5 s staying. Each file reads alone through its summary
    with every schema, channel and QoS, the attachment and custom_data; together they are
    the recording, each message once; rosbags reads the whole bag.
    """
    bag = tmp_path / 'bag'
    sent: list = []
    with Recorder(bag, topics=TOPICS, custom_data=CUSTOM, attachments=[GEOMETRY],
                  max_bag_duration_s=0.5) as recorder:
        for k in range(300):
            _write_tick(recorder, k, T0_NS + k * 10_000_000, sent)
    assert recorder.error is None and recorder.stats.files == 6
    files = []
    for n in range(6):
        path = bag / f'bag_{n}.mcap'
        messages, summary, attachments, records, _ = _file_records(path)
        _assert_self_described(path, messages, summary, attachments, records)
        ticks = sorted({(log_ns - T0_NS) // 10_000_000 for _, log_ns, _, _ in messages})
        assert ticks == list(range(51 * n, min(51 * n + 51, 300))), n
        files.append(messages)
    assert sorted(p.name for p in bag.iterdir()) == [
        'bag_0.mcap', 'bag_1.mcap', 'bag_2.mcap', 'bag_3.mcap', 'bag_4.mcap', 'bag_5.mcap',
        'metadata.yaml']
    _assert_one_recording(bag, files, sent)
    assert recorder.file_path == bag / 'bag_5.mcap'


def test_split_by_size_at_the_first_message_after_the_limit(tmp_path, strict):
    """max_bag_size_bytes: a file is finished at the first message after it reached the size.

    The size is the file's on disk, which grows as chunks are written (rosbag2's MCAP plugin
    counts it alike); the writer looks at it after each batch it takes, so a file's data ends
    within about a batch and a chunk past the limit. Its summary comes on top.
    """
    bag = tmp_path / 'bag'
    limit = 60_000
    sent: list = []
    with Recorder(bag, topics=TOPICS, custom_data=CUSTOM, attachments=[GEOMETRY],
                  chunk_size_bytes=4096, max_bag_size_bytes=limit) as recorder:
        for k in range(200):
            _write_tick(recorder, k, T0_NS + k * 1_000_000, sent)
            if k % 2:  # a batch of two ticks (about 7 kB of CDR) at a time
                deadline = time.monotonic() + 60.0
                while recorder.stats.queued and time.monotonic() < deadline:
                    time.sleep(0.001)
    assert recorder.error is None
    count = recorder.stats.files
    assert count >= 3
    files = []
    for n in range(count):
        path = bag / f'bag_{n}.mcap'
        messages, summary, attachments, records, data_end = _file_records(path)
        _assert_self_described(path, messages, summary, attachments, records)
        if n < count - 1:
            assert limit <= data_end < limit + 16_384, (n, data_end)
        files.append(messages)
    _assert_one_recording(bag, files, sent)
    assert recorder.stats.file_bytes == sum(p.stat().st_size for p in bag.glob('*.mcap'))


def test_metadata_yaml_is_rewritten_as_each_file_is_finished(tmp_path):
    """While recording, metadata.yaml lists the finished files and the one just opened.

    The finished file is complete (its summary reads) while the next one is being written.
    """
    bag = tmp_path / 'bag'
    recorder = Recorder(bag, topics=TOPICS[:2], max_bag_duration_s=1.0)
    try:
        for k in range(12):  # 1.0 s after the first stays; 1.1 s opens the next file
            recorder.write('actuator/length', length(k), T0_NS + k * 100_000_000)
        deadline = time.monotonic() + 60.0
        while not (bag / 'metadata.yaml').exists() and time.monotonic() < deadline:
            time.sleep(0.01)
        info = _bag_info(bag)
        assert info['relative_file_paths'] == ['bag_0.mcap', 'bag_1.mcap']
        assert [f['message_count'] for f in info['files']] == [11, 0]
        assert info['message_count'] == 11
        messages, *_ = _file_records(bag / 'bag_0.mcap')
        assert len(messages) == 11
        assert recorder.file_path == bag / 'bag_1.mcap'
    finally:
        recorder.close()
    assert [f['message_count'] for f in _bag_info(bag)['files']] == [11, 1]


def test_no_limit_is_one_file_named_as_before(tmp_path):
    """0 (the default) for both limits: one file, <dir name>_0.mcap, however long."""
    bag = tmp_path / 'run'
    with Recorder(bag, topics=TOPICS[:1], max_bag_duration_s=0.0,
                  max_bag_size_bytes=0) as recorder:
        for k in range(100):
            recorder.write('actuator/length', length(k), T0_NS + k * 3_600_000_000_000)
    assert recorder.stats.files == 1
    assert sorted(p.name for p in bag.iterdir()) == ['metadata.yaml', 'run_0.mcap']


@pytest.mark.parametrize('option, value', [
    ('max_bag_duration_s', -1.0), ('max_bag_duration_s', 'long'), ('max_bag_duration_s', True),
    ('max_bag_duration_s', math.nan), ('max_bag_duration_s', math.inf),
    ('max_bag_size_bytes', -1), ('max_bag_size_bytes', 1.5e6), ('max_bag_size_bytes', '1M'),
    ('max_bag_size_bytes', False),
])
def test_a_bad_limit_raises_at_construction(tmp_path, option, value):
    """A negative, non-numeric or (size) non-integer limit: RecorderError naming it."""
    with pytest.raises(RecorderError, match=f'{option} must be'):
        Recorder(tmp_path / 'bag', topics=TOPICS, **{option: value})
    assert not any(tmp_path.iterdir())


def test_qos_from_rclpy_profile_and_mapping():
    """An rclpy QoSProfile and a plain mapping give the same recorded profile."""
    from_rclpy = metadata.offered_qos(LATCHED)
    from_mapping = metadata.offered_qos({'depth': 1, 'durability': 'transient_local'})
    assert from_rclpy == from_mapping
    assert from_rclpy.as_dict()['liveliness'] == 'automatic'  # system default, as Fast DDS
    assert metadata.offered_qos(QoSProfile(depth=10)) == metadata.OfferedQos()
    with pytest.raises(RecorderError, match="unknown QoS key 'durabilty'"):
        metadata.offered_qos({'durabilty': 'volatile'})
    with pytest.raises(RecorderError, match='reliability'):
        metadata.offered_qos({'reliability': 'sometimes'})


# --- crashes and recovery ----------------------------------------------------------------

def test_sigkill_keeps_what_reached_the_disk_and_recover_indexes_the_rest(tmp_path):
    """A recorder SIGKILLed at ~1 kHz keeps every message already on disk; recover indexes it.

    No wall-clock bound: the test waits until more than 500 ticks are readable by
    streaming, kills the writer, and requires that nothing readable before the kill is lost
    and that what is left is a gapless prefix.
    """
    bag = tmp_path / 'killed'
    path = bag / 'killed_0.mcap'
    child = subprocess.Popen([sys.executable, str(HERE / 'record_child.py'), str(bag),
                              '--mode', 'kill', '--rate-hz', '1000'], stdout=subprocess.PIPE,
                             text=True)

    def ticks_on_disk() -> list[int]:
        return [int(deserialize_message(m.data, Float64).data)
                for topic, m in stream_messages(path) if topic == 'actuator/length']

    try:
        assert child.stdout.readline().strip() == 'ready'
        deadline = time.monotonic() + 60.0
        before: list[int] = []
        while len(before) <= 500 and time.monotonic() < deadline:
            time.sleep(0.05)
            before = ticks_on_disk() if path.exists() else []
        assert len(before) > 500
        child.send_signal(signal.SIGKILL)
    finally:
        child.kill()
        child.wait(10)
        child.stdout.close()
    assert not (bag / 'metadata.yaml').exists()

    readable = stream_messages(path)
    ticks = ticks_on_disk()
    assert ticks == list(range(len(ticks)))  # a gapless prefix
    assert len(ticks) >= len(before)          # nothing already on disk was lost

    done = subprocess.run([str(CLI), 'recover', str(bag)], capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 0, done.stderr
    _assert_complete(bag, 'killed_0.mcap', readable)


def _assert_complete(bag, name, readable):
    """The recovered bag is indexed and holds exactly the ``readable`` messages."""
    with open(bag / name, 'rb') as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        assert summary is not None and summary.chunk_indexes
        assert summary.statistics.message_count == len(readable)
        indexed = [(c.topic, m.log_time, m.data) for _, c, m in
                   reader.iter_messages(log_time_order=False)]
    assert indexed == [(topic, m.log_time, m.data) for topic, m in readable]
    with AnyReader([bag]) as reader:
        assert sum(1 for _ in reader.messages()) == len(readable)
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['message_count'] == len(readable)
    counts = {t['topic_metadata']['name']: t['message_count']
              for t in info['topics_with_message_count']}
    for topic in counts:
        assert counts[topic] == sum(1 for t, _ in readable if t == topic)


def chunky_bag(bag):
    """1800 messages in many small chunks; returns the .mcap path."""
    with Recorder(bag, topics=TOPICS[:2], chunk_size_bytes=8_000) as recorder:
        for k in range(900):
            recorder.write('actuator/length', length(k), T0_NS + k)
            recorder.write('joint_states', joint_state(k), T0_NS + k)
    assert recorder.error is None
    return bag / 'bag_0.mcap'


@pytest.mark.parametrize('keep', [0.97, 0.6, 0.35])
def test_recover_a_file_cut_anywhere(tmp_path, keep):
    """Cut in the summary, in a late chunk, in an early one: recover keeps all that is readable.

    What is readable is what mcap's streaming reader gets from the cut file.
    """
    bag = tmp_path / 'bag'
    path = chunky_bag(bag)
    data = path.read_bytes()
    path.write_bytes(data[:int(len(data) * keep)])
    (bag / 'metadata.yaml').unlink()
    readable = stream_messages(path)
    assert 0 < len(readable) <= 1800

    recovery = recover(bag)
    assert recovery.message_count == len(readable)
    assert recovery.files[0].backup.read_bytes() == data[:int(len(data) * keep)]
    _assert_complete(bag, 'bag_0.mcap', readable)
    # Again on the now complete file: the same messages, and the first original is kept.
    again = recover(bag)
    assert again.files[0].was_complete and again.message_count == len(readable)
    assert recovery.files[0].backup.read_bytes() == data[:int(len(data) * keep)]


def test_recover_zero_filled_tail_after_power_loss(tmp_path):
    """Blocks that never reached the disk read as zeros: recovery stops before them."""
    bag = tmp_path / 'bag'
    path = chunky_bag(bag)
    data = path.read_bytes()
    cut = len(data) // 2
    path.write_bytes(data[:cut] + bytes(len(data) - cut))
    readable = stream_messages(path)
    assert 0 < len(readable) < 1800
    recovery = recover(bag, keep_original=False)
    assert recovery.files[0].backup is None and not list(bag.glob('*.orig'))
    assert recovery.message_count == len(readable)
    _assert_complete(bag, 'bag_0.mcap', readable)


def _ros1_mcap(path):
    with open(path, 'wb') as stream:
        writer = McapWriter(stream)
        writer.start(profile='ros1')
        writer.finish()


@pytest.mark.parametrize('setup, reason', [
    (lambda d: None, 'no such file or directory'),
    (lambda d: d.mkdir(), 'holds no .mcap file'),
    (lambda d: (d.mkdir(), (d / 'x.mcap').write_bytes(b'not mcap')), 'x.mcap: not an MCAP file'),
    (lambda d: (d.mkdir(), _ros1_mcap(d / 'x.mcap')), "profile 'ros1'"),
])
def test_recover_on_a_directory_that_is_not_a_bag_is_one_line_and_exit_2(tmp_path, setup,
                                                                         reason):
    """`gear-kinematics recover DIR` on a non-bag: one line on stderr, exit status 2."""
    directory = tmp_path / 'dir'
    setup(directory)
    done = subprocess.run([str(CLI), 'recover', str(directory)], capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == 2
    assert done.stdout == ''
    lines = done.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith('gear-kinematics: error: ')
    assert reason in lines[0]


# --- faults never reach the caller -----------------------------------------------------------

def test_unwritable_path_sets_error_and_write_keeps_going():
    """A record path that cannot exist: one-line error, write() returns False, no raise."""
    recorder = Recorder('/proc/gear_kinematics_test/bag', topics=TOPICS)
    assert recorder.error is not None and '\n' not in recorder.error
    assert recorder.error.startswith('cannot record to /proc/gear_kinematics_test/bag: ')
    for k in range(3):
        assert recorder.write('joint_states', joint_state(k), T0_NS + k) is False
    assert recorder.stats.dropped == 3
    recorder.close()
    recorder.close()
    assert recorder.closed


def test_existing_bag_is_never_written_over(tmp_path):
    """A directory that already holds files is refused through `error`, not overwritten."""
    bag = tmp_path / 'bag'
    record(bag, count=1)
    before = {p.name: p.read_bytes() for p in bag.iterdir()}
    recorder = Recorder(bag, topics=TOPICS)
    assert 'already holds files' in recorder.error
    assert recorder.write('joint_states', joint_state(0), T0_NS) is False
    recorder.close()
    assert {p.name: p.read_bytes() for p in bag.iterdir()} == before


def test_full_disk_is_an_error_not_an_exception(tmp_path):
    """Writes failing with EFBIG (RLIMIT_FSIZE): an error and drops, never an exception.

    ``recover`` then indexes what reached the disk.
    """
    bag = tmp_path / 'full'
    done = subprocess.run([sys.executable, str(HERE / 'record_child.py'), str(bag),
                           '--mode', 'fsize', '--limit-bytes', '60000', '--messages', '4000'],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout)
    assert report['raised'] is None
    assert 'File too large' in report['error'] and '\n' not in report['error']
    assert report['dropped'] > 0
    assert report['written'] + report['dropped'] == 4000
    readable = stream_messages(bag / 'full_0.mcap')
    assert recover(bag).message_count == len(readable) > 0
    _assert_complete(bag, 'full_0.mcap', readable)


def test_a_bad_message_is_dropped_and_reported(tmp_path):
    """A message of the wrong type, or a bad time, is counted and named; the rest records."""
    bag = tmp_path / 'bag'
    with Recorder(bag, topics=TOPICS) as recorder:
        assert recorder.write('joint_states', String(data='not a joint state'), T0_NS) is False
        assert recorder.write('joint_states', joint_state(1), -5) is False
        assert recorder.write('no/such/topic', length(0), T0_NS) is False
        assert recorder.write('joint_states', joint_state(2), T0_NS + 1)
    assert recorder.error.startswith('cannot record a message on joint_states: ')
    assert recorder.stats.dropped == 3
    assert recorder.stats.written['joint_states'] == 1


def test_writer_behind_drops_instead_of_blocking(tmp_path):
    """With the writer stalled, write() returns at once; overflow is counted, then recorded."""
    bag = tmp_path / 'bag'
    recorder = Recorder(bag, topics=TOPICS, queue_size=50)
    release = threading.Event()
    add = recorder._worker._file.mcap.add_message

    def stalled(*args):
        release.wait(120.0)
        return add(*args)

    # Private: the writer thread's file writer, stalled so the queue fills.
    recorder._worker._file.mcap.add_message = stalled
    time.sleep(0.05)  # a drain already under way finishes with the old one
    results: list[bool] = []
    writes = threading.Thread(target=lambda: results.extend(
        recorder.write('actuator/length', length(k), T0_NS + k) for k in range(500)))
    writes.start()
    writes.join(60.0)
    assert not writes.is_alive() and not release.is_set()  # never waited for the writer
    release.set()
    recorder.close()
    stats = recorder.stats
    assert stats.written['actuator/length'] == sum(results)
    assert 50 <= sum(results) <= 51  # the queue, and the one message being written
    assert stats.dropped == 500 - sum(results)
    with AnyReader([bag]) as reader:
        assert sum(1 for _ in reader.messages()) == sum(results)


def test_close_is_idempotent_and_safe_from_a_signal_handler(tmp_path):
    """close() from a SIGTERM handler, then again: the file is finished once, cleanly."""
    bag = tmp_path / 'bag'
    recorder = Recorder(bag, topics=TOPICS)
    previous = signal.signal(signal.SIGTERM, lambda *_: recorder.close())
    try:
        for k in range(200):
            recorder.write('joint_states', joint_state(k), T0_NS + k)
            if k == 100:
                os.kill(os.getpid(), signal.SIGTERM)  # the handler runs in this thread
    finally:
        signal.signal(signal.SIGTERM, previous)
    recorder.close()
    recorder.close()
    assert recorder.closed and recorder.error is None
    assert recorder.stats.written['joint_states'] == 101
    assert recorder.stats.dropped == 99  # written after close: counted, not raised
    with AnyReader([bag]) as reader:
        assert sum(1 for _ in reader.messages()) == 101


def test_setup_errors_raise_at_construction(tmp_path):
    """Setups that can never record raise RecorderError naming the cause."""
    with pytest.raises(RecorderError, match='no topics'):
        Recorder(tmp_path / 'a', topics=[])
    with pytest.raises(RecorderError, match="'joint_states' is given twice"):
        Recorder(tmp_path / 'b', topics=[TOPICS[1], TOPICS[1]])
    with pytest.raises(RecorderError, match='no .msg file for message type nope_msgs/msg/X'):
        Recorder(tmp_path / 'c', topics=[TopicSpec('x', 'nope_msgs/msg/X')])
    with pytest.raises(RecorderError, match='compression'):
        Recorder(tmp_path / 'd', topics=TOPICS, compression='gzip')
    assert not any(tmp_path.iterdir())


def test_stats_and_streaming_visibility_within_the_flush_interval(tmp_path):
    """Without closing, messages reach the disk (readable by streaming) while recording goes on."""
    bag = tmp_path / 'bag'
    recorder = Recorder(bag, topics=TOPICS, flush_interval_s=0.1)
    for k in range(50):
        recorder.write('actuator/length', length(k), T0_NS + k)
    deadline = time.monotonic() + 60.0
    while len(stream_messages(recorder.file_path)) < 50 and time.monotonic() < deadline:
        time.sleep(0.02)
    assert len(stream_messages(recorder.file_path)) == 50
    stats = recorder.stats
    assert stats.written['actuator/length'] == 50 and stats.queued == 0
    assert stats.bytes_written == 50 * 12 and stats.file_bytes > 0
    recorder.close()
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())
    assert info['rosbag2_bagfile_information']['message_count'] == 50


def test_recorder_does_not_import_rclpy():
    """Layering: only the node imports rclpy; the recorder takes its messages by attribute."""
    code = ('import sys, gear_kinematics.bag.writer, gear_kinematics.bag.recover; '
            'sys.exit(any(m.split(".")[0] == "rclpy" for m in sys.modules))')
    assert subprocess.run([sys.executable, '-c', code], timeout=60).returncode == 0


def test_stats_give_the_writer_threads_own_cpu_time(tmp_path):
    """RecorderStats.writer_cpu_s: the writer thread's CPU, some of the process's, not more."""
    cpu0 = time.process_time()
    recorder, sent = record(tmp_path / 'bag', count=400)
    process_s = time.process_time() - cpu0
    writer_s = recorder.stats.writer_cpu_s
    assert sum(len(m) for m in sent.values()) == sum(recorder.stats.written.values())
    assert 0.0 < writer_s < process_s
