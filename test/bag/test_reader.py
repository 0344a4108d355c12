"""bag/reader: the one bag-folder resolver and the one record walker.

Files are written by mcap's own Writer; what the walker finds is compared with mcap's own
readers (the indexed ``make_reader`` and the ``StreamReader``). The walker's own parts are
where a torn file stops being whole and what a chunk that fails its CRC ends; those are
checked against offsets taken from the file's summary. A split bag is written by the
project's Recorder.
"""

from __future__ import annotations

import io
from pathlib import Path
import struct

from mcap.reader import make_reader
from mcap.records import Attachment, Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer
import pytest
from std_msgs.msg import Float64
import yaml

from gear_kinematics.bag.reader import (
    bag_files,
    MessageBatch,
    missing_files,
    read_file,
    READ_INDEXED,
    READ_STREAMING,
    RecordSink,
    stream_records,
)
from gear_kinematics.bag.writer import Recorder, TopicSpec
from gear_kinematics.errors import BagError
from gear_kinematics.wire.msgdefs import FLOAT64

T0_NS = 1_760_000_000_000_000_000


def write_mcap(path: Path, count: int = 300, *, chunk_size: int = 2048,
               compression: CompressionType = CompressionType.ZSTD,
               private_record: bool = False) -> Path:
    """Two channels, ``count`` messages each, payloads of varying length; metadata, attachment."""
    with open(path, 'wb') as stream:
        writer = Writer(stream, chunk_size=chunk_size, compression=compression,
                        use_chunking=chunk_size > 0)
        writer.start(profile='ros2', library='test_reader')
        schema = writer.register_schema('std_msgs/msg/String', 'ros2msg', b'string data')
        channels = [writer.register_channel(topic, 'cdr', schema) for topic in ('/a', '/b')]
        writer.add_metadata('note', {'k': 'v'})
        writer.add_attachment(T0_NS, T0_NS, 'rig.txt', 'text/plain', b'bench rig 3')
        if private_record:  # an application record (opcode >= 0x80): readers skip it
            stream.write(struct.pack('<BQ', 0x81, 3) + b'xyz')
        for k in range(count):
            for c, channel in enumerate(channels):
                payload = b'\x00\x01\x00\x00' + bytes([k % 251]) * (k % 17 + c)
                writer.add_message(channel, T0_NS + 10 * k + c, payload, T0_NS + k, k)
        writer.finish()
    return path


class Collect(RecordSink):
    """Everything a walk feeds, in order."""

    def __init__(self) -> None:
        self.schemas: list[Schema] = []
        self.channels: list[Channel] = []
        self.messages_: list[Message] = []
        self.metadata_: list[Metadata] = []
        self.attachments: list[Attachment] = []
        self.heads: list[tuple[int, int, int]] = []

    def schema(self, schema: Schema) -> None:
        self.schemas.append(schema)

    def channel(self, channel: Channel) -> None:
        self.channels.append(channel)

    def messages(self, batch: MessageBatch) -> None:
        records = batch.records()
        heads = batch.heads()
        for i, record in enumerate(records):
            a, n = int(heads.start[i]), int(heads.size[i])
            assert bytes(heads.buffer[a:a + n]) == record.data
            self.heads.append((int(heads.channel_id[i]), int(heads.log_time_ns[i]), n))
        self.messages_.extend(records)

    def metadata(self, metadata: Metadata) -> None:
        self.metadata_.append(metadata)

    def attachment(self, attachment: Attachment) -> None:
        self.attachments.append(attachment)


def mcap_messages(path: Path) -> list[tuple[int, int, int, int, bytes]]:
    """(channel, sequence, log, publish, data) of every message, by mcap's indexed reader."""
    with open(path, 'rb') as stream:
        return [(m.channel_id, m.sequence, m.log_time, m.publish_time, m.data)
                for _, _, m in make_reader(stream).iter_messages(log_time_order=False)]


def fields(messages: list[Message]) -> list[tuple[int, int, int, int, bytes]]:
    return [(m.channel_id, m.sequence, m.log_time, m.publish_time, m.data) for m in messages]


@pytest.mark.parametrize('compression', [CompressionType.ZSTD, CompressionType.LZ4,
                                         CompressionType.NONE])
