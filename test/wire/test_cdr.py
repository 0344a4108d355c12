"""wire/cdr: the layout walker and bulk templates, checked against rosbags' own serializer.

Every payload here is made by rosbags (an implementation that shares no code with the walker);
the offsets the walker finds must hold the values rosbags wrote there, and a bulk read must
give back exactly the values of each payload.
"""

from __future__ import annotations

import struct
from typing import Any

import numpy as np
import pytest
from rosbags_messages import cdr, joint_state_msg, joints_msg, STORE, T

import gear_kinematics as gk
from gear_kinematics.errors import IrregularPayloadError
from gear_kinematics.wire.cdr import BulkTemplate, cdr_layout, PRIMITIVE_DTYPES
from gear_kinematics.wire.msgdefs import FLOAT64, JOINT_STATE, MULTI_DOF_JOINT_TRAJECTORY
from gear_kinematics.wire.si import JOINT_NAMES, state_si

GEOMETRY = gk.load_geometry()


def joint_state(ns: int, positions: list[float], velocities: list[float],
                frame_id: str = 'gear_base') -> bytes:
    return cdr(joint_state_msg(ns, positions, velocities, frame_id=frame_id), JOINT_STATE)


def trajectory(ns: int, positions_m: list[list[float]]) -> bytes:
    return cdr(joints_msg(ns, positions_m), MULTI_DOF_JOINT_TRAJECTORY)


def station(s_mm: float) -> Any:
    """The node's SI state at one length (Table 2 geometry)."""
    return state_si(gk.solve(GEOMETRY, s_mm, GEOMETRY.rate_mm_s, 0.0))


def test_layout_of_a_joint_state_holds_rosbags_values() -> None:
    """Offsets found by the walker hold the values rosbags serialized there (CDR alignment)."""
    state = station(GEOMETRY.s0_mm + 50.0)
    data = joint_state(1_700_000_000_000_000_123, state.joint_position, state.joint_velocity)
    layout = cdr_layout(STORE.fielddefs, JOINT_STATE, data)
    # Encapsulation 4 bytes, then the stamp's sec and nanosec, then frame_id: 4 + 10 bytes.
    assert layout.fields[('header', 'stamp', 'sec')] == (4, '<i4', 1)
    assert layout.fields[('header', 'stamp', 'nanosec')] == (8, '<u4', 1)
    assert layout.strings[('header', 'frame_id')] == 'gear_base'
    assert layout.names('name') == list(JOINT_NAMES)
    offset, dtype, count = layout.fields[('position',)]
    assert count == 7 and (offset - 4) % 8 == 0     # float64[] aligned to 8 from the body
    assert np.frombuffer(data, dtype, count, offset).tolist() == state.joint_position
    offset, dtype, count = layout.fields[('velocity',)]
    assert np.frombuffer(data, dtype, count, offset).tolist() == state.joint_velocity
    assert layout.fields[('effort',)][2] == 0 and layout.end == len(data)


def test_layout_of_float64_and_trajectory() -> None:
    """Float64's value follows the header; each joint's translation where rosbags put it."""
    data = bytes(STORE.serialize_cdr(T[FLOAT64](data=0.5), FLOAT64))
    assert cdr_layout(STORE.fielddefs, FLOAT64, data).fields[('data',)] == (4, '<f8', 1)
    state = station(GEOMETRY.s0_mm + 120.0)
    data = trajectory(0, state.position_m)
    layout = cdr_layout(STORE.fielddefs, MULTI_DOF_JOINT_TRAJECTORY, data)
    assert layout.names('joint_names') == list(gk.MOBILE_JOINTS)
    for i, (x, y) in enumerate(state.position_m):
        base = ('points', 0, 'transforms', i, 'translation')
        for axis, value in (('x', x), ('y', y)):
            offset, dtype, _ = layout.fields[base + (axis,)]
            assert np.frombuffer(data, dtype, 1, offset)[0] == value


@pytest.mark.parametrize('payload', [
    b'\x00\x00\x00\x00' + struct.pack('>d', 0.5),   # CDR_BE: laid out by no template
    b'\x00\x01',                                     # shorter than the header
])
def test_irregular_payloads_are_refused(payload: bytes) -> None:
    """Big-endian or cut payloads raise IrregularPayloadError (decoded generically instead)."""
    with pytest.raises(IrregularPayloadError):
        cdr_layout(STORE.fielddefs, FLOAT64, payload)


def test_cut_payload_and_unknown_type_are_refused() -> None:
    """A payload cut inside its sequences, or a type without definition, is not laid out."""
    state = station(GEOMETRY.s0_mm)
    data = trajectory(0, state.position_m)
    with pytest.raises(IrregularPayloadError, match='cut short|longer than'):
        cdr_layout(STORE.fielddefs, MULTI_DOF_JOINT_TRAJECTORY, data[:200])
    with pytest.raises(IrregularPayloadError, match='not defined'):
        cdr_layout(STORE.fielddefs, 'nope_msgs/msg/X', data)


def test_bulk_template_reads_every_matching_payload_and_only_those() -> None:
    """Many JointStates of one layout read at once; another frame_id of the same length fails.

    The bulk values equal those rosbags serialized, payload for payload.
    """
    lengths = GEOMETRY.s_at(np.linspace(0.0, 8.0, 25))
    states = [station(float(s)) for s in lengths]
    payloads = [joint_state(1_700_000_000_000_000_000 + 10_000_000 * k, st.joint_position,
                            st.joint_velocity, 'gear_bas2' if k == 7 else 'gear_base')
                for k, st in enumerate(states)]
    assert len({len(p) for p in payloads}) == 1          # one length: one candidate template
    layout = cdr_layout(STORE.fielddefs, JOINT_STATE, payloads[0])
    position = layout.fields[('position',)][0]
    values = [(('position', j), position + 8 * j, '<f8') for j in range(7)]
    values.append((('sec', 0), layout.fields[('header', 'stamp', 'sec')][0], '<i4'))
    template = BulkTemplate(layout, payloads[0], values)
    buffer = np.frombuffer(b''.join(payloads), np.uint8)
    starts = np.arange(len(payloads), dtype=np.intp) * len(payloads[0])
    match, read = template.read(buffer, starts)
    assert match.tolist() == [k != 7 for k in range(len(payloads))]
    kept = [st for k, st in enumerate(states) if k != 7]
    for j in range(7):
        assert read[('position', j)].tolist() == [st.joint_position[j] for st in kept]
    assert read[('sec', 0)].tolist() == [1_700_000_000] * len(kept)


def test_primitive_dtypes_are_little_endian_and_sized() -> None:
    """Every ROS primitive but string has a little-endian dtype of its CDR width."""
    widths = {'bool': 1, 'byte': 1, 'char': 1, 'int8': 1, 'uint8': 1, 'int16': 2, 'uint16': 2,
              'int32': 4, 'uint32': 4, 'int64': 8, 'uint64': 8, 'float32': 4, 'float64': 8}
    assert set(PRIMITIVE_DTYPES) == set(widths)
    for name, dtype in PRIMITIVE_DTYPES.items():
        assert np.dtype(dtype).itemsize == widths[name] and dtype[0] == '<'
