"""The one table of how the mechanism is drawn (gear_kinematics.presentation).

Its entries cover the topology's link groups and diagnostic_msgs' four levels; its fixed
joints are Table 2's in m, by the same factor as the SI conversion; and the RViz markers and
the live view's scene take their colours and sizes from it, not from tables of their own.
"""

from __future__ import annotations

import gear_kinematics as gk
from gear_kinematics import presentation
from gear_kinematics.model.topology import FIXED_JOINTS, LINK_GROUPS
from gear_kinematics.ros import diagnostics as health
from gear_kinematics.ros import live, markers
from gear_kinematics.wire.si import M_PER_MM


def test_every_group_and_level_has_its_entry():
    """A colour per link group; a name and a dyad colour per level, OK 0 ... STALE 3."""
    assert set(presentation.GROUP_COLORS) == set(LINK_GROUPS)
    levels = (health.OK, health.WARN, health.ERROR, health.STALE)
    assert [presentation.level_name(level) for level in levels] == [
        'OK', 'WARN', 'ERROR', 'STALE']
    assert [health.LEVEL_NAMES[level] for level in levels] == ['OK', 'WARN', 'ERROR', 'STALE']
    assert presentation.level_name(7) == '7' and presentation.level_name(-1) == '-1'
    assert len(presentation.DYAD_LEVEL_COLORS) == len(levels)
    assert presentation.DYAD_LEVEL_COLORS[health.OK] == presentation.GROUP_COLORS['dyad']
    colours = [*presentation.GROUP_COLORS.values(), *presentation.DYAD_LEVEL_COLORS,
               presentation.FIXED_JOINT_COLOR, presentation.MOBILE_JOINT_COLOR,
               presentation.MARKER_JOINT_COLOR, presentation.MARKER_LINK_COLOR,
               presentation.LABEL_COLOR]
    assert all(len(c) == 4 and all(0.0 <= x <= 1.0 for x in c) for c in colours)


def test_fixed_joints_are_table_2_in_m():
    """A, C, G of the geometry (mm) times wire.si's M_PER_MM, in FIXED_JOINTS order."""
    g = gk.load_geometry()
    fixed = presentation.fixed_joints_m(g)
    assert tuple(fixed) == FIXED_JOINTS
    for name, xy_mm in zip(FIXED_JOINTS, (g.A_mm, g.C_mm, g.G_mm), strict=True):
        assert fixed[name] == (xy_mm[0] * M_PER_MM, xy_mm[1] * M_PER_MM)


def test_markers_and_live_view_read_the_one_table():
    """The markers' and the scene's colours, sizes and level names are the table's own."""
    assert markers.GROUP_COLORS is live.GROUP_COLORS is presentation.GROUP_COLORS
    assert live.DYAD_LEVEL_COLORS is presentation.DYAD_LEVEL_COLORS
    assert live.level_name is presentation.level_name
    assert health.LEVEL_NAMES is presentation.LEVEL_NAMES
    for name in ('LINK_WIDTH_M', 'JOINT_DIAMETER_M', 'LABEL_Z_M', 'LABEL_COLOR'):
        assert getattr(markers, name) is getattr(presentation, name)
        assert getattr(live, name) is getattr(presentation, name)
