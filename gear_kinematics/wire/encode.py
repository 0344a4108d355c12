"""The per-sample messages' CDR: templates whose numbers are patched in place.

The node publishes sensor_msgs/JointState and trajectory_msgs/MultiDOFJointTrajectory for every
input sample (in generate mode also the std_msgs/Float64 length it generated, and with loads
three geometry_msgs/WrenchStamped reactions). For those the
library's serializer costs more than the solve (``bench/bench_wire.py``), so each is a
template: rosbags serializes the message once, with its strings (frame_id, names) and zeros
(:mod:`gear_kinematics.wire.serialize`), the layout walker (:func:`gear_kinematics.wire.cdr.
cdr_layout`) finds where its numbers are, and each sample packs the numbers there with
precompiled :class:`struct.Struct` objects. The bytes are rosbags' bytes, padded as Fast DDS
sends them (:func:`gear_kinematics.wire.cdr.dds_padded`). A template is rebuilt only when a
string changes. Every other message goes through rosbags whole.
"""

from __future__ import annotations

from collections.abc import Sequence
import struct
from typing import Any

import numpy as np
import numpy.typing as npt

from gear_kinematics.wire import msgdefs
from gear_kinematics.wire.cdr import cdr_layout, CDR_LE, CdrLayout
from gear_kinematics.wire.serialize import header, message_types, node_serializer, publishable
from gear_kinematics.wire.si import split_stamp

__all__ = ['JointStateTemplate', 'JointTrajectoryTemplate', 'WrenchStampedTemplate',
           'float64_cdr']

_STAMP = struct.Struct('<iI')
_FLOAT64_MSG = struct.Struct('<4sd')
_FORCE_XY = struct.Struct('<dd')
#: A planar joint's transform after its x, y: z = 0 and the identity rotation (x, y, z, w).
_TRANSFORM_REST = (0.0, 0.0, 0.0, 0.0, 1.0)
_TRANSFORM_DOUBLES = 7     # translation x, y, z; rotation x, y, z, w
_TWIST_DOUBLES = 6         # linear x, y, z; angular x, y, z


def float64_cdr(value: float) -> bytes:
    """std_msgs/msg/Float64 (12 bytes: no padding)."""
    return _FLOAT64_MSG.pack(CDR_LE, value)


def _layout(message: Any, type_name: str) -> tuple[bytearray, CdrLayout]:
    """The padded CDR of a prototype message, as a buffer to patch, and where its fields are."""
    data = publishable(message, type_name)
    return bytearray(data), cdr_layout(node_serializer().fielddefs, type_name, data)


def _offset(layout: CdrLayout, *path: Any) -> int:
    return layout.fields[path][0]


def _contiguous(layout: CdrLayout, path: tuple[Any, ...], count: int, doubles: int) -> int:
    """The offset of the first of ``count`` structs of ``doubles`` float64 packed end to end."""
    first = _offset(layout, *path, 0, *_first_double(doubles))
    for i in range(count):   # what the per-sample pack assumes: checked once, here
        if _offset(layout, *path, i, *_first_double(doubles)) != first + 8 * doubles * i:
            raise AssertionError(f'{path}: elements are not contiguous float64')
    return first


def _first_double(doubles: int) -> tuple[str, str]:
    return ('translation', 'x') if doubles == _TRANSFORM_DOUBLES else ('linear', 'x')


class JointStateTemplate:
    """sensor_msgs/msg/JointState with fixed names and frame, positions and velocities set.

    ``effort`` is empty unless the template is made with ``effort=True``; then it holds one
    value per joint, set by :meth:`encode` too. Without efforts the bytes are those of a
    message whose effort is an empty sequence.

    Parameters
    ----------
    names : sequence of str
        The joint names, in the order of the values given to :meth:`encode`.
    frame_id : str
        The header's frame.
    effort : bool, optional
        Whether the message carries an effort per joint (default False: effort empty).
    """

    def __init__(self, names: Sequence[str], frame_id: str, *, effort: bool = False) -> None:
        self.names = tuple(names)
        self.frame_id = frame_id
        self.effort = effort
        n = len(self.names)
        zeros = [0.0] * n
        message = message_types()[msgdefs.JOINT_STATE](
            header=header(frame_id, 0), name=list(self.names), position=_float64s(zeros),
            velocity=_float64s(zeros), effort=_float64s(zeros if effort else []))
        self._buffer, layout = _layout(message, msgdefs.JOINT_STATE)
        self._stamp_at = _offset(layout, 'header', 'stamp', 'sec')
        self._position_at = _offset(layout, 'position')
        self._velocity_at = _offset(layout, 'velocity')
        self._effort_at = _offset(layout, 'effort') if effort else None
        self._pack_values = struct.Struct(f'<{n}d').pack_into

    def encode(self, stamp_ns: int, position: Sequence[float], velocity: Sequence[float],
               effort: Sequence[float] = ()) -> bytes:
        """The message stamped ``stamp_ns`` (ns) with ``position`` and ``velocity``.

        ``effort`` (one value per joint) is required by a template made with efforts and
        ignored by one without.
        """
        buffer = self._buffer
        _STAMP.pack_into(buffer, self._stamp_at, *split_stamp(stamp_ns))
        self._pack_values(buffer, self._position_at, *position)
        self._pack_values(buffer, self._velocity_at, *velocity)
        if self._effort_at is not None:
            self._pack_values(buffer, self._effort_at, *effort)
        return bytes(buffer)


