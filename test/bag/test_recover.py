"""bag/recover on files the recorder did not write: other records survive, rosbags reads it.

A bag written by mcap's own Writer (a schema, two channels, metadata and an attachment) is cut
and recovered; the result is read back by mcap's indexed reader and by rosbags.
"""

from __future__ import annotations

import contextlib
from pathlib import Path

from mcap.reader import make_reader
from mcap.records import Message
from mcap.stream_reader import CRCValidationError, StreamReader
from mcap.writer import CompressionType, Writer
from rosbags.highlevel import AnyReader
import yaml

from gear_kinematics.bag.metadata import QOS_KEY, qos_yaml
from gear_kinematics.bag.recover import recover
from gear_kinematics.wire.msgdefs import FLOAT64, message_definition

T0_NS = 1_760_000_000_000_000_000


def foreign_bag(bag: Path, count: int = 400) -> Path:
    """A ROS 2 MCAP as another tool writes it: metadata and an attachment up front."""
    bag.mkdir()
    path = bag / 'foreign.mcap'
    with open(path, 'wb') as stream:
        writer = Writer(stream, chunk_size=4096, compression=CompressionType.ZSTD)
        writer.start(profile='ros2', library='test_recover')
        schema = writer.register_schema(FLOAT64, 'ros2msg', message_definition(FLOAT64).encode())
        channel = writer.register_channel('/actuator/length', 'cdr', schema,
                                          {QOS_KEY: qos_yaml(())})
        writer.add_metadata('calibration', {'lvdt': 'serial 42'})
        writer.add_attachment(T0_NS, T0_NS, 'rig.txt', 'text/plain', b'bench rig 3')
        for k in range(count):
            data = b'\x00\x01\x00\x00' + (0.4 + 1e-6 * k).hex().encode()[:8]
            writer.add_message(channel, T0_NS + k * 1_000_000, data, T0_NS + k * 1_000_000, k)
        writer.finish()
    return path


def test_cut_foreign_bag_keeps_metadata_attachment_and_a_message_prefix(tmp_path: Path) -> None:
    """What streams before the cut, and the metadata and attachment, are in the new file."""
    bag = tmp_path / 'bag'
    path = foreign_bag(bag)
    with open(path, 'rb') as stream:
        whole = [(m.log_time, m.data) for _, _, m in make_reader(stream).iter_messages()]
    data = path.read_bytes()
    path.write_bytes(data[:int(0.7 * len(data))])
    recovery = recover(bag)
    (f,) = recovery.files
    assert not f.was_complete and f.discarded_bytes > 0 and f.backup is not None
    assert 0 < recovery.message_count < len(whole)
    with open(path, 'rb') as stream:
        reader = make_reader(stream)
        got = [(m.log_time, m.data) for _, _, m in reader.iter_messages()]
        assert got == whole[:len(got)] and len(got) == recovery.message_count
        names = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        assert names['calibration'] == {'lvdt': 'serial 42'}
        (attachment,) = list(reader.iter_attachments())
        assert (attachment.name, attachment.data) == ('rig.txt', b'bench rig 3')
    with AnyReader([bag]) as reader:
        assert sum(1 for _ in reader.messages()) == recovery.message_count
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['relative_file_paths'] == ['foreign.mcap']
    assert info['message_count'] == recovery.message_count


def test_recover_reads_the_files_metadata_yaml_names(tmp_path: Path) -> None:
    """A bag whose metadata.yaml names one file: a second .mcap beside it is left alone."""
    bag = tmp_path / 'bag'
    foreign_bag(bag, count=20)
    (bag / 'other.mcap').write_bytes(b'not touched')
    (bag / 'metadata.yaml').write_text(yaml.safe_dump({'rosbag2_bagfile_information': {
        'storage_identifier': 'mcap', 'relative_file_paths': ['foreign.mcap']}}))
    recovery = recover(bag, keep_original=False)
    assert [f.path.name for f in recovery.files] == ['foreign.mcap']
    assert recovery.files[0].was_complete and recovery.message_count == 20
    assert (bag / 'other.mcap').read_bytes() == b'not touched'


def test_a_chunk_failing_its_crc_is_where_recovery_stops(tmp_path: Path) -> None:
    """A complete file with one chunk whose CRC fails: the chunks before it are kept.

    The file is discarded from that chunk's first byte on; what is kept is what mcap's own
    stream reader, checking CRCs, yields before it meets the chunk.
    """
    bag = tmp_path / 'bag'
    path = foreign_bag(bag)
    with open(path, 'rb') as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None
    starts = sorted(c.chunk_start_offset for c in summary.chunk_indexes)
    bad = starts[len(starts) // 2]
    data = bytearray(path.read_bytes())
    data[bad + 9 + 24] ^= 0xFF  # head, start and end time, uncompressed size: the stored CRC
    path.write_bytes(bytes(data))
    before = []
    with open(path, 'rb') as stream, contextlib.suppress(CRCValidationError):
        for record in StreamReader(stream, validate_crcs=True).records:
            if isinstance(record, Message):
                before.append((record.log_time, record.data))
    recovery = recover(bag)
    (f,) = recovery.files
    assert not f.was_complete and (f.readable_bytes, f.discarded_bytes) == (bad, len(data) - bad)
    with open(path, 'rb') as stream:
        got = [(m.log_time, m.data) for _, _, m in make_reader(stream).iter_messages()]
    assert got == before and 0 < len(got) == recovery.message_count
