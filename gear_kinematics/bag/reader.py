"""Reading bags: the one bag-folder resolver and the one MCAP record walker.

:func:`bag_files` turns what a user names (a rosbag2 directory, its ``metadata.yaml``, or a
bare ``.mcap`` file) into the list of ``.mcap`` files, honouring ``metadata.yaml``.
:func:`read_file` walks one file and feeds a :class:`RecordSink`: through the summary (mcap's
``SeekingReader``) when the file is complete, else by streaming the data section record by
record up to the first record that cannot be read (a recording that was killed, cut, or
zero-filled by a power loss, or a chunk that fails its CRC). mcap parses every record
(``StreamReader``) and decompresses and CRC-checks every chunk; what is done here is what
mcap does not do: finding where a torn file stops being whole (mcap's stream reader reads a
cut record short without noticing), and handing a chunk's messages on as one batch of offsets
into mcap's decompressed buffer, so a reader of a million messages pays a few numpy
operations per chunk rather than Python objects per message (:meth:`MessageBatch.heads`).
:func:`stream_records` is the streaming walk alone, which ``recover`` uses.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
import io
import os
from pathlib import Path
import struct
from typing import Any, BinaryIO, TypeVar

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.reader import SeekingReader
from mcap.records import Attachment, Channel, Chunk, Header, McapRecord, Message, Metadata, Schema
from mcap.stream_reader import CRCValidationError, get_chunk_data_stream, StreamReader
import numpy as np
import numpy.typing as npt

from gear_kinematics.bag.metadata import (
    bag_name,
    METADATA_FILE,
    read_bag_info,
    split_order,
    STORAGE_IDENTIFIER,
)
from gear_kinematics.errors import BagError, CorruptRecordError, one_line

READ_INDEXED = 'indexed'
READ_STREAMING = 'streaming'
MCAP_MAGIC = b'\x89MCAP0\r\n'

_RECORD_HEAD = struct.Struct('<BQ')
_KNOWN_OPCODES = frozenset(int(op) for op in Opcode)
_OP_PRIVATE = 0x80  # opcodes from here on are application records: skipped
# What a sink is fed; indexes and statistics in the data section are left unparsed (a message
# index costs a Python tuple per message) and rebuilt by whoever needs them.
_FED = frozenset((Opcode.HEADER, Opcode.SCHEMA, Opcode.CHANNEL, Opcode.CHUNK, Opcode.METADATA,
                  Opcode.ATTACHMENT))
_COMPRESSIONS = ('', 'zstd', 'lz4')  # mcap reads any other name as uncompressed
_MESSAGE_HEAD = 22  # channel id u16, sequence u32, log time u64, publish time u64
_LOOSE_BYTES = 1 << 22  # messages outside chunks are batched up to this many bytes

_S = TypeVar('_S', bound='RecordSink')


# --- the resolver -------------------------------------------------------------------------

def bag_files(path: str | os.PathLike[str], *, directory: bool = False,
              partial: bool = False) -> list[Path]:
    """The ``.mcap`` files of a recording, in order.

    Parameters
    ----------
    path : path
        A rosbag2 directory (its ``metadata.yaml`` names the files; without a readable one,
        every ``*.mcap`` in it, in split order: :func:`~gear_kinematics.bag.metadata.split_order`),
        the ``metadata.yaml`` of one, or an ``.mcap`` file.
    directory : bool
        Accept a bag directory only (``recover`` rewrites the directory's metadata, so a
        file it lists that is not there is left out).
    partial : bool
        Leave out the files ``metadata.yaml`` lists that are not there
        (:func:`missing_files` names them) instead of refusing the bag.

    Raises
    ------
    BagError
        One line naming why ``path`` is no MCAP recording: missing, not a bag, another
        storage (sqlite3), a file ``metadata.yaml`` lists that is not there, or a file
        without the MCAP magic.
    """
    source = Path(path)
    if source.is_file() and source.name == METADATA_FILE:
        source = source.parent
    if not source.exists():
        raise BagError(f'{source}: no such file or directory')
    if source.is_file() and not directory:
        files = [source]
    elif not source.is_dir():
        raise BagError(f'{source}: not a bag: not a directory')
    else:
        files = _directory_files(source, partial or directory)
    for file in files:
        _check_magic(file)
    return files


def missing_files(path: str | os.PathLike[str]) -> list[str]:
    """The names ``metadata.yaml`` lists that are not files in the bag, in its order."""
    source = Path(path)
    if source.is_file() and source.name == METADATA_FILE:
        source = source.parent
    info = read_bag_info(source) if source.is_dir() else None
    names = info.relative_file_paths if info is not None else ()
    return [name for name in names if not (source / name).is_file()]


def _directory_files(source: Path, partial: bool) -> list[Path]:
    info = read_bag_info(source)
    if info is not None and info.storage_identifier not in ('', STORAGE_IDENTIFIER):
        raise BagError(f'{source}: a {info.storage_identifier} bag; only MCAP bags can be '
                       'read (record with --storage mcap)')
    names = info.relative_file_paths if info is not None else ()
    files = [source / name for name in names if (source / name).is_file()]
    if len(files) < len(names) and not partial:
        gone = next(name for name in names if not (source / name).is_file())
        raise BagError(f'{source}: {METADATA_FILE} lists {gone}, which is missing (--partial '
                       'reads the files present)')
    if not files:
        files = split_order((p for p in source.glob('*.mcap') if p.is_file()),
                            bag_name(source))
    if not files:
        db3 = (' (sqlite3 bags are not supported: record with --storage mcap)'
               if any(source.glob('*.db3')) else '')
        raise BagError(f'{source}: not a bag: it holds no .mcap file{db3}')
    return files


def _check_magic(path: Path) -> None:
    try:
        with open(path, 'rb') as stream:
            magic = stream.read(len(MCAP_MAGIC))
    except OSError as exc:
        raise BagError(f'cannot read {path}: {one_line(exc)}') from None
    if magic != MCAP_MAGIC:
        what = 'it is empty' if not magic else 'no MCAP magic at its start'
        raise BagError(f'{path}: not an MCAP file ({what})')


# --- what a walk feeds ----------------------------------------------------------------------

@dataclass
class MessageBatch:
    """The message records of one chunk (or of a run of records outside chunks).

    ``body`` and ``length`` are the offset in ``buffer`` and the length of each message
    record's body (channel id, sequence, log and publish time, then the payload).
    """

    buffer: bytes
    body: list[int] = field(default_factory=list)
    length: list[int] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.body)

    def heads(self) -> MessageHeads:
        """The record heads of every message at once, as numpy arrays.

        Raises
        ------
        CorruptRecordError
            If a message record is shorter than its head.
        """
        buf = np.frombuffer(self.buffer, np.uint8)
        body = np.asarray(self.body, dtype=np.intp)
        length = np.asarray(self.length, dtype=np.intp)
        if np.any(length < _MESSAGE_HEAD):
            raise CorruptRecordError('a message record shorter than its header')
        return MessageHeads(buf, _gather(buf, body, 0, '<u2').astype(np.intp),
                            _gather(buf, body, 6, '<u8').astype(np.int64),
                            body + _MESSAGE_HEAD, length - _MESSAGE_HEAD)

    def records(self) -> list[Message]:
        """The messages as mcap's :class:`~mcap.records.Message` records, in order."""
        view = memoryview(self.buffer)
        out = []
        for body, length in zip(self.body, self.length, strict=True):
            if length < _MESSAGE_HEAD:
                raise CorruptRecordError('a message record shorter than its header')
            out.append(Message.read(ReadDataStream(io.BytesIO(view[body:body + length])),
                                    length))
        return out


