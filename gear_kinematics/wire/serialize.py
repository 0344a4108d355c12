"""CDR of message objects, by rosbags' serializer: every message that is not per-sample.

The recorder serializes here for callers without bytes, and the node its messages off the
per-sample path (strings, diagnostics, markers), padded by :func:`~gear_kinematics.wire.cdr.
dds_padded` (:func:`publishable`). Only the per-sample messages have templates of their own
(:mod:`gear_kinematics.wire.encode`).

rosbags' serializer reads fields by attribute, so most rclpy messages (or any objects with the
same attributes) pass as they are. A type is copied into rosbags' dataclass only when a field
needs converting: primitive arrays and sequences (rclpy: ``array.array`` or lists; rosbags:
numpy), ``byte`` (rclpy: bytes of length one; rosbags: a signed char), and a field the object
does not carry but rosbags' dataclass gives a default (the member rosbags adds to an empty
message). The bytes are exactly as long as the content defines (``rclpy.serialization`` in the
Jazzy wheels returns the rmw's size *estimate*, 4 bytes too long for a JointState with an
empty sequence).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
import dataclasses
import functools
import operator
from typing import Any, NamedTuple, TYPE_CHECKING

import numpy as np
import numpy.typing as npt
from rosbags.interfaces import Nodetype

from gear_kinematics.wire import msgdefs
from gear_kinematics.wire.cdr import dds_padded, PRIMITIVE_DTYPES
from gear_kinematics.wire.msgdefs import installed_typestore
from gear_kinematics.wire.si import split_stamp

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

_RAW = (bytes, bytearray, memoryview)


def _signed_byte(value: Any) -> int:
    number = value[0] if isinstance(value, (bytes, bytearray)) else int(value)
    return number - 256 if number > 127 else number


def _to_array(base: str) -> Callable[[Any], npt.NDArray[Any]]:
    dtype = np.dtype(PRIMITIVE_DTYPES[base])

    def convert(value: Any) -> npt.NDArray[Any]:
        if isinstance(value, _RAW):
            return np.frombuffer(value, dtype)
        if isinstance(value, list) and value and isinstance(value[0], bytes):
            return np.frombuffer(b''.join(value), dtype)  # rclpy's byte[]
        return np.ascontiguousarray(value, dtype)  # rclpy's array.array, numpy, or a list

    return convert


def _then(read: Callable[[Any], Any], convert: Callable[[Any], Any]) -> Callable[[Any], Any]:
    return lambda message: convert(read(message))


def _with_default(name: str, default: Any) -> Callable[[Any], Any]:
    return lambda message: getattr(message, name, default)


class ObjectSerializer:
    """Serializes message objects of the given types to CDR.

    Parameters
    ----------
    type_names : iterable of str
        ``pkg/msg/Type`` of every type to serialize; their ``.msg`` files must be installed
        (the definitions are those the recorder writes as schemas).

    Examples
    --------
    >>> serializer = ObjectSerializer(['std_msgs/msg/Float64'])    # doctest: +SKIP
    >>> serializer.serialize(Float64(data=0.5), 'std_msgs/msg/Float64')
    """

    def __init__(self, type_names: Iterable[str]) -> None:
        self._store: Typestore = installed_typestore(list(dict.fromkeys(type_names)))
        for name in list(self._store.fielddefs):
            self._store.get_msgdef(name)  # generate the code now, not on a first message
        self._adapters: dict[str, Callable[[Any], Any] | None] = {}

    def serialize(self, message: Any, type_name: str) -> bytes:
        """The CDR of ``message`` (an object with the fields of ``type_name``).

        Raises
        ------
        Exception
            rosbags' or the adapter's own errors for an object that is not of the type.
        """
        adapt = self.adapter(type_name)
        if adapt is not None:
            message = adapt(message)
        return bytes(self._store.serialize_cdr(message, type_name))

    def serialize_native(self, message: Any, type_name: str) -> bytes:
        """The CDR of ``message``, an instance of rosbags' own class (:attr:`types`)."""
        return bytes(self._store.serialize_cdr(message, type_name))

    @property
    def fielddefs(self) -> Any:
        """The rosbags field definitions of the store's types (the layout walker reads them)."""
        return self._store.fielddefs

    @property
    def types(self) -> Any:
        """The rosbags message classes of the store, by ``pkg/msg/Type``."""
        return self._store.types

    def adapter(self, type_name: str) -> Callable[[Any], Any] | None:
        """The converter of ``type_name``'s objects, or None if they serialize as they are."""
        if type_name in self._adapters:
            return self._adapters[type_name]
        cls = self._store.types[type_name]
        fields: Any = cls  # rosbags' message classes are dataclasses
        defaults = {f.name: f.default for f in dataclasses.fields(fields)
                    if f.default is not dataclasses.MISSING}
        getters: list[Callable[[Any], Any]] = []
        needed = False
        for name, desc in self._store.fielddefs[type_name][1]:
            if name in defaults:
                getters.append(_with_default(name, defaults[name]))
                needed = True
                continue
            read = operator.attrgetter(name)
            convert = self._field(desc)
            if convert is None:
                getters.append(read)
            else:
                getters.append(_then(read, convert))
                needed = True
        adapter = None
        if needed:
            def adapter(message: Any) -> Any:
                return cls(*[get(message) for get in getters])

        self._adapters[type_name] = adapter
        return adapter

    def _field(self, desc: Any) -> Callable[[Any], Any] | None:
        kind = desc[0]
        if kind == Nodetype.BASE:
            return _signed_byte if desc[1][0] == 'byte' else None
        if kind == Nodetype.NAME:
            return self.adapter(desc[1])
        (item_kind, item), _count = desc[1]
        if item_kind == Nodetype.BASE:
            return None if item[0] == 'string' else _to_array(item[0])
        inner = self.adapter(item)
        if inner is None:
            return None
        return lambda items: [inner(x) for x in items]