def test_indexed_read_gives_what_mcap_reads(tmp_path: Path,
                                            compression: CompressionType) -> None:
    """Through the chunk index: every message, field for field, with the heads in numpy."""
    path = write_mcap(tmp_path / 'x.mcap', compression=compression)
    read, sink = read_file(path, Collect)
    assert (read.mode, read.complete, read.unreadable_bytes) == (READ_INDEXED, True, 0)
    assert fields(sink.messages_) == mcap_messages(path)
    assert sink.heads == [(m[0], m[2], len(m[4])) for m in mcap_messages(path)]
    assert list(dict.fromkeys(c.topic for c in sink.channels)) == ['/a', '/b']


def messages_before_error(path: Path) -> list[Message]:
    """The messages mcap's StreamReader (CRCs checked) yields before its first error."""
    out = []
    with open(path, 'rb') as stream:
        try:
            for record in StreamReader(stream, validate_crcs=True).records:
                if isinstance(record, Message):
                    out.append(record)
        except Exception:  # the cut, the zeros or the chunk that fails
            pass
    return out


def chunk_starts(path: Path) -> list[int]:
    """Where each chunk record begins, from the file's summary."""
    with open(path, 'rb') as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None
    return sorted(c.chunk_start_offset for c in summary.chunk_indexes)


def spoil_crc(path: Path, chunk_start: int) -> None:
    """Change the stored CRC of the chunk at ``chunk_start``; its data stay intact."""
    data = bytearray(path.read_bytes())
    data[chunk_start + 9 + 24] ^= 0xFF  # head, start and end time, uncompressed size: the CRC
    path.write_bytes(bytes(data))


def test_streaming_a_torn_file_gives_what_mcaps_stream_reader_gets(tmp_path: Path) -> None:
    """Cut in the middle: the same messages as mcap's StreamReader before its error."""
    path = write_mcap(tmp_path / 'x.mcap', private_record=True)
    data = path.read_bytes()
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(data[:int(0.55 * len(data))])
    expected = messages_before_error(cut)
    read, sink = read_file(cut, Collect)
    assert read.mode == READ_STREAMING and read.complete is False
    assert 'no usable summary' in (read.reason or '')
    assert 0 < read.unreadable_bytes < 2048 + 1024
    assert fields(sink.messages_) == fields(expected) and expected
    assert [m.name for m in sink.metadata_] == ['note']     # the private record was skipped


def test_cut_in_a_record_head_or_at_a_record_boundary(tmp_path: Path) -> None:
    """A cut inside a record's head ignores just those bytes; one between records, none."""
    path = write_mcap(tmp_path / 'x.mcap')
    data = path.read_bytes()
    start = chunk_starts(path)[3]
    for cut_at, unreadable in ((start + 4, 4), (start, 0)):
        cut = tmp_path / f'cut_{cut_at}.mcap'
        cut.write_bytes(data[:cut_at])
        read, sink = read_file(cut, Collect)
        assert (read.mode, read.complete, read.unreadable_bytes) == (READ_STREAMING, False,
                                                                     unreadable)
        assert fields(sink.messages_) == fields(messages_before_error(cut))