@dataclass(frozen=True)
class MessageHeads:
    """Channel, log time and payload span of each message of a batch (:meth:`heads`).

    ``buffer`` is the batch's buffer as uint8; payload i is
    ``buffer[start[i]:start[i] + size[i]]``. Log times are ns.
    """

    buffer: npt.NDArray[np.uint8]
    channel_id: npt.NDArray[np.intp]
    log_time_ns: npt.NDArray[np.int64]
    start: npt.NDArray[np.intp]
    size: npt.NDArray[np.intp]


def _gather(buf: npt.NDArray[np.uint8], offsets: npt.NDArray[np.intp], at: int,
            dtype: str) -> npt.NDArray[Any]:
    width = int(dtype[-1])
    return np.ascontiguousarray(buf[offsets[:, None] + np.arange(at, at + width)]).view(
        dtype)[:, 0]


class RecordSink:
    """What a walk feeds, record kind by record kind; every method does nothing by default.

    Schemas and channels always arrive before the messages that use them, and may arrive
    more than once (from the summary and again from the chunks). Metadata and attachments
    come from a streaming walk, or through the summary when no messages are read
    (``read_file(..., messages=False)``); they are never inside chunks.
    """

    def header(self, header: Header) -> None:
        """The file's header record."""

    def schema(self, schema: Schema) -> None:
        """A schema record."""

    def channel(self, channel: Channel) -> None:
        """A channel record."""

    def messages(self, batch: MessageBatch) -> None:
        """A batch of message records, in file order."""

    def metadata(self, metadata: Metadata) -> None:
        """A metadata record."""

    def attachment(self, attachment: Attachment) -> None:
        """An attachment record."""


