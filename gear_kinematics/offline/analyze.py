"""`gear-kinematics analyze BAG`: check a recording of the node against the model, offline.

A recording is a rosbag2 directory (``metadata.yaml`` and its ``.mcap`` files) or a bare
``.mcap`` file, from the node or from anything else that publishes ``actuator/length``
(std_msgs/Float64, m) or ``joint_states`` (sensor_msgs/JointState; position of
``actuator_ab`` is s in m). No ROS runtime is needed: the MCAP records are read here and the
CDR payloads decoded without rclpy.

Reading is built for hour-long recordings (a million messages). Chunks are read through the
summary's chunk index, or, when the file has no usable summary (a recording that crashed or
was cut), by streaming the data section up to the first unreadable record. The fixed-layout
payloads (Float64, JointState, MultiDOFJointTrajectory) are decoded in bulk: the first
payload of each length on a channel is walked once by :func:`cdr_layout`, which finds the
offset of every field and the bytes that fix the layout (sequence lengths, strings); every
payload of that length whose layout bytes are identical to the template's then has its values
at the same offsets, read for all of them at once with numpy. Any other payload is decoded
by rosbags' generic CDR decoder, and so are the first and last payloads each template
decoded in each chunk, whose values must agree exactly with the bulk read (else the analysis
stops with an internal error).

The model is then evaluated once, vectorised, at every recorded actuator length, and the
recorded outputs are compared with it (see :func:`analyze_recording`).
"""

from __future__ import annotations

import argparse
from collections.abc import Mapping, Sequence
import contextlib
from dataclasses import dataclass, field
import datetime
import json
import math
import os
from pathlib import Path
import struct
from typing import Any, BinaryIO
import zlib

import numpy as np
import numpy.typing as npt

from gear_kinematics.errors import AssemblyError, GearKinematicsError
from gear_kinematics.model.config import load_geometry
from gear_kinematics.model.geometry import Geometry
from gear_kinematics.model.kinematics import assembles, d2_mm, Solution, solve
from gear_kinematics.model.topology import MOBILE_JOINTS
from gear_kinematics.ros import diagnostics as health
from gear_kinematics.wire import topics
from gear_kinematics.wire.si import JOINT_NAMES, M_PER_MM, RAD_PER_DEG

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

TOPIC_LENGTH = topics.INPUT
TOPIC_JOINT_STATES = topics.JOINT_STATES
TOPIC_JOINTS = topics.JOINTS
TOPIC_DIAGNOSTICS = topics.DIAGNOSTICS.lstrip('/')  # names are matched without the slash
TYPE_LENGTH = 'std_msgs/msg/Float64'
TYPE_JOINT_STATES = 'sensor_msgs/msg/JointState'
TYPE_JOINTS = 'trajectory_msgs/msg/MultiDOFJointTrajectory'
TYPE_DIAGNOSTICS = 'diagnostic_msgs/msg/DiagnosticArray'

READ_INDEXED = 'indexed'
READ_STREAMING = 'streaming'

_MCAP_MAGIC = b'\x89MCAP0\r\n'
_METADATA_FILE = 'metadata.yaml'
_NS_PER_S = 1_000_000_000
_MM_PER_M = 1.0 / M_PER_MM
_DEG_PER_RAD = 1.0 / RAD_PER_DEG
_ACTUATOR = JOINT_NAMES[0]
# Bulk-decoded payloads compared with the generic decoder: the first and last of each batch.
_VERIFY_PER_BATCH = 2
# Templates kept per (channel, payload length); payloads matching none are decoded one by one.
_MAX_TEMPLATES = 8
# Payloads of a batch that may fail to lay out before the rest is decoded one by one.
_MAX_LAYOUT_FAILURES = 3


class AnalysisError(GearKinematicsError):
    """A recording that cannot be analysed (one line naming the file and why)."""


# --- MCAP records -------------------------------------------------------------------------

_OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK = 3, 4, 5, 6
_OP_DATA_END = 0x0F
_OP_PRIVATE = 0x80  # opcodes from here on are application records, skipped
_KNOWN_OPCODES = frozenset(range(0x01, 0x10))
_RECORD_HEAD = struct.Struct('<BQ')
_U16 = struct.Struct('<H')
_U32 = struct.Struct('<I')
_U64 = struct.Struct('<Q')
_CHUNK_HEAD = struct.Struct('<QQQI')  # start, end, uncompressed size, uncompressed CRC
_MESSAGE_HEAD = 22  # channel id u16, sequence u32, log time u64, publish time u64


class _CorruptError(Exception):
    """A record that cannot be read (inside this module only)."""


@dataclass(frozen=True)
class _Schema:
    id: int
    name: str
    encoding: str
    data: bytes


@dataclass(frozen=True)
class _Channel:
    id: int
    schema_id: int
    topic: str
    message_encoding: str


def _string(body: bytes, pos: int) -> tuple[str, int]:
    (length,) = _U32.unpack_from(body, pos)
    end = pos + 4 + length
    if end > len(body):
        raise _CorruptError('string past the end of its record')
    return body[pos + 4:end].decode('utf-8'), end


def _parse_schema(body: bytes) -> _Schema:
    try:
        (schema_id,) = _U16.unpack_from(body, 0)
        name, pos = _string(body, 2)
        encoding, pos = _string(body, pos)
        (length,) = _U32.unpack_from(body, pos)
    except (struct.error, UnicodeDecodeError) as exc:
        raise _CorruptError(f'schema record: {exc}') from None
    return _Schema(schema_id, name, encoding, bytes(body[pos + 4:pos + 4 + length]))


def _parse_channel(body: bytes) -> _Channel:
    try:
        channel_id, schema_id = struct.unpack_from('<HH', body, 0)
        topic, pos = _string(body, 4)
        encoding, _ = _string(body, pos)
    except (struct.error, UnicodeDecodeError) as exc:
        raise _CorruptError(f'channel record: {exc}') from None
    return _Channel(channel_id, schema_id, topic, encoding)


def _decompress(compression: str, data: bytes, size: int) -> bytes:
    if compression == '':
        return data
    if compression == 'zstd':
        import zstandard
        return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    if compression == 'lz4':
        import lz4.frame  # type: ignore[import-untyped]
        return bytes(lz4.frame.decompress(data))
    raise _CorruptError(f'unsupported chunk compression {compression!r}')


def _chunk_records(body: bytes) -> bytes:
    """The decompressed, CRC-checked records of a chunk record's body."""
    try:
        _, _, size, crc = _CHUNK_HEAD.unpack_from(body, 0)
        compression, pos = _string(body, _CHUNK_HEAD.size)
        (length,) = _U64.unpack_from(body, pos)
        data = body[pos + 8:pos + 8 + length]
        if len(data) != length:
            raise _CorruptError('chunk records past the end of the chunk')
        records = _decompress(compression, data, size)
    except _CorruptError:
        raise
    except Exception as exc:  # zstd and lz4 raise their own error types on bad data
        raise _CorruptError(f'chunk cannot be decompressed: {_one_line(exc)}') from None
    if len(records) != size:
        raise _CorruptError(f'chunk decompressed to {len(records)} bytes, expected {size}')
    if crc and zlib.crc32(records) != crc:
        raise _CorruptError('chunk CRC mismatch')
    return records


@dataclass
class _Batch:
    """The messages of one chunk (or of a run of unchunked records): where each one is."""

    buffer: bytes
    body: list[int] = field(default_factory=list)     # offset of each message record's body
    length: list[int] = field(default_factory=list)   # its body length


class _Sink:
    """What a file reader feeds: schemas, channels and batches of messages."""

    def schema(self, schema: _Schema) -> None:
        raise NotImplementedError

    def channel(self, channel: _Channel) -> None:
        raise NotImplementedError

    def batch(self, batch: _Batch) -> None:
        raise NotImplementedError


