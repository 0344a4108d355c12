"""Serialize once: the bytes the node publishes are the bytes it records.

The node runs in its own process over real Fast DDS, recording; the probe takes every topic
with raw subscriptions (the CDR as it came off the wire). Every live payload must be in the
bag byte for byte, and every recorded payload must decode to the same values with three
independent decoders: rclpy's ``deserialize_message`` (Fast CDR), rosbags' ``deserialize_cdr``
and mcap_ros2's decoder; rosbags re-serializing it must give the same bytes back, but for the
zeros that pad a DDS payload to a multiple of 4 bytes (no stray bytes, unlike the rclpy size
bug of the Jazzy wheels). Values are checked against the model and
against the node's message shapes of before this change (names, empty effort, one point,
identity rotations, marker ids and namespaces).
"""

from __future__ import annotations

import collections
import math
from pathlib import Path
import signal

from diagnostic_msgs.msg import DiagnosticArray
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from ros_harness import node_process, probe
from rosbags.typesys import get_typestore, Stores
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, String
from trajectory_msgs.msg import MultiDOFJointTrajectory
from visualization_msgs.msg import MarkerArray

import gear_kinematics as gk
from gear_kinematics.model.topology import ALL_JOINTS, LINKS, MOBILE_JOINTS
from gear_kinematics.ros.markers import GROUP_COLORS
from gear_kinematics.wire.si import JOINT_NAMES, state_si

GEOMETRY = gk.load_geometry()
STORE = get_typestore(Stores.ROS2_JAZZY)
TOPICS = {  # recorded name -> (rclpy type, type name, name to subscribe)
    '/joint_states': (JointState, 'sensor_msgs/msg/JointState', 'joint_states'),
    '/mechanism/joints': (MultiDOFJointTrajectory, 'trajectory_msgs/msg/MultiDOFJointTrajectory',
                          'mechanism/joints'),
    '/mechanism/markers': (MarkerArray, 'visualization_msgs/msg/MarkerArray',
                           'mechanism/markers'),
    '/diagnostics': (DiagnosticArray, 'diagnostic_msgs/msg/DiagnosticArray', '/diagnostics'),
    '/gear/position': (String, 'std_msgs/msg/String', 'gear/position'),
    '/actuator/length': (Float64, 'std_msgs/msg/Float64', 'actuator/length'),
}


def _stamp_ns(header) -> int:
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


def _plain(value):
    """A decoded message as nested Python values, whichever decoder made it."""
    if isinstance(value, (bytes, bytearray)):
        return list(value)
    if isinstance(value, (str, int, float, bool)) or value is None:
        return value
    if hasattr(value, 'tolist'):
        return value.tolist()
    if isinstance(value, (list, tuple)) or type(value).__name__ == 'array':
        return [_plain(v) for v in value]
    if hasattr(value, 'get_fields_and_field_types'):   # rclpy
        fields = list(value.get_fields_and_field_types())
    elif hasattr(value, '__dataclass_fields__'):        # rosbags
        fields = [f for f in value.__dataclass_fields__ if f != '__msgtype__']
    else:                                               # mcap_ros2
        fields = [f for f in value.__slots__ if not f.startswith('_')]
    # Upper-case names are a type's constants (rosbags keeps them among its fields).
    return {f.lstrip('_'): _plain(getattr(value, f)) for f in fields
            if not f.lstrip('_').isupper()}


def _levels_as_ints(tree):
    # rclpy holds a byte field as bytes of length 1; rosbags and mcap_ros2 as an int.
    if isinstance(tree, dict):
        return {k: (v[0] if k == 'level' and isinstance(v, list) else _levels_as_ints(v))
                for k, v in tree.items()}
    if isinstance(tree, list):
        return [_levels_as_ints(v) for v in tree]
    return tree


