"""The mechanism's topology, in one table: joints, links and lower pairs (Section 2.1, Fig. 2).

Everything that needs to know which joints exist, how links join them, or what the node's
joint_states reports reads it from here: the kinematics (row order of its arrays), the SI
conversion and the lower pairs, the markers and the Foxglove scene, the figures and the
offline analysis. Pure Python: no numpy needed.
"""

from __future__ import annotations

from typing import Literal, NamedTuple

#: The joints fixed to the airframe.
FIXED_JOINTS = ('A', 'C', 'G')
#: The rigid-block joints (BC-CI-CD-JE-EF-KL turning about C), in the order of
#: :attr:`gear_kinematics.model.geometry.Geometry.block_offsets_mm`.
BLOCK_JOINTS = ('B', 'D', 'E', 'F', 'I', 'J', 'K', 'L')
#: The joint of the guiding dyad that is not on the block.
DYAD_JOINT = 'H'
#: Every mobile joint, in the order the sweep CSV and the messages use.
MOBILE_JOINTS = ('B', 'D', 'E', 'F', 'H', 'I', 'J', 'K', 'L')
#: Row of each mobile joint in the solver's (n_joints, 2, ...) arrays: the block, then H.
STORAGE_ORDER = BLOCK_JOINTS + (DYAD_JOINT,)
#: Every joint, fixed first: the order of markers and scene entities.
ALL_JOINTS = FIXED_JOINTS + MOBILE_JOINTS

#: The nine angles of Table 2, in the order of the solver's angle arrays.
ANGLES = ('alpha', 'beta', 'delta', 'epsilon', 'nu', 'lambda', 'gamma', 'tau', 'sigma')

LinkGroup = Literal['actuator', 'block', 'dyad']


class Link(NamedTuple):
    """A straight link between two joints, and the group it belongs to."""

    a: str
    b: str
    group: LinkGroup


#: The skeleton: the actuator AB, the rigid block, the guiding dyad GH-HI.
LINKS = (
    Link('A', 'B', 'actuator'),
    Link('B', 'C', 'block'), Link('C', 'I', 'block'), Link('C', 'D', 'block'),
    Link('J', 'E', 'block'), Link('E', 'F', 'block'), Link('K', 'L', 'block'),
    Link('G', 'H', 'dyad'), Link('H', 'I', 'dyad'),
)
LINK_GROUPS: tuple[LinkGroup, ...] = ('actuator', 'block', 'dyad')


def links_of(group: LinkGroup) -> tuple[tuple[str, str], ...]:
    """The (a, b) joint pairs of the links of one group."""
    return tuple((link.a, link.b) for link in LINKS if link.group == group)


class Direction(NamedTuple):
    """A direction of Table 2: the angle ``angle`` of the vector ``tail`` -> ``head``."""

    angle: str
    tail: str
    head: str


#: The five Table 2 directions the lower pairs are built from.
DIRECTIONS = (
    Direction('alpha', 'B', 'A'), Direction('beta', 'C', 'B'), Direction('delta', 'C', 'I'),
    Direction('nu', 'H', 'G'), Direction('lambda', 'I', 'H'),
)


class LowerPair(NamedTuple):
    """One entry of joint_states.

    ``kind`` 'prismatic' is the actuator (position s in m). 'absolute' is the direction
    ``head - at`` from +X at a fixed joint; 'interior' is the unsigned angle at ``at``
    between the links to ``first`` and to ``second`` (rad).
    """

    name: str
    kind: Literal['prismatic', 'absolute', 'interior']
    at: str
    first: str
    second: str


#: The mechanism's seven lower pairs, in joint_states order.
LOWER_PAIRS = (
    LowerPair('actuator_ab', 'prismatic', 'A', 'A', 'B'),
    LowerPair('joint_a', 'absolute', 'A', 'B', 'B'),
    LowerPair('joint_c', 'absolute', 'C', 'B', 'B'),
    LowerPair('joint_g', 'absolute', 'G', 'H', 'H'),
    LowerPair('joint_b', 'interior', 'B', 'A', 'C'),
    LowerPair('joint_i', 'interior', 'I', 'C', 'H'),
    LowerPair('joint_h', 'interior', 'H', 'G', 'I'),
)
#: The joint_states names.
JOINT_NAMES = tuple(pair.name for pair in LOWER_PAIRS)
