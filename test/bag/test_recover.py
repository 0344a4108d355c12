"""bag/recover on files the recorder did not write, and on split recordings.

A bag written by mcap's own Writer (a schema, two channels, metadata and an attachment) is cut
and recovered; the result is read back by mcap's indexed reader and by rosbags. A split
recording killed in its third file is recovered with its finished files left as they are.
"""

from __future__ import annotations

import contextlib
from pathlib import Path
import signal
import subprocess
import sys
import time

from mcap.reader import make_reader
from mcap.records import Message
from mcap.stream_reader import CRCValidationError, StreamReader
from mcap.writer import CompressionType, Writer
from rosbags.highlevel import AnyReader
from std_msgs.msg import Float64, String
import yaml

from gear_kinematics.bag.metadata import QOS_KEY, qos_yaml
from gear_kinematics.bag.recover import recover
from gear_kinematics.bag.writer import Recorder, TopicSpec
from gear_kinematics.wire.msgdefs import FLOAT64, message_definition, STRING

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


# --- split recordings ------------------------------------------------------------------------

HERE = Path(__file__).resolve().parent
TOPICS = [TopicSpec('actuator/length', FLOAT64), TopicSpec('rig/note', STRING)]


def _bag_info(bag: Path) -> dict:
    return yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']


def _summary_count(path: Path) -> int:
    with open(path, 'rb') as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None and summary.statistics is not None, path
    return summary.statistics.message_count


def _streamed(path: Path) -> list[Message]:
    """The messages mcap's stream reader gets from a (torn) file, up to the tear."""
    out = []
    with open(path, 'rb') as stream, contextlib.suppress(Exception):
        for record in StreamReader(stream, validate_crcs=True).records:
            if isinstance(record, Message):
                out.append(record)
    return out


def split_bag(bag: Path, files: int = 3) -> None:
    """A recording of ``files`` files of 50 ticks each (10 ms apart, split at 0.49 s)."""
    with Recorder(bag, topics=TOPICS, custom_data={'rig': 'bench 3'},
                  max_bag_duration_s=0.49) as recorder:
        for k in range(50 * files):
            log_ns = T0_NS + k * 10_000_000
            recorder.write('actuator/length', Float64(data=float(k)), log_ns)
            recorder.write('rig/note', String(data=f'tick {k}'), log_ns)
    assert recorder.error is None and recorder.stats.files == files


