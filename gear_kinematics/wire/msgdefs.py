"""Message types: their names, complete definitions, RIHS01 hashes and rosbags type stores.

The node's recordings name every type ``pkg/msg/Type`` and carry, as the schema of each
channel, the complete ``ros2msg`` definition rosbag2 Jazzy writes: the type's ``.msg`` text,
then each dependency after a line of 80 ``=`` and a line ``MSG: pkg/Type``
(rosbag2_cpp's LocalMessageDefinitionSource, reproduced to the byte, dependencies depth first
in sorted order). :func:`typestore` is the one place a rosbags type store is built, from such
definitions: the recorder's (the installed ``.msg`` files) and the offline reader's (a bag's
own schemas). No ROS import: the interfaces are found through the ament index, else under
``sys.prefix``.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
import contextlib
import functools
import json
from pathlib import Path
import re
import sys
from typing import TYPE_CHECKING

from gear_kinematics.errors import RecorderError

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

#: The types of the node's topics (:mod:`gear_kinematics.wire.topics`).
FLOAT64 = 'std_msgs/msg/Float64'
STRING = 'std_msgs/msg/String'
BOOL = 'std_msgs/msg/Bool'
JOINT_STATE = 'sensor_msgs/msg/JointState'
MULTI_DOF_JOINT_TRAJECTORY = 'trajectory_msgs/msg/MultiDOFJointTrajectory'
MARKER_ARRAY = 'visualization_msgs/msg/MarkerArray'
DIAGNOSTIC_ARRAY = 'diagnostic_msgs/msg/DiagnosticArray'
WRENCH_STAMPED = 'geometry_msgs/msg/WrenchStamped'

_DELIMITER = '=' * 80 + '\n'
_MAX_DEPTH = 50  # ROSBAG2_CPP_LOCAL_MESSAGE_DEFINITION_SOURCE_MAX_RECURSION_DEPTH
# rosbag2_cpp's MSG_FIELD_TYPE_REGEX and PRIMITIVE_TYPES: what counts as a dependency.
_FIELD_TYPE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
_PRIMITIVES = frozenset({
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16', 'int32',
    'uint32', 'int64', 'uint64', 'string'})
_ROS_NAME = '[a-zA-Z][a-zA-Z0-9_]*'
_TYPE_NAME = re.compile(f'^({_ROS_NAME})/(?:msg/)?({_ROS_NAME})$')


def split_type(type_name: str) -> tuple[str, str]:
    """``(package, Type)`` of ``pkg/msg/Type`` or ``pkg/Type``; RecorderError otherwise."""
    match = _TYPE_NAME.match(type_name)
    if match is None:
        raise RecorderError(f'message type {type_name!r} is not of the form pkg/msg/Type')
    return match.group(1), match.group(2)


def full_type_name(name: str) -> str:
    """``pkg/msg/Type`` whether ``name`` spells it so or ``pkg/Type`` (as schemas may)."""
    parts = name.split('/')
    return f'{parts[0]}/msg/{parts[1]}' if len(parts) == 2 else name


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
    package, name = split_type(type_name)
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

    Raises
    ------
    RecorderError
        If the type or one of its dependencies is not installed.
    """
    seen: set[str] = set()

    def with_dependencies(name: str, depth: int) -> str:
        if depth <= 0:
            raise RecorderError(f'message type {type_name}: dependencies nest too deeply')
        # Bytes, not text mode: rosbag2 copies the file as it is, line endings included.
        text = interface_file(name, '.msg').read_bytes().decode('utf-8')
        parts = [text]
        for dependency in _dependencies(text, split_type(name)[0]):
            if dependency not in seen:
                seen.add(dependency)
                parts.append(f'\n{_DELIMITER}MSG: {dependency}\n')
                parts.append(with_dependencies(dependency, depth - 1))
        return ''.join(parts)

    return with_dependencies(type_name, _MAX_DEPTH)


def typestore(definitions: Mapping[str, str]) -> Typestore:
    """A rosbags type store of exactly these types, from their complete definitions.

    Parameters
    ----------
    definitions : Mapping[str, str]
        ``pkg/msg/Type`` -> its ``ros2msg`` definition with dependencies (a bag's schema
        data, or :func:`message_definition`).

    Raises
    ------
    Exception
        rosbags' own errors for a definition it cannot parse.
    """
    from rosbags.typesys import get_types_from_msg, get_typestore, Stores

    store = get_typestore(Stores.EMPTY)
    for name, text in definitions.items():
        store.register(get_types_from_msg(text, name))
    return store


def installed_typestore(type_names: Iterable[str]) -> Typestore:
    """:func:`typestore` of the installed definitions of ``type_names``."""
    return typestore({name: message_definition(name) for name in type_names})


def jazzy_typestore() -> Typestore:
    """The ROS 2 Jazzy types rosbags ships: for a bag whose schemas carry no definition."""
    from rosbags.typesys import get_typestore, Stores

    return get_typestore(Stores.ROS2_JAZZY)


@functools.cache
def type_hash(type_name: str) -> str:
    """The RIHS01 type hash of ``type_name`` (``pkg/msg/Type``), as rosidl generated it.

    ``'RIHS01_<64 hex digits>'``, read from the installed ``Type.json`` or, if there is none,
    computed by rosbags from :func:`message_definition`.
    """
    package, name = split_type(type_name)
    full_name = f'{package}/msg/{name}'
    with contextlib.suppress(RecorderError, OSError, ValueError, KeyError, TypeError):
        description = json.loads(interface_file(full_name, '.json').read_bytes())
        for entry in description['type_hashes']:
            if entry['type_name'] == full_name:
                return str(entry['hash_string'])
    return str(installed_typestore([full_name]).hash_rihs01(full_name))
