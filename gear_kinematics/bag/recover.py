"""Recovery of a torn recording: every readable record rewritten as a complete, indexed bag.

After a SIGKILL or a power loss a recording's open ``.mcap`` has no summary and may end in a
partial chunk or in zeros. :func:`recover` streams such a file with the bag reader up to the
first unreadable record and writes what it read into a new file with chunk and message
indexes, statistics and a summary. A file that is complete (its summary reads, every chunk it
indexes passes its CRC) is left as it is: in a split recording that is every file but the one
open at the kill. Then it writes the bag's ``metadata.yaml``, listing every file, the one the
writer had opened but not yet listed too.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path
from typing import Any, NamedTuple

from mcap.exceptions import McapError
from mcap.reader import SeekingReader
from mcap.records import Attachment, Channel, Header, Metadata, Schema
from mcap.writer import CompressionType, LIBRARY_IDENTIFIER, Writer
import numpy as np
import yaml

from gear_kinematics.bag import metadata as meta
from gear_kinematics.bag.metadata import BagFile, BagTopic
from gear_kinematics.bag.reader import (
    bag_files,
    MessageBatch,
    read_file,
    READ_INDEXED,
    RecordSink,
    stream_records,
)
from gear_kinematics.errors import BagError, one_line


class RecoveredFile(NamedTuple):
    """What :func:`recover` made of one ``.mcap`` file."""

    path: Path
    message_count: int
    readable_bytes: int
    discarded_bytes: int
    was_complete: bool
    backup: Path | None


class Recovery(NamedTuple):
    """The outcome of :func:`recover`."""

    directory: Path
    files: tuple[RecoveredFile, ...]
    topics: tuple[BagTopic, ...]
    message_count: int


class _TopicTally:
    def __init__(self, channel: Channel, schema: Schema | None) -> None:
        self.name = channel.topic
        self.type_name = schema.name if schema else ''
        qos_text = channel.metadata.get(meta.QOS_KEY, '')
        self.offered_qos = meta.parse_qos_yaml(qos_text, where=f'{channel.topic}: offered_qos')
        self.type_hash = channel.metadata.get(meta.TYPE_HASH_KEY, '')
        self.message_count = 0

    def topic(self) -> BagTopic:
        return BagTopic(self.name, self.type_name, self.type_hash, self.offered_qos,
                        self.message_count)


class _Rewriter(RecordSink):
    """Writes every record it is fed into a new MCAP file, tallying topics and times."""

    def __init__(self, path: Path, writer: Writer, tallies: dict[str, _TopicTally],
                 bag_info: dict[str, Any]) -> None:
        self.path = path
        self.profile = ''
        self.count = self.start_ns = self.end_ns = 0
        self._writer = writer
        self._tallies = tallies
        self._bag_info = bag_info
        self._schemas: dict[int, Schema] = {}
        self._schema_ids: dict[int, int] = {}
        self._channel_ids: dict[int, int] = {}
        self._channel_topics: dict[int, str] = {}

    def header(self, header: Header) -> None:
        self.profile = header.profile
        if header.profile != meta.PROFILE:
            raise BagError(f'{self.path} is not a ROS 2 bag: MCAP profile '
                           f'{header.profile!r}, expected {meta.PROFILE!r}')

    def schema(self, schema: Schema) -> None:
        if schema.id not in self._schemas:
            self._schemas[schema.id] = schema
            self._schema_ids[schema.id] = self._writer.register_schema(
                schema.name, schema.encoding, schema.data)

    def channel(self, channel: Channel) -> None:
        if channel.id in self._channel_ids:
            return
        schema = self._schemas.get(channel.schema_id)
        if channel.schema_id and schema is None:
            return  # a channel without its schema cannot be read back
        if channel.topic not in self._tallies:
            self._tallies[channel.topic] = _TopicTally(channel, schema)
        # QoS in version 9 spelling, as the rosbag2 record written at the end says.
        metadata = dict(channel.metadata)
        metadata[meta.QOS_KEY] = meta.qos_yaml(self._tallies[channel.topic].offered_qos)
        self._channel_ids[channel.id] = self._writer.register_channel(
            channel.topic, channel.message_encoding, self._schema_ids.get(channel.schema_id, 0),
            metadata)
        self._channel_topics[channel.id] = channel.topic

    def messages(self, batch: MessageBatch) -> None:
        for record in batch.records():
            channel = self._channel_ids.get(record.channel_id)
            if channel is None:
                continue
            self._writer.add_message(channel, record.log_time, record.data,
                                     record.publish_time, record.sequence)
            self._tallies[self._channel_topics[record.channel_id]].message_count += 1
            self.start_ns = record.log_time if not self.count else min(self.start_ns,
                                                                       record.log_time)
            self.end_ns = max(self.end_ns, record.log_time)
            self.count += 1

    def metadata(self, metadata: Metadata) -> None:
        if metadata.name != meta.ROSBAG2_METADATA:
            self._writer.add_metadata(metadata.name, dict(metadata.metadata))
            return
        _note_bag_info(metadata, self._bag_info)

    def attachment(self, attachment: Attachment) -> None:
        self._writer.add_attachment(attachment.create_time, attachment.log_time,
                                    attachment.name, attachment.media_type, attachment.data)


def _note_bag_info(metadata: Metadata, bag_info: dict[str, Any]) -> None:
    """Keep the ros_distro and custom_data of a ``rosbag2`` metadata record."""
    if metadata.name != meta.ROSBAG2_METADATA:
        return
    with contextlib.suppress(yaml.YAMLError, AttributeError, TypeError):
        info = yaml.safe_load(metadata.metadata.get(meta.SERIALIZED_METADATA, ''))
        bag_info.update({k: info[k] for k in ('ros_distro', 'custom_data') if k in info})


class _Tally(RecordSink):
    """The channels of a complete file, its messages per channel and their time span."""

    def __init__(self) -> None:
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.counts: dict[int, int] = {}
        self.count = self.start_ns = self.end_ns = 0

    def schema(self, schema: Schema) -> None:
        self.schemas.setdefault(schema.id, schema)

    def channel(self, channel: Channel) -> None:
        self.channels.setdefault(channel.id, channel)

    def messages(self, batch: MessageBatch) -> None:
        if not len(batch):
            return
        heads = batch.heads()
        ids, counts = np.unique(heads.channel_id, return_counts=True)
        for channel_id, n in zip(ids.tolist(), counts.tolist(), strict=True):
            self.counts[channel_id] = self.counts.get(channel_id, 0) + n
        first, last = int(heads.log_time_ns.min()), int(heads.log_time_ns.max())
        self.start_ns = first if not self.count else min(self.start_ns, first)
        self.end_ns = max(self.end_ns, last)
        self.count += len(batch)


def _complete_file(path: Path, tallies: dict[str, _TopicTally],
                   bag_info: dict[str, Any]) -> tuple[RecoveredFile, BagFile] | None:
    """Tally a file that needs no repair, leaving it untouched; None if it needs one.

    Complete: its summary reads, every chunk the chunk index names passes its CRC and is
    whole, and the statistics count as many messages as the chunks hold.
    """
    read, tally = read_file(path, _Tally)
    if read.mode != READ_INDEXED:
        return None
    try:
        with open(path, 'rb') as stream:
            reader = SeekingReader(stream)
            profile = reader.get_header().profile
            records = list(reader.iter_metadata())
    except (OSError, McapError, ValueError, EOFError) as exc:
        raise BagError(f'cannot read {path}: {one_line(exc)}') from None
    if profile != meta.PROFILE:
        raise BagError(f'{path} is not a ROS 2 bag: MCAP profile {profile!r}, expected '
                       f'{meta.PROFILE!r}')
    for record in records:
        _note_bag_info(record, bag_info)
    for channel_id, channel in tally.channels.items():
        schema = tally.schemas.get(channel.schema_id)
        if channel.schema_id and schema is None:
            continue  # a channel without its schema cannot be read back
        if channel.topic not in tallies:
            tallies[channel.topic] = _TopicTally(channel, schema)
        tallies[channel.topic].message_count += tally.counts.get(channel_id, 0)
    size = path.stat().st_size
    return (RecoveredFile(path, tally.count, size, 0, True, None),
            BagFile(path.name, tally.count, tally.start_ns, tally.end_ns))


def _recording_files(root: Path) -> list[Path]:
    """The bag's files: as :func:`bag_files` finds them, and any the writer had not listed.

    A split recording killed between opening its next file ``<name>_<n>.mcap`` and
    rewriting ``metadata.yaml`` has that file unlisted: every ``<name>_<n>.mcap`` after the
    last one listed is taken too. Other files beside the listed ones are left alone.
    """
    paths = bag_files(root, directory=True)
    name = meta.bag_name(root)
    indexes = [meta.split_index(p.name, name) for p in paths]
    if None in indexes:
        return paths  # not named as the recorder names its files: as listed
    last = max(i for i in indexes if i is not None)
    later = [p for p in root.glob('*.mcap') if p.is_file() and p not in paths
             and (meta.split_index(p.name, name) or -1) > last]
    return meta.split_order([*paths, *later], name)


def _bag_metadata(files: list[BagFile], topics: list[BagTopic],
                  bag_info: dict[str, Any]) -> dict[str, Any]:
    return meta.bag_metadata(files, topics, custom_data=bag_info.get('custom_data'),
                             ros_distro=str(bag_info.get('ros_distro') or meta.ROS_DISTRO))


def _recover_file(path: Path, tallies: dict[str, _TopicTally], bag_info: dict[str, Any],
                  keep_original: bool) -> tuple[RecoveredFile, BagFile]:
    size = path.stat().st_size
    tmp = path.with_name(f'.{path.name}.recover.tmp')
    try:
        with open(path, 'rb') as source, open(tmp, 'wb') as target:
            writer = Writer(target, compression=CompressionType.ZSTD)
            writer.start(profile=meta.PROFILE, library=f'gear_kinematics; {LIBRARY_IDENTIFIER}')
            before = {topic: t.message_count for topic, t in tallies.items()}
            sink = _Rewriter(path, writer, tallies, bag_info)
            complete, readable = stream_records(source, size, sink)
            if sink.profile != meta.PROFILE:
                raise BagError(f'{path} has no readable MCAP header')
            bag_file = BagFile(path.name, sink.count, sink.start_ns, sink.end_ns)
            # The file's own record: its topics' counts in it alone.
            own = [t.topic()._replace(message_count=t.message_count - before.get(topic, 0))
                   for topic, t in tallies.items()]
            writer.add_metadata(meta.ROSBAG2_METADATA, meta.rosbag2_metadata_record(
                _bag_metadata([bag_file], own, bag_info)))
            writer.finish()  # type: ignore[no-untyped-call]  # mcap leaves it unannotated
            target.flush()
            os.fsync(target.fileno())
        backup = None
        if keep_original:
            backup = path.with_name(f'{path.name}.orig')
            if not backup.exists():  # a second recovery keeps the first original
                os.link(path, backup)
        os.replace(tmp, path)
        meta.fsync_directory(path.parent)
    except OSError as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise BagError(f'cannot recover {path}: {one_line(exc)}') from None
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    recovered = RecoveredFile(path, sink.count, readable, size - readable, complete, backup)
    return recovered, bag_file


def recover(directory: str | os.PathLike[str], *, keep_original: bool = True) -> Recovery:
    """Make each ``.mcap`` of a bag a complete, indexed file, and write its ``metadata.yaml``.

    A complete file is left as it is. Of any other, every record up to the first unreadable
    one is kept (schemas, channels, messages in their order, metadata, attachments); the new
    file has chunk and message indexes, statistics and a summary, and replaces the old one
    atomically. Running it on a complete bag changes no file but ``metadata.yaml``.

    Parameters
    ----------
    directory : path
        The bag directory (``metadata.yaml``, if present, names its files, and a split
        recording's next ``<name>_<n>.mcap`` not listed yet is taken too; without it, every
        ``*.mcap`` in it).
    keep_original : bool
        Keep a file rewritten as it was, hard-linked as ``<name>.mcap.orig`` (never
        overwritten).

    Returns
    -------
    Recovery

    Raises
    ------
    BagError
        If ``directory`` is not a bag (one line naming why), or cannot be rewritten.
    """
    root = Path(directory)
    paths = _recording_files(root)
    tallies: dict[str, _TopicTally] = {}
    bag_info: dict[str, Any] = {}
    recovered: list[RecoveredFile] = []
    files: list[BagFile] = []
    for path in paths:
        result, bag_file = (_complete_file(path, tallies, bag_info)
                            or _recover_file(path, tallies, bag_info, keep_original))
        recovered.append(result)
        files.append(bag_file)
    topics = [t.topic() for t in tallies.values()]
    try:
        meta.write_metadata(root, _bag_metadata(files, topics, bag_info))
    except OSError as exc:
        raise BagError(f'cannot write {root / meta.METADATA_FILE}: {one_line(exc)}') from None
    return Recovery(root, tuple(recovered), tuple(topics),
                    sum(r.message_count for r in recovered))