def test_sigkill_in_the_third_file_then_recover(tmp_path: Path) -> None:
    """A split recording killed in its third file: the first two untouched, the third repaired.

    The kill comes once the third file holds 0.5 s of its 1.5 s. metadata.yaml, written as
    the second file was finished, already lists the third; recover rewrites only that one
    (every message up to the tear) and writes metadata.yaml with all three and their counts.
    """
    bag = tmp_path / 'killed'
    third = bag / 'killed_2.mcap'
    child = subprocess.Popen([sys.executable, str(HERE / 'record_child.py'), str(bag),
                              '--mode', 'kill', '--rate-hz', '1000',
                              '--max-bag-duration-s', '1.5'], stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout is not None and child.stdout.readline().strip() == 'ready'
        deadline = time.monotonic() + 120.0
        span_ns = 0
        while span_ns < 500_000_000 and time.monotonic() < deadline:
            time.sleep(0.02)
            times = [m.log_time for m in _streamed(third)] if third.exists() else []
            span_ns = max(times) - min(times) if times else 0
        assert span_ns >= 500_000_000
        child.send_signal(signal.SIGKILL)
    finally:
        child.kill()
        child.wait(10)
        assert child.stdout is not None
        child.stdout.close()
    assert sorted(p.name for p in bag.glob('*.mcap')) == [
        'killed_0.mcap', 'killed_1.mcap', 'killed_2.mcap']
    assert _bag_info(bag)['relative_file_paths'] == [p.name for p in sorted(bag.glob('*.mcap'))]
    finished = {name: (bag / name).read_bytes() for name in ('killed_0.mcap', 'killed_1.mcap')}
    readable = _streamed(third)

    recovery = recover(bag)
    assert [(f.path.name, f.backup is not None) for f in recovery.files] == [
        ('killed_0.mcap', False), ('killed_1.mcap', False), ('killed_2.mcap', True)]
    assert {name: (bag / name).read_bytes() for name in finished} == finished
    assert _summary_count(third) == len(readable) == recovery.files[2].message_count > 0
    info = _bag_info(bag)
    assert info['relative_file_paths'] == ['killed_0.mcap', 'killed_1.mcap', 'killed_2.mcap']
    counts = [_summary_count(bag / name) for name in info['relative_file_paths']]
    assert [f['message_count'] for f in info['files']] == counts
    assert info['message_count'] == sum(counts) == recovery.message_count
    with AnyReader([bag]) as reader:
        ticks = [reader.deserialize(raw, c.msgtype).data for c, _, raw in reader.messages()
                 if c.topic == 'actuator/length']
    assert ticks == [float(k) for k in range(len(ticks))]  # gapless over the three files


def test_recover_takes_the_next_file_metadata_yaml_does_not_list_yet(tmp_path: Path) -> None:
    """Killed between opening the third file and listing it: recover finds it by its name."""
    bag = tmp_path / 'bag'
    split_bag(bag)
    info = _bag_info(bag)
    third = bag / 'bag_2.mcap'
    data = third.read_bytes()
    third.write_bytes(data[:int(0.6 * len(data))])
    readable = _streamed(third)
    (bag / 'metadata.yaml').write_text(yaml.safe_dump({'rosbag2_bagfile_information': {
        **info, 'relative_file_paths': ['bag_0.mcap', 'bag_1.mcap'],
        'files': info['files'][:2]}}))
    (bag / 'bag_x.mcap').write_bytes(b'not a split file: left alone')
    recovery = recover(bag)
    assert [f.path.name for f in recovery.files] == ['bag_0.mcap', 'bag_1.mcap', 'bag_2.mcap']
    assert [f.was_complete for f in recovery.files] == [True, True, False]
    assert _bag_info(bag)['relative_file_paths'] == ['bag_0.mcap', 'bag_1.mcap', 'bag_2.mcap']
    assert recovery.message_count == 200 + len(readable)


def test_recover_of_a_complete_split_bag_changes_only_metadata_yaml(tmp_path: Path) -> None:
    """Every file complete: none is rewritten or backed up; metadata.yaml comes out the same.

    The metadata recover writes from the files alone equals the writer's own, custom_data and
    every file's times and counts included.
    """
    bag = tmp_path / 'bag'
    split_bag(bag)
    before = {p.name: p.read_bytes() for p in bag.iterdir()}
    written = _bag_info(bag)
    recovery = recover(bag)
    assert all(f.was_complete and f.backup is None for f in recovery.files)
    assert {p.name: p.read_bytes() for p in bag.iterdir() if p.suffix == '.mcap'} == {
        name: data for name, data in before.items() if name.endswith('.mcap')}
    assert _bag_info(bag) == written


def test_recover_without_metadata_yaml_lists_twelve_files_in_split_order(tmp_path: Path) -> None:
    """metadata.yaml gone from twelve files: recover lists them by index, bag_2 before bag_10.

    rosbags then reads the bag back gapless in that order.
    """
    bag = tmp_path / 'bag'
    split_bag(bag, files=12)
    (bag / 'metadata.yaml').unlink()
    recovery = recover(bag)
    names = [f'bag_{n}.mcap' for n in range(12)]
    assert [f.path.name for f in recovery.files] == names
    assert _bag_info(bag)['relative_file_paths'] == names
    with AnyReader([bag]) as reader:
        ticks = [reader.deserialize(raw, c.msgtype).data for c, _, raw in reader.messages()
                 if c.topic == 'actuator/length']
    assert ticks == [float(k) for k in range(600)]
