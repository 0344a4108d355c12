"""The input sample: a std_msgs/Float64 length, or the actuator in a sensor_msgs/JointState.

Per sample, so by hand: rosbags' ``deserialize_cdr`` of a JointState builds the whole message
(``bench/bench_wire.py``), where this reads the few numbers the node needs.

A sensor driver or ros2_control's joint_state_broadcaster publishes the actuator as one joint
of a JointState: ``name`` holds ``actuator_ab``, ``position`` its length in m and, when the
driver measures it, ``velocity`` its rate in m/s. The node takes the message as raw bytes and
reads only the stamp and that joint's two numbers, without building a message object: a few
``struct`` reads per sample, whatever else the message carries.

Layout (little-endian plain CDR, XCDR1; offsets aligned from the end of the 4-byte
encapsulation header): ``header.stamp.sec`` int32, ``header.stamp.nanosec`` uint32,
``header.frame_id`` string, ``name`` string[], ``position``, ``velocity``, ``effort``
float64[]. A string is a uint32 length counting its NUL and the bytes; a sequence a uint32
count and its elements, float64 elements aligned to 8.
"""

from __future__ import annotations

import math
import struct
from typing import NamedTuple

from gear_kinematics.errors import InputMessageError
from gear_kinematics.model.topology import JOINT_NAMES
from gear_kinematics.wire.cdr import CDR_LE_ID, HEADER_BYTES
from gear_kinematics.wire.si import NS_PER_S

#: The joint that carries the actuator length (the prismatic pair AB of joint_states).
ACTUATOR_JOINT = JOINT_NAMES[0]
TYPE_NAME = 'sensor_msgs/msg/JointState'

_BODY = HEADER_BYTES
_U32 = struct.Struct('<I')
_STAMP = struct.Struct('<iI')
_F64 = struct.Struct('<d')
_F64_BE = struct.Struct('>d')


class StampedLength(NamedTuple):
    """One actuator sample of a JointState.

    Attributes
    ----------
    stamp_ns : int
        ``header.stamp`` in nanoseconds (0 when the sender left it unset).
    s_m : float
        The actuator length, m (finite or not: the caller validates it like any length).
    s_dot_m_s : float or None
        Its rate, m/s, when the message has velocities; None otherwise.
    """

    stamp_ns: int
    s_m: float
    s_dot_m_s: float | None


def _align(offset: int, size: int) -> int:
    """Round an absolute offset up to ``size``, counted from the end of the header."""
    body = offset - _BODY
    return _BODY + (body + size - 1) // size * size


def read_actuator(data: bytes, joint: bytes = ACTUATOR_JOINT.encode()) -> StampedLength:
    """The stamp, length and rate of ``joint`` in one serialized JointState.

    Parameters
    ----------
    data : bytes
        The CDR payload as a raw subscription delivers it (encapsulation header first).
    joint : bytes
        The joint name, encoded (default ``actuator_ab``).

    Returns
    -------
    StampedLength
        The sample; ``s_dot_m_s`` is None when ``velocity`` is empty.

    Raises
    ------
    InputMessageError
        If the payload is not little-endian CDR, is cut short, does not name the joint, or
        its position (or non-empty velocity) does not have one value per name.
    """
    if data[:2] != CDR_LE_ID:
        raise InputMessageError(f'JointState input is not little-endian CDR '
                                f'(encapsulation {bytes(data[:2]).hex() or "missing"})')
    try:
        sec, nanosec = _STAMP.unpack_from(data, _BODY)
        if nanosec >= NS_PER_S:   # builtin_interfaces/Time: nanosec in [0, 1e9)
            raise InputMessageError(f'JointState input has a stamp of {nanosec} nanosec '
                                    '(not below 1e9)')
        offset = _BODY + 8
        (length,) = _U32.unpack_from(data, offset)               # header.frame_id
        offset = _align(offset + 4 + length, 4)
        (count,) = _U32.unpack_from(data, offset)                # name[]
        offset += 4
        if count > len(data):
            raise InputMessageError(f'JointState input has an impossible name count {count}')
        index = -1
        for i in range(count):
            offset = _align(offset, 4)
            (length,) = _U32.unpack_from(data, offset)
            if length == len(joint) + 1 and data[offset + 4:offset + 3 + length] == joint:
                index = i
            offset += 4 + length
        if offset > len(data):
            raise struct.error('names run past the end')
        if index < 0:
            raise InputMessageError(f'JointState input has no joint {joint.decode()!r} '
                                    f'({count} names)')
        offset = _align(offset, 4)
        (positions,) = _U32.unpack_from(data, offset)            # position[]
        offset += 4
        if positions != count:
            raise InputMessageError(f'JointState input has {positions} positions for '
                                    f'{count} names')
        offset = _align(offset, 8)
        (s_m,) = _F64.unpack_from(data, offset + 8 * index)
        offset = _align(offset + 8 * positions, 4)
        (velocities,) = _U32.unpack_from(data, offset)           # velocity[]
        s_dot_m_s: float | None = None
        if velocities:
            if velocities != count:
                raise InputMessageError(f'JointState input has {velocities} velocities for '
                                        f'{count} names')
            (s_dot_m_s,) = _F64.unpack_from(data, _align(offset + 4, 8) + 8 * index)
            if not math.isfinite(s_dot_m_s):
                raise InputMessageError(f'JointState input velocity of {joint.decode()!r} '
                                        f'is {s_dot_m_s!r} m/s')
    except struct.error:
        raise InputMessageError(f'JointState input is cut short ({len(data)} bytes)') from None
    return StampedLength(sec * NS_PER_S + nanosec, s_m, s_dot_m_s)


def float64_value(data: bytes | bytearray | memoryview) -> float:
    """The ``data`` of a std_msgs/msg/Float64 in CDR of either endianness.

    Raises
    ------
    ValueError
        If ``data`` is too short or has no CDR encapsulation header.
    """
    if len(data) < 12 or data[0] != 0 or data[1] > 1:
        raise ValueError(f'not a CDR std_msgs/Float64: {bytes(data[:16])!r}')
    return float((_F64 if data[1] else _F64_BE).unpack_from(data, _BODY)[0])


def read_input(data: bytes, *, joint_state: bool) -> StampedLength:
    """One input sample: ``actuator_ab`` of a JointState, or a std_msgs/Float64 length.

    A Float64 has no stamp (``stamp_ns`` 0) and no rate (``s_dot_m_s`` None).

    Raises
    ------
    InputMessageError
        If the payload cannot be read as that message (one line naming what is wrong).
    """
    if joint_state:
        return read_actuator(data)
    try:
        return StampedLength(0, float64_value(data), None)
    except ValueError as exc:
        raise InputMessageError(f'input rejected: {exc}') from None
