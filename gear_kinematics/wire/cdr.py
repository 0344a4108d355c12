"""CDR: the encapsulation header, the Fast DDS padding, and where each field of a payload is.

The node's payloads are little-endian plain CDR (XCDR1) behind the 4-byte encapsulation header
:data:`CDR_LE`, as rmw_fastrtps and rosbag2 write them, zero-padded to a multiple of 4 bytes
(:func:`dds_padded`): Fast DDS pads every payload so on its way to another process, so a raw
subscriber gets it padded and rosbag2 records it so. Readers (rosbags, mcap_ros2, rclpy) take up
to 3 such bytes. Alignment counts from the first byte after the header.

Decoding many payloads of one fixed-layout type (a JointState of seven joints, say) needs no
per-message decoder: :func:`cdr_layout` walks the first payload once and records the offset of
every field and the bytes that fix the layout (the encapsulation header, every sequence length,
every string). A :class:`BulkTemplate` built from it then checks, for all payloads of the same
length at once with numpy, that those bytes are identical, and reads the wanted values at their
offsets. A payload that does not match is left to a generic decoder (rosbags).

The walker follows rosbags' field definitions (``Typestore.fielddefs``) and its public
:class:`rosbags.interfaces.Nodetype`; it does not import rosbags' serializers.
"""

from __future__ import annotations

from collections.abc import Hashable, Mapping, Sequence
from dataclasses import dataclass
import struct
from typing import Any

import numpy as np
import numpy.typing as npt
from rosbags.interfaces import Nodetype

from gear_kinematics.errors import IrregularPayloadError

#: Little-endian numpy dtype of each ROS primitive (``bool``, ``byte`` and ``char`` as u1).
PRIMITIVE_DTYPES: Mapping[str, str] = {
    'bool': '<u1', 'byte': '<u1', 'char': '<u1', 'int8': '<i1', 'uint8': '<u1',
    'int16': '<i2', 'uint16': '<u2', 'int32': '<i4', 'uint32': '<u4', 'int64': '<i8',
    'uint64': '<u8', 'float32': '<f4', 'float64': '<f8'}
#: Encapsulation header: plain CDR, little endian, no options.
CDR_LE = b'\x00\x01\x00\x00'
#: Length of the encapsulation header that starts every payload.
HEADER_BYTES = 4
#: The representation identifier, the header's first two bytes: what says "little-endian CDR".
CDR_LE_ID = CDR_LE[:2]

_U32 = struct.Struct('<I')


def dds_padded(data: bytes | bytearray | memoryview) -> bytes:
    """``data`` zero-padded to a multiple of 4 bytes: a payload as Fast DDS sends it."""
    return bytes(data) + bytes(-len(data) % 4)


@dataclass(frozen=True)
class CdrLayout:
    """Where the fields of one little-endian CDR payload are.

    Attributes
    ----------
    fields : Mapping[tuple, tuple[int, str, int]]
        Field path (names and sequence indices, e.g. ``('points', 0, 'transforms', 3,
        'translation', 'x')``) -> (byte offset in the payload, numpy dtype, element count).
        A primitive array or sequence is one entry, its elements contiguous.
    strings : Mapping[tuple, str]
        Field path -> value of every string.
    layout_bytes : numpy.ndarray of intp, shape (K,)
        Offsets of the bytes that fix the layout: the encapsulation header, every sequence
        length and every string (length and characters). Another payload of the same length
        with these bytes equal has every field at the same offset, and the same strings.
    end : int
        Where the content ends; bytes beyond are padding.
    """

    fields: Mapping[tuple[Any, ...], tuple[int, str, int]]
    strings: Mapping[tuple[Any, ...], str]
    layout_bytes: npt.NDArray[np.intp]
    end: int

    def names(self, key: str) -> list[str]:
        """The strings of the string sequence ``key`` (e.g. JointState's ``name``), in order."""
        out: list[str] = []
        while (key, len(out)) in self.strings:
            out.append(self.strings[(key, len(out))])
        return out