@pytest.mark.parametrize('compression', [CompressionType.ZSTD, CompressionType.NONE])
def test_a_chunk_failing_its_crc_ends_the_read_at_its_start(tmp_path: Path,
                                                            compression: CompressionType) -> None:
    """The indexed read fails naming the CRC; streaming keeps every chunk before that one."""
    path = write_mcap(tmp_path / 'x.mcap', compression=compression)
    starts = chunk_starts(path)
    bad = starts[len(starts) // 2]
    spoil_crc(path, bad)
    read, sink = read_file(path, Collect)
    assert (read.mode, read.complete) == (READ_STREAMING, False)
    assert read.reason == 'the indexed read failed (chunk CRC mismatch)'
    assert read.unreadable_bytes == path.stat().st_size - bad
    expected = messages_before_error(path)
    assert fields(sink.messages_) == fields(expected)
    assert 0 < len(expected) < len(mcap_messages(write_mcap(tmp_path / 'whole.mcap')))


def test_zero_filled_tail_of_a_chunked_file(tmp_path: Path) -> None:
    """Zeros from inside a chunk (the size kept, as after a power loss) drop that chunk.

    It no longer decompresses or matches its CRC, so the read stops at its start; zeros that
    begin at a record boundary stop the read there.
    """
    path = write_mcap(tmp_path / 'x.mcap')
    data = path.read_bytes()
    starts = chunk_starts(path)
    bad = starts[len(starts) // 2]
    for zeros_from in (bad + 100, bad):
        torn = tmp_path / f'zeros_{zeros_from}.mcap'
        torn.write_bytes(data[:zeros_from] + bytes(len(data) - zeros_from))
        read, sink = read_file(torn, Collect)
        assert (read.mode, read.complete, read.unreadable_bytes) == (READ_STREAMING, False,
                                                                     len(data) - bad)
        expected = messages_before_error(torn)
        assert fields(sink.messages_) == fields(expected) and expected


def test_metadata_and_attachments_without_messages_read_no_chunk(tmp_path: Path) -> None:
    """messages=False: through the summary's indexes, so a chunk failing its CRC is not met.

    Without a summary the file is streamed as for messages, up to the first unreadable record.
    """
    path = write_mcap(tmp_path / 'x.mcap')
    spoil_crc(path, chunk_starts(path)[1])
    read, sink = read_file(path, Collect, messages=False)
    assert (read.mode, read.complete, read.reason) == (READ_INDEXED, True, None)
    assert sink.messages_ == [] and sink.channels == []
    assert [m.name for m in sink.metadata_] == ['note']
    assert [(a.name, a.data) for a in sink.attachments] == [('rig.txt', b'bench rig 3')]
    data = path.read_bytes()
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(data[:int(0.55 * len(data))])
    read, sink = read_file(cut, Collect, messages=False)
    assert (read.mode, read.complete) == (READ_STREAMING, False)
    assert [m.name for m in sink.metadata_] == ['note']
    assert [(a.name, a.data) for a in sink.attachments] == [('rig.txt', b'bench rig 3')]
    assert fields(sink.messages_) == fields(messages_before_error(cut))


def test_zero_filled_tail_and_unchunked_records(tmp_path: Path) -> None:
    """Messages outside chunks are batched in order; zeros after power loss end the walk."""
    path = write_mcap(tmp_path / 'flat.mcap', count=50, chunk_size=0)
    data = path.read_bytes()
    half = len(data) // 2
    path.write_bytes(data[:half] + bytes(len(data) - half))
    sink = Collect()
    with open(path, 'rb') as stream:
        complete, read_to = stream_records(stream, len(data), sink)
    # Loose messages carry no CRC: the one the zeros begin in may be kept, zeros and all.
    assert complete is False and read_to <= half + 9 + 22 + 4 + 17
    every = mcap_messages(write_mcap(tmp_path / 'whole.mcap', count=50, chunk_size=0))
    kept = fields(sink.messages_)
    assert kept[:-1] == every[:len(kept) - 1] and len(kept) > 10


def test_complete_file_streamed_reaches_the_data_end(tmp_path: Path) -> None:
    """Streaming a complete file: every message, and the data end record."""
    path = write_mcap(tmp_path / 'x.mcap')
    sink = Collect()
    with open(path, 'rb') as stream:
        complete, _ = stream_records(stream, path.stat().st_size, sink)
    assert complete and fields(sink.messages_) == mcap_messages(path)


def test_resolver_honours_metadata_yaml(tmp_path: Path) -> None:
    """metadata.yaml names the files (a stray .mcap is not read); without it, all by name."""
    bag = tmp_path / 'bag'
    bag.mkdir()
    for name in ('bag_1.mcap', 'bag_0.mcap', 'stray.mcap'):
        write_mcap(bag / name, count=2)
    info = {'rosbag2_bagfile_information': {
        'version': 9, 'storage_identifier': 'mcap',
        'relative_file_paths': ['bag_1.mcap', 'bag_0.mcap']}}
    (bag / 'metadata.yaml').write_text(yaml.safe_dump(info))
    assert bag_files(bag) == [bag / 'bag_1.mcap', bag / 'bag_0.mcap']
    assert bag_files(bag / 'metadata.yaml') == bag_files(bag)
    (bag / 'metadata.yaml').unlink()
    assert bag_files(bag) == [bag / 'bag_0.mcap', bag / 'bag_1.mcap', bag / 'stray.mcap']
    assert bag_files(bag / 'stray.mcap') == [bag / 'stray.mcap']


def test_without_metadata_yaml_a_split_bag_is_read_in_split_order(tmp_path: Path) -> None:
    """Twelve files rec_0 .. rec_11 and no metadata.yaml: rec_2 before rec_10, by index.

    A file not named ``rec_<n>.mcap`` comes after them. Read in that order, the messages are
    in log-time order across the files, and each file holds its own five ticks.
    """
    bag = tmp_path / 'rec'
    with Recorder(bag, topics=[TopicSpec('actuator/length', FLOAT64)],
                  max_bag_duration_s=0.45) as recorder:
        for k in range(60):  # 100 ms apart: five ticks per file
            recorder.write('actuator/length', Float64(data=float(k)), T0_NS + k * 100_000_000)
    assert recorder.error is None and recorder.stats.files == 12
    (bag / 'metadata.yaml').unlink()
    write_mcap(bag / 'notes.mcap', count=1)
    files = bag_files(bag)
    assert [f.name for f in files] == [f'rec_{n}.mcap' for n in range(12)] + ['notes.mcap']
    per_file = [[m.log_time for m in read_file(f, Collect)[1].messages_] for f in files[:12]]
    assert per_file == [[T0_NS + k * 100_000_000 for k in range(5 * n, 5 * n + 5)]
                        for n in range(12)]


def test_a_listed_file_that_is_missing(tmp_path: Path) -> None:
    """metadata.yaml lists bag_1.mcap, which is not there: one line naming it.

    With ``partial`` the files present are given, and :func:`missing_files` names the rest;
    ``directory`` (recover, which rewrites the list) leaves it out too.
    """
    bag = tmp_path / 'bag'
    bag.mkdir()
    for name in ('bag_0.mcap', 'bag_2.mcap'):
        write_mcap(bag / name, count=2)
    info = {'rosbag2_bagfile_information': {
        'version': 9, 'storage_identifier': 'mcap',
        'relative_file_paths': ['bag_0.mcap', 'bag_1.mcap', 'bag_2.mcap']}}
    (bag / 'metadata.yaml').write_text(yaml.safe_dump(info))
    for path in (bag, bag / 'metadata.yaml'):
        with pytest.raises(BagError) as error:
            bag_files(path)
        text = str(error.value)
        assert 'lists bag_1.mcap, which is missing' in text and '\n' not in text
        assert '--partial' in text
        assert bag_files(path, partial=True) == [bag / 'bag_0.mcap', bag / 'bag_2.mcap']
        assert missing_files(path) == ['bag_1.mcap']
    assert bag_files(bag, directory=True) == [bag / 'bag_0.mcap', bag / 'bag_2.mcap']
    assert missing_files(bag / 'bag_0.mcap') == []
    write_mcap(bag / 'bag_1.mcap', count=2)
    assert len(bag_files(bag)) == 3 and missing_files(bag) == []


@pytest.mark.parametrize('setup, message', [
    (lambda d: None, 'no such file or directory'),
    (lambda d: d.mkdir(), 'not a bag: it holds no .mcap file'),
    (lambda d: (d.mkdir(), (d / 'x.db3').write_bytes(b'SQLite format 3\0')), 'sqlite3'),
    (lambda d: (d.mkdir(), (d / 'metadata.yaml').write_text(
        'rosbag2_bagfile_information: {storage_identifier: sqlite3, '
        'relative_file_paths: [x.db3]}\n')), 'a sqlite3 bag; only MCAP bags'),
    (lambda d: (d.mkdir(), (d / 'x.mcap').write_bytes(b'')), 'not an MCAP file (it is empty)'),
    (lambda d: (d.mkdir(), (d / 'x.mcap').write_bytes(b'PK\3\4' * 4)), 'no MCAP magic'),
])
def test_resolver_errors_are_one_line(tmp_path: Path, setup: object, message: str) -> None:
    """Each way a path is no MCAP recording is named in one line."""
    directory = tmp_path / 'dir'
    setup(directory)  # type: ignore[operator]
    with pytest.raises(BagError) as error:
        bag_files(directory)
    assert message in str(error.value) and '\n' not in str(error.value)


def test_directory_only_refuses_a_file(tmp_path: Path) -> None:
    """Recover needs the bag directory: a bare .mcap is refused."""
    path = write_mcap(tmp_path / 'x.mcap', count=1)
    with pytest.raises(BagError, match='not a directory'):
        bag_files(path, directory=True)


def test_records_of_a_batch_parse_like_mcap() -> None:
    """MessageBatch.records and heads agree with mcap's Message record layout."""
    body = struct.pack('<HIQQ', 7, 42, T0_NS, T0_NS + 5) + b'payload'
    buffer = b'junk' + body
    batch = MessageBatch(buffer, [4], [len(body)])
    (message,) = batch.records()
    assert (message.channel_id, message.sequence, message.log_time, message.publish_time,
            message.data) == (7, 42, T0_NS, T0_NS + 5, b'payload')
    heads = batch.heads()
    assert heads.channel_id.tolist() == [7] and heads.log_time_ns.tolist() == [T0_NS]
    assert heads.start.tolist() == [4 + 22] and heads.size.tolist() == [7]
    assert io.BytesIO(buffer).read()[26:33] == b'payload'
