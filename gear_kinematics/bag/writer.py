"""Record what the node publishes, and its input, as a rosbag2 MCAP bag (ROS 2 Jazzy).

The caller's thread pays for an append to a bounded queue (and, for a message object, its
serialization). A background thread chunks, compresses and writes: it wakes every
``flush_interval_s`` (sooner when the queue fills), writes what is queued in one batch, closes
the chunk and fsyncs, so a kill or a power loss loses at most about that much
(``gear-kinematics recover`` then rebuilds the index). Nothing here raises into the publishing
path: a message that cannot be recorded is dropped and counted, and the first failure stays
in :attr:`Recorder.error` as one line for the node's diagnostics. The bag layout itself is
:mod:`gear_kinematics.bag.metadata`, each file's :mod:`gear_kinematics.bag.storage`.

With ``max_bag_duration_s`` or ``max_bag_size_bytes`` set, the recording is split as
``ros2 bag record --max-bag-duration/--max-bag-size`` splits it: a message logged more than
the duration after the current file's first message, or the first message after the file
has reached the size on disk, goes to a new file ``<name>_<n+1>.mcap``, the finished one
keeping its summary and indexes. ``metadata.yaml`` is rewritten as each file is finished,
listing every file, the one just opened too; a kill then loses at most the open file's
unflushed tail. All of it happens on the writer thread: the per-message cost of splitting
is one comparison.

Raw CDR given to :meth:`Recorder.write` (bytes, bytearray or memoryview) is recorded unchanged:
the caller owns its exact length (the node serializes each message once, for publishing and
recording alike). A message object is serialized by rosbags from the installed ``.msg``
definitions (:class:`gear_kinematics.wire.serialize.ObjectSerializer`), not by
``rclpy.serialization.serialize_message``, whose Jazzy wheels report the rmw's *estimated* size
(a JointState with an empty ``effort`` came out 4 bytes too long, which strict readers reject).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
import math
import os
from pathlib import Path
import threading
from types import TracebackType
from typing import Any, NamedTuple
import weakref

from gear_kinematics.bag import metadata as meta
from gear_kinematics.bag.metadata import BagTopic
from gear_kinematics.bag.storage import Attachment as Attachment  # the Recorder's, re-exported
from gear_kinematics.bag.storage import FirstError, StorageLayout, WriterThread
from gear_kinematics.errors import one_line, RecorderError
from gear_kinematics.wire import msgdefs
from gear_kinematics.wire.serialize import ObjectSerializer

_UINT64_END = 2**64
_RAW = (bytes, bytearray, memoryview)


class TopicSpec(NamedTuple):
    """One topic to record.

    Attributes
    ----------
    name : str
        The topic name as recorded; rosbag2 records fully qualified names, so pass the
        publisher's ``topic_name`` (e.g. ``'/joint_states'``).
    type_name : str
        ``pkg/msg/Type``; its ``.msg`` files must be installed.
    qos : rclpy QoSProfile, Mapping or None
        The QoS the topic is published (or, for an input, offered) with; see
        :func:`gear_kinematics.bag.metadata.offered_qos`. None is rclpy's default profile.
    """

    name: str
    type_name: str
    qos: Any = None


class RecorderStats(NamedTuple):
    """A snapshot of a recording.

    Attributes
    ----------
    written : dict[str, int]
        Messages handed to the file, per topic. After a write failure some of them may not
        have reached the disk; :attr:`Recorder.error` says how many did.
    dropped : int
        Messages not recorded: queue full, writer failed or closed, or not serializable.
    queued : int
        Messages waiting for the writer thread.
    bytes_written : int
        Serialized (CDR) bytes of the written messages, before compression.
    file_bytes : int
        Size of the ``.mcap`` files as of the writer's last write, in bytes.
    files : int
        ``.mcap`` files of the recording so far, the open one included.
    writer_cpu_s : float
        CPU time the writer thread has used so far, s (its own clock, as of its last drain):
        what recording costs beside the publishing thread's queueing.
    """

    written: dict[str, int]
    dropped: int
    queued: int
    bytes_written: int
    file_bytes: int
    files: int = 1
    writer_cpu_s: float = 0.0


# --- CDR --------------------------------------------------------------------------------

class _Encoder:
    """The bytes to record for one type: raw CDR as given, or a message object serialized."""

    def __init__(self, serializer: ObjectSerializer, type_name: str) -> None:
        self.type_name = type_name
        self._serialize = serializer.serialize

    def __call__(self, message: Any) -> bytes:
        """The bytes of anything but ``bytes`` (which :meth:`Recorder.write` takes as they are).

        Either way, :meth:`Recorder.write` then checks the encapsulation header.
        """
        if isinstance(message, _RAW):
            return bytes(message)  # a bytearray or memoryview the caller may reuse
        return self._serialize(message, self.type_name)


# --- the recorder -----------------------------------------------------------------------

class _Topic:
    __slots__ = ('index', 'name', 'encode', 'sequence')

    def __init__(self, index: int, name: str, encode: _Encoder) -> None:
        self.index = index
        self.name = name
        self.encode = encode
        self.sequence = 0


class Recorder:
    """Records messages into a new rosbag2 directory: ``<dir>/<dir name>_0.mcap`` + metadata.

    Parameters
    ----------
    directory : path
        The bag directory. It is created (with its parents); if it exists it must be empty.
    topics : sequence of TopicSpec
        Every topic that :meth:`write` will be given.
    compression : str
        Chunk compression: ``'zstd'`` (default), ``'lz4'`` or ``'none'``.
    chunk_size_bytes : int
        A chunk is closed when it holds this many uncompressed bytes.
    flush_interval_s : float
        The writer thread writes what is queued, closes the chunk and fsyncs the file this
        often (sooner when a quarter of the queue is waiting), so a kill or a power loss loses
        at most about this much recording (plus what is queued). One batch per interval keeps
        the writer's code hot in the caches: at the node's 1 kHz mix it costs a quarter to a
        third less CPU than a batch every 10 ms. The batch hands the GIL to the publishing thread
        every 64 messages and compression, writes and fsync release it, so the stalls it
        causes the publishing thread stay short; closing a chunk holds it for about 1 us per
        message in it (its message index is built in Python): for 0.1 s of the node's 3 kHz
        mix, under 1 ms. Longer intervals compress a little better and cost a little less.
    queue_size : int
        Messages that may wait for the writer thread; more are dropped, not waited for.
    custom_data : Mapping[str, str], optional
        rosbag2's ``custom_data`` of the bag.
    attachments : sequence of Attachment, optional
        Files attached to the MCAP (e.g. the geometry the node ran with), written when each
        file is opened, so that a file cut short still has them.
    max_bag_duration_s : float
        Split: a message logged more than this after the open file's first message starts
        the next file, ``<dir name>_<n>.mcap`` (rosbag2's ``--max-bag-duration``). 0: never.
    max_bag_size_bytes : int
        Split: the first message after the open file has reached this size on disk starts
        the next file (rosbag2's ``--max-bag-size``; the size grows as chunks are written, so
        a file ends up to about a chunk larger). 0: never.

    Raises
    ------
    RecorderError
        For a setup that can never record (no topics, a duplicate topic, a type whose
        ``.msg`` is not installed, an unreadable QoS, a bad option). A directory that cannot
        be written does not raise: :attr:`error` says why and :meth:`write` drops.

    Examples
    --------
    >>> with Recorder('run1', topics=[TopicSpec('joint_states', 'sensor_msgs/msg/JointState')]
    ...               ) as recorder:                                        # doctest: +SKIP
    ...     recorder.write('joint_states', msg, log_time_ns=node_clock_ns)
    """

    def __init__(self, directory: str | os.PathLike[str], *, topics: Sequence[TopicSpec],
                 compression: str = 'zstd', chunk_size_bytes: int = 1 << 20,
                 flush_interval_s: float = 0.1, queue_size: int = 10_000,
                 custom_data: Mapping[str, str] | None = None,
                 attachments: Sequence[Attachment] = (), max_bag_duration_s: float = 0.0,
                 max_bag_size_bytes: int = 0) -> None:
        self._directory = Path(directory)
        self._file_path = self._directory / meta.split_file_name(
            meta.bag_name(self._directory), 0)
        self._error = FirstError()
        self._accepting = False
        self._worker: WriterThread | None = None
        self._drop_lock = threading.RLock()  # the caller's side only; never the writer's
        self._dropped = 0
        compression_kind = meta.compression_type(compression)
        if not isinstance(chunk_size_bytes, int) or chunk_size_bytes < 1:
            raise RecorderError(f'chunk_size_bytes must be a positive integer, got '
                                f'{chunk_size_bytes!r}')
        if not flush_interval_s > 0.0:
            raise RecorderError(f'flush_interval_s must be positive, got {flush_interval_s!r}')
        if not isinstance(queue_size, int) or queue_size < 1:
            raise RecorderError(f'queue_size must be a positive integer, got {queue_size!r}')
        if isinstance(max_bag_duration_s, bool) or not isinstance(
                max_bag_duration_s, (int, float)) or not 0.0 <= max_bag_duration_s < math.inf:
            raise RecorderError(f'max_bag_duration_s must be a number >= 0 (0: no split), got '
                                f'{max_bag_duration_s!r}')
        if isinstance(max_bag_size_bytes, bool) or not isinstance(max_bag_size_bytes, int) \
                or max_bag_size_bytes < 0:
            raise RecorderError(f'max_bag_size_bytes must be an integer >= 0 (0: no split), '
                                f'got {max_bag_size_bytes!r}')
        if custom_data is not None and not all(
                isinstance(k, str) and isinstance(v, str) for k, v in custom_data.items()):
            raise RecorderError('custom_data must map strings to strings')
        for attachment in attachments:
            if not isinstance(attachment, Attachment):
                raise RecorderError(f'attachments must be Attachment records, got '
                                    f'{attachment!r}')
        self._queue_size = queue_size
        self._wake_at = queue_size // 4
        self._topics, bag_topics = self._prepare(topics)
        layout = StorageLayout(self._directory, bag_topics, compression_kind, chunk_size_bytes,
                               custom_data, attachments)
        try:
            self._directory.mkdir(parents=True, exist_ok=True)
            if any(self._directory.iterdir()):
                raise RecorderError('the directory already holds files (a bag is never '
                                    'written over)')
            first = layout.open(0)
        except Exception as exc:  # the path's fault: told through `error`, never raised
            self._error.set(f'cannot record to {self._directory}: {one_line(exc)}')
            return
        self._worker = WriterThread(layout=layout, first=first,
                                    flush_interval_s=flush_interval_s,
                                    max_duration_ns=round(max_bag_duration_s * 1e9),
                                    max_size_bytes=max_bag_size_bytes, error=self._error)
        self._worker.thread.start()
        self._accepting = True
        # Finish the file at interpreter exit if the owner never closed it.
        self._finalizer = weakref.finalize(self, self._worker.stop, 30.0)

    def _prepare(self, specs: Sequence[TopicSpec]) -> tuple[dict[str, _Topic], list[BagTopic]]:
        if not specs:
            raise RecorderError('no topics to record')
        type_names = []
        for spec in specs:
            if not isinstance(spec, TopicSpec):
                spec = TopicSpec(*spec)
            if not isinstance(spec.name, str) or not spec.name:
                raise RecorderError(f'topic name must be a non-empty string, got {spec.name!r}')
            msgdefs.message_definition(spec.type_name)  # raises, naming a type not installed
            if spec.type_name not in type_names:
                type_names.append(spec.type_name)
        serializer = ObjectSerializer(type_names)
        encoders = {name: _Encoder(serializer, name) for name in type_names}
        topics: dict[str, _Topic] = {}
        bag_topics: list[BagTopic] = []
        for index, spec in enumerate(TopicSpec(*s) for s in specs):
            if spec.name in topics:
                raise RecorderError(f'topic {spec.name!r} is given twice')
            qos = meta.offered_qos(spec.qos, where=f'topic {spec.name}')
            topics[spec.name] = _Topic(index, spec.name, encoders[spec.type_name])
            bag_topics.append(BagTopic(spec.name, spec.type_name,
                                       msgdefs.type_hash(spec.type_name), (qos,)))
        return topics, bag_topics

    # The publishing path: no locks the writer holds, no I/O, no raising.
    def write(self, topic: str, message: Any, log_time_ns: int,
              publish_time_ns: int | None = None) -> bool:
        """Queue one message; never blocks on the file and never raises.

        Parameters
        ----------
        topic : str
            One of the recorded topic names.
        message : bytes, bytearray, memoryview or message object
            The message's CDR, recorded unchanged (it must be exactly as long as its content:
            the bytes published, e.g. from :mod:`gear_kinematics.wire`); or a message of the
            topic's type (an rclpy message, or any object with its fields), serialized here.
        log_time_ns : int
            Receive/record time, ns since the epoch of the node's clock (rosbag2's
            ``recv_timestamp``; ``ros2 bag play`` replays by it).
        publish_time_ns : int, optional
            Publish time, ns; defaults to ``log_time_ns``.

        Returns
        -------
        bool
            True if queued; False if dropped (counted in :attr:`stats`). The MCAP sequence
            number counts every call per topic, so gaps in a bag mark dropped messages.
        """
        entry = self._topics.get(topic)
        if entry is None:
            self._drop(f'no topic {topic!r} in this recording')
            return False
        entry.sequence = sequence = (entry.sequence + 1) & 0xFFFFFFFF
        worker = self._worker
        if not self._accepting or worker is None or worker.failed:
            self._drop()
            return False
        queued = len(worker.queue)
        if queued >= self._queue_size:
            self._drop()
            return False
        if publish_time_ns is None:
            publish_time_ns = log_time_ns
        try:
            if not (0 <= log_time_ns < _UINT64_END and 0 <= publish_time_ns < _UINT64_END):
                raise RecorderError(f'time out of range: log {log_time_ns!r}, publish '
                                    f'{publish_time_ns!r} ns')
            # bytes (the node's own CDR) as they are, with no call to the encoder
            data = message if type(message) is bytes else entry.encode(message)
            if len(data) < 4 or data[0] != 0 or data[1] > 1:
                raise RecorderError('not CDR: no CDR_LE/CDR_BE encapsulation header')
        except Exception as exc:  # a bad message must not stop the node
            self._drop(f'cannot record a message on {topic}: {one_line(exc)}')
            return False
        worker.queue.append((entry.index, log_time_ns, publish_time_ns, sequence, data))
        if queued == self._wake_at:  # filling faster than one drain per flush interval
            worker.wake()
        return True

    def _drop(self, reason: str | None = None) -> None:
        with self._drop_lock:
            self._dropped += 1
        if reason is not None:
            self._error.set(reason)

    def close(self, timeout_s: float | None = 30.0) -> None:
        """Write what is queued, finish the open file (summary, indexes), write metadata.yaml.

        Idempotent, and safe from a signal-driven shutdown: a second call, from any thread or
        from a signal handler, waits for the same finish. Later writes are dropped.

        Parameters
        ----------
        timeout_s : float or None
            How long to wait for the writer thread; None waits as long as it takes.
        """
        self._accepting = False
        if self._worker is not None:
            self._worker.stop(timeout_s)
            if not self._worker.thread.is_alive():
                self._finalizer.detach()

    @property
    def error(self) -> str | None:
        """The first failure (opening, writing, a bad message), one line; None if none."""
        return self._error.text

    @property
    def stats(self) -> RecorderStats:
        """Messages written per topic, dropped and queued, and bytes, as of now."""
        worker = self._worker
        with self._drop_lock:
            dropped = self._dropped
        if worker is None:
            return RecorderStats({t: 0 for t in self._topics}, dropped, 0, 0, 0)
        written = list(worker.written)
        return RecorderStats({t.name: written[t.index] for t in self._topics.values()},
                             dropped + worker.dropped, len(worker.queue), worker.bytes_written,
                             worker.file_bytes, worker.files, worker.cpu_s)

    @property
    def directory(self) -> Path:
        """The bag directory."""
        return self._directory

    @property
    def file_path(self) -> Path:
        """The ``.mcap`` file being written (the last one, once closed)."""
        worker = self._worker
        return self._file_path if worker is None else worker.file_path

    @property
    def closed(self) -> bool:
        """True once :meth:`close` has finished (or recording never started)."""
        return self._worker is None or (not self._accepting
                                        and not self._worker.thread.is_alive())

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 traceback: TracebackType | None) -> None:
        self.close()

