"""The recording model: a bag's analysed topics decoded into columns, one row per message.

A recording is a rosbag2 directory (``metadata.yaml`` and its ``.mcap`` files) or a bare
``.mcap`` file, from the node or from anything else that publishes ``actuator/length``
(std_msgs/Float64, m), ``joint_states`` (sensor_msgs/JointState; position of
``actuator_ab`` is s in m) or ``mechanism/joints``. No ROS runtime is needed: the records are
walked by :mod:`gear_kinematics.bag.reader`, the payloads decoded without rclpy.

Reading is built for hour-long recordings (a million messages). The fixed-layout payloads
(Float64, JointState, MultiDOFJointTrajectory) are decoded in bulk: the first payload of each
length on a channel is laid out once (:func:`gear_kinematics.wire.cdr.cdr_layout`) and every
payload of that length with the same layout bytes is read at the same offsets, for all of
them at once (:class:`gear_kinematics.wire.cdr.BulkTemplate`). Any other payload is decoded
by rosbags' generic CDR decoder, and so are the first and last payloads each template decoded
in each chunk, whose values must agree exactly with the bulk read (else reading stops with an
internal error).

Namespaced nodes (``-r __ns:=/left_gear``) publish ``/left_gear/joint_states`` and so on: a
topic is recognised by its last components, and its namespace is what comes before. A
recording of one gear is read whatever its namespace; one that holds several gears must be
read with ``namespace`` naming which.
"""

from __future__ import annotations

from collections.abc import Callable, Collection, Hashable, Mapping, Sequence
import contextlib
from dataclasses import dataclass, field
import math
import os
from pathlib import Path
from typing import Any, cast

import numpy as np
import numpy.typing as npt

from gear_kinematics.bag.metadata import MESSAGE_ENCODING
from gear_kinematics.bag.reader import bag_files, FileRead, MessageBatch, read_file, RecordSink
from gear_kinematics.errors import (
    AnalysisError,
    CorruptRecordError,
    IrregularPayloadError,
    one_line,
)
from gear_kinematics.model.topology import JOINT_NAMES, MOBILE_JOINTS
from gear_kinematics.wire import msgdefs, topics
from gear_kinematics.wire.cdr import BulkTemplate, cdr_layout, CdrLayout
from gear_kinematics.wire.si import M_PER_MM, NS_PER_S, RAD_PER_DEG

IntArray = npt.NDArray[np.int64]

TOPIC_LENGTH = topics.INPUT
TOPIC_JOINT_STATES = topics.JOINT_STATES
TOPIC_JOINTS = topics.JOINTS
TOPIC_DIAGNOSTICS = topics.DIAGNOSTICS.lstrip('/')  # names are matched without the slash
#: The type each decoded topic must have.
TYPES = {TOPIC_LENGTH: msgdefs.FLOAT64, TOPIC_JOINT_STATES: msgdefs.JOINT_STATE,
         TOPIC_JOINTS: msgdefs.MULTI_DOF_JOINT_TRAJECTORY,
         TOPIC_DIAGNOSTICS: msgdefs.DIAGNOSTIC_ARRAY}
#: The recorded SI values in the library's units (mm, degrees).
MM_PER_M = 1.0 / M_PER_MM
DEG_PER_RAD = 1.0 / RAD_PER_DEG

_ACTUATOR = JOINT_NAMES[0]
# Bulk-decoded payloads compared with the generic decoder: the first and last of each batch.
_VERIFY_PER_BATCH = 2
# Templates kept per (channel, payload length); payloads matching none are decoded one by one.
_MAX_TEMPLATES = 8
# Payloads of a batch that may fail to lay out before the rest is decoded one by one.
_MAX_LAYOUT_FAILURES = 3
# The joints message's per-joint vectors: column -> (field of points[0], leaf).
_JOINT_VECTORS = {'xy': ('transforms', 'translation'), 'vxy': ('velocities', 'linear'),
                  'axy': ('accelerations', 'linear')}


@dataclass(frozen=True)
class _Column:
    width: int
    dtype: str
    fill: float | int


