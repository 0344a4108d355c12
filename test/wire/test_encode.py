"""The per-sample templates' CDR against two independent serializers (byte identity).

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
from rosbags_messages import golden_cdr, header, STORE, T

from gear_kinematics.wire import encode
from gear_kinematics.wire.decode import float64_value

FRAMES = ['', 'a', 'ab', 'abc', 'gear', 'gear_base', 'gear_base_2', 'fuselage', 'ünïcode']
NAMES = ('actuator_ab', 'joint_a', 'joint_c', 'joint_g', 'joint_b', 'joint_i', 'joint_h')
MOBILE = ('B', 'D', 'E', 'F', 'H', 'I', 'J', 'K', 'L')


def _values(seed: int, n: int) -> list[float]:
    rng = np.random.default_rng(seed)
    return [float(x) for x in rng.normal(0.0, 3.0, n)]


def test_float64_golden_and_decoded():
    """std_msgs/Float64: 4-byte header + one float64, both endiannesses read back."""
    for value in (0.0, 0.443593, -1.5, math.inf, 1e-300):
        data = encode.float64_cdr(value)
        assert data == golden_cdr(T['std_msgs/msg/Float64'](data=value), 'std_msgs/msg/Float64')
        assert float64_value(data) == value
        from std_msgs.msg import Float64
        assert deserialize_message(data, Float64).data == value
    big_endian = bytes(STORE.serialize_cdr(T['std_msgs/msg/Float64'](data=0.5),
                                           'std_msgs/msg/Float64', little_endian=False))
    assert float64_value(big_endian) == 0.5
    with pytest.raises(ValueError, match='not a CDR'):
        float64_value(b'\x01\x00\x00\x00' + bytes(8))


@pytest.mark.parametrize('frame_id', FRAMES)
def test_joint_state_golden(frame_id):
    """sensor_msgs/JointState: names, 7 positions and velocities, empty effort; exact bytes."""
    from sensor_msgs.msg import JointState
    template = encode.JointStateTemplate(NAMES, frame_id)
    for seed, stamp_ns in ((1, 0), (2, 1_765_432_109_876_543_210), (3, 999_999_999)):
        position, velocity = _values(seed, 7), _values(seed + 10, 7)
        data = template.encode(stamp_ns, position, velocity)
        golden = golden_cdr(T['sensor_msgs/msg/JointState'](
            header=header(stamp_ns, frame_id), name=list(NAMES),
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
        golden = golden_cdr(T['trajectory_msgs/msg/MultiDOFJointTrajectory'](
            header=header(stamp_ns, frame_id), joint_names=list(MOBILE), points=[point]),
            'trajectory_msgs/msg/MultiDOFJointTrajectory')
        assert data == golden
        msg = deserialize_message(data, MultiDOFJointTrajectory)
        assert list(msg.joint_names) == list(MOBILE) and len(msg.points) == 1
        transforms = msg.points[0].transforms
        assert [c for t in transforms for c in (t.translation.x, t.translation.y)] == p
        assert all(t.rotation.w == 1.0 and t.translation.z == 0.0 for t in transforms)
        assert [c for t in msg.points[0].accelerations for c in (t.linear.x, t.linear.y)] == a


@pytest.mark.parametrize('frame_id', FRAMES)
def test_joint_state_with_efforts_golden(frame_id):
    """sensor_msgs/JointState with an effort per joint (the node with loads): exact bytes."""
    from sensor_msgs.msg import JointState
    template = encode.JointStateTemplate(NAMES, frame_id, effort=True)
    for seed, stamp_ns in ((6, 0), (7, 1_765_432_109_876_543_210)):
        position, velocity = _values(seed, 7), _values(seed + 10, 7)
        effort = [_values(seed + 20, 1)[0] * 1e4] + [0.0] * 6
        data = template.encode(stamp_ns, position, velocity, effort)
        golden = golden_cdr(T['sensor_msgs/msg/JointState'](
            header=header(stamp_ns, frame_id), name=list(NAMES),
            position=np.array(position), velocity=np.array(velocity),
            effort=np.array(effort)), 'sensor_msgs/msg/JointState')
        assert data == golden
        msg = deserialize_message(data, JointState)
        assert list(msg.effort) == effort and list(msg.position) == position
        assert list(msg.velocity) == velocity and msg.header.frame_id == frame_id


@pytest.mark.parametrize('frame_id', FRAMES)
def test_joint_state_without_efforts_is_unchanged(frame_id):
    """Made without efforts (the default), the bytes are those of an empty effort, given any.

    The same bytes as a template that knows no effort option at all: rosbags' message with
    ``effort=[]``, for the effort argument omitted or given.
    """
    plain = encode.JointStateTemplate(NAMES, frame_id)
    explicit = encode.JointStateTemplate(NAMES, frame_id, effort=False)
    position, velocity = _values(8, 7), _values(9, 7)
    golden = golden_cdr(T['sensor_msgs/msg/JointState'](
        header=header(123_456_789, frame_id), name=list(NAMES), position=np.array(position),
        velocity=np.array(velocity), effort=np.array([], dtype=np.float64)),
        'sensor_msgs/msg/JointState')
    assert plain.encode(123_456_789, position, velocity) == golden
    assert explicit.encode(123_456_789, position, velocity, [1.0] * 7) == golden


@pytest.mark.parametrize('frame_id', FRAMES)
def test_wrench_stamped_golden(frame_id):
    """geometry_msgs/WrenchStamped: force x, y given, z and the torque zero; exact bytes."""
    from geometry_msgs.msg import WrenchStamped
    template = encode.WrenchStampedTemplate(frame_id)
    vec = T['geometry_msgs/msg/Vector3']
    for seed, stamp_ns in ((10, 0), (11, 1_765_432_109_876_543_210), (12, 999_999_999)):
        fx, fy = (v * 1e4 for v in _values(seed, 2))
        data = template.encode(stamp_ns, fx, fy)
        golden = golden_cdr(T['geometry_msgs/msg/WrenchStamped'](
            header=header(stamp_ns, frame_id), wrench=T['geometry_msgs/msg/Wrench'](
                force=vec(x=fx, y=fy, z=0.0), torque=vec(x=0.0, y=0.0, z=0.0))),
            'geometry_msgs/msg/WrenchStamped')
        assert data == golden
        msg = deserialize_message(data, WrenchStamped)
        assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == divmod(stamp_ns, 10**9)
        assert msg.header.frame_id == frame_id
        assert (msg.wrench.force.x, msg.wrench.force.y, msg.wrench.force.z) == (fx, fy, 0.0)
        assert (msg.wrench.torque.x, msg.wrench.torque.y, msg.wrench.torque.z) == (0.0,) * 3
