"""Split bags as rosbag2 lays them out, each file written by rosbags' own rosbag2 Writer.

rosbags writes one file per bag; ``ros2 bag record --max-bag-duration`` writes several, named
``<bag>_<n>.mcap`` and listed, with their times and counts, in one ``metadata.yaml``.
:func:`write_rosbags_split` writes each part with rosbags (MCAP storage, zstd chunks), moves
its file into the bag and writes that one ``metadata.yaml`` from the parts' own.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
import shutil
from typing import Any

from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode
from rosbags_messages import STORE
import yaml

Message = tuple[str, str, int, Any]   # topic, type, log time (ns), message or CDR bytes


def write_rosbags_split(directory: Path, parts: Sequence[Sequence[Message]]) -> Path:
    """A rosbag2 bag of one ``.mcap`` file per part, in order; its ``metadata.yaml``."""
    directory.mkdir(parents=True)
    infos: list[dict[str, Any]] = []
    names: list[str] = []
    for i, part in enumerate(parts):
        staging = directory.parent / f'.{directory.name}_part{i}'
        writer = Writer(staging, version=9, storage_plugin=StoragePlugin.MCAP)
        writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        with writer:
            connections: dict[str, Any] = {}
            for topic, type_name, log_ns, msg in part:
                if topic not in connections:
                    connections[topic] = writer.add_connection(topic, type_name,
                                                               typestore=STORE)
                data = msg if isinstance(msg, bytes) else bytes(
                    STORE.serialize_cdr(msg, type_name))
                writer.write(connections[topic], log_ns, data)
        name = f'{directory.name}_{i}.mcap'
        (staging / f'{staging.name}.mcap').rename(directory / name)
        infos.append(yaml.safe_load((staging / 'metadata.yaml').read_text())[
            'rosbag2_bagfile_information'])
        names.append(name)
        shutil.rmtree(staging)
    (directory / 'metadata.yaml').write_text(yaml.safe_dump(
        {'rosbag2_bagfile_information': _merged(infos, names)}, sort_keys=False))
    return directory


def _merged(infos: Sequence[dict[str, Any]], names: Sequence[str]) -> dict[str, Any]:
    """One bag's metadata from its parts': every file, times and counts summed."""
    starts = [info['starting_time']['nanoseconds_since_epoch'] for info in infos]
    ends = [s + info['duration']['nanoseconds'] for s, info in zip(starts, infos, strict=True)]
    topics: dict[str, dict[str, Any]] = {}
    for info in infos:
        for entry in info['topics_with_message_count']:
            name = entry['topic_metadata']['name']
            if name in topics:
                topics[name]['message_count'] += entry['message_count']
            else:
                topics[name] = dict(entry)
    merged = dict(infos[0])
    merged.update({
        'duration': {'nanoseconds': max(ends) - min(starts)},
        'starting_time': {'nanoseconds_since_epoch': min(starts)},
        'message_count': sum(info['message_count'] for info in infos),
        'topics_with_message_count': list(topics.values()),
        'relative_file_paths': list(names),
        'files': [{'path': name, 'starting_time': info['starting_time'],
                   'duration': info['duration'], 'message_count': info['message_count']}
                  for name, info in zip(names, infos, strict=True)],
    })
    return merged
