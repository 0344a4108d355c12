"""The node's CDR encoders against two independent serializers (issue 10, byte identity).

Golden bytes: rosbags' ``serialize_cdr`` (the reference implementation, strict sizes) of the
same message, zero-padded to a multiple of 4 bytes as Fast DDS pads a payload, must equal
the template's bytes exactly, padding included, for several values and
for odd and even string lengths (frame_id '' to 'gear_base_2' shifts every later field's
alignment). The bytes must also decode with rclpy's own ``deserialize_message`` (Fast CDR) to
the values given. No ROS graph is needed.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from rclpy.serialization import deserialize_message
from rosbags.typesys import get_typestore, Stores

from gear_kinematics.wire import encode

STORE = get_typestore(Stores.ROS2_JAZZY)
T = STORE.types
FRAMES = ['', 'a', 'ab', 'abc', 'gear', 'gear_base', 'gear_base_2', 'fuselage', 'ünïcode']
NAMES = ('actuator_ab', 'joint_a', 'joint_c', 'joint_g', 'joint_b', 'joint_i', 'joint_h')
MOBILE = ('B', 'D', 'E', 'F', 'H', 'I', 'J', 'K', 'L')


def _header(stamp_ns: int, frame_id: str):
    sec, nanosec = divmod(stamp_ns, 1_000_000_000)
    return T['std_msgs/msg/Header'](stamp=T['builtin_interfaces/msg/Time'](sec=sec,
                                                                        nanosec=nanosec),
                                    frame_id=frame_id)


def _rosbags(msg, type_name: str) -> bytes:
    """The CDR rosbags writes, zero-padded to a multiple of 4 bytes as a DDS payload is."""
    data = bytes(STORE.serialize_cdr(msg, type_name))
    return data + bytes(-len(data) % 4)


def _values(seed: int, n: int) -> list[float]:
    rng = np.random.default_rng(seed)
    return [float(x) for x in rng.normal(0.0, 3.0, n)]


def test_float64_golden_and_decoded():
    """std_msgs/Float64: 4-byte header + one float64, both endiannesses read back."""
    for value in (0.0, 0.443593, -1.5, math.inf, 1e-300):
        data = encode.float64_cdr(value)
        assert data == _rosbags(T['std_msgs/msg/Float64'](data=value), 'std_msgs/msg/Float64')
        assert encode.float64_value(data) == value
        from std_msgs.msg import Float64
        assert deserialize_message(data, Float64).data == value
    big_endian = bytes(STORE.serialize_cdr(T['std_msgs/msg/Float64'](data=0.5),
                                           'std_msgs/msg/Float64', little_endian=False))
    assert encode.float64_value(big_endian) == 0.5
    with pytest.raises(ValueError, match='not a CDR'):
        encode.float64_value(b'\x01\x00\x00\x00' + bytes(8))


@pytest.mark.parametrize('frame_id', FRAMES)
def test_joint_state_golden(frame_id):
    """sensor_msgs/JointState: names, 7 positions and velocities, empty effort; exact bytes."""
    from sensor_msgs.msg import JointState
    template = encode.JointStateTemplate(NAMES, frame_id)
    for seed, stamp_ns in ((1, 0), (2, 1_765_432_109_876_543_210), (3, 999_999_999)):
        position, velocity = _values(seed, 7), _values(seed + 10, 7)
        data = template.encode(stamp_ns, position, velocity)
        golden = _rosbags(T['sensor_msgs/msg/JointState'](
            header=_header(stamp_ns, frame_id), name=list(NAMES),
            position=np.array(position), velocity=np.array(velocity),
            effort=np.array([], dtype=np.float64)), 'sensor_msgs/msg/JointState')
        assert data == golden
        msg = deserialize_message(data, JointState)
        assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == divmod(stamp_ns, 10**9)
        assert msg.header.frame_id == frame_id
        assert list(msg.name) == list(NAMES)
        assert list(msg.position) == position and list(msg.velocity) == velocity
        assert len(msg.effort) == 0


@pytest.mark.parametrize('frame_id', FRAMES)
def test_joint_trajectory_golden(frame_id):
    """trajectory_msgs/MultiDOFJointTrajectory: one point, 9 transforms and twists each."""
    from trajectory_msgs.msg import MultiDOFJointTrajectory
    template = encode.JointTrajectoryTemplate(MOBILE, frame_id)
    vec, quat = T['geometry_msgs/msg/Vector3'], T['geometry_msgs/msg/Quaternion']
    for seed, stamp_ns in ((4, 12_345), (5, 1_765_432_109_000_000_001)):
        p, v, a = _values(seed, 18), _values(seed + 1, 18), _values(seed + 2, 18)
        data = template.encode(stamp_ns, p, v, a)
        point = T['trajectory_msgs/msg/MultiDOFJointTrajectoryPoint'](
            transforms=[T['geometry_msgs/msg/Transform'](
                translation=vec(x=p[2 * i], y=p[2 * i + 1], z=0.0),
                rotation=quat(x=0.0, y=0.0, z=0.0, w=1.0)) for i in range(9)],
            velocities=[T['geometry_msgs/msg/Twist'](linear=vec(x=v[2 * i], y=v[2 * i + 1], z=0.0),
                                                     angular=vec(x=0.0, y=0.0, z=0.0))
                        for i in range(9)],
            accelerations=[T['geometry_msgs/msg/Twist'](
                linear=vec(x=a[2 * i], y=a[2 * i + 1], z=0.0), angular=vec(x=0.0, y=0.0, z=0.0))
                for i in range(9)],
            time_from_start=T['builtin_interfaces/msg/Duration'](sec=0, nanosec=0))
        golden = _rosbags(T['trajectory_msgs/msg/MultiDOFJointTrajectory'](
            header=_header(stamp_ns, frame_id), joint_names=list(MOBILE), points=[point]),
            'trajectory_msgs/msg/MultiDOFJointTrajectory')
        assert data == golden
        msg = deserialize_message(data, MultiDOFJointTrajectory)
        assert list(msg.joint_names) == list(MOBILE) and len(msg.points) == 1
        transforms = msg.points[0].transforms
        assert [c for t in transforms for c in (t.translation.x, t.translation.y)] == p
        assert all(t.rotation.w == 1.0 and t.translation.z == 0.0 for t in transforms)
        assert [c for t in msg.points[0].accelerations for c in (t.linear.x, t.linear.y)] == a


@pytest.mark.parametrize('text', ['', 'D', 'UP', 'DOWN', 'IN_TRANSIT', 'FAULT'])
def test_string_golden(text):
    """std_msgs/String, every gear position and the empty string."""
    from std_msgs.msg import String
    data = encode.string_cdr(text)
    assert data == _rosbags(T['std_msgs/msg/String'](data=text), 'std_msgs/msg/String')
    assert deserialize_message(data, String).data == text


def test_string_with_nul_refused():
    """A NUL cannot be carried by a CDR string: a clear error, not a cut string."""
    with pytest.raises(ValueError, match='NUL'):
        encode.string_cdr('a\x00b')


def test_diagnostic_array_golden():
    """diagnostic_msgs/DiagnosticArray: byte levels, odd strings, empty and full values."""
    from diagnostic_msgs.msg import DiagnosticArray
    statuses = [
        encode.DiagnosticStatusData(0, 'gear_kinematics: Actuator input', 's = 500.000 mm',
                                    'landing_gear', (('s_m', '0.5'), ('gear_position', 'UP'))),
        encode.DiagnosticStatusData(3, 'x', '', 'hw', ()),
        encode.DiagnosticStatusData(1, 'gear_kinematics: Input overrun', 'skipped 3', 'abc',
                                    (('received_hz', '2000'),)),
    ]
    for frame_id in ('', 'ab'):
        data = encode.diagnostic_array_cdr(1_765_000_000_123_456_789, statuses, frame_id)
        golden = _rosbags(T['diagnostic_msgs/msg/DiagnosticArray'](
            header=_header(1_765_000_000_123_456_789, frame_id),
            status=[T['diagnostic_msgs/msg/DiagnosticStatus'](
                level=s.level, name=s.name, message=s.message, hardware_id=s.hardware_id,
                values=[T['diagnostic_msgs/msg/KeyValue'](key=k, value=v) for k, v in s.values])
                for s in statuses]), 'diagnostic_msgs/msg/DiagnosticArray')
        assert data == golden
        msg = deserialize_message(data, DiagnosticArray)
        assert [(s.level, s.name, s.message, s.hardware_id) for s in msg.status] == [
            (bytes([s.level]), s.name, s.message, s.hardware_id) for s in statuses]
        assert [(kv.key, kv.value) for kv in msg.status[0].values] == list(statuses[0].values)


@pytest.mark.parametrize('frame_id', ['gear_base', 'ab', ''])
def test_marker_array_golden(frame_id):
    """visualization_msgs/MarkerArray: a line list with per-point colours, spheres, labels."""
    from visualization_msgs.msg import MarkerArray
    specs = [encode.MarkerSpec('links', 0, 5, (0.01, 0.0, 0.0), (0.2, 0.4, 0.9, 1.0), 4,
                               ((1.0, 0.0, 0.0, 1.0),) * 2 + ((0.0, 1.0, 0.0, 1.0),) * 2),
             encode.MarkerSpec('joints', 1, 7, (0.03, 0.03, 0.03), (0.9, 0.5, 0.1, 1.0), 3),
             encode.MarkerSpec('labels', 2, 9, (0.0, 0.0, 0.05), (1.0, 1.0, 1.0, 1.0),
                               text='B'),
             encode.MarkerSpec('labels', 3, 9, (0.0, 0.0, 0.05), (1.0, 1.0, 1.0, 1.0),
                               text='AB')]
    template = encode.MarkerArrayTemplate(specs, frame_id)
    points = [_values(7, 12), _values(8, 9), None, None]
    positions = [None, None, (0.1, 0.2, 0.03), (-0.3, 0.4, 0.03)]
    data = template.encode(1_765_000_000_000_000_042, points, positions)

    vec, point_t = T['geometry_msgs/msg/Vector3'], T['geometry_msgs/msg/Point']
    rgba = T['std_msgs/msg/ColorRGBA']
    zero_time = T['builtin_interfaces/msg/Duration'](sec=0, nanosec=0)
    markers = []
    for spec, xyz, position in zip(specs, points, positions, strict=True):
        xyz = xyz or []
        pos = position or (0.0, 0.0, 0.0)
        markers.append(T['visualization_msgs/msg/Marker'](
            header=_header(1_765_000_000_000_000_042, frame_id), ns=spec.ns, id=spec.id,
            type=spec.type, action=0,
            pose=T['geometry_msgs/msg/Pose'](
                position=point_t(x=pos[0], y=pos[1], z=pos[2]),
                orientation=T['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0)),
            scale=vec(*spec.scale), color=rgba(*spec.color), lifetime=zero_time,
            frame_locked=False,
            points=[point_t(x=xyz[i], y=xyz[i + 1], z=xyz[i + 2]) for i in range(0, len(xyz), 3)],
            colors=[rgba(*c) for c in spec.colors], texture_resource='',
            texture=T['sensor_msgs/msg/CompressedImage'](
                header=_header(0, ''), format='', data=np.array([], dtype=np.uint8)),
            uv_coordinates=[], text=spec.text, mesh_resource='',
            mesh_file=T['visualization_msgs/msg/MeshFile'](filename='',
                                                           data=np.array([], dtype=np.uint8)),
            mesh_use_embedded_materials=False))
    golden = _rosbags(T['visualization_msgs/msg/MarkerArray'](markers=markers),
                      'visualization_msgs/msg/MarkerArray')
    assert data == golden
    msg = deserialize_message(data, MarkerArray)
    assert [m.text for m in msg.markers] == ['', '', 'B', 'AB']
    assert [m.header.frame_id for m in msg.markers] == [frame_id] * 4
    assert [c for p in msg.markers[0].points for c in (p.x, p.y, p.z)] == points[0]
    assert msg.markers[3].pose.position.x == -0.3 and msg.markers[2].pose.orientation.w == 1.0
