"""The recording model: a bag read in one pass over its files, chunk by chunk.

A recording is a rosbag2 directory (``metadata.yaml`` and its ``.mcap`` files) or a bare
``.mcap`` file, from the node or from anything else that publishes ``actuator/length``
(std_msgs/Float64, m), ``joint_states`` (sensor_msgs/JointState; position of
``actuator_ab`` is s in m) or ``mechanism/joints``. No ROS runtime is needed: the records are
walked by :mod:`gear_kinematics.bag.reader`, the payloads decoded without rclpy
(:mod:`gear_kinematics.offline.decode`).

A recording split over several files (rosbag2's ``--max-bag-duration`` or ``--max-bag-size``,
or the node's own splitting) reads as one, in log-time order across its files. A torn file is
read up to its tear. A file that ``metadata.yaml`` lists but that is not there is an error;
with ``partial`` the files present are read and :attr:`RecordingInfo.missing_files` names
the others.

:func:`read_gear` reads a recording once and feeds one gear's rows, in log-time order, to the
caller's analysis (a :class:`~gear_kinematics.offline.ordering.Paired`) through
:class:`~gear_kinematics.offline.ordering.Ordered`; what it keeps itself is bounded by the
recording's topics and files, not its length: counts per topic, the span of log times, the
decoding statistics, and the ``/diagnostics`` statuses the caller asks for (a log time and a
level per status, about one a second). A recording that defeats the window of
:mod:`~gear_kinematics.offline.ordering` (log times that go back by more than it) is read a
second time holding its rows, so the result is the sorted recording's whatever the order.
:func:`read_recording` reads into whole columns instead (:class:`Recording`).

Namespaced nodes (``-r __ns:=/left_gear``) publish ``/left_gear/joint_states`` and so on: a
topic is recognised by its last components, and its namespace is what comes before. A
recording of one gear is read whatever its namespace; one that holds several gears must be
read with ``namespace`` naming which.
"""

from __future__ import annotations

from array import array
from collections.abc import Callable, Collection, Mapping, Sequence
import copy
from dataclasses import dataclass
import os
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import numpy.typing as npt

from gear_kinematics.bag.extent import decompressed_bytes
from gear_kinematics.bag.reader import bag_files, FileRead, missing_files, read_file
from gear_kinematics.errors import AnalysisError
from gear_kinematics.offline.decode import (
    COLUMNS,
    columns,
    Decoder,
    DecodeStats,
    DEG_PER_RAD,
    IntArray,
    MM_PER_M,
    MOTION_COLUMNS,
    split_topic,
    stamp_ns,
    TOPIC_DIAGNOSTICS,
    TOPIC_JOINT_STATES,
    TOPIC_JOINTS,
    TOPIC_LENGTH,
    TYPES,
)
from gear_kinematics.offline.ordering import Ordered, Paired, Rows, WINDOW_NS

OnProgress = Callable[[int], None]
_G = TypeVar('_G', bound=Paired)
# Bytes of file per decompressed byte, for a file without a summary until one with is read.
_RATIO_GUESS = 0.25


@dataclass(frozen=True)
class DiagnosticSample:
    """One status of one ``/diagnostics`` message."""

    log_time_ns: int
    name: str
    level: int


class Statuses:
    """The ``/diagnostics`` statuses a reading kept: name, log time and level, as read."""

    def __init__(self, names: Sequence[str], name_id: npt.NDArray[np.int64],
                 log_time_ns: IntArray, level: IntArray) -> None:
        self.names = tuple(names)
        self._name_id, self._log_time_ns, self._level = name_id, log_time_ns, level

    def of(self, kind: str) -> tuple[IntArray, IntArray] | None:
        """Log times and levels of the statuses called ``kind``, in log-time order.

        ``node: kind`` is ``kind`` too. None if there is none.
        """
        ids = [i for i, name in enumerate(self.names)
               if name == kind or name.endswith(f': {kind}')]
        mask = np.isin(self._name_id, ids)
        if not np.any(mask):
            return None
        order = np.argsort(self._log_time_ns[mask], kind='stable')
        return self._log_time_ns[mask][order], self._level[mask][order]

    def samples(self) -> tuple[DiagnosticSample, ...]:
        """Every status kept, in log-time order."""
        order = np.argsort(self._log_time_ns, kind='stable')
        return tuple(DiagnosticSample(int(self._log_time_ns[i]),
                                      self.names[int(self._name_id[i])], int(self._level[i]))
                     for i in order.tolist())


