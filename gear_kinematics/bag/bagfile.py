"""The rosbag2 bag as ROS 2 Jazzy writes it with the MCAP storage plugin, and its recovery.

A bag is a directory holding ``metadata.yaml`` and one ``.mcap`` file. What makes
``ros2 bag info``, ``ros2 bag play`` and rosbags accept it, and what this module writes:

- MCAP profile ``ros2``; one schema per message type, encoding ``ros2msg``, whose data is the
  complete definition: the type's ``.msg`` text, then each dependency after a line of 80 ``=``
  and a line ``MSG: pkg/Type`` (rosbag2_cpp's LocalMessageDefinitionSource, reproduced to the
  byte, dependencies depth first in sorted order).
- One channel per topic, message encoding ``cdr``, with the channel metadata
  ``offered_qos_profiles`` (the QoS list as a YAML string, metadata version 9 spelling) and
  ``topic_type_hash`` (RIHS01, from the ``.json`` type description rosidl installs).
- A metadata record named ``rosbag2`` whose ``serialized_metadata`` is the bag metadata in YAML.
  rosbag2 reads the QoS strings with the version found there; without the record it assumes
  version 8 (integers) and cannot parse version 9 QoS.
- ``metadata.yaml``: ``rosbag2_bagfile_information``, version 9, in yaml-cpp's layout.

:func:`recover` rewrites a truncated ``.mcap`` (a recording killed or cut by power loss) into a
complete, indexed file from every record that is still readable.
"""

from __future__ import annotations

import argparse
from collections.abc import Iterator, Mapping, Sequence
import contextlib
import functools
import io
import json
import os
from pathlib import Path
import re
import struct
import sys
from typing import Any, BinaryIO, NamedTuple

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Attachment, Channel, Chunk, Message, Metadata, Schema
from mcap.stream_reader import breakup_chunk
from mcap.writer import CompressionType, LIBRARY_IDENTIFIER, Writer
import yaml

from gear_kinematics.errors import RecorderError

METADATA_VERSION = 9
ROS_DISTRO = 'jazzy'
STORAGE_IDENTIFIER = 'mcap'
PROFILE = 'ros2'
SCHEMA_ENCODING = 'ros2msg'
MESSAGE_ENCODING = 'cdr'
#: Name of the MCAP metadata record that carries the bag metadata, and its one key.
ROSBAG2_METADATA = 'rosbag2'
SERIALIZED_METADATA = 'serialized_metadata'
METADATA_FILE = 'metadata.yaml'
#: RMW_DURATION_INFINITE (INT64_MAX ns), what Fast DDS reports for an unset duration policy.
DURATION_INFINITE_NS = 2**63 - 1
#: rosbag2's starting time of an empty bag.
TIME_MAX_NS = 2**63 - 1
MCAP_MAGIC = b'\x89MCAP0\r\n'

_NS_PER_S = 1_000_000_000
_DELIMITER = '=' * 80 + '\n'
_MAX_DEPTH = 50  # ROSBAG2_CPP_LOCAL_MESSAGE_DEFINITION_SOURCE_MAX_RECURSION_DEPTH
# rosbag2_cpp's MSG_FIELD_TYPE_REGEX and PRIMITIVE_TYPES: what counts as a dependency.
_FIELD_TYPE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
_PRIMITIVES = frozenset({
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16', 'int32',
    'uint32', 'int64', 'uint64', 'string'})
_ROS_NAME = '[a-zA-Z][a-zA-Z0-9_]*'
_TYPE_NAME = re.compile(f'^({_ROS_NAME})/(?:msg/)?({_ROS_NAME})$')
_COMPRESSION = {'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4,
                'none': CompressionType.NONE}


# --- message definitions and type hashes ---------------------------------------------------

def _split_type(type_name: str) -> tuple[str, str]:
    match = _TYPE_NAME.match(type_name)
    if match is None:
        raise RecorderError(f'message type {type_name!r} is not of the form pkg/msg/Type')
    return match.group(1), match.group(2)