_STAMP = {'sec': _Column(1, '<i4', 0), 'nanosec': _Column(1, '<u4', 0)}
# A topic's messages become these columns, one row per message, whichever decoder read them.
COLUMNS: dict[str, dict[str, _Column]] = {
    TOPIC_LENGTH: {'data': _Column(1, '<f8', math.nan)},
    TOPIC_JOINT_STATES: {**_STAMP, 'position': _Column(len(JOINT_NAMES), '<f8', math.nan),
                         's_dot': _Column(1, '<f8', math.nan)},
    TOPIC_JOINTS: {**_STAMP, **{name: _Column(2 * len(MOBILE_JOINTS), '<f8', math.nan)
                                for name in _JOINT_VECTORS}},
}
#: The joints columns only compare needs (velocities and accelerations): read on request.
MOTION_COLUMNS = ('vxy', 'axy')
_Columns = Mapping[str, Mapping[str, _Column]]
# (column, index in it) -> (byte offset, dtype): what a bulk read of a template extracts.
_Plan = list[tuple[tuple[str, int], int, str]]


def split_topic(topic: str) -> tuple[str, str] | None:
    """(namespace, analysed topic) of a recorded topic name, or None if it is none of them.

    ``/left_gear/joint_states`` -> ``('/left_gear', 'joint_states')``, ``/joint_states`` ->
    ``('', 'joint_states')``. ``/diagnostics`` is global: only its root name counts.
    """
    bare = topic.lstrip('/')
    if bare == TOPIC_DIAGNOSTICS:
        return '', TOPIC_DIAGNOSTICS
    for role in (TOPIC_LENGTH, TOPIC_JOINT_STATES, TOPIC_JOINTS):
        if bare == role:
            return '', role
        if bare.endswith('/' + role):
            return '/' + bare[:-len(role) - 1], role
    return None


def _columns(motion: bool) -> _Columns:
    """The columns to decode: :data:`COLUMNS`, without the joints' motion unless asked."""
    if motion:
        return COLUMNS
    joints = {k: v for k, v in COLUMNS[TOPIC_JOINTS].items() if k not in MOTION_COLUMNS}
    return {**COLUMNS, TOPIC_JOINTS: joints}


def _plan(topic: str, layout: CdrLayout, columns: _Columns) -> _Plan:
    """Where a template's payloads hold the values of the topic's columns."""
    f = layout.fields
    plan: _Plan = []

    def stamp() -> None:
        sec = f.get(('header', 'stamp', 'sec'))
        nanosec = f.get(('header', 'stamp', 'nanosec'))
        if sec is None or nanosec is None:
            raise IrregularPayloadError('no header stamp')
        plan.extend([(('sec', 0), sec[0], '<i4'), (('nanosec', 0), nanosec[0], '<u4')])

    if topic == TOPIC_LENGTH:
        plan.append((('data', 0), f[('data',)][0], '<f8'))
    elif topic == TOPIC_JOINT_STATES:
        stamp()
        position, velocity = f[('position',)], f[('velocity',)]
        for i, name in enumerate(layout.names('name')):
            if name in JOINT_NAMES and i < position[2]:
                plan.append((('position', JOINT_NAMES.index(name)), position[0] + 8 * i, '<f8'))
            if name == _ACTUATOR and i < velocity[2]:
                plan.append((('s_dot', 0), velocity[0] + 8 * i, '<f8'))
    elif topic == TOPIC_JOINTS:
        stamp()
        for i, name in enumerate(layout.names('joint_names')):
            if name not in MOBILE_JOINTS:
                continue
            j = MOBILE_JOINTS.index(name)
            for column, (vectors, leaf) in _JOINT_VECTORS.items():
                if column not in columns[topic]:
                    continue
                x = f.get(('points', 0, vectors, i, leaf, 'x'))
                y = f.get(('points', 0, vectors, i, leaf, 'y'))
                if x is not None and y is not None:
                    plan.extend([((column, 2 * j), x[0], '<f8'),
                                 ((column, 2 * j + 1), y[0], '<f8')])
    return plan


