"""The rosbag2 bag as ROS 2 Jazzy writes it with the MCAP storage plugin: its metadata.

A bag is a directory holding ``metadata.yaml`` and one or more ``.mcap`` files, named as
rosbag2 names them: ``<bag name>_0.mcap``, ``<bag name>_1.mcap``, ... (a recording split by
duration or size), each of which describes itself alone. What makes
``ros2 bag info``, ``ros2 bag play`` and rosbags accept it, and what the writer and
``recover`` write with the help of this module:

- MCAP profile ``ros2``; one schema per message type, encoding ``ros2msg``, whose data is the
  complete definition (:func:`gear_kinematics.wire.msgdefs.message_definition`).
- One channel per topic, message encoding ``cdr``, with the channel metadata
  ``offered_qos_profiles`` (the QoS list as a YAML string, metadata version 9 spelling) and
  ``topic_type_hash`` (RIHS01, :func:`gear_kinematics.wire.msgdefs.type_hash`).
- A metadata record named ``rosbag2`` whose ``serialized_metadata`` is the bag metadata in YAML
  (in each file, that file's own: its name, times and counts, and the bag's custom_data).
  rosbag2 reads the QoS strings with the version found there; without the record it assumes
  version 8 (integers) and cannot parse version 9 QoS.
- ``metadata.yaml``: ``rosbag2_bagfile_information``, version 9, in YAML block layout.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
import contextlib
import os
from pathlib import Path
from typing import Any, NamedTuple

from mcap.writer import CompressionType
import yaml

from gear_kinematics.errors import one_line, RecorderError
from gear_kinematics.wire.si import NS_PER_S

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
#: The channel metadata keys rosbag2 writes.
QOS_KEY = 'offered_qos_profiles'
TYPE_HASH_KEY = 'topic_type_hash'
#: RMW_DURATION_INFINITE (INT64_MAX ns), what Fast DDS reports for an unset duration policy.
DURATION_INFINITE_NS = 2**63 - 1
#: rosbag2's starting time of an empty bag.
TIME_MAX_NS = 2**63 - 1

_COMPRESSION = {'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4,
                'none': CompressionType.NONE}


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
            return {'sec': ns // NS_PER_S, 'nsec': ns % NS_PER_S}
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
        ns = _integer(where, f'{kind}.sec', value['sec']) * NS_PER_S + _integer(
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


def parse_qos_yaml(text: str, *, where: str = QOS_KEY) -> tuple[OfferedQos, ...]:
    """Read ``offered_qos_profiles`` (a YAML string or list), keeping the recorded values."""
    try:
        items = yaml.safe_load(text) if isinstance(text, str) else text
    except yaml.YAMLError as exc:
        raise RecorderError(f'{where}: not YAML: {one_line(exc)}') from None
    if items is None:
        return ()
    if not isinstance(items, list):
        raise RecorderError(f'{where}: expected a list of QoS profiles, got {items!r}')
    return tuple(offered_qos(item, where=where, resolve=False) for item in items)


# --- metadata.yaml ----------------------------------------------------------------------

# libyaml's emitter where PyYAML has it (its wheels do): about five times the pure emitter's
# speed, and the same bytes. A split writes three of these documents on the writer thread.
class _Dumper(getattr(yaml, 'CSafeDumper', yaml.SafeDumper)):  # type: ignore[misc]
    """Block layout, with ``""`` for an empty string and ``~`` for null, as yaml-cpp."""


def _represent_str(dumper: yaml.SafeDumper, value: str) -> yaml.ScalarNode:
    if value == '':
        return dumper.represent_scalar('tag:yaml.org,2002:str', '', style='"')
    return dumper.represent_str(value)


def _represent_none(dumper: yaml.SafeDumper, value: None) -> yaml.ScalarNode:
    return dumper.represent_scalar('tag:yaml.org,2002:null', '~')


_Dumper.add_representer(str, _represent_str)
_Dumper.add_representer(type(None), _represent_none)


def dump_yaml(data: Any) -> str:
    """YAML in block layout, keys in the given order, as rosbag2 reads it."""
    text: str = yaml.dump(data, Dumper=_Dumper, default_flow_style=False, sort_keys=False,
                          allow_unicode=True, width=2**30)
    return text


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
                QOS_KEY: [q.as_dict() for q in t.offered_qos],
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


def bag_name(directory: str | os.PathLike[str]) -> str:
    """The name a bag's files take: its directory's own name (``'bag'`` for ``/``)."""
    return Path(os.path.abspath(directory)).name or 'bag'


def split_file_name(name: str, index: int) -> str:
    """rosbag2's name of file ``index`` of the bag ``name``: ``<name>_<index>.mcap``."""
    return f'{name}_{index}.{STORAGE_IDENTIFIER}'


def split_index(file_name: str, name: str) -> int | None:
    """The n of a file named ``<name>_<n>.mcap`` (:func:`split_file_name`); None if not so."""
    prefix, suffix = f'{name}_', f'.{STORAGE_IDENTIFIER}'
    if not (file_name.startswith(prefix) and file_name.endswith(suffix)):
        return None
    digits = file_name[len(prefix):len(file_name) - len(suffix)]
    if not (digits.isascii() and digits.isdigit()) or str(int(digits)) != digits:
        return None
    return int(digits)


def split_order(paths: Iterable[Path], name: str) -> list[Path]:
    """``paths`` in split order: ``<name>_<n>.mcap`` by n, then files not so named, by name.

    The order rosbag2 wrote a split bag's files in (:func:`split_index`), which sorting the
    names is not: ``<name>_10.mcap`` would come before ``<name>_2.mcap``.
    """
    def key(path: Path) -> tuple[bool, int, str]:
        index = split_index(path.name, name)
        return (index is None, index or 0, path.name)
    return sorted(paths, key=key)


class BagInfo(NamedTuple):
    """What a bag's ``metadata.yaml`` says about its storage (see :func:`read_bag_info`)."""

    storage_identifier: str
    relative_file_paths: tuple[str, ...]


def read_bag_info(directory: Path) -> BagInfo | None:
    """Read the storage and file names of ``directory/metadata.yaml``; None if unreadable.

    A missing, unreadable or malformed file gives None: the caller then looks for the
    ``.mcap`` files itself, as rosbag2 cannot help either.
    """
    with contextlib.suppress(OSError, yaml.YAMLError, UnicodeDecodeError, TypeError,
                             KeyError, AttributeError):
        info = yaml.safe_load((directory / METADATA_FILE).read_text(encoding='utf-8'))
        info = info['rosbag2_bagfile_information']
        return BagInfo(str(info.get('storage_identifier', '') or ''),
                       tuple(str(name) for name in info['relative_file_paths']))
    return None


def compression_type(name: str) -> CompressionType:
    """The MCAP chunk compression called ``name`` ('zstd', 'lz4' or 'none')."""
    try:
        return _COMPRESSION[name]
    except KeyError:
        raise RecorderError(f'compression {name!r} is not one of '
                            f'{", ".join(_COMPRESSION)}') from None