@dataclass(frozen=True)
class RecordingInfo:
    """What :func:`read_gear` learned of a recording besides the gear's rows."""

    source: str
    files: tuple[FileRead, ...]
    messages_per_topic: Mapping[str, int]
    start_time_ns: int
    end_time_ns: int
    decoding: DecodeStats
    namespace: str
    namespaces: tuple[str, ...]
    statuses: Statuses
    missing_files: tuple[str, ...] = ()


class _StatusLog:
    """The statuses kept so far (arrays: a reading's state is copied file by file)."""

    def __init__(self, kinds: Collection[str] | None) -> None:
        self.kinds = None if kinds is None else tuple(kinds)
        self.names: dict[str, int] = {}
        self.name_id = array('q')
        self.log_time_ns = array('q')
        self.level = array('q')

    def add(self, log_time_ns: int, statuses: Sequence[tuple[str, int]]) -> None:
        for name, level in statuses:
            if self.kinds is not None and not any(
                    name == k or name.endswith(f': {k}') for k in self.kinds):
                continue
            self.name_id.append(self.names.setdefault(name, len(self.names)))
            self.log_time_ns.append(log_time_ns)
            self.level.append(level)

    def kept(self, keep: Callable[[str], bool]) -> Statuses:
        names = sorted(self.names, key=self.names.__getitem__)
        ids = np.asarray(self.name_id, dtype=np.int64)
        mask = np.isin(ids, [i for i, name in enumerate(names) if keep(name)])
        return Statuses(names, ids[mask], np.asarray(self.log_time_ns, dtype=np.int64)[mask],
                        np.asarray(self.level, dtype=np.int64)[mask])


class _Progress:
    """Bytes of the files read so far, for ``on_progress`` (by the decompressed batches)."""

    def __init__(self, on_progress: OnProgress | None) -> None:
        self.call = on_progress
        self.reported = 0          # over every file of this reading
        self.done = 0              # of the current file
        self.size = self.seen = 0
        self.expected: int | None = None
        self.file_bytes = self.batch_bytes = 0  # of files read with a summary: the ratio

    def start(self, file: Path) -> None:
        if self.call is None:
            return
        self.size, self.seen, self.done = file.stat().st_size, 0, 0
        self.expected = decompressed_bytes(file)

    def batch(self, decompressed: int) -> None:
        if self.call is None:
            return
        self.seen += decompressed
        if self.expected:
            self._move(int(self.size * min(1.0, self.seen / self.expected)))
        else:
            ratio = self.file_bytes / self.batch_bytes if self.batch_bytes else _RATIO_GUESS
            self._move(int(min(self.seen * ratio, 0.99 * self.size)))

    def restart(self) -> None:
        self.seen = 0
        if self.call is not None:
            self._move(0)

    def end(self) -> None:
        if self.call is None:
            return
        if self.expected and self.seen:
            self.file_bytes += self.size
            self.batch_bytes += self.seen
        self._move(self.size)

    def rewind(self) -> None:
        if self.call is not None and self.reported:
            self.call(-self.reported)
        self.reported = self.done = 0

    def _move(self, at: int) -> None:
        assert self.call is not None
        if at != self.done:
            self.call(at - self.done)
            self.reported += at - self.done
            self.done = at


@dataclass(frozen=True)
class _FileSummary:
    counts: Mapping[str, int]
    start_ns: int | None
    end_ns: int | None
    namespaces: frozenset[str]
    stats: tuple[int, int, int]


def _summary(decoder: Decoder) -> _FileSummary:
    counts: dict[str, int] = {}
    for channel_id, count in decoder.counts.items():
        topic = decoder.channels[channel_id].topic
        counts[topic] = counts.get(topic, 0) + count
    found = frozenset(role[0] for role in decoder.roles.values()
                      if role is not None and role[1] != TOPIC_DIAGNOSTICS)
    return _FileSummary(counts, decoder.start_ns, decoder.end_ns, found,
                        (decoder.bulk, decoder.generic, decoder.verified))