class JointTrajectoryTemplate:
    """trajectory_msgs/msg/MultiDOFJointTrajectory: one point with every joint's planar state.

    Each joint has a transform (translation x, y; z = 0; identity rotation), a velocity and an
    acceleration (linear x, y; angular zero); ``time_from_start`` is zero.

    Parameters
    ----------
    joint_names : sequence of str
        The joints, in the order of the coordinates given to :meth:`encode`.
    frame_id : str
        The header's frame.
    """

    def __init__(self, joint_names: Sequence[str], frame_id: str) -> None:
        self.joint_names = tuple(joint_names)
        self.frame_id = frame_id
        n = len(self.joint_names)
        types = message_types()
        vector3 = types['geometry_msgs/msg/Vector3']
        twist = types['geometry_msgs/msg/Twist']
        point = types['trajectory_msgs/msg/MultiDOFJointTrajectoryPoint'](
            transforms=[types['geometry_msgs/msg/Transform'](
                translation=vector3(x=0.0, y=0.0, z=0.0),
                rotation=types['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0))
                for _ in range(n)],
            velocities=[twist(linear=vector3(x=0.0, y=0.0, z=0.0),
                              angular=vector3(x=0.0, y=0.0, z=0.0)) for _ in range(n)],
            accelerations=[twist(linear=vector3(x=0.0, y=0.0, z=0.0),
                                 angular=vector3(x=0.0, y=0.0, z=0.0)) for _ in range(n)],
            time_from_start=types['builtin_interfaces/msg/Duration'](sec=0, nanosec=0))
        message = types[msgdefs.MULTI_DOF_JOINT_TRAJECTORY](
            header=header(frame_id, 0), joint_names=list(self.joint_names), points=[point])
        self._buffer, layout = _layout(message, msgdefs.MULTI_DOF_JOINT_TRAJECTORY)
        self._stamp_at = _offset(layout, 'header', 'stamp', 'sec')
        self._transforms_at = _contiguous(layout, ('points', 0, 'transforms'), n,
                                          _TRANSFORM_DOUBLES)
        self._velocities_at = _contiguous(layout, ('points', 0, 'velocities'), n,
                                          _TWIST_DOUBLES)
        self._accelerations_at = _contiguous(layout, ('points', 0, 'accelerations'), n,
                                             _TWIST_DOUBLES)
        # A transform is x, y, then z and the rotation's x, y, z (zeros), then its w (one).
        self._pack_transforms = struct.Struct('<' + 'dd32xd' * n).pack_into
        self._transform_values = [0.0, 0.0, 1.0] * n
        # A twist is linear x, y then four zeros (z, angular): packed with zero padding, so
        # that the interleaved x, y go in as given, with no list to build per message.
        self._pack_twists = struct.Struct('<' + 'dd32x' * n).pack_into

    def encode(self, stamp_ns: int, position_xy: Sequence[float], velocity_xy: Sequence[float],
               acceleration_xy: Sequence[float]) -> bytes:
        """The message stamped ``stamp_ns`` (ns).

        Parameters
        ----------
        position_xy, velocity_xy, acceleration_xy : sequence of float, shape (2 n,)
            Interleaved x0, y0, x1, y1, ... of each joint, in m, m/s and m/s^2.
        """
        buffer = self._buffer
        _STAMP.pack_into(buffer, self._stamp_at, *split_stamp(stamp_ns))
        values = self._transform_values
        values[0::3] = position_xy[0::2]
        values[1::3] = position_xy[1::2]
        self._pack_transforms(buffer, self._transforms_at, *values)
        self._pack_twists(buffer, self._velocities_at, *velocity_xy)
        self._pack_twists(buffer, self._accelerations_at, *acceleration_xy)
        return bytes(buffer)


class WrenchStampedTemplate:
    """geometry_msgs/msg/WrenchStamped of a planar force: force x, y set, z and torque zero.

    Parameters
    ----------
    frame_id : str
        The header's frame.
    """

    def __init__(self, frame_id: str) -> None:
        self.frame_id = frame_id
        types = message_types()
        vector3 = types['geometry_msgs/msg/Vector3']
        message = types[msgdefs.WRENCH_STAMPED](
            header=header(frame_id, 0), wrench=types['geometry_msgs/msg/Wrench'](
                force=vector3(x=0.0, y=0.0, z=0.0), torque=vector3(x=0.0, y=0.0, z=0.0)))
        self._buffer, layout = _layout(message, msgdefs.WRENCH_STAMPED)
        self._stamp_at = _offset(layout, 'header', 'stamp', 'sec')
        self._force_at = _offset(layout, 'wrench', 'force', 'x')
        if _offset(layout, 'wrench', 'force', 'y') != self._force_at + 8:
            raise AssertionError('wrench.force: x and y are not contiguous float64')

    def encode(self, stamp_ns: int, force_x: float, force_y: float) -> bytes:
        """The message stamped ``stamp_ns`` (ns) with the force (``force_x``, ``force_y``), N."""
        buffer = self._buffer
        _STAMP.pack_into(buffer, self._stamp_at, *split_stamp(stamp_ns))
        _FORCE_XY.pack_into(buffer, self._force_at, force_x, force_y)
        return bytes(buffer)


def _float64s(values: list[float]) -> npt.NDArray[np.float64]:
    return np.array(values, dtype=np.float64)   # rosbags' type of a float64[]