# --- the node's messages off the per-sample path ------------------------------------------

class DiagnosticStatusData(NamedTuple):
    """The fields of one diagnostic_msgs/DiagnosticStatus (``level``: 0 OK ... 3 STALE)."""

    level: int
    name: str
    message: str
    hardware_id: str
    values: tuple[tuple[str, str], ...]


@functools.cache
def node_serializer() -> ObjectSerializer:
    """The serializer of the node's messages (built once): the per-sample ones' templates too."""
    return ObjectSerializer([msgdefs.STRING, msgdefs.DIAGNOSTIC_ARRAY, msgdefs.MARKER_ARRAY,
                             msgdefs.JOINT_STATE, msgdefs.MULTI_DOF_JOINT_TRAJECTORY,
                             msgdefs.WRENCH_STAMPED])


def publishable(message: Any, type_name: str) -> bytes:
    """The CDR of ``message`` (rosbags' class) as the node publishes and records it: padded."""
    return dds_padded(node_serializer().serialize_native(message, type_name))


def message_types() -> Any:
    """The rosbags message classes of :func:`node_serializer`'s types, by ``pkg/msg/Type``."""
    return node_serializer().types


def string_cdr(text: str) -> bytes:
    """std_msgs/msg/String."""
    return publishable(message_types()[msgdefs.STRING](data=text), msgdefs.STRING)


def diagnostic_array_cdr(stamp_ns: int, statuses: Sequence[DiagnosticStatusData],
                         frame_id: str = '') -> bytes:
    """diagnostic_msgs/msg/DiagnosticArray stamped ``stamp_ns`` (ns)."""
    types = message_types()
    key_value = types['diagnostic_msgs/msg/KeyValue']
    status = types['diagnostic_msgs/msg/DiagnosticStatus']
    array = types[msgdefs.DIAGNOSTIC_ARRAY](
        header=header(frame_id, stamp_ns),
        status=[status(level=s.level, name=s.name, message=s.message,
                       hardware_id=s.hardware_id,
                       values=[key_value(key=k, value=v) for k, v in s.values])
                for s in statuses])
    return publishable(array, msgdefs.DIAGNOSTIC_ARRAY)


def header(frame_id: str, stamp_ns: int) -> Any:
    """A std_msgs/Header (rosbags' class) in ``frame_id``, stamped ``stamp_ns`` (ns)."""
    types = message_types()
    sec, nanosec = split_stamp(stamp_ns)
    return types['std_msgs/msg/Header'](
        stamp=types['builtin_interfaces/msg/Time'](sec=sec, nanosec=nanosec), frame_id=frame_id)
