"""The RViz markers of the mechanism (mechanism/markers), from the one topology table.

Three kinds in one visualization_msgs/MarkerArray, their ids and namespaces fixed:
``links`` (id 0, a LINE_LIST of every link of :data:`~gear_kinematics.model.topology.LINKS`,
each vertex coloured by its link's group), ``joints`` (id 1, a SPHERE_LIST of
:data:`~gear_kinematics.model.topology.ALL_JOINTS`) and ``labels`` (ids 2 on, one
TEXT_VIEW_FACING per joint). The layout is built once per frame_id by
:class:`~gear_kinematics.wire.encode.MarkerArrayTemplate`; an update patches the stamps and
the coordinates. No rclpy here: the node publishes the bytes.
"""

from __future__ import annotations

from gear_kinematics.model.geometry import Geometry
from gear_kinematics.model.topology import (
    ALL_JOINTS,
    FIXED_JOINTS,
    LinkGroup,
    LINKS,
    MOBILE_JOINTS,
)
from gear_kinematics.wire.encode import MarkerArrayTemplate, MarkerSpec
from gear_kinematics.wire.si import M_PER_MM, StateSI

RGBA = tuple[float, float, float, float]

LINE_LIST, SPHERE_LIST, TEXT_VIEW_FACING = 5, 7, 9   # visualization_msgs/Marker types

#: Colour of each link group.
GROUP_COLORS: dict[LinkGroup, RGBA] = {
    'actuator': (0.95, 0.55, 0.10, 1.0),
    'block': (0.20, 0.40, 0.90, 1.0),
    'dyad': (0.20, 0.80, 0.30, 1.0),
}
LINK_COLOR: RGBA = (0.2, 0.4, 0.9, 1.0)       # the marker's own colour (used without vertex ones)
JOINT_COLOR: RGBA = (0.9, 0.5, 0.1, 1.0)
LABEL_COLOR: RGBA = (1.0, 1.0, 1.0, 1.0)
LINK_WIDTH_M = 0.01
JOINT_DIAMETER_M = 0.03
LABEL_HEIGHT_M = 0.05
LABEL_Z_M = 0.03


def marker_specs() -> list[MarkerSpec]:
    """The fixed part of every marker, in id order."""
    link_colors = tuple(GROUP_COLORS[link.group] for link in LINKS for _ in (link.a, link.b))
    specs = [
        MarkerSpec('links', 0, LINE_LIST, (LINK_WIDTH_M, 0.0, 0.0), LINK_COLOR,
                   points=2 * len(LINKS), colors=link_colors),
        MarkerSpec('joints', 1, SPHERE_LIST, (JOINT_DIAMETER_M,) * 3, JOINT_COLOR,
                   points=len(ALL_JOINTS)),
    ]
    specs += [MarkerSpec('labels', 2 + i, TEXT_VIEW_FACING, (0.0, 0.0, LABEL_HEIGHT_M),
                         LABEL_COLOR, text=name) for i, name in enumerate(ALL_JOINTS)]
    return specs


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
        self._fixed_m = {name: (xy[0] * M_PER_MM, xy[1] * M_PER_MM) for name, xy in
                         zip(FIXED_JOINTS, (geometry.A_mm, geometry.C_mm, geometry.G_mm),
                             strict=True)}
        self._specs = marker_specs()
        self._template = MarkerArrayTemplate(self._specs, frame_id)
        self._keep: list[None] = [None] * len(ALL_JOINTS)

    @property
    def frame_id(self) -> str:
        """The frame of every marker."""
        return self._template.frame_id

    @frame_id.setter
    def frame_id(self, frame_id: str) -> None:
        self._template = MarkerArrayTemplate(self._specs, frame_id)

    def encode(self, stamp_ns: int, state: StateSI) -> bytes:
        """The CDR of the markers at one solved sample, stamped ``stamp_ns`` (ns)."""
        where = dict(self._fixed_m)
        xy = state.position_xy_m
        for i, name in enumerate(MOBILE_JOINTS):
            where[name] = (xy[2 * i], xy[2 * i + 1])
        lines = [c for link in LINKS for name in (link.a, link.b) for c in (*where[name], 0.0)]
        spheres = [c for name in ALL_JOINTS for c in (*where[name], 0.0)]
        labels = [(*where[name], LABEL_Z_M) for name in ALL_JOINTS]
        return self._template.encode(stamp_ns, [lines, spheres, *self._keep],
                                     [None, None, *labels])