# --- the walker ---------------------------------------------------------------------------

def _parse(record: bytes | memoryview) -> McapRecord:
    """One whole record (opcode, length, body), parsed by mcap's stream reader on its own.

    On its own, so that a damaged record cannot make mcap read on into the next one.
    """
    try:
        return next(StreamReader(io.BytesIO(record), skip_magic=True, emit_chunks=True,
                                 record_size_limit=None).records)
    except Exception as exc:  # mcap raises assorted errors on a damaged record
        what = Opcode(record[0]).name.lower()
        raise CorruptRecordError(f'{what} record: {one_line(exc)}') from None


def _feed(record: McapRecord, sink: RecordSink) -> None:
    if isinstance(record, Chunk):
        _walk_chunk(record, sink)
    elif isinstance(record, Schema):
        sink.schema(record)
    elif isinstance(record, Channel):
        sink.channel(record)
    elif isinstance(record, Header):
        sink.header(record)
    elif isinstance(record, Metadata):
        sink.metadata(record)
    elif isinstance(record, Attachment):
        sink.attachment(record)


def _decompress(chunk: Chunk) -> bytes:
    """The records of a chunk, decompressed and CRC-checked by mcap."""
    if chunk.compression not in _COMPRESSIONS:
        raise CorruptRecordError(f'unsupported chunk compression {chunk.compression!r}')
    try:
        stream, size = get_chunk_data_stream(chunk, validate_crc=True)
        records = stream.read(size)
    except CRCValidationError:
        raise CorruptRecordError('chunk CRC mismatch') from None
    except Exception as exc:  # zstd and lz4 raise their own error types on bad data
        raise CorruptRecordError(f'chunk cannot be decompressed: {one_line(exc)}') from None
    if len(records) != chunk.uncompressed_size:
        raise CorruptRecordError(f'chunk decompressed to {len(records)} bytes, expected '
                                 f'{chunk.uncompressed_size}')
    return records


def _walk_chunk(chunk: Chunk, sink: RecordSink) -> int:
    """Feed the records of one chunk; the number of messages in it.

    The per-message work is one head unpack and two appends: everything else about the
    messages is read later by the sink, for all of them at once.

    Raises
    ------
    CorruptRecordError
        If the chunk cannot be decompressed, fails its CRC, or a record in it is cut short.
    """
    buffer = _decompress(chunk)
    batch = MessageBatch(buffer)
    bodies, lengths = batch.body, batch.length
    head = _RECORD_HEAD.unpack_from
    view = memoryview(buffer)
    pos, end = 0, len(buffer)
    try:
        while pos < end:
            opcode, length = head(buffer, pos)
            start = pos + _RECORD_HEAD.size
            at, pos = pos, start + length
            if opcode == Opcode.MESSAGE:
                bodies.append(start)
                lengths.append(length)
            elif opcode in (Opcode.SCHEMA, Opcode.CHANNEL) and pos <= end:
                _feed(_parse(view[at:pos]), sink)
    except struct.error:
        raise CorruptRecordError('a record inside a chunk is cut short') from None
    if pos != end:
        raise CorruptRecordError('the last record of a chunk runs past its end')
    if bodies:
        sink.messages(batch)
    return len(bodies)


def _read_indexed(stream: BinaryIO, sink: RecordSink, messages: bool) -> bool:
    """Read through the summary; False if the file has no usable summary.

    With ``messages``, every chunk the chunk index names; without, the metadata and
    attachments the summary indexes, and no chunk.

    Raises
    ------
    CorruptRecordError
        If a chunk the index points to cannot be read, or the messages read are not as many
        as the summary's statistics count (messages outside chunks, say).
    """
    try:
        stream.seek(0)
        reader = SeekingReader(stream)
        summary = reader.get_summary()
        extras = ([*reader.iter_metadata(), *reader.iter_attachments()]
                  if summary is not None and not messages else [])
    except Exception:  # a missing footer or a damaged summary: mcap raises assorted errors
        return False
    if summary is not None and not messages:
        for extra in extras:
            _feed(extra, sink)
        return True
    if summary is None or not summary.chunk_indexes:
        return False
    for schema in summary.schemas.values():
        sink.schema(schema)
    for channel in summary.channels.values():
        sink.channel(channel)
    read = 0
    for index in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
        stream.seek(index.chunk_start_offset)
        record = stream.read(index.chunk_length)
        if len(record) != index.chunk_length or record[0] != Opcode.CHUNK:
            raise CorruptRecordError('a chunk index points past the end of the file or at '
                                     'no chunk')
        chunk = _parse(record)
        assert isinstance(chunk, Chunk)  # the opcode says so
        read += _walk_chunk(chunk, sink)
    stats = summary.statistics
    if stats is not None and stats.message_count != read:
        raise CorruptRecordError(f'{read} messages in the chunks, the statistics count '
                                 f'{stats.message_count}')
    return True