def _row_from_message(topic: str, msg: Any, columns: _Columns) -> dict[str, list[Any]]:
    """The columns of one message decoded by rosbags (the generic path)."""
    if topic == TOPIC_LENGTH:
        return {'data': [float(msg.data)]}
    row: dict[str, list[Any]] = {name: [col.fill] * col.width
                                 for name, col in columns[topic].items()}
    row['sec'] = [int(msg.header.stamp.sec)]
    row['nanosec'] = [int(msg.header.stamp.nanosec)]
    if topic == TOPIC_JOINT_STATES:
        position, velocity = list(msg.position), list(msg.velocity)
        for i, name in enumerate(msg.name):
            if name in JOINT_NAMES and i < len(position):
                row['position'][JOINT_NAMES.index(name)] = float(position[i])
            if name == _ACTUATOR and i < len(velocity):
                row['s_dot'][0] = float(velocity[i])
        return row
    point = msg.points[0] if msg.points else None
    for i, name in enumerate(msg.joint_names):
        if name not in MOBILE_JOINTS or point is None:
            continue
        j = MOBILE_JOINTS.index(name)
        for column, (vectors, leaf) in _JOINT_VECTORS.items():
            if column not in row:
                continue
            items = getattr(point, vectors)
            if i < len(items):
                vector = getattr(items[i], leaf)
                row[column][2 * j] = float(vector.x)
                row[column][2 * j + 1] = float(vector.y)
    return row


def _key(key: Hashable) -> tuple[str, int]:
    """A plan's (column, index) key, as a bulk read gives it back."""
    return cast(tuple[str, int], key)


@dataclass
class _Template:
    plan: _Plan
    bulk: BulkTemplate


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


class _Decoder(RecordSink):
    """Sorts the messages of one file by channel and decodes the analysed topics."""

    def __init__(self, path: Path, wanted: Collection[str], columns: _Columns) -> None:
        self.path = path
        self.wanted = wanted
        self.columns = columns
        self.schemas: dict[int, Any] = {}
        self.channels: dict[int, Any] = {}
        self.roles: dict[int, tuple[str, str] | None] = {}
        self.counts: dict[int, int] = {}
        self.start_ns: int | None = None
        self.end_ns: int | None = None
        self.data: dict[tuple[str, str], _TopicData] = {}  # (namespace, topic)
        self.diagnostics: list[tuple[int, bytes, int]] = []  # log time, payload, channel
        self.templates: dict[tuple[int, int], list[_Template]] = {}
        self.stores: dict[int, Any] = {}
        self.bulk = self.generic = self.verified = 0

    def schema(self, schema: Any) -> None:
        self.schemas.setdefault(schema.id, schema)

    def channel(self, channel: Any) -> None:
        self.channels.setdefault(channel.id, channel)

    def messages(self, batch: MessageBatch) -> None:
        heads = batch.heads()
        channel, log_time = heads.channel_id, heads.log_time_ns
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
            if role[1] == TOPIC_DIAGNOSTICS:
                for r in rows.tolist():
                    a = int(heads.start[r])
                    self.diagnostics.append((int(log_time[r]), batch.buffer[
                        a:a + int(heads.size[r])], channel_id))
                continue
            for payload_size in np.unique(heads.size[rows]).tolist():
                same = rows[heads.size[rows] == payload_size]
                self._decode(role, channel_id, batch.buffer, heads.buffer, heads.start[same],
                             int(payload_size), log_time[same])

    def _role(self, channel_id: int) -> tuple[str, str] | None:
        if channel_id in self.roles:
            return self.roles[channel_id]
        channel = self.channels.get(channel_id)
        if channel is None:
            raise CorruptRecordError(f'a message on channel {channel_id}, which no record '
                                     'defines')
        role = split_topic(channel.topic)
        if role is not None and role[1] not in self.wanted:
            role = None
        if role is not None:
            schema = self.schemas.get(channel.schema_id)
            type_name = msgdefs.full_type_name(schema.name if schema else '')
            if type_name != TYPES[role[1]]:
                raise AnalysisError(f'{self.path}: topic {channel.topic} has type '
                                    f'{type_name or "(no schema)"}, expected '
                                    f'{TYPES[role[1]]}')
            if channel.message_encoding != MESSAGE_ENCODING:
                raise AnalysisError(f'{self.path}: topic {channel.topic} is encoded as '
                                    f'{channel.message_encoding!r}, expected {MESSAGE_ENCODING}')
        self.roles[channel_id] = role
        return role

    def store(self, channel_id: int) -> Any:
        """The rosbags type store of the channel's schema (the bag's own definitions)."""
        schema_id = self.channels[channel_id].schema_id
        if schema_id not in self.stores:
            schema = self.schemas[schema_id]
            try:
                text = bytes(schema.data).decode('utf-8')
                if not text.strip():  # rosbags would make it an empty message
                    raise ValueError('no message definition')
                store = msgdefs.typestore({msgdefs.full_type_name(schema.name): text})
            except Exception:  # rosbags raises assorted errors on a bad definition
                store = msgdefs.jazzy_typestore()  # none usable: Jazzy's own
            self.stores[schema_id] = store
        return self.stores[schema_id]

    def decode_one(self, channel_id: int, payload: bytes, log_time_ns: int) -> Any:
        """One payload decoded by rosbags; AnalysisError naming the message if it cannot be."""
        channel = self.channels[channel_id]
        role = split_topic(channel.topic)
        assert role is not None  # only analysed topics are decoded
        type_name = TYPES[role[1]]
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
                                f'logged at {log_time_ns} ns: {one_line(exc)}') from None

    def _new_template(self, role: str, channel_id: int, payload: bytes) -> _Template | None:
        """Lay out ``payload`` as a new template; None if it cannot be or enough exist."""
        known = self.templates.setdefault((channel_id, len(payload)), [])
        if len(known) >= _MAX_TEMPLATES:
            return None
        try:
            layout = cdr_layout(self.store(channel_id).fielddefs, TYPES[role], payload)
            plan = _plan(role, layout, self.columns)
        except (IrregularPayloadError, KeyError):
            return None
        values: list[tuple[Hashable, int, str]] = list(plan)
        template = _Template(plan, BulkTemplate(layout, payload, values))
        known.append(template)
        return template

    def _decode(self, key: tuple[str, str], channel_id: int, raw: bytes,
                buf: npt.NDArray[np.uint8], start: npt.NDArray[np.intp], size: int,
                log_time: IntArray) -> None:
        """Decode payloads of one size on one channel: in bulk where a template fits."""
        role = key[1]
        out = {name: np.full((start.size, col.width), col.fill, dtype=col.dtype)
               for name, col in self.columns[role].items()}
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
            for name, values in _row_from_message(role, msg, self.columns).items():
                out[name][r] = values
        self.generic += len(generic)
        self.data.setdefault(key, _TopicData(role)).add(log_time, out)

    def _bulk(self, template: _Template, buf: npt.NDArray[np.uint8],
              start: npt.NDArray[np.intp], todo: npt.NDArray[np.intp],
              out: dict[str, npt.NDArray[Any]], channel_id: int, raw: bytes, size: int,
              log_time: IntArray, role: str) -> npt.NDArray[np.intp]:
        """Read the rows of ``todo`` that match ``template``; return the others."""
        match, values = template.bulk.read(buf, start[todo])
        rows = todo[match]
        if not rows.size:
            return todo
        for key, column in values.items():
            name, index = _key(key)
            out[name][rows, index] = column
        self.bulk += int(rows.size)
        for r in sorted({int(rows[0]), int(rows[-1])})[:_VERIFY_PER_BATCH]:
            a = int(start[r])
            msg = self.decode_one(channel_id, raw[a:a + size], int(log_time[r]))
            for name, expected in _row_from_message(role, msg, self.columns).items():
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


