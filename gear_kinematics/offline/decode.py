"""The payloads of the analysed topics, decoded batch by batch into rows of columns.

A recording's analysed topics are ``actuator/length`` (std_msgs/Float64, m), ``joint_states``
(sensor_msgs/JointState; position of ``actuator_ab`` is s in m), ``mechanism/joints``
(trajectory_msgs/MultiDOFJointTrajectory) and ``/diagnostics``. :class:`Decoder` is the
:class:`~gear_kinematics.bag.reader.RecordSink` of one file: it hands each batch's rows, per
topic, to a :class:`RowSink` as it decodes them and keeps nothing of them itself.

Decoding is built for hour-long recordings (a million messages). The fixed-layout payloads
(Float64, JointState, MultiDOFJointTrajectory) are decoded in bulk: the first payload of each
length on a channel is laid out once (:func:`gear_kinematics.wire.cdr.cdr_layout`) and every
payload of that length with the same layout bytes is read at the same offsets, for all of
them at once (:class:`gear_kinematics.wire.cdr.BulkTemplate`). Any other payload is decoded
by rosbags' generic CDR decoder, and so are the first and last payloads each template decoded
in each batch, whose values must agree exactly with the bulk read (else reading stops with an
internal error). A ``/diagnostics`` message is decoded by rosbags, into its statuses' names and
levels.

Namespaced nodes (``-r __ns:=/left_gear``) publish ``/left_gear/joint_states`` and so on: a
topic is recognised by its last components, and its namespace is what comes before.
"""

from __future__ import annotations

from collections.abc import Collection, Hashable, Mapping, Sequence
import contextlib
from dataclasses import dataclass
import math
from pathlib import Path
from typing import Any, cast, Protocol

import numpy as np
import numpy.typing as npt

from gear_kinematics.bag.metadata import MESSAGE_ENCODING
from gear_kinematics.bag.reader import MessageBatch, RecordSink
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
class Column:
    """One column of a topic's rows: values per row, their dtype, and the missing value."""

    width: int
    dtype: str
    fill: float | int


_STAMP = {'sec': Column(1, '<i4', 0), 'nanosec': Column(1, '<u4', 0)}
#: A topic's messages become these columns, one row per message, whichever decoder read them.
COLUMNS: dict[str, dict[str, Column]] = {
    TOPIC_LENGTH: {'data': Column(1, '<f8', math.nan)},
    TOPIC_JOINT_STATES: {**_STAMP, 'position': Column(len(JOINT_NAMES), '<f8', math.nan),
                         's_dot': Column(1, '<f8', math.nan),
                         # actuator_ab's effort: F (N) in a recording made with loads
                         'effort': Column(1, '<f8', math.nan)},
    TOPIC_JOINTS: {**_STAMP, **{name: Column(2 * len(MOBILE_JOINTS), '<f8', math.nan)
                                for name in _JOINT_VECTORS}},
}
#: The joints columns only compare needs (velocities and accelerations): read on request.
MOTION_COLUMNS = ('vxy', 'axy')
Columns = Mapping[str, Mapping[str, Column]]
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


def columns(motion: bool) -> Columns:
    """The columns to decode: :data:`COLUMNS`, without the joints' motion unless asked."""
    if motion:
        return COLUMNS
    joints = {k: v for k, v in COLUMNS[TOPIC_JOINTS].items() if k not in MOTION_COLUMNS}
    return {**COLUMNS, TOPIC_JOINTS: joints}


def stamp_ns(sec: npt.NDArray[Any], nanosec: npt.NDArray[Any]) -> IntArray:
    """Header stamps in ns from the ``sec`` and ``nanosec`` columns."""
    return np.asarray(sec[:, 0].astype(np.int64) * NS_PER_S + nanosec[:, 0].astype(np.int64))


def _plan(topic: str, layout: CdrLayout, wanted: Columns) -> _Plan:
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
        effort = f.get(('effort',)) if 'effort' in wanted[topic] else None
        for i, name in enumerate(layout.names('name')):
            if name in JOINT_NAMES and i < position[2]:
                plan.append((('position', JOINT_NAMES.index(name)), position[0] + 8 * i, '<f8'))
            if name == _ACTUATOR and i < velocity[2]:
                plan.append((('s_dot', 0), velocity[0] + 8 * i, '<f8'))
            if name == _ACTUATOR and effort is not None and i < effort[2]:
                plan.append((('effort', 0), effort[0] + 8 * i, '<f8'))
    elif topic == TOPIC_JOINTS:
        stamp()
        for i, name in enumerate(layout.names('joint_names')):
            if name not in MOBILE_JOINTS:
                continue
            j = MOBILE_JOINTS.index(name)
            for column, (vectors, leaf) in _JOINT_VECTORS.items():
                if column not in wanted[topic]:
                    continue
                x = f.get(('points', 0, vectors, i, leaf, 'x'))
                y = f.get(('points', 0, vectors, i, leaf, 'y'))
                if x is not None and y is not None:
                    plan.extend([((column, 2 * j), x[0], '<f8'),
                                 ((column, 2 * j + 1), y[0], '<f8')])
    return plan