def stream_records(stream: BinaryIO, size: int, sink: RecordSink) -> tuple[bool, int]:
    """Walk the data section record by record, up to its end or the first unreadable record.

    A record is readable when its whole length is in the file, its opcode is known (or
    private, and skipped), and it parses; a chunk also when it decompresses with a matching
    CRC. Records outside chunks reach the sink in file order.

    Returns
    -------
    complete : bool
        Whether the data end record was reached.
    read_to : int
        The offset up to which the file was used.
    """
    pos = len(MCAP_MAGIC)
    stream.seek(pos)
    loose = MessageBatch(b'')
    parts: list[bytes] = []
    loose_size = 0

    def flush_loose() -> None:
        nonlocal loose, parts, loose_size
        if loose.body:
            sink.messages(MessageBatch(b''.join(parts), loose.body, loose.length))
        loose, parts, loose_size = MessageBatch(b''), [], 0

    complete = False
    try:
        while True:
            head = stream.read(_RECORD_HEAD.size)
            if len(head) < _RECORD_HEAD.size:
                break
            opcode, length = _RECORD_HEAD.unpack(head)
            end = pos + _RECORD_HEAD.size + length
            if (opcode not in _KNOWN_OPCODES and opcode < _OP_PRIVATE) or end > size:
                break  # a cut, or a zero-filled tail after a power loss
            body = stream.read(length)
            if len(body) < length:
                break
            if opcode == Opcode.DATA_END:
                pos, complete = end, True
                break
            if opcode == Opcode.MESSAGE:
                parts.append(body)
                loose.body.append(loose_size)
                loose.length.append(length)
                loose_size += length
                if loose_size > _LOOSE_BYTES:
                    flush_loose()
            else:
                flush_loose()
                if opcode in _FED:
                    _feed(_parse(head + body), sink)
            pos = end
    except CorruptRecordError:
        pass  # the first unreadable record ends what can be used
    flush_loose()
    return complete, pos


@dataclass(frozen=True)
class FileRead:
    """How one ``.mcap`` file was read.

    ``mode`` is :data:`READ_INDEXED` (through the summary) or :data:`READ_STREAMING` (record
    by record, because the summary was missing or unusable); ``complete`` is False when
    streaming stopped at an unreadable record before the end of the data section, whose
    ``unreadable_bytes`` were then ignored.
    """

    path: str
    mode: str
    complete: bool
    unreadable_bytes: int
    reason: str | None  # why the indexed read was not used, or None


def read_file(path: Path, make_sink: Callable[[], _S], *,
              messages: bool = True) -> tuple[FileRead, _S]:
    """Walk one ``.mcap`` file into a sink made by ``make_sink``: indexed, else streamed.

    If the indexed read fails part way, a new sink is made and the file streamed from the
    start, so nothing of the failed read is kept.

    Parameters
    ----------
    path : Path
        The ``.mcap`` file.
    make_sink : callable
        Makes an empty sink.
    messages : bool
        False when the sink wants no messages: an indexed read then feeds only the metadata
        and attachments the summary indexes, and reads no chunk (a streaming read feeds
        every record still).

    Raises
    ------
    BagError
        If the file cannot be read at all.
    """
    try:
        size = path.stat().st_size
        with open(path, 'rb') as stream:
            sink = make_sink()
            try:
                if _read_indexed(stream, sink, messages):
                    return FileRead(str(path), READ_INDEXED, True, 0, None), sink
                reason = 'the file has no usable summary (a crashed or cut recording?)'
            except CorruptRecordError as exc:
                reason = f'the indexed read failed ({exc})'
            sink = make_sink()
            complete, read_to = stream_records(stream, size, sink)
            unreadable = 0 if complete else size - read_to
            return FileRead(str(path), READ_STREAMING, complete, unreadable, reason), sink
    except OSError as exc:
        raise BagError(f'cannot read {path}: {one_line(exc)}') from None