def _read_bag(bag: Path) -> dict[str, list[tuple[bytes, object]]]:
    out: dict[str, list[tuple[bytes, object]]] = collections.defaultdict(list)
    path = next(bag.glob('*.mcap'))
    with path.open('rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for _, channel, message, decoded in reader.iter_decoded_messages():
            out[channel.topic].append((bytes(message.data), decoded))
    return out


def test_published_bytes_are_recorded_bytes_and_decode_alike(tmp_path):
    """Raw live payloads == recorded payloads; three decoders agree field by field."""
    bag = tmp_path / 'bag'
    live: dict[str, list[bytes]] = {}
    with probe() as p, node_process(tmp_path, {'record_path': str(bag), 'hold_s': 0.2,
                                               'rate_hz': 100.0}) as node:
        for topic, (msg_type, _, name) in TOPICS.items():
            bucket: list[bytes] = live.setdefault(topic, [])
            latched = topic == '/gear/position'
            qos = QoSProfile(depth=1000 if not latched else 1,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched
                                         else DurabilityPolicy.VOLATILE))
            p.node.create_subscription(msg_type, name, bucket.append, qos, raw=True)
        assert p.spin_until(lambda: len(live['/joint_states']) > 80
                            and len(live['/diagnostics']) >= 2
                            and len(live['/mechanism/markers']) >= 3
                            and live['/gear/position'], 30.0), node.output()
        code, _ = node.stop(signal.SIGINT)
    assert code == 0
    recorded = _read_bag(bag)
    for topic, (msg_type, type_name, _) in TOPICS.items():
        payloads = [data for data, _ in recorded[topic]]
        assert payloads, topic
        on_disk = set(payloads)
        # Every payload that went out on the wire is in the bag, byte for byte.
        missing = [data for data in live[topic] if data not in on_disk]
        assert not missing, (topic, len(missing), len(live[topic]))
        for data, by_mcap in recorded[topic]:
            by_rclpy = deserialize_message(data, msg_type)
            by_rosbags = STORE.deserialize_cdr(data, type_name)
            # No stray bytes: rosbags' strict size, then zeros to a multiple of 4 (DDS's).
            again = bytes(STORE.serialize_cdr(by_rosbags, type_name))
            assert again + bytes(-len(again) % 4) == data, topic
            trees = [_levels_as_ints(_plain(m)) for m in (by_rclpy, by_rosbags, by_mcap)]
            assert trees[0] == trees[1] == trees[2], topic

    # The values: the model at each published length, in the message shapes of before.
    for data, _ in recorded['/joint_states']:
        msg = deserialize_message(data, JointState)
        assert list(msg.name) == list(JOINT_NAMES) and len(msg.effort) == 0
        assert msg.header.frame_id == 'gear_base'
        s_mm, s_dot = msg.position[0] * 1e3, msg.velocity[0] * 1e3
        expected = state_si(gk.solve(GEOMETRY, s_mm, s_dot, 0.0))
        assert list(msg.position) == pytest.approx(expected.joint_position, abs=1e-12)
        assert list(msg.velocity) == pytest.approx(expected.joint_velocity, abs=1e-12)
    by_stamp = {_stamp_ns(m.header): m for m in (deserialize_message(d, JointState)
                                                 for d, _ in recorded['/joint_states'])}
    for data, _ in recorded['/mechanism/joints']:
        msg = deserialize_message(data, MultiDOFJointTrajectory)
        assert list(msg.joint_names) == list(MOBILE_JOINTS) and len(msg.points) == 1
        point = msg.points[0]
        assert (point.time_from_start.sec, point.time_from_start.nanosec) == (0, 0)
        twin = by_stamp[_stamp_ns(msg.header)]        # one stamp per update
        expected = state_si(gk.solve(GEOMETRY, twin.position[0] * 1e3, twin.velocity[0] * 1e3,
                                     0.0))
        got = [c for t in point.transforms for c in (t.translation.x, t.translation.y)]
        assert got == pytest.approx(expected.position_xy_m, abs=1e-12)
        assert all((t.translation.z, t.rotation.x, t.rotation.y, t.rotation.z, t.rotation.w)
                   == (0.0, 0.0, 0.0, 0.0, 1.0) for t in point.transforms)
        got = [c for t in point.velocities for c in (t.linear.x, t.linear.y)]
        assert got == pytest.approx(expected.velocity_xy_m_s, abs=1e-12)
        assert all(t.angular.z == 0.0 for t in point.accelerations)
    for data, _ in recorded['/mechanism/markers']:
        markers = deserialize_message(data, MarkerArray).markers
        assert [(m.ns, m.id) for m in markers] == [('links', 0), ('joints', 1)] + [
            ('labels', 2 + i) for i in range(len(ALL_JOINTS))]
        assert len(markers[0].points) == 2 * len(LINKS) == len(markers[0].colors)
        colour = markers[0].colors[0]                  # link AB: the actuator's group colour
        assert (colour.r, colour.g, colour.b) == pytest.approx(GROUP_COLORS['actuator'][:3])
        assert [m.text for m in markers[2:]] == list(ALL_JOINTS)
        assert len({_stamp_ns(m.header) for m in markers}) == 1
        a = markers[1].points[0]                       # joint A, fixed (Table 1, mm -> m)
        assert (a.x, a.y) == pytest.approx((GEOMETRY.A_mm[0] * 1e-3, GEOMETRY.A_mm[1] * 1e-3))
    names = set()
    for data, _ in recorded['/diagnostics']:
        for status in deserialize_message(data, DiagnosticArray).status:
            names.add(status.name)
            assert status.hardware_id and status.level[0] in (0, 1, 2, 3)
    assert {'gear_kinematics: Actuator input', 'gear_kinematics: Guiding dyad',
            'gear_kinematics: Transmission angle at B', 'gear_kinematics: Recorder'} <= names
    lengths = [deserialize_message(d, Float64).data for d, _ in recorded['/actuator/length']]
    assert all(math.isfinite(x) and x > 0.4 for x in lengths)
    assert [deserialize_message(d, String).data for d, _ in recorded['/gear/position']][0] == \
        'DOWN'
