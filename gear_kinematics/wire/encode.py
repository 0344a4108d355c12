"""The CDR bytes of every message the node publishes and records: the one owner of the layouts.

The node serializes each message once, here, publishes those bytes raw and hands the same bytes
to the recorder. Encoding is little-endian plain CDR (XCDR1, encapsulation ``00 01 00 00``),
as rmw_fastrtps and rosbag2 write it; alignment counts from the first byte after the
encapsulation header and padding bytes are zero, so the bytes equal rosbags'
``serialize_cdr`` of the same message, then zero-padded to a multiple of 4 bytes: Fast DDS
pads every payload so on its way to another process (a raw subscriber gets it padded, and
rosbag2 records it so), and the node's bytes are the same on the wire and in its bag. Readers
take up to 3 such bytes (rosbags, mcap_ros2, rclpy). ``rclpy.serialization.serialize_message``
is never used for what is published or recorded: the Jazzy wheels hand back the rmw's
estimated size, with stray trailing bytes (a JointState with an empty ``effort`` came out 4
bytes too long, past any padding).

Two speeds:

* Templates for the per-sample messages (:class:`JointStateTemplate`,
  :class:`JointTrajectoryTemplate`, :func:`float64_cdr`): the layout is built once, with its
  strings (frame_id, names), and each sample only patches numbers in place with precompiled
  :class:`struct.Struct` objects. A template is rebuilt only when a string changes. Its
  ``writes`` name those patches (:class:`Write`): ``encode`` makes them, and the node's
  per-sample program (:mod:`gear_kinematics.wire.sample`) compiles them into its code.
* :class:`CdrWriter` for what has variable parts and is off the per-sample path (String,
  DiagnosticArray, and the layout of the markers, whose points are then patched).

Pure Python (struct only): no ROS import, so the layouts are tested without a ROS graph.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
import struct
from typing import Any, NamedTuple

__all__ = ['CDR_LE', 'CdrWriter', 'DiagnosticStatusData', 'JointStateTemplate',
           'JointTrajectoryTemplate', 'MarkerArrayTemplate', 'MarkerSpec', 'diagnostic_array_cdr',
           'float64_cdr', 'float64_value', 'split_stamp', 'string_cdr', 'Write']

#: Encapsulation header: plain CDR, little endian, no options.
CDR_LE = b'\x00\x01\x00\x00'
_NS_PER_S = 1_000_000_000

_U32 = struct.Struct('<I')
_STAMP = struct.Struct('<iI')
_FLOAT64_MSG = struct.Struct('<4sd')
_F64_LE = struct.Struct('<d')
_F64_BE = struct.Struct('>d')


class Write(NamedTuple):
    """``pack_into(buffer, offset, *values)``: one patch of a template's numbers."""

    pack_into: Callable[..., None]
    buffer: bytearray
    offset: int
    values: tuple[Any, ...]


#: A planar joint's transform after its x, y: z = 0 and the identity rotation (x, y, z, w).
_TRANSFORM_REST = (0.0, 0.0, 0.0, 0.0, 1.0)


def split_stamp(stamp_ns: int) -> tuple[int, int]:
    """(sec, nanosec) of builtin_interfaces/Time for a time in ns (floor, as rclpy's Time)."""
    return divmod(stamp_ns, _NS_PER_S)