def _walk_records(buffer: bytes, sink: _Sink) -> None:
    """Feed the schema, channel and message records packed in ``buffer`` (a chunk's records).

    The per-message work is one header unpack and two appends: everything else about the
    messages is read later, for all of them at once.
    """
    batch = _Batch(buffer)
    bodies, lengths = batch.body, batch.length
    head = _RECORD_HEAD.unpack_from
    pos, end = 0, len(buffer)
    try:
        while pos < end:
            opcode, length = head(buffer, pos)
            body = pos + 9
            pos = body + length
            if opcode == _OP_MESSAGE:
                bodies.append(body)
                lengths.append(length)
            elif opcode == _OP_SCHEMA:
                sink.schema(_parse_schema(buffer[body:pos]))
            elif opcode == _OP_CHANNEL:
                sink.channel(_parse_channel(buffer[body:pos]))
    except struct.error:
        raise _CorruptError('a record inside a chunk is cut short') from None
    if pos != end:
        raise _CorruptError('the last record of a chunk runs past its end')
    if bodies:
        sink.batch(batch)


@dataclass(frozen=True)
class FileRead:
    """How one ``.mcap`` file was read.

    ``mode`` is :data:`READ_INDEXED` (through the summary's chunk index) or
    :data:`READ_STREAMING` (record by record, because the summary was missing or unusable);
    ``complete`` is False when streaming stopped at an unreadable record before the end of
    the data section, whose ``unreadable_bytes`` were then ignored.
    """

    path: str
    mode: str
    complete: bool
    unreadable_bytes: int
    reason: str | None  # why the indexed read was not used, or None


def _read_indexed(stream: BinaryIO, sink: _Decoder) -> bool:
    """Read every chunk through the summary; False if the file has no usable summary.

    Raises
    ------
    _CorruptError
        If a chunk the index points to cannot be read, or the messages read are not as many
        as the summary's statistics count (messages outside chunks, say).
    """
    from mcap.reader import SeekingReader

    try:
        stream.seek(0)
        summary = SeekingReader(stream).get_summary()
    except Exception:  # a missing footer or a damaged summary: mcap raises assorted errors
        return False
    if summary is None or not summary.chunk_indexes:
        return False
    for schema in summary.schemas.values():
        sink.schema(_Schema(schema.id, schema.name, schema.encoding, bytes(schema.data)))
    for channel in summary.channels.values():
        sink.channel(_Channel(channel.id, channel.schema_id, channel.topic,
                              channel.message_encoding))
    for index in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
        stream.seek(index.chunk_start_offset)
        record = stream.read(index.chunk_length)
        if len(record) != index.chunk_length or record[0] != _OP_CHUNK:
            raise _CorruptError('a chunk index points past the end of the file or at no chunk')
        _walk_records(_chunk_records(record[9:]), sink)
    stats = summary.statistics
    read = sum(sink.counts.values())
    if stats is not None and stats.message_count != read:
        raise _CorruptError(f'{read} messages in the chunks, the statistics count '
                            f'{stats.message_count}')
    return True


def _read_streaming(stream: BinaryIO, size: int, sink: _Sink) -> tuple[bool, int]:
    """Read the data section record by record; (reached its end, offset read up to)."""
    pos = len(_MCAP_MAGIC)
    stream.seek(pos)
    loose = _Batch(b'')
    loose_parts: list[bytes] = []
    loose_size = 0

    def flush_loose() -> None:
        nonlocal loose, loose_parts, loose_size
        if loose.body:
            sink.batch(_Batch(b''.join(loose_parts), loose.body, loose.length))
        loose, loose_parts, loose_size = _Batch(b''), [], 0

    complete = False
    try:
        while True:
            head = stream.read(9)
            if len(head) < 9:
                break
            opcode, length = _RECORD_HEAD.unpack(head)
            if (opcode not in _KNOWN_OPCODES and opcode < _OP_PRIVATE) \
                    or pos + 9 + length > size:
                break  # a cut, or a zero-filled tail after a power loss
            body = stream.read(length)
            if len(body) < length:
                break
            if opcode == _OP_DATA_END:
                pos += 9 + length
                complete = True
                break
            if opcode == _OP_MESSAGE:
                loose_parts.append(body)
                loose.body.append(loose_size)
                loose.length.append(length)
                loose_size += length
                if loose_size > 1 << 22:
                    flush_loose()
            elif opcode == _OP_CHUNK:
                flush_loose()
                _walk_records(_chunk_records(body), sink)
            elif opcode == _OP_SCHEMA:
                sink.schema(_parse_schema(body))
            elif opcode == _OP_CHANNEL:
                sink.channel(_parse_channel(body))
            pos += 9 + length
    except _CorruptError:
        pass  # the first unreadable record ends what can be used
    flush_loose()
    return complete, pos


def _read_file(path: Path) -> tuple[FileRead, _Decoder]:
    try:
        size = path.stat().st_size
        with open(path, 'rb') as stream:
            magic = stream.read(len(_MCAP_MAGIC))
            if magic != _MCAP_MAGIC:
                what = 'it is empty' if not magic else 'no MCAP magic at its start'
                raise AnalysisError(f'{path}: not an MCAP file ({what})')
            sink = _Decoder(path)
            try:
                if _read_indexed(stream, sink):
                    return FileRead(str(path), READ_INDEXED, True, 0, None), sink
                reason = 'the file has no usable summary (a crashed or cut recording?)'
            except _CorruptError as exc:
                reason = f'the indexed read failed ({exc})'
            sink = _Decoder(path)  # start again: nothing of the failed read is kept
            complete, read_to = _read_streaming(stream, size, sink)
            unreadable = 0 if complete else size - read_to
            return FileRead(str(path), READ_STREAMING, complete, unreadable, reason), sink
    except OSError as exc:
        raise AnalysisError(f'cannot read {path}: {_one_line(exc)}') from None


def bag_files(path: str | os.PathLike[str]) -> list[Path]:
    """The ``.mcap`` files of a recording, in order.

    Parameters
    ----------
    path : path
        A rosbag2 directory (its ``metadata.yaml`` names the files; without one, every
        ``*.mcap`` in it, sorted), the ``metadata.yaml`` of one, or an ``.mcap`` file.

    Raises
    ------
    AnalysisError
        If ``path`` does not exist or is no MCAP recording.
    """
    source = Path(path)
    if source.is_file() and source.name == _METADATA_FILE:
        source = source.parent
    if source.is_file():
        return [source]
    if not source.exists():
        raise AnalysisError(f'{source}: no such file or directory')
    if not source.is_dir():
        raise AnalysisError(f'{source}: not a file or directory')
    names: list[str] = []
    storage = ''
    with contextlib.suppress(OSError, ValueError, TypeError, KeyError, AttributeError,
                             ImportError):
        import yaml
        info = yaml.safe_load((source / _METADATA_FILE).read_text(encoding='utf-8'))
        info = info['rosbag2_bagfile_information']
        storage = str(info.get('storage_identifier', ''))
        names = [str(n) for n in info['relative_file_paths']]
    if storage and storage != 'mcap':
        raise AnalysisError(f'{source}: a {storage} bag; only MCAP bags can be analysed '
                            '(record with --storage mcap)')
    files = [source / n for n in names if (source / n).is_file()]
    if not files:
        files = sorted(p for p in source.glob('*.mcap') if p.is_file())
    if not files:
        db3 = ' (sqlite3 bags are not supported: record with --storage mcap)' \
            if any(source.glob('*.db3')) else ''
        raise AnalysisError(f'{source}: not a bag: no metadata.yaml nor .mcap file{db3}')
    return files


# --- CDR layout ---------------------------------------------------------------------------

_PRIMITIVES = {'bool': '<u1', 'byte': '<u1', 'char': '<u1', 'int8': '<i1', 'uint8': '<u1',
               'int16': '<i2', 'uint16': '<u2', 'int32': '<i4', 'uint32': '<u4',
               'int64': '<i8', 'uint64': '<u8', 'float32': '<f4', 'float64': '<f8'}
_NODE_BASE, _NODE_NAME, _NODE_ARRAY, _NODE_SEQUENCE = 1, 2, 3, 4  # rosbags' Nodetype
_CDR_LE = b'\x00\x01'


class IrregularPayloadError(Exception):
    """A payload :func:`cdr_layout` cannot lay out (big-endian, cut short, unknown type)."""


