"""Reading the actuator sample from raw JointState CDR (gear_kinematics.wire.decode).

The payloads come from two independent serializers: the rmw's (rclpy.serialization, what a
raw subscription delivers, padding bytes uninitialised and a few trailing bytes over) and
rosbags' (exact length). The reader must agree with both on every layout: names of every
length (so every string padding), the joint anywhere in the list, velocity present or empty.
"""

import re

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest
from rclpy.serialization import serialize_message
from rosbags.typesys import get_typestore, Stores
from sensor_msgs.msg import JointState

from gear_kinematics.errors import InputMessageError
from gear_kinematics.wire.decode import ACTUATOR_JOINT, read_actuator

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
JS = TYPESTORE.types['sensor_msgs/msg/JointState']
HEADER = TYPESTORE.types['std_msgs/msg/Header']
TIME = TYPESTORE.types['builtin_interfaces/msg/Time']


def rclpy_payload(names, position, velocity, sec=12, nanosec=345_678_901, frame_id=''):
    msg = JointState(name=names, position=position, velocity=velocity)
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
    msg.header.frame_id = frame_id
    return serialize_message(msg)


def rosbags_payload(names, position, velocity, sec=12, nanosec=345_678_901, frame_id=''):
    msg = JS(header=HEADER(stamp=TIME(sec=sec, nanosec=nanosec), frame_id=frame_id),
             name=names, position=np.array(position, dtype=np.float64),
             velocity=np.array(velocity, dtype=np.float64),
             effort=np.array([], dtype=np.float64))
    return TYPESTORE.serialize_cdr(msg, 'sensor_msgs/msg/JointState').tobytes()


def test_the_broadcaster_message_with_one_joint():
    """joint_state_broadcaster with one prismatic joint: stamp, position (m), velocity (m/s)."""
    for serialize in (rclpy_payload, rosbags_payload):
        sample = read_actuator(serialize(['actuator_ab'], [0.443593], [0.021075]))
        assert sample.stamp_ns == 12_345_678_901
        assert sample.s_m == 0.443593
        assert sample.s_dot_m_s == 0.021075
    assert ACTUATOR_JOINT == 'actuator_ab'


def test_velocity_is_optional():
    sample = read_actuator(rclpy_payload(['actuator_ab'], [0.5], []))
    assert sample.s_dot_m_s is None and sample.s_m == 0.5


names = st.lists(st.text(alphabet='abcdefghijklmnopqrstuvwxyz_', min_size=0, max_size=13)
                 .filter(lambda n: n != 'actuator_ab'), max_size=6)


@settings(max_examples=150, deadline=None)
@given(others=names, where=st.integers(0, 6), frame=st.text(
    alphabet='abcdefgh_/', max_size=9), with_velocity=st.booleans(),
    sec=st.integers(0, 2**31 - 1), nanosec=st.integers(0, 999_999_999), data=st.data())
def test_agrees_with_both_serializers_on_every_layout(others, where, frame, with_velocity,
                                                      sec, nanosec, data):
    """The joint anywhere among names of any length, any frame_id, velocity or not."""
    all_names = list(others)
    all_names.insert(min(where, len(all_names)), 'actuator_ab')
    index = all_names.index('actuator_ab')
    floats = st.floats(-1e3, 1e3, allow_nan=False)
    position = data.draw(st.lists(floats, min_size=len(all_names), max_size=len(all_names)))
    velocity = (data.draw(st.lists(floats, min_size=len(all_names), max_size=len(all_names)))
                if with_velocity else [])
    for serialize in (rclpy_payload, rosbags_payload):
        sample = read_actuator(serialize(all_names, position, velocity, sec, nanosec, frame))
        assert sample.stamp_ns == sec * 10**9 + nanosec
        assert sample.s_m == position[index]
        assert sample.s_dot_m_s == (velocity[index] if with_velocity else None)


# Named by the words, not the payload: rclpy's bytes carry uninitialised padding (in the
# alignment gaps and at the end), so ids built from them differ between processes, and
# pytest-xdist's workers must agree on them.
@pytest.mark.parametrize('payload, words', [
    (rclpy_payload(['joint_a'], [0.1], []), "no joint 'actuator_ab' (1 names)"),
    (rclpy_payload(['actuator_ab', 'b'], [0.1], []), '1 positions for 2 names'),
    (rclpy_payload(['actuator_ab'], [0.1], [0.2, 0.3]), '2 velocities for 1 names'),
    (rclpy_payload(['actuator_ab'], [0.1], [float('nan')]), "velocity of 'actuator_ab' is nan"),
    (rclpy_payload(['actuator_ab'], [0.1], [])[:30], 'cut short (30 bytes)'),
    (b'\x00\x00' + rclpy_payload(['actuator_ab'], [0.1], [])[2:], 'not little-endian CDR'),
    (b'', 'not little-endian CDR (encapsulation missing)'),
    # A stamp past int32 seconds once normalised: the outputs could not carry it.
    (rclpy_payload(['actuator_ab'], [0.1], [], sec=2**31 - 1, nanosec=4_000_000_000),
     'stamp of 4000000000 nanosec (not below 1e9)'),
], ids=lambda value: value if isinstance(value, str) else 'payload')
def test_bad_messages_are_one_line_errors(payload, words):
    with pytest.raises(InputMessageError, match=r'^JointState input .*' + re.escape(words)):
        read_actuator(payload)
