"""The writer thread of a recording, and its storage files: opened, split, finished.

Every ``.mcap`` of a bag (the first, and each one a split opens) begins alike: the header, a
schema per message type, a channel per topic with ``offered_qos_profiles`` and
``topic_type_hash``, the ``rosbag2`` metadata record (version 9, with the bag's custom_data)
and the attachments (the geometry the node ran with), fsynced before any message. So each
file reads, and is analysed, on its own, and a file cut short still has all of it.
Finishing a file writes its own ``rosbag2`` record (its name, times and counts), then the
summary and indexes, and fsyncs it.

:class:`WriterThread` owns the open file: it drains the queue the publishing thread fills
(bag/writer.py), writes, flushes and fsyncs, and splits the recording into the next file when
a limit is reached, rewriting ``metadata.yaml`` as each file is finished.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping, Sequence
import contextlib
from importlib.metadata import version
import os
from pathlib import Path
import threading
import time
from typing import Any, NamedTuple

from mcap.writer import CompressionType, Writer

from gear_kinematics.bag import metadata as meta
from gear_kinematics.bag.metadata import BagFile, BagTopic
from gear_kinematics.errors import one_line
from gear_kinematics.wire import msgdefs

_YIELD_EVERY = 64  # messages the writer thread handles before it lets the publishing thread run
_NEVER = 2**64  # no log time is after it: the file is not split by time
_SLOW = -1  # every log time is after it: the next message begins a file (the open or the next)


class Attachment(NamedTuple):
    """A file to attach to the MCAP: its name, media type, bytes and creation time (ns)."""

    name: str
    media_type: str
    data: bytes
    create_time_ns: int


class StorageFile(NamedTuple):
    """An open ``.mcap`` file: its path, its stream, and the mcap writer on it."""

    path: Path
    stream: Any
    mcap: Writer


class StorageLayout:
    """What every file of one bag holds before its messages, and how it is named.

    Parameters
    ----------
    directory : Path
        The bag directory; file ``n`` is ``<directory>/<bag name>_<n>.mcap``.
    topics : sequence of BagTopic
        Every topic, in channel order (channel id = index + 1).
    compression : CompressionType
        Chunk compression.
    chunk_size_bytes : int
        A chunk is closed when it holds this many uncompressed bytes.
    custom_data : Mapping[str, str], optional
        rosbag2's ``custom_data`` of the bag.
    attachments : sequence of Attachment
        Attached to every file.
    """

    def __init__(self, directory: Path, topics: Sequence[BagTopic],
                 compression: CompressionType, chunk_size_bytes: int,
                 custom_data: Mapping[str, str] | None,
                 attachments: Sequence[Attachment]) -> None:
        self.directory = directory
        self.name = meta.bag_name(directory)
        self.topics = list(topics)
        self.custom_data = custom_data
        self._compression = compression
        self._chunk_size_bytes = chunk_size_bytes
        self._attachments = list(attachments)
        self._library = f'gear_kinematics recorder; mcap-python/{version("mcap")}'
        # The same in every file: made once, not at each split.
        self._schemas = {t.type_name: msgdefs.message_definition(t.type_name).encode()
                         for t in self.topics}
        self._channel_metadata = [{meta.QOS_KEY: meta.qos_yaml(t.offered_qos),
                                   meta.TYPE_HASH_KEY: t.type_hash} for t in self.topics]

    def path(self, index: int) -> Path:
        """The path of file ``index``."""
        return self.directory / meta.split_file_name(self.name, index)

    def open(self, index: int) -> StorageFile:
        """Create file ``index`` (never over an existing one), self-described and fsynced.

        Raises
        ------
        OSError, RecorderError
            If it cannot be created or written; nothing of it is left behind.
        """
        path = self.path(index)
        stream = open(path, 'xb')  # the writer thread closes it
        try:
            meta.fsync_directory(self.directory)
            mcap = Writer(stream, chunk_size=self._chunk_size_bytes,
                          compression=self._compression)
            mcap.start(profile=meta.PROFILE, library=self._library)
            schema_ids = {type_name: mcap.register_schema(type_name, meta.SCHEMA_ENCODING,
                                                          definition)
                          for type_name, definition in self._schemas.items()}
            for topic, metadata in zip(self.topics, self._channel_metadata, strict=True):
                mcap.register_channel(topic.name, meta.MESSAGE_ENCODING,
                                      schema_ids[topic.type_name], metadata)
            # The version-9 metadata up front: a file cut short still has it for rosbag2.
            initial = meta.bag_metadata([BagFile(path.name, 0, 0, 0)], self.topics,
                                        custom_data=self.custom_data)
            mcap.add_metadata(meta.ROSBAG2_METADATA, meta.rosbag2_metadata_record(initial))
            for attachment in self._attachments:
                mcap.add_attachment(attachment.create_time_ns, attachment.create_time_ns,
                                    attachment.name, attachment.media_type, attachment.data)
            stream.flush()
            os.fsync(stream.fileno())
        except BaseException:
            stream.close()
            with contextlib.suppress(OSError):
                path.unlink()
            raise
        return StorageFile(path, stream, mcap)

    def finish(self, file: StorageFile, contents: BagFile, counts: Sequence[int]) -> int:
        """Finish ``file`` (its rosbag2 record, summary, indexes), fsync and close it.

        Parameters
        ----------
        file : StorageFile
        contents : BagFile
            Its messages' count and times.
        counts : sequence of int
            Its messages per topic, in :attr:`topics` order.

        Returns
        -------
        int
            The finished file's size, bytes.

        Raises
        ------
        OSError
            If it cannot be written; the stream is left to the caller to close.
        """
        topics = [t._replace(message_count=n) for t, n in zip(self.topics, counts, strict=True)]
        own = meta.bag_metadata([contents], topics, custom_data=self.custom_data)
        file.mcap.add_metadata(meta.ROSBAG2_METADATA, meta.rosbag2_metadata_record(own))
        file.mcap.finish()  # type: ignore[no-untyped-call]
        file.stream.flush()
        os.fsync(file.stream.fileno())
        size: int = file.stream.tell()
        file.stream.close()
        return size


# --- the writer thread ----------------------------------------------------------------

class FirstError:
    """The first failure of a recording, as one line; later ones are not kept."""

    def __init__(self) -> None:
        self.text: str | None = None

    def set(self, text: str) -> None:
        """Keep ``text``, on one line, unless a failure is already kept."""
        if self.text is None:
            self.text = ' '.join(text.split())


class WriterThread:
    """Owns the open file; everything here but :meth:`stop` runs on the writer thread.

    The publishing thread appends ``(topic index, log ns, publish ns, sequence, CDR)`` to
    :attr:`queue` and reads :attr:`failed`, :attr:`written`, the sizes and :attr:`cpu_s`;
    nothing else.
    ``max_duration_ns`` and ``max_size_bytes`` split the recording (0: never).
    """

    def __init__(self, *, layout: StorageLayout, first: StorageFile, flush_interval_s: float,
                 max_duration_ns: int, max_size_bytes: int, error: FirstError) -> None:
        self.queue: deque[tuple[int, int, int, int, bytes]] = deque()
        self.written = [0] * len(layout.topics)
        self.bytes_written = 0
        self.file_bytes = first.stream.tell()
        self.file_path = first.path  # the file being written
        self.dropped = 0
        self.cpu_s = 0.0  # this thread's CPU time, s, as of its last drain
        self._layout = layout
        self._file: StorageFile | None = first
        self._index = 0
        self._finished: list[BagFile] = []  # the files before the open one
        self._finished_bytes = 0
        self._file_base = [0] * len(layout.topics)  # self.written when the open file began
        self._directory = layout.directory
        self._flush_interval_s = flush_interval_s
        self._max_duration_ns = max_duration_ns
        self._max_size_bytes = max_size_bytes
        self._error = error
        self.failed = False  # read by the publishing thread on every write: a plain attribute
        self._durable = 0  # messages fsynced to disk
        self._timed = False  # any message in the open file yet
        self._start_ns = 0
        self._end_ns = 0
        self._split_after_ns = _SLOW  # a message logged after this begins a file
        self._stop = False
        self._wake = threading.Event()
        self._stop_lock = threading.RLock()  # re-entered if a signal handler calls stop()
        self.thread = threading.Thread(target=self._run, name='gear_kinematics.bag.writer',
                                       daemon=True)

    @property
    def files(self) -> int:
        """Files of the recording so far, the open one included."""
        return len(self._finished) + (self._file is not None)

    def stop(self, timeout_s: float | None) -> None:
        """Ask the thread to drain, finish the file and write metadata.yaml; wait for it.

        Safe to call again, from any thread or from a signal handler that interrupted a call
        already waiting: each call waits for the same thread.
        """
        self._stop = True
        self._wake.set()
        thread = self.thread
        if thread is threading.current_thread() or thread.ident is None:
            return
        thread.join(timeout_s)
        if thread.is_alive():
            self._error.set(f'closing {self.file_path} timed out after {timeout_s} s; the file '
                            'may be unfinished')
            return
        with self._stop_lock:  # messages that arrived after the last drain
            leftover = len(self.queue)
            self.queue.clear()
            self.dropped += leftover

    def _run(self) -> None:
        try:
            self._loop()
        except Exception as exc:  # a bug here must still leave a readable file
            self._fail('recording', exc)
        finally:
            self._finish()

    def wake(self) -> None:
        """Drain now rather than at the next flush (the publishing thread: the queue fills)."""
        self._wake.set()

    def _loop(self) -> None:
        # One drain per flush interval (or sooner, woken by a filling queue or by stop), not
        # one every few ms: a batch of a few hundred messages runs with the writer's code
        # and data hot in the caches, at a quarter to a third less CPU per message than
        # batches of a few dozen (bench/bench_node.py, the writer thread at 1 kHz).
        interval = self._flush_interval_s
        wake = self._wake
        last_flush = time.monotonic()
        unflushed = 0
        while True:
            wake.clear()  # before reading _stop: a stop() after this sets it again
            stopping = self._stop
            unflushed += self._drain()
            if unflushed and time.monotonic() - last_flush >= interval:
                self._flush()
                last_flush, unflushed = time.monotonic(), 0
            self.cpu_s = time.thread_time()
            if stopping and not self.queue:
                return
            wake.wait(max(0.0, last_flush + interval - time.monotonic()) if unflushed
                      else interval)

    def _drain(self) -> int:
        """Write every message queued; how many were written."""
        queue = self.queue
        if self.failed or self._file is None:
            self._drop_queued()
            return 0
        popleft, written = queue.popleft, self.written
        add = self._file.mcap.add_message
        split_after = self._split_after_ns
        start, end = self._start_ns, self._end_ns
        count = nbytes = 0
        try:
            while queue:
                index, log_ns, publish_ns, sequence, data = popleft()
                if log_ns > split_after:  # the one per-message cost of splitting
                    self._start_ns, self._end_ns = start, end
                    if not self._begin_file(log_ns):  # e.g. the next file cannot be opened
                        self.dropped += 1
                        break
                    add = self._file.mcap.add_message
                    split_after, start, end = self._split_after_ns, log_ns, log_ns
                elif log_ns > end:
                    end = log_ns
                elif log_ns < start:
                    start = log_ns
                try:
                    add(index + 1, log_ns, data, publish_ns, sequence)
                except Exception as exc:  # e.g. ENOSPC as a full chunk is written
                    self._fail('writing', exc)
                    self.dropped += 1
                    break
                written[index] += 1
                nbytes += len(data)
                count += 1
                if not count % _YIELD_EVERY:
                    time.sleep(0)  # hand the GIL to the publishing thread
        finally:
            self._start_ns, self._end_ns = start, end
            self.bytes_written += nbytes
        if self.failed:
            self._drop_queued()
        elif count:
            self._measure()
        return count

    def _drop_queued(self) -> None:
        queue = self.queue
        while queue:  # one by one: the publishing thread may be appending
            queue.popleft()
            self.dropped += 1

    def _begin_file(self, log_ns: int) -> bool:
        """Begin a file with a message logged after ``_split_after_ns``; False if none opens.

        The message is the open file's first, or the open file is finished and it is the
        next one's first.
        """
        if self._timed:
            self._split()
            if self.failed or self._file is None:
                return False
        self._timed = True
        self._start_ns = self._end_ns = log_ns
        self._split_after_ns = (log_ns + self._max_duration_ns if self._max_duration_ns
                                else _NEVER)
        return True

    def _measure(self) -> None:
        """Take the open file's size; once it has reached the limit, split at the next message.

        The file grows as chunks are written, so this runs after each drain and flush only.
        """
        if self._file is None:
            return
        size = self._file.stream.tell()
        self.file_bytes = self._finished_bytes + size
        if self._max_size_bytes and self._timed and size >= self._max_size_bytes:
            self._split_after_ns = _SLOW

    def _flush(self) -> None:
        if self.failed or self._file is None:
            return
        try:
            self._file.mcap.flush()  # type: ignore[no-untyped-call]  # closes the chunk
            os.fsync(self._file.stream.fileno())
        except Exception as exc:
            self._fail('flushing', exc)
            return
        self._durable = sum(self.written)
        self._measure()

    def _fail(self, action: str, exc: BaseException) -> None:
        self.failed = True
        self._error.set(f'recording to {self.file_path} failed while {action}: '
                        f'{one_line(exc)}; {self._durable} messages are on disk '
                        f'(`gear-kinematics recover {self._directory}` indexes them)')

    def _open_counts(self) -> list[int]:
        return [n - base for n, base in zip(self.written, self._file_base, strict=True)]

    def _open_contents(self) -> BagFile:
        count = sum(self.written) - sum(self._file_base)
        return BagFile(self.file_path.name, count, self._start_ns, self._end_ns)

    def metadata(self) -> dict[str, Any]:
        """The bag metadata of what was written so far, every file listed."""
        topics = [t._replace(message_count=n) for t, n in zip(self._layout.topics, self.written,
                                                                   strict=True)]
        files = self._finished + ([self._open_contents()] if self._file is not None else [])
        return meta.bag_metadata(files, topics, custom_data=self._layout.custom_data)

    def _finish_open_file(self) -> None:
        """Finish the open file (summary, indexes, its own rosbag2 record) and close it.

        Raises
        ------
        OSError
            If it cannot be finished (the file is then closed as it is).
        """
        file = self._file
        assert file is not None  # the callers check
        contents = self._open_contents()
        try:
            size = self._layout.finish(file, contents, self._open_counts())
        finally:
            with contextlib.suppress(OSError):
                file.stream.close()
        self._file = None
        self._finished.append(contents)
        self._finished_bytes += size
        self.file_bytes = self._finished_bytes
        self._durable = sum(self.written)

    def _split(self) -> None:
        """Finish the open file and open the next; metadata.yaml then lists them all."""
        try:
            self._finish_open_file()
        except Exception as exc:
            self._fail('finishing the file', exc)
            return
        try:
            self._file = self._layout.open(self._index + 1)
        except Exception as exc:
            self._fail(f'opening {self._layout.path(self._index + 1).name}', exc)
            with contextlib.suppress(OSError):  # the files finished: a complete bag
                meta.write_metadata(self._directory, self.metadata())
            return
        self._index += 1
        self.file_path = self._file.path
        self._file_base = list(self.written)
        self._timed = False
        self._split_after_ns = _SLOW
        self._measure()
        try:
            meta.write_metadata(self._directory, self.metadata())
        except Exception as exc:
            self._fail(f'writing {meta.METADATA_FILE}', exc)

    def _finish(self) -> None:
        if not self.failed and self._file is not None:
            try:
                self._finish_open_file()
                meta.write_metadata(self._directory, self.metadata())
            except Exception as exc:
                self._fail('finishing the file', exc)
        if self._file is not None:
            with contextlib.suppress(OSError):
                self._file.stream.close()
        self.cpu_s = time.thread_time()