@dataclass(frozen=True)
class CdrLayout:
    """Where the fields of one little-endian CDR payload are.

    Attributes
    ----------
    fields : Mapping[tuple, tuple[int, str, int]]
        Field path (names and sequence indices, e.g. ``('points', 0, 'transforms', 3,
        'translation', 'x')``) -> (byte offset in the payload, numpy dtype, element count).
        A primitive array or sequence is one entry, its elements contiguous.
    strings : Mapping[tuple, str]
        Field path -> value of every string.
    layout_bytes : numpy.ndarray of intp, shape (K,)
        Offsets of the bytes that fix the layout: the encapsulation header, every sequence
        length and every string (length and characters). Another payload of the same length
        with these bytes equal has every field at the same offset, and the same strings.
    end : int
        Where the content ends; bytes beyond are padding.
    """

    fields: Mapping[tuple[Any, ...], tuple[int, str, int]]
    strings: Mapping[tuple[Any, ...], str]
    layout_bytes: npt.NDArray[np.intp]
    end: int


def cdr_layout(fielddefs: Mapping[str, Any], type_name: str, data: bytes) -> CdrLayout:
    """Walk one CDR payload of ``type_name`` and record where each field is.

    Parameters
    ----------
    fielddefs : Mapping
        rosbags' ``Typestore.fielddefs``: type name -> (constants, fields).
    type_name : str
        ``pkg/msg/Type`` of the payload.
    data : bytes
        The payload, starting with its 4-byte encapsulation header (CDR_LE only).

    Raises
    ------
    IrregularPayloadError
        If the payload is not little-endian CDR, is cut short, or uses a type or field kind
        this walker does not lay out (the caller decodes it generically instead).
    """
    if len(data) < 4 or data[:2] != _CDR_LE:
        raise IrregularPayloadError('not little-endian CDR')
    fields: dict[tuple[Any, ...], tuple[int, str, int]] = {}
    strings: dict[tuple[Any, ...], str] = {}
    layout = [0, 1, 2, 3]
    size = len(data)
    pos = 4

    def align(n: int) -> None:
        nonlocal pos
        pos = 4 + -(-(pos - 4) // n) * n

    def need(n: int) -> None:
        if pos + n > size:
            raise IrregularPayloadError('payload cut short')

    def read_u32() -> int:
        nonlocal pos
        align(4)
        need(4)
        (value,) = _U32.unpack_from(data, pos)
        layout.extend(range(pos, pos + 4))
        pos += 4
        return int(value)

    def primitive(base: str, count: int, path: tuple[Any, ...]) -> None:
        nonlocal pos
        dtype = _PRIMITIVES.get(base)
        if dtype is None:
            raise IrregularPayloadError(f'field type {base!r}')
        width = int(dtype[-1])
        if count:
            align(width)
            need(width * count)
        fields[path] = (pos, dtype, count)
        pos += width * count

    def string(path: tuple[Any, ...]) -> None:
        nonlocal pos
        length = read_u32()
        need(length)
        layout.extend(range(pos, pos + length))
        try:
            strings[path] = data[pos:pos + max(length - 1, 0)].decode('utf-8')
        except UnicodeDecodeError:
            raise IrregularPayloadError('a string is not UTF-8') from None
        pos += length

    def elements(desc: Any, count: int, path: tuple[Any, ...]) -> None:
        node, arg = desc
        if node == _NODE_BASE and arg[0] != 'string':
            primitive(arg[0], count, path)
            return
        if count > size - pos:
            raise IrregularPayloadError('sequence longer than the payload')
        for i in range(count):
            one(desc, path + (i,))

    def one(desc: Any, path: tuple[Any, ...]) -> None:
        node, arg = desc
        if node == _NODE_BASE:
            if arg[0] == 'string':
                string(path)
            else:
                primitive(arg[0], 1, path)
        elif node == _NODE_NAME:
            struct_fields(arg, path)
        elif node == _NODE_ARRAY:
            elements(arg[0], int(arg[1]), path)
        elif node == _NODE_SEQUENCE:
            elements(arg[0], read_u32(), path)
        else:
            raise IrregularPayloadError(f'field kind {node!r}')

    def struct_fields(name: str, path: tuple[Any, ...]) -> None:
        definition = fielddefs.get(name)
        if definition is None:
            raise IrregularPayloadError(f'type {name} is not defined')
        for field_name, desc in definition[1]:
            one(desc, path + (field_name,))

    struct_fields(type_name, ())
    return CdrLayout(fields, strings, np.array(layout, dtype=np.intp), pos)


# --- decoding the topics the analysis needs ----------------------------------------------

@dataclass(frozen=True)
class _Column:
    width: int
    dtype: str
    fill: float | int


# A topic's messages become these columns, one row per message, whichever decoder read them.
_COLUMNS: dict[str, dict[str, _Column]] = {
    TOPIC_LENGTH: {'data': _Column(1, '<f8', math.nan)},
    TOPIC_JOINT_STATES: {'sec': _Column(1, '<i4', 0), 'nanosec': _Column(1, '<u4', 0),
                         'position': _Column(len(JOINT_NAMES), '<f8', math.nan),
                         's_dot': _Column(1, '<f8', math.nan)},
    TOPIC_JOINTS: {'sec': _Column(1, '<i4', 0), 'nanosec': _Column(1, '<u4', 0),
                   'xy': _Column(2 * len(MOBILE_JOINTS), '<f8', math.nan)},
}
_TYPES = {TOPIC_LENGTH: TYPE_LENGTH, TOPIC_JOINT_STATES: TYPE_JOINT_STATES,
          TOPIC_JOINTS: TYPE_JOINTS, TOPIC_DIAGNOSTICS: TYPE_DIAGNOSTICS}
# (column, index in it, byte offset, dtype) for each value a bulk read extracts.
_Plan = list[tuple[str, int, int, str]]


def _plan(topic: str, layout: CdrLayout) -> _Plan:
    """Where a template's payloads hold the values of the topic's columns."""
    f = layout.fields
    plan: _Plan = []

    def stamp() -> None:
        sec = f.get(('header', 'stamp', 'sec'))
        nanosec = f.get(('header', 'stamp', 'nanosec'))
        if sec is None or nanosec is None:
            raise IrregularPayloadError('no header stamp')
        plan.extend([('sec', 0, sec[0], '<i4'), ('nanosec', 0, nanosec[0], '<u4')])

    if topic == TOPIC_LENGTH:
        plan.append(('data', 0, f[('data',)][0], '<f8'))
    elif topic == TOPIC_JOINT_STATES:
        stamp()
        names = _names(layout, 'name')
        position, velocity = f[('position',)], f[('velocity',)]
        for i, name in enumerate(names):
            if name in JOINT_NAMES and i < position[2]:
                plan.append(('position', JOINT_NAMES.index(name), position[0] + 8 * i, '<f8'))
            if name == _ACTUATOR and i < velocity[2]:
                plan.append(('s_dot', 0, velocity[0] + 8 * i, '<f8'))
    elif topic == TOPIC_JOINTS:
        stamp()
        for i, name in enumerate(_names(layout, 'joint_names')):
            x = f.get(('points', 0, 'transforms', i, 'translation', 'x'))
            y = f.get(('points', 0, 'transforms', i, 'translation', 'y'))
            if name in MOBILE_JOINTS and x is not None and y is not None:
                j = MOBILE_JOINTS.index(name)
                plan.extend([('xy', 2 * j, x[0], '<f8'), ('xy', 2 * j + 1, y[0], '<f8')])
    return plan


def _names(layout: CdrLayout, key: str) -> list[str]:
    names: list[str] = []
    while (key, len(names)) in layout.strings:
        names.append(layout.strings[(key, len(names))])
    return names


def _row_from_message(topic: str, msg: Any) -> dict[str, Any]:
    """The columns of one message decoded by rosbags (the generic path)."""
    if topic == TOPIC_LENGTH:
        return {'data': [float(msg.data)]}
    columns = _COLUMNS[topic]
    row = {name: [col.fill] * col.width for name, col in columns.items()}
    row['sec'] = [int(msg.header.stamp.sec)]
    row['nanosec'] = [int(msg.header.stamp.nanosec)]
    if topic == TOPIC_JOINT_STATES:
        position, velocity = list(msg.position), list(msg.velocity)
        for i, name in enumerate(msg.name):
            if name in JOINT_NAMES and i < len(position):
                row['position'][JOINT_NAMES.index(name)] = float(position[i])
            if name == _ACTUATOR and i < len(velocity):
                row['s_dot'][0] = float(velocity[i])
    else:
        transforms = msg.points[0].transforms if msg.points else []
        for i, name in enumerate(msg.joint_names):
            if name in MOBILE_JOINTS and i < len(transforms):
                j = MOBILE_JOINTS.index(name)
                row['xy'][2 * j] = float(transforms[i].translation.x)
                row['xy'][2 * j + 1] = float(transforms[i].translation.y)
    return row


@dataclass
class _Template:
    plan: _Plan
    layout_bytes: npt.NDArray[np.intp]
    expected: npt.NDArray[np.uint8]
    gather: npt.NDArray[np.intp]   # payload offsets to gather: values by dtype, then layout
    slices: list[tuple[str, slice, list[tuple[str, int]]]]  # dtype, gathered span, targets


def _template(topic: str, layout: CdrLayout, data: bytes) -> _Template:
    plan = _plan(topic, layout)
    gather: list[npt.NDArray[np.intp]] = []
    slices = []
    at = 0
    for dtype in sorted({p[3] for p in plan}):
        entries = [p for p in plan if p[3] == dtype]
        width = int(dtype[-1])
        for _, _, offset, _ in entries:
            gather.append(np.arange(offset, offset + width))
        span = slice(at, at + width * len(entries))
        slices.append((dtype, span, [(c, i) for c, i, _, _ in entries]))
        at = span.stop
    gather.append(layout.layout_bytes)
    expected = np.frombuffer(data, np.uint8)[layout.layout_bytes]
    return _Template(plan, layout.layout_bytes, expected, np.concatenate(gather).astype(np.intp),
                     slices)


@dataclass
class _TopicData:
    """The decoded rows of one topic, batch by batch, until they are concatenated."""

    topic: str
    log_time: list[IntArray] = field(default_factory=list)
    columns: dict[str, list[npt.NDArray[Any]]] = field(default_factory=dict)

    def add(self, log_time: IntArray, columns: Mapping[str, npt.NDArray[Any]]) -> None:
        self.log_time.append(log_time)
        for name, values in columns.items():
            self.columns.setdefault(name, []).append(values)


@dataclass(frozen=True)
class DecodeStats:
    """How the payloads of the analysed topics were decoded."""

    bulk: int        # read at template offsets
    generic: int     # decoded one by one by rosbags
    verified: int    # bulk-read payloads also decoded by rosbags and found identical


class _Decoder(_Sink):
    """Sorts the messages of one file by channel and decodes the analysed topics."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.schemas: dict[int, _Schema] = {}
        self.channels: dict[int, _Channel] = {}
        self.roles: dict[int, str | None] = {}
        self.counts: dict[int, int] = {}
        self.start_ns: int | None = None
        self.end_ns: int | None = None
        self.data = {t: _TopicData(t) for t in _COLUMNS}
        self.diagnostics: list[tuple[int, bytes, int]] = []  # log time, payload, channel
        self.templates: dict[tuple[int, int], list[_Template]] = {}
        self.stores: dict[int, Any] = {}
        self.bulk = self.generic = self.verified = 0

    # The sink ---------------------------------------------------------------------------

    def schema(self, schema: _Schema) -> None:
        self.schemas.setdefault(schema.id, schema)

    def channel(self, channel: _Channel) -> None:
        self.channels.setdefault(channel.id, channel)

    def batch(self, batch: _Batch) -> None:
        buf = np.frombuffer(batch.buffer, np.uint8)
        body = np.asarray(batch.body, dtype=np.intp)
        length = np.asarray(batch.length, dtype=np.intp)
        if np.any(length < _MESSAGE_HEAD):
            raise _CorruptError('a message record shorter than its header')
        channel = _gather(buf, body, 0, '<u2').astype(np.intp)
        log_time = _gather(buf, body, 6, '<u8').astype(np.int64)
        start = body + _MESSAGE_HEAD
        size = length - _MESSAGE_HEAD
        ids, counts = np.unique(channel, return_counts=True)
        roles = [self._role(c) for c in ids.tolist()]  # raises before anything is kept
        first, last = int(log_time.min()), int(log_time.max())
        self.start_ns = first if self.start_ns is None else min(self.start_ns, first)
        self.end_ns = last if self.end_ns is None else max(self.end_ns, last)
        for channel_id, count, role in zip(ids.tolist(), counts.tolist(), roles, strict=True):
            self.counts[channel_id] = self.counts.get(channel_id, 0) + count
            if role is None:
                continue
            rows = np.flatnonzero(channel == channel_id)
            if role == TOPIC_DIAGNOSTICS:
                for r in rows.tolist():
                    self.diagnostics.append((int(log_time[r]), batch.buffer[
                        start[r]:start[r] + size[r]], channel_id))
                continue
            for payload_size in np.unique(size[rows]).tolist():
                same = rows[size[rows] == payload_size]
                self._decode(role, channel_id, batch.buffer, buf, start[same],
                             int(payload_size), log_time[same])

    # Roles ------------------------------------------------------------------------------

    def _role(self, channel_id: int) -> str | None:
        if channel_id in self.roles:
            return self.roles[channel_id]
        channel = self.channels.get(channel_id)
        if channel is None:
            raise _CorruptError(f'a message on channel {channel_id}, which no record defines')
        topic = channel.topic.lstrip('/')
        role = topic if topic in _TYPES else None
        if role is not None:
            schema = self.schemas.get(channel.schema_id)
            type_name = _full_type_name(schema.name if schema else '')
            if type_name != _TYPES[role]:
                raise AnalysisError(f'{self.path}: topic {channel.topic} has type '
                                    f'{type_name or "(no schema)"}, expected {_TYPES[role]}')
            if channel.message_encoding != 'cdr':
                raise AnalysisError(f'{self.path}: topic {channel.topic} is encoded as '
                                    f'{channel.message_encoding!r}, expected cdr')
        self.roles[channel_id] = role
        return role

    def store(self, channel_id: int) -> Any:
        """The rosbags type store of the channel's schema (the bag's own definitions)."""
        schema_id = self.channels[channel_id].schema_id
        if schema_id not in self.stores:
            from rosbags.typesys import get_types_from_msg, get_typestore, Stores
            schema = self.schemas[schema_id]
            name = _full_type_name(schema.name)
            try:
                text = schema.data.decode('utf-8')
                if not text.strip():  # rosbags would make it an empty message
                    raise ValueError('no message definition')
                store = get_typestore(Stores.EMPTY)
                store.register(get_types_from_msg(text, name))
            except Exception:  # rosbags raises assorted errors on a bad definition
                store = get_typestore(Stores.ROS2_JAZZY)  # none usable: Jazzy's own
            self.stores[schema_id] = store
        return self.stores[schema_id]

    def decode_one(self, channel_id: int, payload: bytes, log_time_ns: int) -> Any:
        """One payload decoded by rosbags; AnalysisError naming the message if it cannot be."""
        channel = self.channels[channel_id]
        type_name = _TYPES[channel.topic.lstrip('/')]
        store = self.store(channel_id)
        try:
            return store.deserialize_cdr(payload, type_name)
        except Exception as exc:  # rosbags raises assorted errors on malformed CDR
            # rosbags refuses trailing bytes, which some serializers leave (rclpy's Jazzy
            # wheels: 4); cut them off if the content itself lays out.
            with contextlib.suppress(Exception):  # then the first error is the one to tell
                end = cdr_layout(store.fielddefs, type_name, payload).end
                if end < len(payload):
                    return store.deserialize_cdr(payload[:end], type_name)
            raise AnalysisError(f'{self.path}: cannot decode the {channel.topic} message '
                                f'logged at {log_time_ns} ns: {_one_line(exc)}') from None

    # Bulk decoding ----------------------------------------------------------------------

    def _new_template(self, role: str, channel_id: int, payload: bytes) -> _Template | None:
        """Lay out ``payload`` as a new template; None if it cannot be or enough exist."""
        known = self.templates.setdefault((channel_id, len(payload)), [])
        if len(known) >= _MAX_TEMPLATES:
            return None
        try:
            layout = cdr_layout(self.store(channel_id).fielddefs, _TYPES[role], payload)
            template = _template(role, layout, payload)
        except (IrregularPayloadError, KeyError):
            return None
        known.append(template)
        return template

    def _decode(self, role: str, channel_id: int, raw: bytes, buf: npt.NDArray[np.uint8],
                start: npt.NDArray[np.intp], size: int, log_time: IntArray) -> None:
        """Decode payloads of one size on one channel: in bulk where a template fits."""
        columns = _COLUMNS[role]
        out = {name: np.full((start.size, col.width), col.fill, dtype=col.dtype)
               for name, col in columns.items()}
        todo = np.arange(start.size)
        for template in self.templates.get((channel_id, size), []):
            todo = self._bulk(template, buf, start, todo, out, channel_id, raw, size, log_time,
                              role)
            if not todo.size:
                break
        generic: list[int] = []
        failures = 0
        while todo.size and failures < _MAX_LAYOUT_FAILURES:
            # A new template from the first payload left: it fits at least that one.
            first = int(start[todo[0]])
            new = self._new_template(role, channel_id, raw[first:first + size])
            if new is None:  # that one is irregular (or templates are full): decode it alone
                failures += 1
                generic.append(int(todo[0]))
                todo = todo[1:]
                continue
            todo = self._bulk(new, buf, start, todo, out, channel_id, raw, size, log_time,
                              role)
        generic.extend(todo.tolist())
        for r in generic:
            a = int(start[r])
            msg = self.decode_one(channel_id, raw[a:a + size], int(log_time[r]))
            for name, values in _row_from_message(role, msg).items():
                out[name][r] = values
        self.generic += len(generic)
        self.data[role].add(log_time, out)

    def _bulk(self, template: _Template, buf: npt.NDArray[np.uint8],
              start: npt.NDArray[np.intp], todo: npt.NDArray[np.intp],
              out: dict[str, npt.NDArray[Any]], channel_id: int, raw: bytes, size: int,
              log_time: IntArray, role: str) -> npt.NDArray[np.intp]:
        """Read the rows of ``todo`` that match ``template``; return the others."""
        gathered = buf[start[todo][:, None] + template.gather[None, :]]
        n_layout = template.layout_bytes.size
        match = np.all(gathered[:, gathered.shape[1] - n_layout:] == template.expected, axis=1)
        rows = todo[match]
        if not rows.size:
            return todo
        values = gathered[match]
        for dtype, span, targets in template.slices:
            block = np.ascontiguousarray(values[:, span]).view(dtype)
            for k, (column, index) in enumerate(targets):
                out[column][rows, index] = block[:, k]
        self.bulk += int(rows.size)
        for r in sorted({int(rows[0]), int(rows[-1])})[:_VERIFY_PER_BATCH]:
            a = int(start[r])
            msg = self.decode_one(channel_id, raw[a:a + size], int(log_time[r]))
            for name, expected in _row_from_message(role, msg).items():
                got = out[name][r]
                if not np.array_equal(got, np.asarray(expected, dtype=got.dtype),
                                      equal_nan=True):
                    raise AnalysisError(
                        f'{self.path}: internal error: the bulk decoding of {role} disagrees '
                        f'with the generic decoder at log time {int(log_time[r])} ns '
                        f'({name}: {got.tolist()} != {list(expected)})')
            self.verified += 1
        left: npt.NDArray[np.intp] = todo[~match]
        return left


def _gather(buf: npt.NDArray[np.uint8], offsets: npt.NDArray[np.intp], at: int,
            dtype: str) -> npt.NDArray[Any]:
    width = int(dtype[-1])
    return np.ascontiguousarray(buf[offsets[:, None] + np.arange(at, at + width)]).view(
        dtype)[:, 0]


def _full_type_name(name: str) -> str:
    """``pkg/msg/Type`` whether the schema spells it so or ``pkg/Type``."""
    parts = name.split('/')
    return f'{parts[0]}/msg/{parts[1]}' if len(parts) == 2 else name


# --- the recording ------------------------------------------------------------------------

@dataclass(frozen=True)
class TopicSeries:
    """The decoded messages of one analysed topic, in log-time order.

    ``columns`` maps a column name to an array with one row per message: for
    ``actuator/length`` ``data`` (N, 1) in m; for ``joint_states`` ``sec``, ``nanosec``
    (header stamp), ``position`` (N, 7) in :data:`~gear_kinematics.wire.si.JOINT_NAMES` order
    (NaN where a message lacks a joint) and ``s_dot`` (N, 1), the velocity of actuator_ab in
    m/s; for ``mechanism/joints`` ``sec``, ``nanosec`` and ``xy`` (N, 18), the x, y in m of
    each joint of :data:`~gear_kinematics.model.geometry.MOBILE_JOINTS`.
    """

    topic: str
    log_time_ns: IntArray
    columns: Mapping[str, npt.NDArray[Any]]

    @property
    def size(self) -> int:
        """Number of messages."""
        return int(self.log_time_ns.size)

    @property
    def stamp_ns(self) -> IntArray:
        """Header stamps in ns (topics with a header)."""
        sec = self.columns['sec'][:, 0].astype(np.int64)
        return sec * _NS_PER_S + self.columns['nanosec'][:, 0].astype(np.int64)


@dataclass(frozen=True)
class DiagnosticSample:
    """One status of one ``/diagnostics`` message."""

    log_time_ns: int
    name: str
    level: int


@dataclass(frozen=True)
class Recording:
    """What :func:`read_recording` decoded of a recording."""

    source: str
    files: tuple[FileRead, ...]
    messages_per_topic: Mapping[str, int]
    start_time_ns: int
    end_time_ns: int
    lengths: TopicSeries | None
    joint_states: TopicSeries | None
    joints: TopicSeries | None
    diagnostics: tuple[DiagnosticSample, ...]
    decoding: DecodeStats


def read_recording(path: str | os.PathLike[str]) -> Recording:
    """Read and decode a recording (see the module docstring for how).

    Parameters
    ----------
    path : path
        A rosbag2 directory, its ``metadata.yaml``, or an ``.mcap`` file.

    Raises
    ------
    AnalysisError
        If the path is no readable MCAP recording, holds no message at all, or a message of
        an analysed topic cannot be decoded.
    """
    files = bag_files(path)
    reads: list[FileRead] = []
    decoders: list[_Decoder] = []
    for file in files:
        read, decoder = _read_file(file)
        reads.append(read)
        decoders.append(decoder)
    counts: dict[str, int] = {}
    for decoder in decoders:
        for channel_id, count in decoder.counts.items():
            topic = decoder.channels[channel_id].topic
            counts[topic] = counts.get(topic, 0) + count
    starts = [d.start_ns for d in decoders if d.start_ns is not None]
    ends = [d.end_ns for d in decoders if d.end_ns is not None]
    if not starts:
        why = '' if all(r.complete for r in reads) else ' (no complete record)'
        raise AnalysisError(f'{path}: the recording holds no message{why}')
    series = {topic: _concatenate(topic, [d.data[topic] for d in decoders])
              for topic in _COLUMNS}
    diagnostics: list[DiagnosticSample] = []
    for decoder in decoders:
        for log_time_ns, payload, channel_id in decoder.diagnostics:
            msg = decoder.decode_one(channel_id, payload, log_time_ns)
            diagnostics.extend(DiagnosticSample(log_time_ns, str(status.name),
                                                _level(status.level))
                               for status in msg.status)
    diagnostics.sort(key=lambda d: d.log_time_ns)
    stats = DecodeStats(sum(d.bulk for d in decoders), sum(d.generic for d in decoders),
                        sum(d.verified for d in decoders))
    return Recording(str(path), tuple(reads), dict(sorted(counts.items())), min(starts),
                     max(ends), series[TOPIC_LENGTH], series[TOPIC_JOINT_STATES],
                     series[TOPIC_JOINTS], tuple(diagnostics), stats)


def _level(value: Any) -> int:
    if isinstance(value, (bytes, bytearray)):
        return int(value[0])
    return int(value)


def _concatenate(topic: str, parts: Sequence[_TopicData]) -> TopicSeries | None:
    log_times = [t for p in parts for t in p.log_time]
    if not log_times:
        return None
    log_time = np.concatenate(log_times)
    order = np.argsort(log_time, kind='stable')
    columns = {name: np.concatenate([v for p in parts for v in p.columns[name]])[order]
               for name in _COLUMNS[topic]}
    return TopicSeries(topic, log_time[order], columns)


# --- the analysis -------------------------------------------------------------------------

@dataclass(frozen=True)
class Deviation:
    """The largest deviation of one recorded output from the model.

    ``max_abs_error`` is in ``unit``: m for lengths and positions (the Euclidean distance in
    the plane for a joint position), rad for angles (wrapped to [0, pi]). ``t_s`` is the time
    of the message where it occurs, from the start of the recording; ``samples`` the number of
    compared messages. With no compared message, the error and its time are None.
    """

    unit: str
    max_abs_error: float | None
    log_time_ns: int | None
    t_s: float | None
    samples: int

    def json_dict(self) -> dict[str, Any]:
        """``max_abs_error_m`` and ``_mm`` (or ``_rad`` and ``_deg``), ``t_s``, ...."""
        scale, second = (_MM_PER_M, 'mm') if self.unit == 'm' else (_DEG_PER_RAD, 'deg')
        error = self.max_abs_error
        return {f'max_abs_error_{self.unit}': error,
                f'max_abs_error_{second}': None if error is None else error * scale,
                't_s': self.t_s, 'log_time_ns': self.log_time_ns, 'samples': self.samples}


@dataclass(frozen=True)
class LevelTimes:
    """Time a diagnostic status spent at each level, in s (see :func:`level_times_s`)."""

    ok_s: float
    warn_s: float
    error_s: float
    stale_s: float
    samples: int


@dataclass(frozen=True)
class Analysis:
    """The offline check of one recording (:func:`analyze_recording`).

    The model stations are the recorded actuator lengths: ``actuator/length`` when the
    recording has it, else the actuator_ab position of ``joint_states``.
    """

    source: str
    files: tuple[FileRead, ...]
    messages_per_topic: Mapping[str, int]
    start_time_ns: int
    end_time_ns: int
    length_topic: str
    samples: int                 # recorded actuator lengths
    samples_not_assembled: int   # lengths at which the linkage cannot assemble (not solved)
    s_min_mm: float | None
    s_max_mm: float | None
    stroke_min_mm: float
    stroke_max_mm: float
    stroke_fraction: float       # of [stroke_min, stroke_max] covered by [s_min, s_max]
    joint_states_deviation: Mapping[str, Deviation]
    joints_deviation: Mapping[str, Deviation]
    d2_max_mm: float | None
    d2_min_mm: float | None
    mu_H_max_deg: float | None
    mu_H_min_deg: float | None
    gamma_min_deg: float
    criterion_met: bool
    dyad_levels: LevelTimes | None
    input_levels: LevelTimes | None
    decoding: DecodeStats

    @property
    def start_time_s(self) -> float:
        """Log time of the first message, s since the epoch."""
        return self.start_time_ns / _NS_PER_S

    @property
    def end_time_s(self) -> float:
        """Log time of the last message, s since the epoch."""
        return self.end_time_ns / _NS_PER_S

    @property
    def duration_s(self) -> float:
        """From the first message to the last, s."""
        return (self.end_time_ns - self.start_time_ns) / _NS_PER_S

    @property
    def complete(self) -> bool:
        """Whether every file was read to its end."""
        return all(f.complete for f in self.files)

    def json_dict(self) -> dict[str, Any]:
        """The object ``analyze --json`` prints."""
        dyad, inputs = self.dyad_levels, self.input_levels
        return {
            'source': self.source,
            'read_mode': _read_mode(self.files),
            'complete': self.complete,
            'unreadable_bytes': sum(f.unreadable_bytes for f in self.files),
            'messages_per_topic': dict(self.messages_per_topic),
            'message_count': sum(self.messages_per_topic.values()),
            'start_time_ns': self.start_time_ns,
            'end_time_ns': self.end_time_ns,
            'start_time_s': self.start_time_s,
            'end_time_s': self.end_time_s,
            'duration_s': self.duration_s,
            'length_topic': self.length_topic,
            'samples': self.samples,
            'samples_not_assembled': self.samples_not_assembled,
            's_min_mm': self.s_min_mm,
            's_max_mm': self.s_max_mm,
            'stroke_min_mm': self.stroke_min_mm,
            'stroke_max_mm': self.stroke_max_mm,
            'stroke_fraction': self.stroke_fraction,
            'max_deviation': {
                TOPIC_JOINT_STATES: {k: v.json_dict()
                                     for k, v in self.joint_states_deviation.items()},
                TOPIC_JOINTS: {k: v.json_dict() for k, v in self.joints_deviation.items()},
            },
            'd2_max_mm': self.d2_max_mm,
            'd2_min_mm': self.d2_min_mm,
            'mu_H_max_deg': self.mu_H_max_deg,
            'mu_H_min_deg': self.mu_H_min_deg,
            'gamma_min_deg': self.gamma_min_deg,
            'criterion_met': self.criterion_met,
            'dyad_warn_s': None if dyad is None else dyad.warn_s,
            'dyad_error_s': None if dyad is None else dyad.error_s,
            'input_stale_s': None if inputs is None else inputs.stale_s,
            'decoding': {'bulk': self.decoding.bulk, 'generic': self.decoding.generic,
                         'verified': self.decoding.verified},
        }


def _read_mode(files: Sequence[FileRead]) -> str:
    return READ_STREAMING if any(f.mode == READ_STREAMING for f in files) else READ_INDEXED


def joint_positions_si(solution: Solution) -> FloatArray:
    """The positions of :data:`~gear_kinematics.wire.si.JOINT_NAMES` at N stations, shape (N, 7).

    The vectorised form of :func:`gear_kinematics.wire.si.lower_pairs` (same operations in the
    same order): m for actuator_ab, rad in (-pi, pi] or [0, pi] for the angles.
    """
    angle = solution.angle_deg
    alpha, beta, delta, nu, lam = (np.asarray(angle[n]) * RAD_PER_DEG
                                   for n in ('alpha', 'beta', 'delta', 'nu', 'lambda'))
    pi = math.pi
    return np.stack([
        np.asarray(solution.s_mm) * M_PER_MM, _wrap_rad(alpha + pi), _wrap_rad(beta),
        _wrap_rad(nu + pi), np.abs(_wrap_rad((beta + pi) - alpha)),
        np.abs(_wrap_rad(lam - (delta + pi))), np.abs(_wrap_rad((lam + pi) - nu)),
    ], axis=1)


def _wrap_rad(angle: FloatArray) -> FloatArray:
    """Wrap angles in rad to (-pi, pi], as :mod:`gear_kinematics.wire.si` does."""
    return np.asarray(angle - 2.0 * math.pi * np.ceil((angle - math.pi) / (2.0 * math.pi)))


def level_times_s(samples: Sequence[DiagnosticSample], end_time_ns: int) -> LevelTimes:
    """Integrate a status's level over log time (zero-order hold).

    Each level holds from the log time of the ``/diagnostics`` message that carries it to
    the log time of the next message carrying the same status, and the last one to
    ``end_time_ns`` (the end of the recording). Before the first such message the level is
    unknown and counts nowhere. The node publishes a status at once when its level changes
    and every second otherwise, so this is exact to within the recording's timing.
    """
    times = np.array([s.log_time_ns for s in samples] + [end_time_ns], dtype=np.int64)
    durations = np.maximum(np.diff(times), 0) / _NS_PER_S
    levels = np.array([s.level for s in samples], dtype=np.int64)
    total = {level: float(np.sum(durations[levels == level]))
             for level in (health.OK, health.WARN, health.ERROR, health.STALE)}
    return LevelTimes(total[health.OK], total[health.WARN], total[health.ERROR],
                      total[health.STALE], len(samples))


def _status_times(recording: Recording, name: str) -> LevelTimes | None:
    suffix = f': {name}'
    samples = [d for d in recording.diagnostics if d.name == name or d.name.endswith(suffix)]
    return level_times_s(samples, recording.end_time_ns) if samples else None


def _latest_at_or_before(times: IntArray, at: IntArray) -> IntArray:
    """Index of the latest of sorted ``times`` at or before each of ``at`` (-1: none)."""
    return np.searchsorted(times, at, side='right') - 1


def _deviation(unit: str, error: FloatArray, log_time: IntArray, start_ns: int) -> Deviation:
    ok = np.isfinite(error)
    if not np.any(ok):
        return Deviation(unit, None, None, None, 0)
    masked = np.where(ok, error, -1.0)
    i = int(np.argmax(masked))
    return Deviation(unit, float(error[i]), int(log_time[i]), (int(log_time[i]) - start_ns)
                     / _NS_PER_S, int(np.count_nonzero(ok)))


class _Stations:
    """The model solved at the assembled stations of one series of actuator lengths.

    ``ok`` marks the lengths that are positive, finite and assemble the linkage; ``index``
    maps each length to its row of ``solution`` (-1 where not ``ok``).
    """

    def __init__(self, geometry: Geometry, s_mm: FloatArray, s_dot_mm_s: FloatArray) -> None:
        self.s_mm = s_mm
        self.finite = np.isfinite(s_mm) & (s_mm > 0.0)
        self.ok = self.finite & assembles(geometry, np.where(self.finite, s_mm,
                                                             geometry.s0_mm))
        self.index = np.full(s_mm.shape, -1, dtype=np.intp)
        self.index[self.ok] = np.arange(int(np.count_nonzero(self.ok)))
        s_dot = np.where(np.isfinite(s_dot_mm_s), s_dot_mm_s, 0.0)[self.ok]
        self.solution: Solution | None = None
        if np.any(self.ok):
            try:
                self.solution = solve(geometry, s_mm[self.ok], s_dot)
            except AssemblyError as exc:
                raise AnalysisError(f'the model cannot be evaluated at a recorded length: '
                                    f'{exc}') from None


def analyze_recording(recording: Recording, geometry: Geometry) -> Analysis:
    """Re-evaluate the model at the recorded actuator lengths and compare the outputs.

    - The stations are the ``actuator/length`` samples (s_dot = 0: positions, d2 and mu_H do
      not depend on it) or, without that topic, the ``joint_states`` messages (s from
      actuator_ab, s_dot from its velocity where recorded).
    - ``joint_states`` is compared at its own s, solved with its own s_dot; its actuator_ab
      is compared with the latest ``actuator/length`` at or before it in log time (the input
      the node solved), and not at all without that topic.
    - ``mechanism/joints`` is compared at the s of the ``joint_states`` message with the same
      header stamp (the node stamps both outputs of an update alike), else at the latest
      ``actuator/length`` at or before it in log time, else at the latest ``joint_states``.
    - The dyad summary is over every station: d2 where triangle ABC closes, mu_H where the
      linkage assembles. The criterion is met when gamma_min <= mu_H <= 180 - gamma_min at
      every assembled station and no station has ABC closed but the dyad open (a dead centre
      reached or passed).
    - Time in each level of the 'Guiding dyad' and 'Actuator input' statuses: see
      :func:`level_times_s`.

    Raises
    ------
    AnalysisError
        If the recording has neither ``actuator/length`` nor ``joint_states`` with an
        actuator_ab position.
    """
    lengths, states = recording.lengths, recording.joint_states
    state_stations = length_stations = None
    if states is not None and np.any(np.isfinite(states.columns['position'][:, 0])):
        state_stations = _Stations(geometry, states.columns['position'][:, 0] * _MM_PER_M,
                                   states.columns['s_dot'][:, 0] * _MM_PER_M)
    if lengths is not None:
        s_m = lengths.columns['data'][:, 0]
        length_stations = _Stations(geometry, s_m * _MM_PER_M, np.zeros_like(s_m))
    if length_stations is not None:
        stations, length_topic = length_stations, TOPIC_LENGTH
    elif state_stations is not None:
        stations, length_topic = state_stations, TOPIC_JOINT_STATES
    else:
        what = ('joint_states has no actuator_ab position' if states is not None else
                f'no message on {TOPIC_LENGTH} nor {TOPIC_JOINT_STATES}')
        raise AnalysisError(f'{recording.source}: nothing to analyse: {what}')

    s_mm = stations.s_mm[stations.finite]
    lo, hi = sorted((geometry.s0_mm, geometry.s_end_mm))
    s_min = float(np.min(s_mm)) if s_mm.size else None
    s_max = float(np.max(s_mm)) if s_mm.size else None
    fraction = 0.0
    if s_min is not None and s_max is not None and hi > lo:
        fraction = max(0.0, min(s_max, hi) - max(s_min, lo)) / (hi - lo)
    dyad = _dyad_summary(geometry, stations)
    return Analysis(
        source=recording.source, files=recording.files,
        messages_per_topic=recording.messages_per_topic,
        start_time_ns=recording.start_time_ns, end_time_ns=recording.end_time_ns,
        length_topic=length_topic, samples=int(stations.s_mm.size),
        samples_not_assembled=int(stations.s_mm.size - np.count_nonzero(stations.ok)),
        s_min_mm=s_min, s_max_mm=s_max, stroke_min_mm=lo, stroke_max_mm=hi,
        stroke_fraction=fraction,
        joint_states_deviation=_joint_states_deviation(recording, state_stations),
        joints_deviation=_joints_deviation(recording, state_stations, length_stations),
        d2_max_mm=dyad[0], d2_min_mm=dyad[1], mu_H_max_deg=dyad[2], mu_H_min_deg=dyad[3],
        gamma_min_deg=geometry.gamma_min_deg, criterion_met=dyad[4],
        dyad_levels=_status_times(recording, health.DYAD),
        input_levels=_status_times(recording, health.INPUT), decoding=recording.decoding)


def _dyad_summary(geometry: Geometry, stations: _Stations
                  ) -> tuple[float | None, float | None, float | None, float | None, bool]:
    """d2 max and min (mm), mu_H max and min (deg), and the criterion, over the stations."""
    with np.errstate(invalid='ignore'):
        d2 = d2_mm(geometry, stations.s_mm[stations.finite])
    d2 = d2[np.isfinite(d2)]          # triangle ABC closes: d2 exists, whether or not I does
    d2_max = float(np.max(d2)) if d2.size else None
    d2_min = float(np.min(d2)) if d2.size else None
    if stations.solution is None:
        return d2_max, d2_min, None, None, False
    mu = np.asarray(stations.solution.mu_H_deg)
    gamma = geometry.gamma_min_deg
    dead_centre = d2.size > mu.size
    met = not dead_centre and bool(np.all((mu >= gamma) & (mu <= 180.0 - gamma)))
    return d2_max, d2_min, float(np.max(mu)), float(np.min(mu)), met


def _joint_states_deviation(recording: Recording, stations: _Stations | None
                            ) -> dict[str, Deviation]:
    """joint_states against the model at its own s (actuator_ab: against the input)."""
    states, lengths = recording.joint_states, recording.lengths
    if states is None:
        return {}
    recorded = states.columns['position']
    model = np.full(recorded.shape, np.nan)
    if stations is not None and stations.solution is not None:
        model[stations.ok] = joint_positions_si(stations.solution)
    error = np.abs(np.remainder(recorded - model + math.pi, 2.0 * math.pi) - math.pi)
    if lengths is not None:
        k = _latest_at_or_before(lengths.log_time_ns, states.log_time_ns)
        paired = np.where(k >= 0, lengths.columns['data'][np.maximum(k, 0), 0], np.nan)
        error[:, 0] = np.abs(recorded[:, 0] - paired)
    else:
        error[:, 0] = np.nan  # s itself is the station: nothing independent to compare
    return {name: _deviation('m' if j == 0 else 'rad', error[:, j], states.log_time_ns,
                             recording.start_time_ns)
            for j, name in enumerate(JOINT_NAMES)}


def _joints_deviation(recording: Recording, state_stations: _Stations | None,
                      length_stations: _Stations | None) -> dict[str, Deviation]:
    """mechanism/joints against the model at the s each message was solved for."""
    joints, states, lengths = recording.joints, recording.joint_states, recording.lengths
    if joints is None:
        return {}
    model_xy = np.full(joints.columns['xy'].shape, np.nan)
    todo = np.ones(joints.size, dtype=bool)

    def fill(stations: _Stations | None, index: IntArray, found: npt.NDArray[np.bool_]
             ) -> None:
        nonlocal todo
        if stations is None or stations.solution is None:
            return
        found = found & todo
        row = stations.index[np.where(found, index, 0)]
        use = found & (row >= 0)
        model_xy[use] = _positions_m(stations.solution, row[use])
        todo = todo & ~found

    if states is not None:
        stamps = states.stamp_ns
        if np.unique(stamps).size == stamps.size:  # stamps identify the updates
            order = np.argsort(stamps)
            at = np.minimum(np.searchsorted(stamps[order], joints.stamp_ns), stamps.size - 1)
            fill(state_stations, order[at], stamps[order][at] == joints.stamp_ns)
    for series, stations in ((lengths, length_stations), (states, state_stations)):
        if series is not None and np.any(todo):
            k = _latest_at_or_before(series.log_time_ns, joints.log_time_ns)
            fill(stations, k, k >= 0)
    diff = (joints.columns['xy'] - model_xy).reshape(joints.size, len(MOBILE_JOINTS), 2)
    distance = np.hypot(diff[:, :, 0], diff[:, :, 1])
    return {name: _deviation('m', distance[:, j], joints.log_time_ns, recording.start_time_ns)
            for j, name in enumerate(MOBILE_JOINTS)}


def _positions_m(solution: Solution, rows: npt.NDArray[np.intp]) -> FloatArray:
    """x, y of every MOBILE_JOINTS joint at the given stations, in m, shape (n, 18)."""
    xy = np.stack([solution.position[name][rows] for name in MOBILE_JOINTS], axis=1)
    return np.asarray(xy.reshape(rows.size, -1) * M_PER_MM)


def analyze(path: str | os.PathLike[str], geometry: Geometry) -> Analysis:
    """Read the recording at ``path`` and analyse it (:func:`analyze_recording`)."""
    return analyze_recording(read_recording(path), geometry)


# --- the command --------------------------------------------------------------------------

def _utc(ns: int) -> str:
    moment = datetime.datetime.fromtimestamp(ns / _NS_PER_S, tz=datetime.timezone.utc)
    return moment.isoformat(timespec='milliseconds').replace('+00:00', 'Z')


def _fmt(value: float | None, spec: str, unit: str = '') -> str:
    return 'n/a' if value is None else f'{value:{spec}}{unit}'


def _read_note(files: Sequence[FileRead]) -> list[str]:
    lines = []
    for f in files:
        if f.mode == READ_STREAMING:
            if f.complete:
                tail = 'read to the end of its data section'
            elif f.unreadable_bytes:
                tail = (f'read up to the first unreadable record; the last '
                        f'{f.unreadable_bytes} bytes were ignored')
            else:
                tail = 'every record was read, but the file ends without its data-end record'
            lines.append(f'  note: {Path(f.path).name}: streamed record by record, as '
                         f'{f.reason or "the indexed read was not possible"}; {tail}')
    return lines


def format_analysis(analysis: Analysis) -> str:
    """The readable report of ``analyze``."""
    a = analysis
    total = sum(a.messages_per_topic.values())
    width = max(len(t) for t in a.messages_per_topic)
    lines = [f'Recording {a.source} ({_read_mode(a.files)} read of {len(a.files)} file'
             f'{"s" if len(a.files) != 1 else ""})']
    lines += _read_note(a.files)
    topics = len(a.messages_per_topic)
    lines.append(f'  {total} messages on {topics} topic{"s" if topics != 1 else ""}:')
    lines += [f'    {topic:<{width}}  {count:>9}' for topic, count in
              a.messages_per_topic.items()]
    lines.append(f'  time: {_utc(a.start_time_ns)} to {_utc(a.end_time_ns)}, '
                 f'{a.duration_s:.3f} s (log times {a.start_time_s:.6f} to '
                 f'{a.end_time_s:.6f} s)')
    lines.append(f'  stroke: s = {_fmt(a.s_min_mm, ".3f")} to {_fmt(a.s_max_mm, ".3f")} mm '
                 f'from {a.samples} {a.length_topic} samples, {100 * a.stroke_fraction:.1f} % '
                 f'of the configured stroke [{a.stroke_min_mm:.3f}, {a.stroke_max_mm:.3f}] mm')
    if a.samples_not_assembled:
        lines.append(f'  {a.samples_not_assembled} of the lengths are not positive finite '
                     'numbers or cannot assemble the linkage: not solved, not compared')
    lines.append('  largest deviation from the model (at t from the start):')
    if not a.joint_states_deviation and not a.joints_deviation:
        lines.append('    no joint_states nor mechanism/joints to compare')
    for topic, deviations in ((TOPIC_JOINT_STATES, a.joint_states_deviation),
                              (TOPIC_JOINTS, a.joints_deviation)):
        if not deviations:
            continue
        lines.append(f'    {topic}:')
        for name, d in deviations.items():
            if d.max_abs_error is None:
                why = ('s is the station itself: no actuator/length to compare with'
                       if name == _ACTUATOR and a.length_topic == TOPIC_JOINT_STATES
                       else 'nothing to compare')
                lines.append(f'      {name:<12} n/a ({why})')
                continue
            scale, second = (_MM_PER_M, 'mm') if d.unit == 'm' else (_DEG_PER_RAD, 'deg')
            lines.append(f'      {name:<12} {d.max_abs_error:.3e} {d.unit:<3} = '
                         f'{d.max_abs_error * scale:.3e} {second:<3} at t = {d.t_s:.3f} s '
                         f'({d.samples} messages)')
    gamma = a.gamma_min_deg
    verdict = 'met' if a.criterion_met else 'NOT met'
    lines.append(f'  guiding dyad: d2 from {_fmt(a.d2_min_mm, ".2f")} to '
                 f'{_fmt(a.d2_max_mm, ".2f")} mm, mu_H from {_fmt(a.mu_H_min_deg, ".1f")} to '
                 f'{_fmt(a.mu_H_max_deg, ".1f")} deg; criterion gamma_min = {gamma:g} deg '
                 f'(mu_H within [{gamma:g}, {180 - gamma:g}] deg at every sample): {verdict}')
    if a.dyad_levels is None:
        lines.append(f"  diagnostics: no '{health.DYAD}' status recorded")
    else:
        dyad = a.dyad_levels
        lines.append(f"  diagnostics '{health.DYAD}': WARN {dyad.warn_s:.3f} s, ERROR "
                     f'{dyad.error_s:.3f} s (OK {dyad.ok_s:.3f} s, {dyad.samples} statuses)')
    if a.input_levels is not None:
        i = a.input_levels
        lines.append(f"  diagnostics '{health.INPUT}': STALE {i.stale_s:.3f} s, ERROR "
                     f'{i.error_s:.3f} s, WARN {i.warn_s:.3f} s')
    if a.dyad_levels is not None or a.input_levels is not None:
        lines.append('    (each level holds from the /diagnostics message carrying it to the '
                     'next carrying that status, the last to the end of the recording)')
    c = a.decoding
    lines.append(f'  decoding: {c.bulk} payloads in bulk ({c.verified} cross-checked against '
                 f'the generic decoder), {c.generic} one by one')
    return '\n'.join(lines)


def cmd_analyze(args: argparse.Namespace) -> int:
    """Run ``gear-kinematics analyze``."""
    geometry = load_geometry(args.config)
    analysis = analyze(args.bag, geometry)
    if args.json:
        print(json.dumps(analysis.json_dict()))
    else:
        print(format_analysis(analysis))
    return 0


def add_analyze_parser(sub: Any, config_help: str) -> None:
    """Register ``analyze`` on the subparsers of :func:`gear_kinematics.cli.main.build_parser`."""
    parser = sub.add_parser(
        'analyze', help='check a recording against the model (offline, no ROS needed)',
        description='Read a recording of the node (rosbag2 directory or .mcap file), or any '
        f'recording with {TOPIC_LENGTH} or {TOPIC_JOINT_STATES}: messages per topic, time span, '
        'stroke covered, largest deviation of the recorded outputs from the model at the '
        'recorded actuator lengths, the guiding-dyad summary and the time in WARN and ERROR.')
    parser.add_argument('bag', metavar='BAG', help='rosbag2 directory or .mcap file')
    parser.add_argument('--config', metavar='F', help=config_help)
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    parser.set_defaults(func=cmd_analyze)


def _one_line(exc: BaseException) -> str:
    if isinstance(exc, OSError) and exc.strerror:
        return exc.strerror
    return ' '.join((str(exc) or type(exc).__name__).split())


__all__ = [
    'Analysis', 'AnalysisError', 'CdrLayout', 'DecodeStats', 'Deviation', 'DiagnosticSample',
    'FileRead', 'IrregularPayloadError', 'LevelTimes', 'Recording', 'TopicSeries',
    'add_analyze_parser', 'analyze', 'analyze_recording', 'bag_files', 'cdr_layout',
    'cmd_analyze', 'format_analysis', 'joint_positions_si', 'level_times_s', 'read_recording',
]