class CdrWriter:
    """Appends CDR fields to a growing buffer, aligning each to its size.

    Offsets (:attr:`offset`) are absolute in the final bytes, encapsulation header included,
    so that a template can patch the field it recorded.
    """

    __slots__ = ('buffer',)

    def __init__(self) -> None:
        self.buffer = bytearray(CDR_LE)

    @property
    def offset(self) -> int:
        """The absolute offset of the next byte."""
        return len(self.buffer)

    def align(self, size: int) -> None:
        """Pad with zeros to a multiple of ``size`` (1, 2, 4 or 8), counted from the body."""
        pad = -(len(self.buffer) - 4) % size
        if pad:
            self.buffer += bytes(pad)

    def pack(self, fmt: str, *values: object, align: int) -> int:
        """Append ``values`` packed by the struct format ``fmt`` (no '<'); return its offset."""
        self.align(align)
        at = len(self.buffer)
        self.buffer += struct.pack('<' + fmt, *values)
        return at

    def u8(self, value: int) -> int:
        """uint8, byte, char or bool (0/1)."""
        return self.pack('B', value, align=1)

    def i32(self, value: int) -> int:
        """int32."""
        return self.pack('i', value, align=4)

    def u32(self, value: int) -> int:
        """uint32 (also a sequence's length)."""
        return self.pack('I', value, align=4)

    def f32(self, *values: float) -> int:
        """One or more consecutive float32."""
        return self.pack(f'{len(values)}f', *values, align=4)

    def f64(self, *values: float) -> int:
        """One or more consecutive float64."""
        return self.pack(f'{len(values)}d', *values, align=8)

    def string(self, text: str) -> int:
        """A string: uint32 length including the NUL, UTF-8 bytes, NUL."""
        data = text.encode('utf-8')
        if b'\x00' in data:
            raise ValueError(f'a CDR string cannot hold NUL characters: {text!r}')
        at = self.u32(len(data) + 1)
        self.buffer += data + b'\x00'
        return at

    def strings(self, texts: Sequence[str]) -> None:
        """A string[] sequence."""
        self.u32(len(texts))
        for text in texts:
            self.string(text)

    def stamp(self, sec: int = 0, nanosec: int = 0) -> int:
        """builtin_interfaces/Time (or Duration); returns the offset of ``sec``."""
        return self.pack('iI', sec, nanosec, align=4)

    def header(self, frame_id: str, sec: int = 0, nanosec: int = 0) -> int:
        """std_msgs/Header; returns the offset of its stamp."""
        at = self.stamp(sec, nanosec)
        self.string(frame_id)
        return at

    def float64s(self, values: Sequence[float]) -> int:
        """A float64[] sequence; returns the offset of its first element."""
        self.u32(len(values))
        if not values:  # an empty sequence is its count alone: no alignment after it
            return len(self.buffer)
        self.align(8)
        at = len(self.buffer)
        self.buffer += struct.pack(f'<{len(values)}d', *values)
        return at

    def pad(self) -> None:
        """Zero-pad the message to a multiple of 4 bytes (the end of a DDS payload)."""
        self.buffer += bytes(-len(self.buffer) % 4)

    def getvalue(self) -> bytes:
        """The message, padded to a multiple of 4 bytes."""
        self.pad()
        return bytes(self.buffer)


# --- std_msgs/Float64 and std_msgs/String -----------------------------------------------

def float64_cdr(value: float) -> bytes:
    """std_msgs/msg/Float64 (12 bytes: no padding)."""
    return _FLOAT64_MSG.pack(CDR_LE, value)


def float64_value(data: bytes | bytearray | memoryview) -> float:
    """The ``data`` of a std_msgs/msg/Float64 in CDR of either endianness.

    Raises
    ------
    ValueError
        If ``data`` is too short or has no CDR encapsulation header.
    """
    if len(data) < 12 or data[0] != 0 or data[1] > 1:
        raise ValueError(f'not a CDR std_msgs/Float64: {bytes(data[:16])!r}')
    return float((_F64_LE if data[1] else _F64_BE).unpack_from(data, 4)[0])


def string_cdr(text: str) -> bytes:
    """std_msgs/msg/String."""
    writer = CdrWriter()
    writer.string(text)
    return writer.getvalue()


# --- sensor_msgs/JointState ---------------------------------------------------------------

