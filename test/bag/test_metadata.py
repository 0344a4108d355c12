"""bag/metadata: rosbag2 Jazzy's metadata.yaml and QoS strings, read back by rosbags.

The layout rules are rosbag2_storage's (yaml.hpp, metadata version 9) and its qos.cpp; the
independent reader is rosbags' rosbag2 Reader, which parses metadata.yaml and each QoS itself.
"""

from __future__ import annotations

from pathlib import Path

from mcap.writer import CompressionType, Writer
import pytest
from rosbags.rosbag2 import Reader as Rosbag2Reader
import yaml

from gear_kinematics.bag import metadata
from gear_kinematics.bag.metadata import BagFile, BagTopic, OfferedQos
from gear_kinematics.errors import RecorderError
from gear_kinematics.wire.msgdefs import FLOAT64, message_definition, type_hash

T0_NS = 1_760_000_000_000_000_000


def test_empty_bag_metadata_is_rosbag2s() -> None:
    """No message: rosbag2's starting time INT64_MAX, zero duration, every key in order."""
    info = metadata.bag_metadata([BagFile('b_0.mcap', 0, 0, 0)], [])
    assert list(info) == ['version', 'storage_identifier', 'duration', 'starting_time',
                          'message_count', 'topics_with_message_count', 'compression_format',
                          'compression_mode', 'relative_file_paths', 'files', 'custom_data',
                          'ros_distro']
    assert info['starting_time'] == {'nanoseconds_since_epoch': 2**63 - 1}
    assert info['duration'] == {'nanoseconds': 0} and info['message_count'] == 0
    assert info['files'][0]['starting_time'] == {'nanoseconds_since_epoch': 2**63 - 1}


def test_span_over_files_ignores_empty_ones() -> None:
    """Start and duration over the files that hold messages (ns since the epoch)."""
    files = [BagFile('a.mcap', 3, T0_NS + 10, T0_NS + 50), BagFile('b.mcap', 0, 0, 0),
             BagFile('c.mcap', 2, T0_NS + 60, T0_NS + 90)]
    info = metadata.bag_metadata(files, [], custom_data={'rig': 'left'})
    assert info['starting_time'] == {'nanoseconds_since_epoch': T0_NS + 10}
    assert info['duration'] == {'nanoseconds': 80}
    assert info['message_count'] == 5 and info['relative_file_paths'] == ['a.mcap', 'b.mcap',
                                                                          'c.mcap']
    assert info['custom_data'] == {'rig': 'left'}


def test_qos_yaml_round_trip_keeps_recorded_values() -> None:
    """offered_qos_profiles as version 9 writes it: names, {sec, nsec}; parsed back alike."""
    latched = OfferedQos(depth=1, durability='transient_local', deadline_ns=1_500_000_000)
    text = metadata.qos_yaml([latched, OfferedQos()])
    items = yaml.safe_load(text)
    assert items[0]['durability'] == 'transient_local'
    assert items[0]['deadline'] == {'sec': 1, 'nsec': 500_000_000}
    assert items[1]['lifespan'] == {'sec': 9223372036, 'nsec': 854775807}   # infinite
    assert metadata.parse_qos_yaml(text) == (latched, OfferedQos())
    # Version 8 and older spell policies as rmw integers: read, kept as given (no resolving).
    old = metadata.parse_qos_yaml('- {history: 1, depth: 5, reliability: 2, durability: 0}')
    assert (old[0].history, old[0].reliability, old[0].durability) == (
        'keep_last', 'best_effort', 'system_default')
    with pytest.raises(RecorderError, match='not YAML'):
        metadata.parse_qos_yaml('- [unclosed')