def _row_from_message(topic: str, msg: Any, wanted: Columns) -> dict[str, list[Any]]:
    """The columns of one message decoded by rosbags (the generic path)."""
    if topic == TOPIC_LENGTH:
        return {'data': [float(msg.data)]}
    row: dict[str, list[Any]] = {name: [col.fill] * col.width
                                 for name, col in wanted[topic].items()}
    row['sec'] = [int(msg.header.stamp.sec)]
    row['nanosec'] = [int(msg.header.stamp.nanosec)]
    if topic == TOPIC_JOINT_STATES:
        position, velocity = list(msg.position), list(msg.velocity)
        effort = list(msg.effort) if 'effort' in row else []
        for i, name in enumerate(msg.name):
            if name in JOINT_NAMES and i < len(position):
                row['position'][JOINT_NAMES.index(name)] = float(position[i])
            if name == _ACTUATOR and i < len(velocity):
                row['s_dot'][0] = float(velocity[i])
            if name == _ACTUATOR and i < len(effort):
                row['effort'][0] = float(effort[i])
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


def _level(value: Any) -> int:
    if isinstance(value, (bytes, bytearray)):
        return int(value[0])
    return int(value)


@dataclass
class _Template:
    plan: _Plan
    bulk: BulkTemplate


@dataclass(frozen=True)
class DecodeStats:
    """How the payloads of the analysed topics were decoded."""

    bulk: int        # read at template offsets
    generic: int     # decoded one by one by rosbags
    verified: int    # bulk-read payloads also decoded by rosbags and found identical


class RowSink(Protocol):
    """Where a :class:`Decoder` puts what it decodes, in the order it decodes it."""

    def rows(self, namespace: str, topic: str, log_time_ns: IntArray,
             values: Mapping[str, npt.NDArray[Any]]) -> None:
        """Rows of one analysed topic: log times (ns) and one array per column."""

    def statuses(self, log_time_ns: int, statuses: Sequence[tuple[str, int]]) -> None:
        """The (name, level) of each status of one ``/diagnostics`` message."""

    def undecodable(self, error: AnalysisError) -> None:
        """A ``/diagnostics`` message that cannot be decoded (raised at the end of reading)."""

    def batch_done(self, decompressed_bytes: int) -> bool:
        """A batch was read; False when the rest of the file is not wanted any more."""


class Decoder(RecordSink):
    """Sorts the messages of one file by channel and decodes the analysed topics.

    Counts, the log-time span, the channels' namespaces and the decoding statistics stay
    here; the decoded rows and statuses go to ``out`` batch by batch.
    """

    def __init__(self, path: Path, wanted: Collection[str], decoded: Columns,
                 out: RowSink) -> None:
        self.path = path
        self.wanted = wanted
        self.columns = decoded
        self.out = out
        self.schemas: dict[int, Any] = {}
        self.channels: dict[int, Any] = {}
        self.roles: dict[int, tuple[str, str] | None] = {}
        self.counts: dict[int, int] = {}
        self.start_ns: int | None = None
        self.end_ns: int | None = None
        self.templates: dict[tuple[int, int], list[_Template]] = {}
        self.stores: dict[int, Any] = {}
        self.bulk = self.generic = self.verified = 0
        self.wanting = True

    def schema(self, schema: Any) -> None:
        """Keep the first record of each schema id."""
        self.schemas.setdefault(schema.id, schema)

    def channel(self, channel: Any) -> None:
        """Keep the first record of each channel id."""
        self.channels.setdefault(channel.id, channel)

    def messages(self, batch: MessageBatch) -> None:
        """Count a batch, decode its analysed topics and hand the rows on."""
        if not self.wanting:
            return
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
                    self._statuses(channel_id, batch.buffer[a:a + int(heads.size[r])],
                                   int(log_time[r]))
                continue
            for payload_size in np.unique(heads.size[rows]).tolist():
                same = rows[heads.size[rows] == payload_size]
                self._decode(role, channel_id, batch.buffer, heads.buffer, heads.start[same],
                             int(payload_size), log_time[same])
        self.wanting = self.out.batch_done(len(batch.buffer))

    def _statuses(self, channel_id: int, payload: bytes, log_time_ns: int) -> None:
        try:
            msg = self.decode_one(channel_id, payload, log_time_ns)
        except AnalysisError as exc:
            self.out.undecodable(exc)
            return
        self.out.statuses(log_time_ns, [(str(status.name), _level(status.level))
                                        for status in msg.status])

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
        self.out.rows(key[0], role, log_time, out)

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