@dataclass(frozen=True)
class TopicSeries:
    """The decoded messages of one analysed topic, in log-time order.

    ``columns`` maps a column name to an array with one row per message: for
    ``actuator/length`` ``data`` (N, 1) in m; for ``joint_states`` ``sec``, ``nanosec``
    (header stamp), ``position`` (N, 7) in :data:`~gear_kinematics.model.topology.JOINT_NAMES`
    order (NaN where a message lacks a joint) and ``s_dot`` (N, 1), the velocity of
    actuator_ab in m/s; for ``mechanism/joints`` ``sec``, ``nanosec`` and ``xy``, ``vxy``,
    ``axy`` (N, 18): the position (m), linear velocity (m/s) and linear acceleration (m/s^2),
    x then y, of each joint of :data:`~gear_kinematics.model.topology.MOBILE_JOINTS`
    (``vxy`` and ``axy`` only when read with ``motion``).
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
        return sec * NS_PER_S + self.columns['nanosec'][:, 0].astype(np.int64)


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
    namespace: str = ''
    namespaces: tuple[str, ...] = ('',)


def read_recording(path: str | os.PathLike[str], topics: Collection[str] = tuple(TYPES), *,
                   motion: bool = False, namespace: str | None = None) -> Recording:
    """Read and decode a recording (see the module docstring for how).

    Parameters
    ----------
    path : path
        A rosbag2 directory, its ``metadata.yaml``, or an ``.mcap`` file.
    topics : collection of str
        The topics to decode, of :data:`TYPES` (default all); the others are only counted.
    motion : bool
        Also decode the velocities and accelerations of ``mechanism/joints``
        (:data:`MOTION_COLUMNS`); off, their columns are absent and reading is faster.
    namespace : str, optional
        The gear to read, by its namespace (``/left_gear``; ``/`` or ``''`` for the root).
        Needed when the recording holds the topics of several; with one, it may be left out.
        With several gears, only statuses named by a fully qualified node name under the
        namespace (``/left_gear/gk_left: ...``) are taken as that gear's.

    Raises
    ------
    BagError
        If the path is no readable MCAP recording.
    AnalysisError
        If the recording holds no message at all, or a message of a decoded topic has
        another type or cannot be decoded, or it holds several gears and ``namespace`` does
        not name one of them.
    """
    wanted = frozenset(topics)
    columns = _columns(motion)
    reads: list[FileRead] = []
    decoders: list[_Decoder] = []
    for file in bag_files(path):
        read, decoder = read_file(file, _decoder_factory(file, wanted, columns))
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
    found = sorted({role[0] for d in decoders for role in d.roles.values()
                    if role is not None and role[1] != TOPIC_DIAGNOSTICS}) or ['']
    chosen = _choose_namespace(path, found, namespace)
    series = {topic: _concatenate([d.data[(chosen, topic)] for d in decoders
                                   if (chosen, topic) in d.data], columns[topic])
              for topic in COLUMNS}
    diagnostics: list[DiagnosticSample] = []
    for decoder in decoders:
        for log_time_ns, payload, channel_id in decoder.diagnostics:
            msg = decoder.decode_one(channel_id, payload, log_time_ns)
            diagnostics.extend(DiagnosticSample(log_time_ns, str(status.name),
                                                _level(status.level))
                               for status in msg.status
                               if len(found) == 1 or _in_namespace(str(status.name), chosen))
    diagnostics.sort(key=lambda d: d.log_time_ns)
    stats = DecodeStats(sum(d.bulk for d in decoders), sum(d.generic for d in decoders),
                        sum(d.verified for d in decoders))
    return Recording(str(path), tuple(reads), dict(sorted(counts.items())), min(starts),
                     max(ends), series[TOPIC_LENGTH], series[TOPIC_JOINT_STATES],
                     series[TOPIC_JOINTS], tuple(diagnostics), stats, chosen, tuple(found))


def _show(namespace: str) -> str:
    return namespace or '/'


def _choose_namespace(path: str | os.PathLike[str], found: Sequence[str],
                      namespace: str | None) -> str:
    """The namespace to read: the one asked for, or the only one there is."""
    names = ', '.join(_show(ns) for ns in found)
    if namespace is None:
        if len(found) > 1:
            raise AnalysisError(f'{path}: the recording holds {len(found)} gears, in the '
                                f'namespaces {names}: choose one with --namespace')
        return found[0]
    wanted = '/' + namespace.strip('/') if namespace.strip('/') else ''
    if wanted not in found:
        raise AnalysisError(f'{path}: no gear in the namespace {_show(wanted)} (the recording '
                            f'has {names})')
    return wanted


def _in_namespace(status_name: str, namespace: str) -> bool:
    """Whether a status named by a fully qualified node name belongs to ``namespace``."""
    node = status_name.split(': ', 1)[0]
    return node.startswith('/') and node.rsplit('/', 1)[0] == namespace


def _decoder_factory(path: Path, wanted: Collection[str], columns: _Columns
                     ) -> Callable[[], _Decoder]:
    return lambda: _Decoder(path, wanted, columns)


def _level(value: Any) -> int:
    if isinstance(value, (bytes, bytearray)):
        return int(value[0])
    return int(value)


def _concatenate(parts: Sequence[_TopicData], columns: Mapping[str, _Column]
                 ) -> TopicSeries | None:
    log_times = [t for p in parts for t in p.log_time]
    if not log_times:
        return None
    log_time = np.concatenate(log_times)
    order = np.argsort(log_time, kind='stable')
    decoded = {name: np.concatenate([v for p in parts for v in p.columns[name]])[order]
               for name in columns}
    return TopicSeries(parts[0].topic, log_time[order], decoded)
