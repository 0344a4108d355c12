"""How the mechanism is drawn: the one table of colours, sizes and level names.

The RViz markers (``mechanism/markers``, :mod:`gear_kinematics.ros.markers`) and the live
view's Foxglove scene (:mod:`gear_kinematics.ros.live`) both read it, so a link group has one
colour wherever it is shown. Colours are RGBA in [0, 1], sizes in m; diagnostic levels follow
diagnostic_msgs/DiagnosticStatus (OK 0, WARN 1, ERROR 2, STALE 3). The offline figures keep
a palette of their own (matplotlib's, on a white page).

Standard library and the model only: no ROS, no wire format.
"""

from __future__ import annotations

from gear_kinematics.model.geometry import Geometry
from gear_kinematics.model.topology import FIXED_JOINTS, LinkGroup

RGBA = tuple[float, float, float, float]

__all__ = ['ACTUATOR_FORCE_COLOR', 'DYAD_LEVEL_COLORS', 'FIXED_JOINT_COLOR',
           'FORCE_ARROW_LENGTH_M', 'FORCE_HEAD_DIAMETER_M', 'FORCE_HEAD_LENGTH_M',
           'FORCE_SHAFT_DIAMETER_M', 'GROUP_COLORS', 'JOINT_DIAMETER_M', 'LABEL_COLOR',
           'LABEL_FONT_PX', 'LABEL_HEIGHT_M', 'LABEL_Z_M', 'LEVEL_NAMES', 'LINK_WIDTH_M',
           'MARKER_JOINT_COLOR', 'MARKER_LINK_COLOR', 'MOBILE_JOINT_COLOR', 'REACTION_COLOR',
           'RGBA', 'fixed_joints_m', 'level_name']

# --- links ----------------------------------------------------------------------------------

#: Colour of each link group of topology.LINK_GROUPS.
GROUP_COLORS: dict[LinkGroup, RGBA] = {
    'actuator': (0.95, 0.55, 0.10, 1.0),
    'block': (0.20, 0.40, 0.90, 1.0),
    'dyad': (0.20, 0.80, 0.30, 1.0),
}
#: Width of a link's line (RViz LINE_LIST scale.x; Foxglove line thickness), m.
LINK_WIDTH_M = 0.01
#: The links marker's own colour: RViz shows it where a viewer ignores the per-vertex ones.
MARKER_LINK_COLOR: RGBA = GROUP_COLORS['block']

# --- joints and their labels ----------------------------------------------------------------

#: Diameter of a joint's sphere, m.
JOINT_DIAMETER_M = 0.03
#: The Foxglove scene's joints: fixed (ground) darker than the mobile ones.
FIXED_JOINT_COLOR: RGBA = (0.35, 0.35, 0.35, 1.0)
MOBILE_JOINT_COLOR: RGBA = (0.95, 0.95, 0.95, 1.0)
#: The RViz joints marker: one SPHERE_LIST, one colour for every joint.
MARKER_JOINT_COLOR: RGBA = (0.9, 0.5, 0.1, 1.0)
LABEL_COLOR: RGBA = (1.0, 1.0, 1.0, 1.0)
#: Height of a label's text in RViz (TEXT_VIEW_FACING scale.z), m.
LABEL_HEIGHT_M = 0.05
#: A label sits this far above its joint, out of the plane (z), m.
LABEL_Z_M = 0.03
#: Size of a label's text in Foxglove (scale-invariant: screen pixels).
LABEL_FONT_PX = 14.0

# --- forces (with a loads section: the live view's arrows) ---------------------------------

#: The reactions of the ground at A, C and G, drawn from the fixed joint along the force.
REACTION_COLOR: RGBA = (0.10, 0.80, 0.90, 1.0)
#: The actuator's force on the block, drawn from B along F u (away from A in compression).
ACTUATOR_FORCE_COLOR: RGBA = (0.90, 0.20, 0.80, 1.0)
#: The length of an arrow of the reference force (the largest of the configured stroke), m;
#: other forces in proportion.
FORCE_ARROW_LENGTH_M = 0.3
#: An arrow's shaft diameter, its head's length (shorter arrows: all head) and diameter, m.
FORCE_SHAFT_DIAMETER_M = 0.008
FORCE_HEAD_LENGTH_M = 0.04
FORCE_HEAD_DIAMETER_M = 0.025

# --- diagnostic levels ----------------------------------------------------------------------

#: Name of each diagnostic level, indexed by the level.
LEVEL_NAMES: tuple[str, ...] = ('OK', 'WARN', 'ERROR', 'STALE')
#: The guiding dyad's colour by its diagnostic level: OK keeps the group colour.
DYAD_LEVEL_COLORS: tuple[RGBA, ...] = (GROUP_COLORS['dyad'], (1.0, 0.75, 0.0, 1.0),
                                       (0.90, 0.10, 0.10, 1.0), (0.55, 0.55, 0.55, 1.0))

# The factor of wire.si.M_PER_MM (this module sits below wire; a test holds them equal).
_M_PER_MM = 1e-3


def level_name(level: int) -> str:
    """'OK', 'WARN', 'ERROR' or 'STALE' for a diagnostic level (its number otherwise)."""
    return LEVEL_NAMES[level] if 0 <= level < len(LEVEL_NAMES) else str(level)


def fixed_joints_m(geometry: Geometry) -> dict[str, tuple[float, float]]:
    """(x, y) in m of each fixed joint (A, C, G) of ``geometry``, in FIXED_JOINTS order."""
    return {name: (xy[0] * _M_PER_MM, xy[1] * _M_PER_MM) for name, xy in
            zip(FIXED_JOINTS, (geometry.A_mm, geometry.C_mm, geometry.G_mm), strict=True)}