class JointStateTemplate:
    """sensor_msgs/msg/JointState with fixed names and frame, positions and velocities set.

    ``effort`` is empty, as the node publishes it.

    Parameters
    ----------
    names : sequence of str
        The joint names, in the order of the values given to :meth:`encode`.
    frame_id : str
        The header's frame.
    """

    def __init__(self, names: Sequence[str], frame_id: str) -> None:
        self.names = tuple(names)
        self.frame_id = frame_id
        n = len(self.names)
        writer = CdrWriter()
        self._stamp_at = writer.header(frame_id)
        writer.strings(self.names)
        self._position_at = writer.float64s([0.0] * n)
        self._velocity_at = writer.float64s([0.0] * n)
        writer.float64s([])
        writer.pad()
        self._buffer = writer.buffer
        self._values = struct.Struct(f'<{n}d')

    def encode(self, stamp_ns: int, position: Sequence[float], velocity: Sequence[float]
               ) -> bytes:
        """The message stamped ``stamp_ns`` (ns) with ``position`` and ``velocity``."""
        for pack_into, buffer, offset, values in self.writes(*split_stamp(stamp_ns),
                                                             position, velocity):
            pack_into(buffer, offset, *values)
        return bytes(self._buffer)

    def writes(self, sec: Any, nanosec: Any, position: Sequence[Any], velocity: Sequence[Any]
               ) -> list[Write]:
        """The numbers of one message as writes into the template's buffer (see :class:`Write`).

        :meth:`encode` makes them; the node's per-sample program (:mod:`gear_kinematics.wire.
        sample`) compiles them into its code, and then takes the bytes with :meth:`message`.
        """
        buffer = self._buffer
        return [Write(_STAMP.pack_into, buffer, self._stamp_at, (sec, nanosec)),
                Write(self._values.pack_into, buffer, self._position_at, tuple(position)),
                Write(self._values.pack_into, buffer, self._velocity_at, tuple(velocity))]

    def message(self) -> bytes:
        """The message as its buffer holds it now (after its :meth:`writes` were made)."""
        return bytes(self._buffer)


# --- trajectory_msgs/MultiDOFJointTrajectory ----------------------------------------------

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
        writer = CdrWriter()
        self._stamp_at = writer.header(frame_id)
        writer.strings(self.joint_names)
        writer.u32(1)                                   # points
        # Transform: translation (3) then rotation (4); Twist: linear (3) then angular (3).
        twists = [0.0] * (6 * n)
        writer.u32(n)
        self._transforms_at = writer.f64(*(0.0, 0.0, *_TRANSFORM_REST) * n)
        writer.u32(n)
        self._velocities_at = writer.f64(*twists)
        writer.u32(n)
        self._accelerations_at = writer.f64(*twists)
        writer.stamp()                                  # time_from_start
        writer.pad()
        self._buffer = writer.buffer
        self._pack_transforms = struct.Struct(f'<{7 * n}d').pack_into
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
        for pack_into, buffer, offset, values in self.writes(
                *split_stamp(stamp_ns), position_xy, velocity_xy, acceleration_xy):
            pack_into(buffer, offset, *values)
        return bytes(self._buffer)

    def writes(self, sec: Any, nanosec: Any, position_xy: Sequence[Any],
               velocity_xy: Sequence[Any], acceleration_xy: Sequence[Any]) -> list[Write]:
        """The numbers of one message as writes into the template's buffer (see :class:`Write`).

        As :meth:`JointStateTemplate.writes`; the arguments are :meth:`encode`'s.
        """
        buffer = self._buffer
        transforms: list[Any] = []
        for i in range(len(self.joint_names)):   # translation x, y, 0; rotation identity
            transforms += (position_xy[2 * i], position_xy[2 * i + 1], *_TRANSFORM_REST)
        return [Write(_STAMP.pack_into, buffer, self._stamp_at, (sec, nanosec)),
                Write(self._pack_transforms, buffer, self._transforms_at, tuple(transforms)),
                Write(self._pack_twists, buffer, self._velocities_at, tuple(velocity_xy)),
                Write(self._pack_twists, buffer, self._accelerations_at,
                      tuple(acceleration_xy))]

    def message(self) -> bytes:
        """The message as its buffer holds it now (after its :meth:`writes` were made)."""
        return bytes(self._buffer)


# --- diagnostic_msgs/DiagnosticArray ------------------------------------------------------

class DiagnosticStatusData(NamedTuple):
    """The fields of one diagnostic_msgs/DiagnosticStatus (``level``: 0 OK ... 3 STALE)."""

    level: int
    name: str
    message: str
    hardware_id: str
    values: tuple[tuple[str, str], ...]


