"""The RViz markers of the mechanism (mechanism/markers), from the one topology table.

Three kinds in one visualization_msgs/MarkerArray, their ids and namespaces fixed:
``links`` (id 0, a LINE_LIST of every link of :data:`~gear_kinematics.model.topology.LINKS`,
each vertex coloured by its link's group), ``joints`` (id 1, a SPHERE_LIST of
:data:`~gear_kinematics.model.topology.ALL_JOINTS`) and ``labels`` (ids 2 on, one
TEXT_VIEW_FACING per joint). Colours and sizes are those of :mod:`gear_kinematics.presentation`.

The message is rosbags' objects, built once per frame_id; an update sets the stamp and the
mobile joints' coordinates in them and serializes (:func:`~gear_kinematics.wire.serialize.
publishable`). No rclpy here: the node publishes the bytes.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from gear_kinematics.model.geometry import Geometry
from gear_kinematics.model.topology import ALL_JOINTS, LINKS, MOBILE_JOINTS
from gear_kinematics.presentation import (
    fixed_joints_m,
    GROUP_COLORS,
    JOINT_DIAMETER_M,
    LABEL_COLOR,
    LABEL_HEIGHT_M,
    LABEL_Z_M,
    LINK_WIDTH_M,
    MARKER_JOINT_COLOR,
    MARKER_LINK_COLOR,
    RGBA,
)
from gear_kinematics.wire.msgdefs import MARKER_ARRAY
from gear_kinematics.wire.serialize import header, message_types, publishable
from gear_kinematics.wire.si import split_stamp, StateSI


class MechanismMarkers:
    """The mechanism/markers message of one geometry, in one frame.

    Parameters
    ----------
    geometry : Geometry
        Gives the fixed joints (mm).
    frame_id : str
        The frame of every marker.
    """

    def __init__(self, geometry: Geometry, frame_id: str) -> None:
        self._fixed_m = fixed_joints_m(geometry)
        self.frame_id = frame_id

    @property
    def frame_id(self) -> str:
        """The frame of every marker."""
        return self._frame_id

    @frame_id.setter
    def frame_id(self, frame_id: str) -> None:
        self._frame_id = frame_id
        self._build(frame_id)

    def _build(self, frame_id: str) -> None:
        types = message_types()
        point, color = types['geometry_msgs/msg/Point'], types['std_msgs/msg/ColorRGBA']
        marker_type = types['visualization_msgs/msg/Marker']
        # One Point per joint, shared by the links' vertices and the joints' spheres (both in
        # the plane), and one per label (above it): an update sets each mobile joint's twice.
        joints = {name: point(x=0.0, y=0.0, z=0.0) for name in ALL_JOINTS}
        labels = {name: point(x=0.0, y=0.0, z=LABEL_Z_M) for name in ALL_JOINTS}
        for name, (x, y) in self._fixed_m.items():
            joints[name].x = labels[name].x = x
            joints[name].y = labels[name].y = y
        # Every marker's header is this one, so the stamp is set once per update.
        self._header = header(frame_id, 0)
        # The texture and the mesh are unused: left empty, their header unstamped.
        texture = types['sensor_msgs/msg/CompressedImage'](
            header=header('', 0), format='', data=np.empty(0, np.uint8))
        mesh = types['visualization_msgs/msg/MeshFile'](filename='', data=np.empty(0, np.uint8))

        def marker(ns: str, id_: int, kind: int, scale: tuple[float, float, float],
                   rgba: RGBA, *, position: Any = None, points: list[Any] | None = None,
                   colors: list[Any] | None = None, text: str = '') -> Any:
            return marker_type(
                header=self._header, ns=ns, id=id_, type=kind, action=marker_type.ADD,
                pose=types['geometry_msgs/msg/Pose'](
                    position=point(x=0.0, y=0.0, z=0.0) if position is None else position,
                    orientation=types['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0,
                                                                      w=1.0)),
                scale=types['geometry_msgs/msg/Vector3'](x=scale[0], y=scale[1], z=scale[2]),
                color=color(*rgba),
                lifetime=types['builtin_interfaces/msg/Duration'](sec=0, nanosec=0),  # forever
                frame_locked=False, points=points or [], colors=colors or [],
                texture_resource='', texture=texture, uv_coordinates=[], text=text,
                mesh_resource='', mesh_file=mesh, mesh_use_embedded_materials=False)

        ends = [name for link in LINKS for name in (link.a, link.b)]
        markers = [
            marker('links', 0, marker_type.LINE_LIST, (LINK_WIDTH_M, 0.0, 0.0),
                   MARKER_LINK_COLOR, points=[joints[name] for name in ends],
                   colors=[color(*GROUP_COLORS[link.group]) for link in LINKS
                           for _ in (link.a, link.b)]),
            marker('joints', 1, marker_type.SPHERE_LIST, (JOINT_DIAMETER_M,) * 3,
                   MARKER_JOINT_COLOR, points=[joints[name] for name in ALL_JOINTS]),
        ]
        markers += [marker('labels', 2 + i, marker_type.TEXT_VIEW_FACING,
                           (0.0, 0.0, LABEL_HEIGHT_M), LABEL_COLOR, position=labels[name],
                           text=name) for i, name in enumerate(ALL_JOINTS)]
        self._message = types[MARKER_ARRAY](markers=markers)
        self._mobile = [(joints[name], labels[name]) for name in MOBILE_JOINTS]

    def encode(self, stamp_ns: int, state: StateSI) -> bytes:
        """The CDR of the markers at one solved sample, stamped ``stamp_ns`` (ns)."""
        stamp = self._header.stamp
        stamp.sec, stamp.nanosec = split_stamp(stamp_ns)
        xy = state.position_xy_m
        for i, (joint, label) in enumerate(self._mobile):
            joint.x = label.x = xy[2 * i]
            joint.y = label.y = xy[2 * i + 1]
        return publishable(self._message, MARKER_ARRAY)