class _Pass:
    """One reading of a recording: the RowSink of every file's decoder.

    It holds the gears' windows, the statuses and the first undecodable status message.
    """

    def __init__(self, make_gear: Callable[[], Paired], namespace: str | None,
                 window_ns: int | None, kinds: Collection[str] | None,
                 progress: _Progress) -> None:
        self.make_gear = make_gear
        self.namespace = namespace
        self.window_ns = window_ns
        self.progress = progress
        self.gears: dict[str, Ordered] = {}
        self.several = False     # gears of several namespaces and none chosen: an error
        self.log = _StatusLog(kinds)
        self.deferred: AnalysisError | None = None
        self.stopped = False     # the window could not keep the order: read again whole
        self.reads: list[FileRead] = []
        self.summaries: list[_FileSummary] = []

    def rows(self, namespace: str, topic: str, log_time_ns: IntArray,
             values: Mapping[str, npt.NDArray[Any]]) -> None:
        if self.several or (self.namespace is not None and namespace != self.namespace):
            return
        gear = self.gears.get(namespace)
        if gear is None:
            if self.namespace is None and self.gears:
                self.several = True
                self.gears.clear()
                return
            gear = self.gears[namespace] = Ordered(self.make_gear(), self.window_ns)
        gear.add(topic, log_time_ns, values)

    def statuses(self, log_time_ns: int, statuses: Sequence[tuple[str, int]]) -> None:
        self.log.add(log_time_ns, statuses)

    def undecodable(self, error: AnalysisError) -> None:
        if self.deferred is None:
            self.deferred = error

    def batch_done(self, decompressed_bytes: int) -> bool:
        for gear in self.gears.values():
            gear.advance()
            self.stopped = self.stopped or gear.violated
        self.progress.batch(decompressed_bytes)
        return not self.stopped

    def _state(self) -> tuple[Any, ...]:
        return self.gears, self.several, self.log, self.deferred, self.stopped

    def read(self, files: Sequence[Path], wanted: Collection[str], decoded: Any) -> None:
        """Read every file (up to where the window fails), then release what is left."""
        for file in files:
            saved = copy.deepcopy(self._state())
            tries = 0

            def make(file: Path = file, saved: Any = saved) -> Decoder:
                nonlocal tries
                if tries:  # the indexed read failed part way: forget what it gave
                    (self.gears, self.several, self.log, self.deferred,
                     self.stopped) = copy.deepcopy(saved)
                    self.progress.restart()
                tries += 1
                return Decoder(file, wanted, decoded, self)

            self.progress.start(file)
            read, decoder = read_file(file, make)
            self.progress.end()
            self.reads.append(read)
            self.summaries.append(_summary(decoder))
            if self.stopped:
                return
        for gear in self.gears.values():
            gear.finish()
            self.stopped = self.stopped or gear.violated


def recording_bytes(path: str | os.PathLike[str], *, partial: bool = False) -> int:
    """The size of the files a reading of ``path`` reads (what ``on_progress`` counts)."""
    return sum(file.stat().st_size for file in bag_files(path, partial=partial))


def read_gear(path: str | os.PathLike[str], make_gear: Callable[[], _G], *,
              topics: Collection[str] = tuple(TYPES), motion: bool = False,
              namespace: str | None = None, statuses: Collection[str] | None = (),
              partial: bool = False, on_progress: OnProgress | None = None,
              window_ns: int | None = WINDOW_NS) -> tuple[RecordingInfo, _G]:
    """Read a recording once; feed the chosen gear's rows, in log-time order, to a new gear.

    Parameters
    ----------
    path : path
        A rosbag2 directory, its ``metadata.yaml``, or an ``.mcap`` file.
    make_gear : callable
        Makes the analysis the rows go to (a :class:`~gear_kinematics.offline.ordering.Paired`).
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
    statuses : collection of str, or None
        The ``/diagnostics`` statuses to keep, by name (``node: name`` too); None keeps all.
    partial : bool
        Read the files present of a bag whose ``metadata.yaml`` lists missing ones.
    on_progress : callable, optional
        Called with each increment of the bytes read (negative when a second reading starts
        over); their total is :func:`recording_bytes`.
    window_ns : int or None
        The window of :class:`~gear_kinematics.offline.ordering.Ordered`; None holds every
        row to the end.

    Raises
    ------
    BagError
        If the path is no readable MCAP recording, or lists a missing file (not ``partial``).
    AnalysisError
        If the recording holds no message at all, or a message of a decoded topic has
        another type or cannot be decoded, or it holds several gears and ``namespace`` does
        not name one of them.
    """
    files = bag_files(path, partial=partial)
    missing = tuple(missing_files(path)) if partial else ()
    wanted = frozenset(topics)
    chosen_ns = None if namespace is None else _normal(namespace)
    progress = _Progress(on_progress)
    while True:
        reading = _Pass(make_gear, chosen_ns, window_ns, statuses, progress)
        reading.read(files, wanted, columns(motion))
        if not reading.stopped or window_ns is None:
            break
        progress.rewind()
        window_ns = None
    summaries, reads = reading.summaries, reading.reads
    counts: dict[str, int] = {}
    for summary in summaries:
        for topic, count in summary.counts.items():
            counts[topic] = counts.get(topic, 0) + count
    starts = [s.start_ns for s in summaries if s.start_ns is not None]
    ends = [s.end_ns for s in summaries if s.end_ns is not None]
    if not starts:
        why = '' if all(r.complete for r in reads) else ' (no complete record)'
        raise AnalysisError(f'{path}: the recording holds no message{why}')
    found = sorted({ns for s in summaries for ns in s.namespaces}) or ['']
    chosen = _choose_namespace(path, found, namespace)
    if reading.deferred is not None:
        raise reading.deferred
    ordered = reading.gears.get(chosen)
    if ordered is None:
        ordered = Ordered(make_gear(), window_ns)
        ordered.finish()
    kept = reading.log.kept(lambda name: len(found) == 1 or _in_namespace(name, chosen))
    stats = DecodeStats(*(sum(s.stats[k] for s in summaries) for k in range(3)))
    info = RecordingInfo(str(path), tuple(reads), dict(sorted(counts.items())), min(starts),
                         max(ends), stats, chosen, tuple(found), kept, missing)
    gear: _G = ordered.sink  # type: ignore[assignment]  # made by make_gear
    return info, gear