def diagnostic_array_cdr(stamp_ns: int, statuses: Sequence[DiagnosticStatusData],
                         frame_id: str = '') -> bytes:
    """diagnostic_msgs/msg/DiagnosticArray (off the per-sample path: built whole)."""
    writer = CdrWriter()
    writer.header(frame_id, *split_stamp(stamp_ns))
    writer.u32(len(statuses))
    for status in statuses:
        writer.u8(status.level)
        writer.string(status.name)
        writer.string(status.message)
        writer.string(status.hardware_id)
        writer.u32(len(status.values))
        for key, value in status.values:
            writer.string(key)
            writer.string(value)
    return writer.getvalue()


# --- visualization_msgs/MarkerArray -------------------------------------------------------

class MarkerSpec(NamedTuple):
    """The fixed part of one visualization_msgs/Marker (action ADD, identity orientation).

    ``points`` is how many geometry_msgs/Point the marker carries (their coordinates are
    patched per update); ``colors`` is empty or one RGBA per point.
    """

    ns: str
    id: int
    type: int
    scale: tuple[float, float, float]
    color: tuple[float, float, float, float]
    points: int = 0
    colors: tuple[tuple[float, float, float, float], ...] = ()
    text: str = ''


class MarkerArrayTemplate:
    """visualization_msgs/msg/MarkerArray of fixed markers whose positions are patched.

    Parameters
    ----------
    markers : sequence of MarkerSpec
    frame_id : str
        The frame of every marker's header.
    """

    def __init__(self, markers: Sequence[MarkerSpec], frame_id: str) -> None:
        self.markers = tuple(markers)
        self.frame_id = frame_id
        writer = CdrWriter()
        writer.u32(len(self.markers))
        self._stamps_at: list[int] = []
        self._positions_at: list[int] = []
        self._points_at: list[int] = []
        for spec in self.markers:
            self._stamps_at.append(writer.header(frame_id))
            writer.string(spec.ns)
            writer.pack('iii', spec.id, spec.type, 0, align=4)       # id, type, action ADD
            self._positions_at.append(writer.f64(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0))  # pose
            writer.f64(*spec.scale)
            writer.f32(*spec.color)
            writer.stamp()                                          # lifetime 0: forever
            writer.u8(0)                                            # frame_locked
            writer.u32(spec.points)
            self._points_at.append(writer.f64(*([0.0] * (3 * spec.points)))
                                   if spec.points else writer.offset)
            writer.u32(len(spec.colors))
            for rgba in spec.colors:
                writer.f32(*rgba)
            writer.string('')                                       # texture_resource
            writer.header('')                                       # texture: header,
            writer.string('')                                       # format,
            writer.u32(0)                                           # data
            writer.u32(0)                                           # uv_coordinates
            writer.string(spec.text)
            writer.string('')                                       # mesh_resource
            writer.string('')                                       # mesh_file: filename,
            writer.u32(0)                                           # data
            writer.u8(0)                                            # embedded materials
        writer.pad()
        self._buffer = writer.buffer
        self._packs = [struct.Struct(f'<{3 * spec.points}d').pack_into for spec in self.markers]

    def encode(self, stamp_ns: int, points: Sequence[Sequence[float] | None],
               positions: Sequence[tuple[float, float, float] | None]) -> bytes:
        """The array stamped ``stamp_ns`` (ns).

        Parameters
        ----------
        points : sequence, one per marker
            The marker's points as x0, y0, z0, x1, ... (m), or None to keep them.
        positions : sequence, one per marker
            The marker's pose position (x, y, z) in m, or None to keep it.
        """
        buffer = self._buffer
        sec, nanosec = split_stamp(stamp_ns)
        for at in self._stamps_at:
            _STAMP.pack_into(buffer, at, sec, nanosec)
        for pack, at, xyz in zip(self._packs, self._points_at, points, strict=True):
            if xyz is not None:
                pack(buffer, at, *xyz)
        for at, position in zip(self._positions_at, positions, strict=True):
            if position is not None:
                struct.pack_into('<3d', buffer, at, *position)
        return bytes(buffer)