def _share_directories(package: str) -> list[Path]:
    """Where ``package``'s share directory may be: the ament index first, then this prefix."""
    found = []
    try:
        from ament_index_python.packages import get_package_share_directory
        found.append(Path(get_package_share_directory(package)))
    except (ImportError, LookupError, OSError, ValueError):
        pass  # no ament index (a bare venv): the interfaces are installed under sys.prefix
    found.append(Path(sys.prefix) / 'share' / package)
    return found


def interface_file(type_name: str, suffix: str) -> Path:
    """The installed interface file of a message type.

    Parameters
    ----------
    type_name : str
        ``pkg/msg/Type`` (or ``pkg/Type``, as dependencies are spelled inside ``.msg`` files).
    suffix : str
        ``'.msg'`` or ``'.json'`` (the type description with its RIHS01 hashes).

    Returns
    -------
    Path
        ``<share>/pkg/msg/Type<suffix>``.

    Raises
    ------
    RecorderError
        If no such file is installed.
    """
    package, name = _split_type(type_name)
    candidates = [share / 'msg' / f'{name}{suffix}' for share in _share_directories(package)]
    for path in candidates:
        if path.is_file():
            return path
    raise RecorderError(f'no {suffix} file for message type {type_name} '
                        f'(looked for {", ".join(str(p) for p in candidates)})')


def _dependencies(text: str, package: str) -> list[str]:
    found = set()
    for match in _FIELD_TYPE.finditer(text):
        name = match.group(1)
        if name not in _PRIMITIVES:
            found.add(name if '/' in name else f'{package}/{name}')
    return sorted(found)


@functools.cache
def message_definition(type_name: str) -> str:
    r"""The complete ``ros2msg`` definition of a type, byte for byte as rosbag2 Jazzy stores it.

    Parameters
    ----------
    type_name : str
        ``pkg/msg/Type``.

    Returns
    -------
    str
        The ``.msg`` text followed, depth first, by every dependency not yet written, each
        introduced by ``'\n' + '=' * 80 + '\nMSG: pkg/Type\n'``.
    """
    seen: set[str] = set()

    def with_dependencies(name: str, depth: int) -> str:
        if depth <= 0:
            raise RecorderError(f'message type {type_name}: dependencies nest too deeply')
        # Bytes, not text mode: rosbag2 copies the file as it is, line endings included.
        text = interface_file(name, '.msg').read_bytes().decode('utf-8')
        parts = [text]
        for dependency in _dependencies(text, _split_type(name)[0]):
            if dependency not in seen:
                seen.add(dependency)
                parts.append(f'\n{_DELIMITER}MSG: {dependency}\n')
                parts.append(with_dependencies(dependency, depth - 1))
        return ''.join(parts)

    return with_dependencies(type_name, _MAX_DEPTH)


@functools.cache
def type_hash(type_name: str) -> str:
    """The RIHS01 type hash of a message type, as rosidl generated it.

    Parameters
    ----------
    type_name : str
        ``pkg/msg/Type``.

    Returns
    -------
    str
        ``'RIHS01_<64 hex digits>'``, read from the installed ``Type.json`` or, if there is
        none, computed by rosbags from :func:`message_definition`.
    """
    package, name = _split_type(type_name)
    full_name = f'{package}/msg/{name}'
    with contextlib.suppress(RecorderError, OSError, ValueError, KeyError, TypeError):
        description = json.loads(interface_file(full_name, '.json').read_bytes())
        for entry in description['type_hashes']:
            if entry['type_name'] == full_name:
                return str(entry['hash_string'])
    from rosbags.typesys import get_types_from_msg, get_typestore, Stores
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(message_definition(full_name), full_name))
    return store.hash_rihs01(full_name)


# --- QoS --------------------------------------------------------------------------------

# rmw's policy enums in value order, spelled as rmw_qos_*_policy_to_str (metadata version 9).
_POLICY_NAMES: dict[str, tuple[str, ...]] = {
    'history': ('system_default', 'keep_last', 'keep_all', 'unknown'),
    'reliability': ('system_default', 'reliable', 'best_effort', 'unknown', 'best_available'),
    'durability': ('system_default', 'transient_local', 'volatile', 'unknown', 'best_available'),
    'liveliness': ('system_default', 'automatic', 'manual_by_node', 'manual_by_topic',
                   'unknown', 'best_available'),
}
# What rmw_fastrtps reports for a publisher that left a policy at the system default.
_SYSTEM_DEFAULT = {'history': 'keep_last', 'reliability': 'reliable', 'durability': 'volatile',
                   'liveliness': 'automatic'}