def cdr_layout(fielddefs: Mapping[str, Any], type_name: str, data: bytes) -> CdrLayout:
    """Walk one CDR payload of ``type_name`` and record where each field is.

    Parameters
    ----------
    fielddefs : Mapping
        rosbags' ``Typestore.fielddefs``: type name -> (constants, fields).
    type_name : str
        ``pkg/msg/Type`` of the payload.
    data : bytes
        The payload, starting with its 4-byte encapsulation header (little-endian only).

    Raises
    ------
    IrregularPayloadError
        If the payload is not little-endian CDR, is cut short, or uses a type or field kind
        this walker does not lay out (the caller decodes it generically instead).
    """
    if len(data) < HEADER_BYTES or data[:2] != CDR_LE_ID:
        raise IrregularPayloadError('not little-endian CDR')
    fields: dict[tuple[Any, ...], tuple[int, str, int]] = {}
    strings: dict[tuple[Any, ...], str] = {}
    layout = list(range(HEADER_BYTES))
    size = len(data)
    pos = HEADER_BYTES

    def align(n: int) -> None:
        nonlocal pos
        pos = HEADER_BYTES + -(-(pos - HEADER_BYTES) // n) * n

    def need(n: int) -> None:
        if pos + n > size:
            raise IrregularPayloadError('payload cut short')

    def read_u32() -> int:
        nonlocal pos
        align(4)
        need(4)
        (value,) = _U32.unpack_from(data, pos)
        layout.extend(range(pos, pos + 4))
        pos += 4
        return int(value)

    def primitive(base: str, count: int, path: tuple[Any, ...]) -> None:
        nonlocal pos
        dtype = PRIMITIVE_DTYPES.get(base)
        if dtype is None:
            raise IrregularPayloadError(f'field type {base!r}')
        width = int(dtype[-1])
        if count:
            align(width)
            need(width * count)
        fields[path] = (pos, dtype, count)
        pos += width * count

    def string(path: tuple[Any, ...]) -> None:
        nonlocal pos
        length = read_u32()
        need(length)
        layout.extend(range(pos, pos + length))
        try:
            strings[path] = data[pos:pos + max(length - 1, 0)].decode('utf-8')
        except UnicodeDecodeError:
            raise IrregularPayloadError('a string is not UTF-8') from None
        pos += length

    def elements(desc: Any, count: int, path: tuple[Any, ...]) -> None:
        node, arg = desc
        if node == Nodetype.BASE and arg[0] != 'string':
            primitive(arg[0], count, path)
            return
        if count > size - pos:
            raise IrregularPayloadError('sequence longer than the payload')
        for i in range(count):
            one(desc, path + (i,))

    def one(desc: Any, path: tuple[Any, ...]) -> None:
        node, arg = desc
        if node == Nodetype.BASE:
            if arg[0] == 'string':
                string(path)
            else:
                primitive(arg[0], 1, path)
        elif node == Nodetype.NAME:
            struct_fields(arg, path)
        elif node == Nodetype.ARRAY:
            elements(arg[0], int(arg[1]), path)
        elif node == Nodetype.SEQUENCE:
            elements(arg[0], read_u32(), path)
        else:
            raise IrregularPayloadError(f'field kind {node!r}')

    def struct_fields(name: str, path: tuple[Any, ...]) -> None:
        definition = fielddefs.get(name)
        if definition is None:
            raise IrregularPayloadError(f'type {name} is not defined')
        for field_name, desc in definition[1]:
            one(desc, path + (field_name,))

    struct_fields(type_name, ())
    return CdrLayout(fields, strings, np.array(layout, dtype=np.intp), pos)


class BulkTemplate:
    """Reads values at fixed offsets from every payload that shares a template's layout.

    Parameters
    ----------
    layout : CdrLayout
        The layout of ``data``.
    data : bytes
        The template payload; others match it if their :attr:`CdrLayout.layout_bytes` are
        equal to its own (and they have its length: the caller groups payloads by length).
    values : sequence of (key, offset, dtype)
        What to read: a key of the caller's choosing, the byte offset and the numpy dtype.
    """

    def __init__(self, layout: CdrLayout, data: bytes,
                 values: Sequence[tuple[Hashable, int, str]]) -> None:
        gather: list[npt.NDArray[np.intp]] = []
        self._slices: list[tuple[str, slice, list[Hashable]]] = []
        at = 0
        for dtype in sorted({dtype for _, _, dtype in values}):
            entries = [(key, offset) for key, offset, d in values if d == dtype]
            width = int(dtype[-1])
            for _, offset in entries:
                gather.append(np.arange(offset, offset + width, dtype=np.intp))
            span = slice(at, at + width * len(entries))
            self._slices.append((dtype, span, [key for key, _ in entries]))
            at = span.stop
        gather.append(layout.layout_bytes)
        self._gather = np.concatenate(gather).astype(np.intp)
        self._n_layout = int(layout.layout_bytes.size)
        self._expected = np.frombuffer(data, np.uint8)[layout.layout_bytes]
        self.size = len(data)

    def read(self, buffer: npt.NDArray[np.uint8], starts: npt.NDArray[np.intp]
             ) -> tuple[npt.NDArray[np.bool_], dict[Hashable, npt.NDArray[Any]]]:
        """Match and read the payloads starting at ``starts`` (offsets into ``buffer``).

        Returns
        -------
        match : numpy.ndarray of bool, shape (N,)
            Which payloads have the template's layout.
        values : dict
            key -> the values of the matching payloads, shape (count of match,).
        """
        gathered = buffer[starts[:, None] + self._gather[None, :]]
        layout = gathered[:, gathered.shape[1] - self._n_layout:]
        match: npt.NDArray[np.bool_] = np.all(layout == self._expected, axis=1)
        values: dict[Hashable, npt.NDArray[Any]] = {}
        if not np.any(match):
            return match, values
        rows = gathered[match]
        for dtype, span, keys in self._slices:
            block = np.ascontiguousarray(rows[:, span]).view(dtype)
            for k, key in enumerate(keys):
                values[key] = block[:, k]
        return match, values