def test_written_metadata_is_read_by_rosbags(tmp_path: Path) -> None:
    """A bag whose metadata.yaml and file come from this module: rosbags reads both."""
    bag = tmp_path / 'bag'
    bag.mkdir()
    topic = BagTopic('/actuator/length', FLOAT64, type_hash(FLOAT64),
                     (OfferedQos(depth=1000),), 3)
    files = [BagFile('bag_0.mcap', 3, T0_NS, T0_NS + 2_000_000)]
    info = metadata.bag_metadata(files, [topic])
    with open(bag / 'bag_0.mcap', 'wb') as stream:
        writer = Writer(stream, compression=CompressionType.ZSTD)
        writer.start(profile=metadata.PROFILE, library='test_metadata')
        schema = writer.register_schema(FLOAT64, metadata.SCHEMA_ENCODING,
                                        message_definition(FLOAT64).encode())
        channel = writer.register_channel(
            topic.name, metadata.MESSAGE_ENCODING, schema,
            {metadata.QOS_KEY: metadata.qos_yaml(topic.offered_qos),
             metadata.TYPE_HASH_KEY: topic.type_hash})
        for k in range(3):
            writer.add_message(channel, T0_NS + k * 1_000_000, b'\x00\x01\x00\x00' + bytes(8),
                               T0_NS + k * 1_000_000)
        writer.add_metadata(metadata.ROSBAG2_METADATA, metadata.rosbag2_metadata_record(info))
        writer.finish()
    path = metadata.write_metadata(bag, info)
    assert path == bag / 'metadata.yaml' and not list(bag.glob('.*.tmp'))
    with Rosbag2Reader(bag) as reader:
        assert reader.message_count == 3 and reader.duration == 2_000_000 + 1
        (connection,) = reader.connections
        assert connection.topic == '/actuator/length' and connection.msgtype == FLOAT64
        assert connection.ext.offered_qos_profiles[0].depth == 1000
    assert metadata.read_bag_info(bag) == metadata.BagInfo('mcap', ('bag_0.mcap',))


def test_read_bag_info_of_unreadable_metadata_is_none(tmp_path: Path) -> None:
    """No metadata.yaml, or a broken one: None, so the caller looks for .mcap files."""
    assert metadata.read_bag_info(tmp_path) is None
    (tmp_path / 'metadata.yaml').write_text('rosbag2_bagfile_information: [not, a, map\n')
    assert metadata.read_bag_info(tmp_path) is None
    (tmp_path / 'metadata.yaml').write_text('rosbag2_bagfile_information: {version: 9}\n')
    assert metadata.read_bag_info(tmp_path) is None


def test_compression_names() -> None:
    """zstd, lz4 and none, as rosbag2's MCAP plugin reads them; anything else is named."""
    assert metadata.compression_type('zstd') == CompressionType.ZSTD
    assert metadata.compression_type('none') == CompressionType.NONE
    with pytest.raises(RecorderError, match="compression 'gzip' is not one of zstd, lz4, none"):
        metadata.compression_type('gzip')


def test_split_file_names_are_rosbag2s(tmp_path: Path) -> None:
    """<bag name>_<n>.mcap, the bag name its directory's; anything else has no index."""
    assert metadata.bag_name(tmp_path / 'run') == 'run'
    assert metadata.bag_name(tmp_path / 'run' / '') == 'run'
    assert metadata.bag_name('/') == 'bag'
    assert [metadata.split_file_name('run', n) for n in (0, 1, 12)] == [
        'run_0.mcap', 'run_1.mcap', 'run_12.mcap']
    assert [metadata.split_index(f'run_{n}.mcap', 'run') for n in (0, 1, 12)] == [0, 1, 12]
    for other in ('run.mcap', 'run_.mcap', 'run_01.mcap', 'run_1.mcap.orig', 'run_-1.mcap',
                  'run_x.mcap', 'walk_1.mcap', 'run_1_2.mcap', 'run_١.mcap'):
        assert metadata.split_index(other, 'run') is None, other


def test_each_file_of_a_split_bag_has_its_own_entry() -> None:
    """files: one entry per file, its own start, duration and count; the bag spans them all."""
    files = [BagFile('run_0.mcap', 4, T0_NS, T0_NS + 30), BagFile('run_1.mcap', 2, T0_NS + 31,
                                                                 T0_NS + 40)]
    info = metadata.bag_metadata(files, [])
    assert info['files'] == [
        {'path': 'run_0.mcap', 'starting_time': {'nanoseconds_since_epoch': T0_NS},
         'duration': {'nanoseconds': 30}, 'message_count': 4},
        {'path': 'run_1.mcap', 'starting_time': {'nanoseconds_since_epoch': T0_NS + 31},
         'duration': {'nanoseconds': 9}, 'message_count': 2}]
    assert info['duration'] == {'nanoseconds': 40} and info['message_count'] == 6