def _normal(namespace: str) -> str:
    return '/' + namespace.strip('/') if namespace.strip('/') else ''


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
    wanted = _normal(namespace)
    if wanted not in found:
        raise AnalysisError(f'{path}: no gear in the namespace {_show(wanted)} (the recording '
                            f'has {names})')
    return wanted


def _in_namespace(status_name: str, namespace: str) -> bool:
    """Whether a status named by a fully qualified node name belongs to ``namespace``."""
    node = status_name.split(': ', 1)[0]
    return node.startswith('/') and node.rsplit('/', 1)[0] == namespace


# --- whole columns -------------------------------------------------------------------------

@dataclass(frozen=True)
class TopicSeries:
    """The decoded messages of one analysed topic, in log-time order.

    ``columns`` maps a column name to an array with one row per message: for
    ``actuator/length`` ``data`` (N, 1) in m; for ``joint_states`` ``sec``, ``nanosec``
    (header stamp), ``position`` (N, 7) in :data:`~gear_kinematics.model.topology.JOINT_NAMES`
    order (NaN where a message lacks a joint), ``s_dot`` (N, 1), the velocity of
    actuator_ab in m/s, and ``effort`` (N, 1), its effort, F in N (NaN where the message has
    none: a node without loads); for ``mechanism/joints`` ``sec``, ``nanosec`` and ``xy``, ``vxy``,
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
        return stamp_ns(self.columns['sec'], self.columns['nanosec'])

    def rows(self) -> Rows:
        """The series as rows (for an analysis fed in one block)."""
        return Rows(self.log_time_ns, self.columns)


@dataclass(frozen=True)
class Recording:
    """What :func:`read_recording` decoded of a recording: every message, in columns."""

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


class _Columns(Paired):
    """Keeps the one release of a whole reading."""

    blocks: tuple[Rows | None, ...] = (None, None, None)

    def release(self, lengths: Rows | None, states: Rows | None, joints: Rows | None,
                joints_cut_ns: int | None, final: bool) -> None:
        self.blocks = (lengths, states, joints)


def read_recording(path: str | os.PathLike[str], topics: Collection[str] = tuple(TYPES), *,
                   motion: bool = False, namespace: str | None = None,
                   partial: bool = False) -> Recording:
    """Read and decode a whole recording into columns (for tests and work in memory).

    The parameters and errors are those of :func:`read_gear`; every status is kept.
    """
    info, gear = read_gear(path, _Columns, topics=topics, motion=motion, namespace=namespace,
                           statuses=None, partial=partial, window_ns=None)
    series = [None if rows is None else TopicSeries(topic, rows.log_time_ns, rows.columns)
              for topic, rows in zip((TOPIC_LENGTH, TOPIC_JOINT_STATES, TOPIC_JOINTS),
                                     gear.blocks, strict=True)]
    return Recording(info.source, info.files, info.messages_per_topic, info.start_time_ns,
                     info.end_time_ns, series[0], series[1], series[2],
                     info.statuses.samples(), info.decoding, info.namespace, info.namespaces)


__all__ = [
    'COLUMNS', 'DEG_PER_RAD', 'DecodeStats', 'DiagnosticSample', 'IntArray', 'MM_PER_M',
    'MOTION_COLUMNS', 'Recording', 'RecordingInfo', 'Statuses', 'TOPIC_DIAGNOSTICS',
    'TOPIC_JOINTS', 'TOPIC_JOINT_STATES', 'TOPIC_LENGTH', 'TYPES', 'TopicSeries', 'read_gear',
    'read_recording', 'recording_bytes', 'split_topic',
]