_DURATIONS = ('deadline', 'lifespan', 'liveliness_lease_duration')


class OfferedQos(NamedTuple):
    """One offered QoS profile as rosbag2 records it; defaults are rclpy's default profile.

    Durations are in ns; :data:`DURATION_INFINITE_NS` is infinite.
    """

    history: str = 'keep_last'
    depth: int = 10
    reliability: str = 'reliable'
    durability: str = 'volatile'
    deadline_ns: int = DURATION_INFINITE_NS
    lifespan_ns: int = DURATION_INFINITE_NS
    liveliness: str = 'automatic'
    liveliness_lease_duration_ns: int = DURATION_INFINITE_NS
    avoid_ros_namespace_conventions: bool = False

    def as_dict(self) -> dict[str, Any]:
        """The profile as rosbag2 (metadata version 9) serializes it, keys in its order."""
        def duration(ns: int) -> dict[str, int]:
            return {'sec': ns // _NS_PER_S, 'nsec': ns % _NS_PER_S}
        return {
            'history': self.history,
            'depth': self.depth,
            'reliability': self.reliability,
            'durability': self.durability,
            'deadline': duration(self.deadline_ns),
            'lifespan': duration(self.lifespan_ns),
            'liveliness': self.liveliness,
            'liveliness_lease_duration': duration(self.liveliness_lease_duration_ns),
            'avoid_ros_namespace_conventions': self.avoid_ros_namespace_conventions,
        }


def _policy(where: str, kind: str, value: Any, resolve: bool) -> str:
    names = _POLICY_NAMES[kind]
    if isinstance(value, str):
        name = value.lower()
    elif hasattr(value, 'name') and isinstance(value.name, str):  # an rclpy policy enum
        name = value.name.lower()
    elif isinstance(value, int) and not isinstance(value, bool) and 0 <= value < len(names):
        name = names[value]  # metadata version 8 and older, and rmw's integer values
    else:
        raise RecorderError(f'{where}: {kind} {value!r} is not one of {", ".join(names)}')
    if name not in names:
        raise RecorderError(f'{where}: {kind} {value!r} is not one of {", ".join(names)}')
    if resolve and name == 'system_default':
        return _SYSTEM_DEFAULT[kind]
    return name


def _duration_ns(where: str, kind: str, value: Any, resolve: bool) -> int:
    if isinstance(value, Mapping) and set(value) == {'sec', 'nsec'}:
        ns = _integer(where, f'{kind}.sec', value['sec']) * _NS_PER_S + _integer(
            where, f'{kind}.nsec', value['nsec'])
    elif hasattr(value, 'nanoseconds'):  # an rclpy Duration
        ns = _integer(where, kind, value.nanoseconds)
    else:
        ns = _integer(where, kind, value)
    if ns < 0:
        raise RecorderError(f'{where}: {kind} must not be negative, got {value!r}')
    if ns >= DURATION_INFINITE_NS or (resolve and ns == 0):  # 0 is "unspecified": DDS infinite
        return DURATION_INFINITE_NS
    return ns


def _integer(where: str, key: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise RecorderError(f'{where}: {key} expected an integer, got {value!r}')
    return value


def offered_qos(profile: Any, *, where: str = 'qos', resolve: bool = True) -> OfferedQos:
    """Read a QoS profile given the way a caller has it.

    Parameters
    ----------
    profile : rclpy QoSProfile, Mapping, OfferedQos or None
        An rclpy ``QoSProfile`` (read by attribute, so rclpy is not imported here); a mapping
        with rosbag2's keys (``history``, ``depth``, ``reliability``, ``durability``,
        ``deadline``, ``lifespan``, ``liveliness``, ``liveliness_lease_duration``,
        ``avoid_ros_namespace_conventions``; policies by name or rmw value, durations in ns or
        as ``{sec, nsec}``; keys left out take rclpy's defaults); or None for rclpy's default
        profile (keep last 10, reliable, volatile).
    where : str
        Named in errors (e.g. the topic).
    resolve : bool
        Write ``system_default`` policies and unset (zero) durations as Fast DDS reports them
        to rosbag2 (reliable, volatile, automatic, infinite). Off to keep a recording's values.

    Returns
    -------
    OfferedQos

    Raises
    ------
    RecorderError
        Naming the key and the value that cannot be read.
    """
    if profile is None:
        return OfferedQos()
    if isinstance(profile, OfferedQos):
        return profile
    if isinstance(profile, Mapping):
        keys = ('history', 'depth', 'reliability', 'durability', *_DURATIONS, 'liveliness',
                'avoid_ros_namespace_conventions')
        unknown = sorted(set(profile) - set(keys))
        if unknown:
            raise RecorderError(f'{where}: unknown QoS key {unknown[0]!r} '
                                f'(expected one of {", ".join(keys)})')
        values = dict(profile)
    else:
        values = {}
        for key in ('history', 'depth', 'reliability', 'durability', *_DURATIONS, 'liveliness',
                    'avoid_ros_namespace_conventions'):
            if not hasattr(profile, key):
                raise RecorderError(f'{where}: expected an rclpy QoSProfile or a mapping, got '
                                    f'{type(profile).__name__} without {key!r}')
            values[key] = getattr(profile, key)
    default = OfferedQos()
    fields: dict[str, Any] = {}
    for kind in _POLICY_NAMES:
        fields[kind] = (_policy(where, kind, values[kind], resolve) if kind in values
                        else getattr(default, kind))
    for kind in _DURATIONS:
        fields[f'{kind}_ns'] = (_duration_ns(where, kind, values[kind], resolve)
                                if kind in values else getattr(default, f'{kind}_ns'))
    fields['depth'] = _integer(where, 'depth', values.get('depth', default.depth))
    avoid = values.get('avoid_ros_namespace_conventions', False)
    if not isinstance(avoid, bool):
        raise RecorderError(f'{where}: avoid_ros_namespace_conventions expected true or false, '
                            f'got {avoid!r}')
    fields['avoid_ros_namespace_conventions'] = avoid
    return OfferedQos(**fields)


def qos_yaml(profiles: Sequence[OfferedQos]) -> str:
    """The channel metadata ``offered_qos_profiles``: the profile list as a YAML string."""
    if not profiles:
        return ''
    return dump_yaml([profile.as_dict() for profile in profiles]).rstrip('\n')


def parse_qos_yaml(text: str, *, where: str = 'offered_qos_profiles') -> tuple[OfferedQos, ...]:
    """Read ``offered_qos_profiles`` (a YAML string or list), keeping the recorded values."""
    try:
        items = yaml.safe_load(text) if isinstance(text, str) else text
    except yaml.YAMLError as exc:
        raise RecorderError(f'{where}: not YAML: {_one_line(exc)}') from None
    if items is None:
        return ()
    if not isinstance(items, list):
        raise RecorderError(f'{where}: expected a list of QoS profiles, got {items!r}')
    return tuple(offered_qos(item, where=where, resolve=False) for item in items)


# --- metadata.yaml ----------------------------------------------------------------------

class _Dumper(yaml.SafeDumper):
    """yaml-cpp's block layout: sequences indented under their key, ``""`` and ``~``."""

    def increase_indent(self, flow: bool = False, indentless: bool = False) -> None:
        super().increase_indent(flow, False)


def _represent_str(dumper: yaml.SafeDumper, value: str) -> yaml.ScalarNode:
    if value == '':
        return dumper.represent_scalar('tag:yaml.org,2002:str', '', style='"')
    return dumper.represent_str(value)


def _represent_none(dumper: yaml.SafeDumper, value: None) -> yaml.ScalarNode:
    return dumper.represent_scalar('tag:yaml.org,2002:null', '~')


_Dumper.add_representer(str, _represent_str)
_Dumper.add_representer(type(None), _represent_none)


def dump_yaml(data: Any) -> str:
    """YAML in the layout rosbag2 (yaml-cpp) writes."""
    return yaml.dump(data, Dumper=_Dumper, default_flow_style=False, sort_keys=False,
                     allow_unicode=True, width=2**30)


class BagTopic(NamedTuple):
    """One topic of a bag, as its metadata describes it."""

    name: str
    type_name: str
    type_hash: str
    offered_qos: tuple[OfferedQos, ...]
    message_count: int = 0


class BagFile(NamedTuple):
    """One storage file of a bag. Times are ns since the epoch of the recording clock."""

    path: str
    message_count: int
    start_ns: int
    end_ns: int


def bag_metadata(files: Sequence[BagFile], topics: Sequence[BagTopic], *,
                 custom_data: Mapping[str, str] | None = None,
                 ros_distro: str = ROS_DISTRO) -> dict[str, Any]:
    """The bag metadata (``rosbag2_bagfile_information``), keys in rosbag2's order.

    Parameters
    ----------
    files : sequence of BagFile
        The storage files, in order; ``path`` relative to the bag directory.
    topics : sequence of BagTopic
        Every topic, with its message count over all files.
    custom_data : Mapping[str, str], optional
        rosbag2's free key-value strings.
    ros_distro : str
        Distribution that recorded the bag.

    Returns
    -------
    dict
        What goes under ``rosbag2_bagfile_information`` in ``metadata.yaml``, and as the
        ``serialized_metadata`` of the MCAP ``rosbag2`` metadata record.
    """
    def span(start_ns: int, end_ns: int, count: int) -> tuple[int, int]:
        return (start_ns, end_ns - start_ns) if count else (TIME_MAX_NS, 0)

    count = sum(f.message_count for f in files)
    counted = [f for f in files if f.message_count]
    start_ns, duration_ns = span(min((f.start_ns for f in counted), default=0),
                                 max((f.end_ns for f in counted), default=0), count)
    file_entries = []
    for f in files:
        f_start, f_duration = span(f.start_ns, f.end_ns, f.message_count)
        file_entries.append({
            'path': f.path,
            'starting_time': {'nanoseconds_since_epoch': f_start},
            'duration': {'nanoseconds': f_duration},
            'message_count': f.message_count,
        })
    return {
        'version': METADATA_VERSION,
        'storage_identifier': STORAGE_IDENTIFIER,
        'duration': {'nanoseconds': duration_ns},
        'starting_time': {'nanoseconds_since_epoch': start_ns},
        'message_count': count,
        'topics_with_message_count': [{
            'topic_metadata': {
                'name': t.name,
                'type': t.type_name,
                'serialization_format': MESSAGE_ENCODING,
                'offered_qos_profiles': [q.as_dict() for q in t.offered_qos],
                'type_description_hash': t.type_hash,
            },
            'message_count': t.message_count,
        } for t in topics],
        'compression_format': '',
        'compression_mode': '',
        'relative_file_paths': [f.path for f in files],
        'files': file_entries,
        'custom_data': dict(custom_data) if custom_data else None,
        'ros_distro': ros_distro,
    }


def rosbag2_metadata_record(metadata: Mapping[str, Any]) -> dict[str, str]:
    """The data of the MCAP metadata record ``rosbag2``."""
    return {SERIALIZED_METADATA: dump_yaml(dict(metadata))}


def fsync_directory(directory: Path) -> None:
    """Make a new or renamed entry of ``directory`` durable (best effort)."""
    with contextlib.suppress(OSError):  # not every file system can sync a directory
        fd = os.open(directory, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def write_metadata(directory: Path, metadata: Mapping[str, Any]) -> Path:
    """Write ``metadata.yaml`` atomically and durably (temporary file, fsync, rename).

    Raises
    ------
    OSError
        If it cannot be written; a previous ``metadata.yaml`` is then left as it was.
    """
    path = directory / METADATA_FILE
    tmp = directory / f'.{METADATA_FILE}.tmp'
    text = dump_yaml({'rosbag2_bagfile_information': dict(metadata)})
    try:
        with open(tmp, 'w', encoding='utf-8', newline='') as stream:
            stream.write(text)
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(tmp, path)
    except OSError:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    fsync_directory(directory)
    return path


def _one_line(exc: BaseException) -> str:
    if isinstance(exc, OSError) and exc.strerror:
        text = exc.strerror
    else:
        text = str(exc) or type(exc).__name__
    return ' '.join(text.split())


# --- recovery ---------------------------------------------------------------------------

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


class _Scan:
    """Where reading a possibly truncated ``.mcap`` stopped."""

    def __init__(self) -> None:
        self.readable_bytes = len(MCAP_MAGIC)
        self.complete = False
        self.profile = ''


_KNOWN_OPCODES = frozenset(int(op) for op in Opcode)
_RECORD_HEAD = struct.Struct('<BQ')


def _parse_record(opcode: int, body: bytes) -> Any:
    stream = ReadDataStream(io.BytesIO(body))
    parsers = {Opcode.SCHEMA: Schema.read, Opcode.CHANNEL: Channel.read,
               Opcode.CHUNK: Chunk.read, Opcode.METADATA: Metadata.read,
               Opcode.ATTACHMENT: Attachment.read}
    if opcode == Opcode.MESSAGE:
        return Message.read(stream, len(body))
    parser = parsers.get(Opcode(opcode))
    return None if parser is None else parser(stream)


def _header_profile(body: bytes) -> str:
    (length,) = struct.unpack_from('<I', body)
    return body[4:4 + length].decode('utf-8', 'replace')


def _readable_records(stream: BinaryIO, path: Path, scan: _Scan) -> Iterator[Any]:
    """The data-section records of an MCAP file up to the first one that cannot be read.

    A record is readable when its whole length is in the file, its opcode is known, it parses,
    and (a chunk) it decompresses with a matching CRC. Chunks yield the records inside them.
    Reading stops at the data end record (``scan.complete``) or at the first unreadable
    record (a cut or a zero-filled tail after power loss); ``scan.readable_bytes`` is then the
    offset up to which the file was used.
    """
    size = path.stat().st_size
    position = len(MCAP_MAGIC)
    while True:
        head = stream.read(_RECORD_HEAD.size)
        if len(head) < _RECORD_HEAD.size:
            return
        opcode, length = _RECORD_HEAD.unpack(head)
        end = position + _RECORD_HEAD.size + length
        if opcode not in _KNOWN_OPCODES or end > size:
            return
        body = stream.read(length)
        if len(body) < length:
            return
        if opcode == Opcode.DATA_END:
            scan.readable_bytes, scan.complete = end, True
            return
        if opcode == Opcode.HEADER:
            try:
                scan.profile = _header_profile(body)
            except (struct.error, IndexError):
                return
            if scan.profile != PROFILE:
                raise RecorderError(f'{path} is not a ROS 2 bag: MCAP profile '
                                    f'{scan.profile!r}, expected {PROFILE!r}')
        else:
            try:
                record = _parse_record(opcode, body)
                inner = (breakup_chunk(record, validate_crc=True)
                         if isinstance(record, Chunk) else [record])
            except Exception:  # any failure marks the end of what is readable
                return
            yield from (r for r in inner if r is not None)
        position = end
        scan.readable_bytes = end


def _bag_files(directory: Path) -> list[Path]:
    if not directory.is_dir():
        what = 'no such directory' if not directory.exists() else 'not a directory'
        raise RecorderError(f'{directory} is not a bag: {what}')
    names: list[str] = []
    with contextlib.suppress(OSError, yaml.YAMLError, TypeError, KeyError, AttributeError):
        info = yaml.safe_load((directory / METADATA_FILE).read_text(encoding='utf-8'))
        names = [Path(str(n)).name for n in info['rosbag2_bagfile_information'][
            'relative_file_paths']]
        names = [n for n in names if (directory / n).is_file()]
    if not names:
        names = sorted(p.name for p in directory.glob('*.mcap') if p.is_file())
    if not names:
        raise RecorderError(f'{directory} is not a bag: it holds no .mcap file')
    files = [directory / n for n in names]
    for path in files:
        try:
            with open(path, 'rb') as stream:
                magic = stream.read(len(MCAP_MAGIC))
        except OSError as exc:
            raise RecorderError(f'cannot read {path}: {_one_line(exc)}') from None
        if magic != MCAP_MAGIC:
            raise RecorderError(f'{directory} is not a bag: {path.name} is not an MCAP file')
    return files


class _TopicTally:
    def __init__(self, channel: Channel, schema: Schema | None) -> None:
        self.name = channel.topic
        self.type_name = schema.name if schema else ''
        qos_text = channel.metadata.get('offered_qos_profiles', '')
        self.offered_qos = parse_qos_yaml(qos_text, where=f'{channel.topic}: offered_qos')
        self.type_hash = channel.metadata.get('topic_type_hash', '')
        self.message_count = 0


def _recover_file(path: Path, tallies: dict[str, _TopicTally],
                  bag_info: dict[str, Any], keep_original: bool) -> tuple[RecoveredFile, BagFile]:
    size = path.stat().st_size
    scan = _Scan()
    tmp = path.with_name(f'.{path.name}.recover.tmp')
    schemas: dict[int, Schema] = {}
    schema_ids: dict[int, int] = {}
    channel_ids: dict[int, int] = {}
    channel_topics: dict[int, str] = {}
    count, start_ns, end_ns = 0, 0, 0
    try:
        with open(path, 'rb') as source, open(tmp, 'wb') as target:
            source.read(len(MCAP_MAGIC))
            writer = Writer(target, compression=CompressionType.ZSTD)
            writer.start(profile=PROFILE, library=_library())
            for record in _readable_records(source, path, scan):
                if isinstance(record, Schema) and record.id not in schemas:
                    schemas[record.id] = record
                    schema_ids[record.id] = writer.register_schema(
                        record.name, record.encoding, record.data)
                elif isinstance(record, Channel) and record.id not in channel_ids:
                    schema = schemas.get(record.schema_id)
                    if record.schema_id and schema is None:
                        continue  # a channel without its schema cannot be read back
                    if record.topic not in tallies:
                        tallies[record.topic] = _TopicTally(record, schema)
                    # QoS in version 9 spelling, as the rosbag2 record written below says.
                    metadata = dict(record.metadata)
                    metadata['offered_qos_profiles'] = qos_yaml(
                        tallies[record.topic].offered_qos)
                    channel_ids[record.id] = writer.register_channel(
                        record.topic, record.message_encoding,
                        schema_ids.get(record.schema_id, 0), metadata)
                    channel_topics[record.id] = record.topic
                elif isinstance(record, Message) and record.channel_id in channel_ids:
                    writer.add_message(channel_ids[record.channel_id], record.log_time,
                                       record.data, record.publish_time, record.sequence)
                    tallies[channel_topics[record.channel_id]].message_count += 1
                    start_ns = record.log_time if not count else min(start_ns, record.log_time)
                    end_ns = max(end_ns, record.log_time)
                    count += 1
                elif isinstance(record, Metadata):
                    if record.name == ROSBAG2_METADATA:
                        with contextlib.suppress(yaml.YAMLError, AttributeError, TypeError):
                            info = yaml.safe_load(record.metadata.get(SERIALIZED_METADATA, ''))
                            bag_info.update({k: info[k] for k in ('ros_distro', 'custom_data')
                                             if k in info})
                    else:
                        writer.add_metadata(record.name, dict(record.metadata))
                elif isinstance(record, Attachment):
                    writer.add_attachment(record.create_time, record.log_time, record.name,
                                          record.media_type, record.data)
            if scan.profile != PROFILE:
                raise RecorderError(f'{path} has no readable MCAP header')
            bag_file = BagFile(path.name, count, start_ns, end_ns)
            topics = [_as_topic(t) for t in tallies.values()]
            writer.add_metadata(ROSBAG2_METADATA, rosbag2_metadata_record(bag_metadata(
                [bag_file], topics, custom_data=bag_info.get('custom_data'),
                ros_distro=str(bag_info.get('ros_distro') or ROS_DISTRO))))
            writer.finish()
            target.flush()
            os.fsync(target.fileno())
        backup = None
        if keep_original:
            backup = path.with_name(f'{path.name}.orig')
            if not backup.exists():  # a second recovery keeps the first original
                os.link(path, backup)
        os.replace(tmp, path)
        fsync_directory(path.parent)
    except OSError as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise RecorderError(f'cannot recover {path}: {_one_line(exc)}') from None
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    recovered = RecoveredFile(path, count, scan.readable_bytes, size - scan.readable_bytes,
                              scan.complete, backup)
    return recovered, bag_file


def _as_topic(tally: _TopicTally) -> BagTopic:
    return BagTopic(tally.name, tally.type_name, tally.type_hash, tally.offered_qos,
                    tally.message_count)


def _library() -> str:
    return f'gear_kinematics; {LIBRARY_IDENTIFIER}'


def recover(directory: str | os.PathLike[str], *, keep_original: bool = True) -> Recovery:
    """Rewrite each ``.mcap`` of a bag as a complete, indexed file, and its ``metadata.yaml``.

    Every record up to the first unreadable one is kept (schemas, channels, messages in their
    order, metadata, attachments); the new file has chunk and message indexes, statistics and
    a summary, and replaces the old one atomically. Running it on a complete bag rewrites the
    same messages.

    Parameters
    ----------
    directory : path
        The bag directory (``metadata.yaml``, if present, names its files; else every
        ``*.mcap`` in it).
    keep_original : bool
        Keep the file as it was, hard-linked as ``<name>.mcap.orig`` (never overwritten).

    Returns
    -------
    Recovery

    Raises
    ------
    RecorderError
        If ``directory`` is not a bag (one line naming why), or cannot be rewritten.
    """
    directory = Path(directory)
    paths = _bag_files(directory)
    tallies: dict[str, _TopicTally] = {}
    bag_info: dict[str, Any] = {}
    recovered: list[RecoveredFile] = []
    bag_files: list[BagFile] = []
    for path in paths:
        result, bag_file = _recover_file(path, tallies, bag_info, keep_original)
        recovered.append(result)
        bag_files.append(bag_file)
    topics = tuple(_as_topic(t) for t in tallies.values())
    try:
        write_metadata(directory, bag_metadata(
            bag_files, topics, custom_data=bag_info.get('custom_data'),
            ros_distro=str(bag_info.get('ros_distro') or ROS_DISTRO)))
    except OSError as exc:
        raise RecorderError(f'cannot write {directory / METADATA_FILE}: {_one_line(exc)}') \
            from None
    return Recovery(directory, tuple(recovered), topics, sum(r.message_count for r in recovered))


def cmd_recover(args: argparse.Namespace) -> int:
    """``gear-kinematics recover DIR``: print one line per file; errors raise RecorderError."""
    recovery = recover(args.directory, keep_original=not args.no_backup)
    for f in recovery.files:
        state = ('was complete' if f.was_complete else
                 f'discarded {f.discarded_bytes} unreadable bytes at the end')
        kept = f'; original kept as {f.backup.name}' if f.backup else ''
        print(f'{f.path}: {f.message_count} messages on {len(recovery.topics)} topics '
              f'recovered ({state}){kept}')
    print(f'wrote {recovery.directory / METADATA_FILE}')
    return 0


def add_recover_parser(commands: Any) -> None:
    """Register ``recover`` on the CLI's subparsers (``commands``)."""
    parser = commands.add_parser(
        'recover', help='rebuild a complete, indexed bag from a truncated recording',
        description='Rewrite the .mcap of a rosbag2 directory from every record that is '
        'still readable (after a kill or a power loss) as a complete, indexed file, and '
        'write its metadata.yaml.')
    parser.add_argument('directory', metavar='DIR', help='the bag directory')
    parser.add_argument('--no-backup', action='store_true',
                        help='do not keep the original file as <name>.mcap.orig')
    parser.set_defaults(func=cmd_recover)


def compression_type(name: str) -> CompressionType:
    """The MCAP chunk compression called ``name`` ('zstd', 'lz4' or 'none')."""
    try:
        return _COMPRESSION[name]
    except KeyError:
        raise RecorderError(f'compression {name!r} is not one of '
                            f'{", ".join(_COMPRESSION)}') from None
