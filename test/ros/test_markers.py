"""The RViz markers (mechanism/markers, gear_kinematics.ros.markers), without a ROS graph.

The bytes are read back by rosbags' own Jazzy typestore (not the node's serializer) field by
field: ids, namespaces, types, the presentation table's colours and sizes, every joint where
the kinematics puts it (Section 2.1; the fixed joints of Table 2 in m), one stamp for all.
The message objects are built once per frame_id and only their numbers change per update, so
an update must give the bytes a fresh build would.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest
from rosbags.typesys import get_typestore, Stores

import gear_kinematics as gk
from gear_kinematics.model.topology import ALL_JOINTS, FIXED_JOINTS, LINKS, MOBILE_JOINTS
from gear_kinematics.presentation import (
    GROUP_COLORS,
    JOINT_DIAMETER_M,
    LABEL_COLOR,
    LABEL_HEIGHT_M,
    LABEL_Z_M,
    LINK_WIDTH_M,
    MARKER_JOINT_COLOR,
    MARKER_LINK_COLOR,
)
from gear_kinematics.ros.markers import MechanismMarkers
from gear_kinematics.wire.si import state_si, StateSI

GEOMETRY = gk.load_geometry()
STORE = get_typestore(Stores.ROS2_JAZZY)
MARKER_ARRAY = 'visualization_msgs/msg/MarkerArray'
LINE_LIST, SPHERE_LIST, TEXT_VIEW_FACING = 5, 7, 9    # visualization_msgs/Marker
STAMP_NS = 1_765_000_000_000_000_042


def _state(fraction: float) -> StateSI:
    g = GEOMETRY
    return state_si(gk.solve(g, g.s0_mm + fraction * (g.s_end_mm - g.s0_mm), g.rate_mm_s))


def _where_m(geometry: gk.Geometry, state: StateSI) -> dict[str, tuple[float, float]]:
    """Every joint in m: Table 2's fixed joints, the state's mobile ones (x, y interleaved)."""
    where = {name: (xy[0] * 1e-3, xy[1] * 1e-3) for name, xy in
             zip(FIXED_JOINTS, (geometry.A_mm, geometry.C_mm, geometry.G_mm), strict=True)}
    xy = state.position_xy_m
    for i, name in enumerate(MOBILE_JOINTS):
        where[name] = (xy[2 * i], xy[2 * i + 1])
    return where


def _rgba(color: Any) -> tuple[float, float, float, float]:
    return (color.r, color.g, color.b, color.a)


def _f32(rgba: tuple[float, ...]) -> tuple[float, ...]:
    """A colour as CDR carries it (float32)."""
    return tuple(float(np.float32(c)) for c in rgba)


def _check(data: bytes, frame_id: str, stamp_ns: int, where: dict[str, tuple[float, float]]
           ) -> None:
    """``data`` is the mechanism's MarkerArray at ``where``, field by field (rosbags' read)."""
    assert data[:4] == b'\x00\x01\x00\x00' and len(data) % 4 == 0
    msg = STORE.deserialize_cdr(data, MARKER_ARRAY)
    markers = msg.markers
    assert [(m.ns, m.id, m.type) for m in markers] == [
        ('links', 0, LINE_LIST), ('joints', 1, SPHERE_LIST)] + [
        ('labels', 2 + i, TEXT_VIEW_FACING) for i in range(len(ALL_JOINTS))]
    for m in markers:
        assert m.header.frame_id == frame_id
        assert m.header.stamp.sec * 10**9 + m.header.stamp.nanosec == stamp_ns
        assert m.action == 0 and not m.frame_locked and not m.mesh_use_embedded_materials
        assert (m.lifetime.sec, m.lifetime.nanosec) == (0, 0)               # forever
        o = m.pose.orientation
        assert (o.x, o.y, o.z, o.w) == (0.0, 0.0, 0.0, 1.0)
        assert m.texture_resource == m.mesh_resource == m.mesh_file.filename == ''
        assert m.texture.header.frame_id == m.texture.format == ''
        assert (m.texture.header.stamp.sec, m.texture.header.stamp.nanosec) == (0, 0)
        assert m.texture.data.size == m.mesh_file.data.size == len(m.uv_coordinates) == 0
    links, joints, labels = markers[0], markers[1], markers[2:]
    ends = [name for link in LINKS for name in (link.a, link.b)]
    assert [(p.x, p.y, p.z) for p in links.points] == [(*where[n], 0.0) for n in ends]
    assert [_rgba(c) for c in links.colors] == [_f32(GROUP_COLORS[link.group])
                                                for link in LINKS for _ in (link.a, link.b)]
    assert _rgba(links.color) == _f32(MARKER_LINK_COLOR)
    assert (links.scale.x, links.scale.y, links.scale.z) == (LINK_WIDTH_M, 0.0, 0.0)
    assert links.text == '' and links.pose.position.x == links.pose.position.y == 0.0
    assert [(p.x, p.y, p.z) for p in joints.points] == [(*where[n], 0.0) for n in ALL_JOINTS]
    assert joints.colors == [] and _rgba(joints.color) == _f32(MARKER_JOINT_COLOR)
    assert (joints.scale.x, joints.scale.y, joints.scale.z) == (JOINT_DIAMETER_M,) * 3
    for label, name in zip(labels, ALL_JOINTS, strict=True):
        p = label.pose.position
        assert (p.x, p.y, p.z) == (*where[name], LABEL_Z_M)
        assert label.text == name and label.points == [] and label.colors == []
        assert _rgba(label.color) == _f32(LABEL_COLOR)
        assert (label.scale.x, label.scale.y, label.scale.z) == (0.0, 0.0, LABEL_HEIGHT_M)
    # The bytes are exactly rosbags' CDR of what they hold, padded to 4 (Fast DDS's rule).
    again = bytes(STORE.serialize_cdr(msg, MARKER_ARRAY))
    assert data == again + bytes(-len(again) % 4)


@pytest.mark.parametrize('frame_id', ['gear_base', '', 'map', 'b\u00e2se/x'])
def test_markers_read_back_field_by_field(frame_id):
    """Every field of the array as rosbags reads it: the topology, the table, the state."""
    markers = MechanismMarkers(GEOMETRY, frame_id)
    assert markers.frame_id == frame_id
    for fraction in (0.0, 0.37, 1.0):
        state = _state(fraction)
        _check(markers.encode(STAMP_NS, state), frame_id, STAMP_NS,
               _where_m(GEOMETRY, state))


def test_an_update_gives_the_bytes_of_a_fresh_build():
    """Encoding after other samples, or after a frame_id change, equals a new object's bytes."""
    kept = MechanismMarkers(GEOMETRY, 'gear_base')
    for k, fraction in enumerate((0.1, 0.9, 0.5)):
        state = _state(fraction)
        stamp = STAMP_NS + k * 100_000_000
        assert kept.encode(stamp, state) == MechanismMarkers(GEOMETRY, 'gear_base').encode(
            stamp, state)
    kept.frame_id = 'gear_2/base'
    state = _state(0.25)
    data = kept.encode(1, state)
    assert kept.frame_id == 'gear_2/base'
    assert data == MechanismMarkers(GEOMETRY, 'gear_2/base').encode(1, state)
    _check(data, 'gear_2/base', 1, _where_m(GEOMETRY, state))


def test_fixed_joints_follow_the_geometry():
    """Another geometry's fixed joints A, C, G (mm) appear in m, the mobile ones unchanged."""
    moved = dataclasses.replace(GEOMETRY, A_mm=(1.5, -2.25), C_mm=(0.1, 0.2),
                                G_mm=(-1000.0, 330.0))
    state = _state(0.5)
    data = MechanismMarkers(moved, 'gear_base').encode(STAMP_NS, state)
    where = _where_m(moved, state)
    assert where['A'] == pytest.approx((1.5e-3, -2.25e-3), abs=1e-18)
    _check(data, 'gear_base', STAMP_NS, where)
