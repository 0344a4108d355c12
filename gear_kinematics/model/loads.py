"""The actuator force and the reactions at A, C and G along the stroke (Newton-Euler).

The bodies are the rigid block BC-CI-CD-JE-EF-KL (turning about C) and the two links GH and
HI of the guiding dyad; the actuator AB is a massless two-force member. The loads are gravity
on each body and constant point forces on mobile joints (a force at a joint of the block acts
on the block, one at H on HI: where a force on a pin is booked moves only the pin's internal
force, never F or a reaction). The inertial terms come from the closed-form accelerations of
:func:`gear_kinematics.model.kinematics.solve`, s_ddot included.

Sign conventions, in the XOY frame of the geometry file:

- F, the actuator force, is positive in compression: the actuator pushes B away from A, and
  acts on the block at B as F u, with u = (B - A) / |B - A|;
- the reaction at a fixed joint is the force the ground exerts on the mechanism there (N), so
  R_A = F u;
- :attr:`LoadSolution.pin_N` holds the two pin forces of the dyad: at H the force of GH on
  HI, at I the force of HI on the block.

The dynamics run in SI (m, kg, s): the model's mm become m here, nowhere else. Per station the
equations solve in closed form, in this order: the moments of GH about G and of HI about I
give the pin force at H (a 2x2 solve whose determinant is (H - G) x (H - I), zero only at the
dyad's dead centres), the forces of HI and GH give the pin force at I and R_G, the block's
moment about C gives F (divided by (B - C) x u, zero only at the dead centres of triangle
ABC), and its forces give R_C. Nothing on the block enters the dyad's equations: the guiding
dyad is an Assur group that adds no constraint on the block, so it carries only its own
weight and inertia (and a force at H).

One function of plain arithmetic serves floats (:func:`loads_scalar`, on a
:class:`~gear_kinematics.model.kinematics.ScalarSolution`) and arrays (:func:`solve_loads`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
import math
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from gear_kinematics.errors import AssemblyError
from gear_kinematics.model.geometry import Geometry
from gear_kinematics.model.kinematics import ScalarSolution, solve, solve_scalar
from gear_kinematics.model.topology import (
    BLOCK_JOINTS,
    DYAD_JOINT,
    FIXED_JOINTS,
    MOBILE_JOINTS,
    STORAGE_ORDER,
)

FloatArray = npt.NDArray[np.float64]

#: Gravity when the file gives none: 9.81 m/s^2 along -Y of the geometry's XOY frame.
STANDARD_GRAVITY_M_S2 = (0.0, -9.81)
#: The joints carrying a pin force of the dyad, in :attr:`LoadSolution.pin_N`.
PIN_JOINTS = ('H', 'I')

_M_PER_MM = 1e-3
_B, _I, _H = (STORAGE_ORDER.index(name) for name in ('B', 'I', DYAD_JOINT))
# Stations per pass of solve_loads: the kinematics of one pass stay small in memory.
_CHUNK = 1 << 16


@dataclass(frozen=True)
class BlockMass:
    """Mass properties of the rigid block.

    ``cg_mm`` is where its centre of mass is at wheel-down (s = s0), in the geometry's frame;
    it then moves rigidly with the block. None puts it at the pivot C. ``inertia_kg_m2`` is
    about that centre of mass.
    """

    mass_kg: float = 0.0
    cg_mm: tuple[float, float] | None = None
    inertia_kg_m2: float = 0.0


@dataclass(frozen=True)
class LinkMass:
    """Mass properties of a link of the dyad; its centre of mass is at mid-link.

    ``inertia_kg_m2`` is about that centre; None is a slender rod's m L^2 / 12.
    """

    mass_kg: float = 0.0
    inertia_kg_m2: float | None = None


@dataclass(frozen=True)
class Loads:
    """The ``loads`` section of a geometry file: masses and loads, SI units.

    ``point_forces_N`` are constant forces (N, XOY frame) on mobile joints, as pairs
    (joint, (fx, fy)). ``actuator_rated_force_N`` (None: not set) is the force above which
    the actuator is overloaded.
    """

    gravity_m_s2: tuple[float, float] = STANDARD_GRAVITY_M_S2
    block: BlockMass = BlockMass()
    GH: LinkMass = LinkMass()
    HI: LinkMass = LinkMass()
    point_forces_N: tuple[tuple[str, tuple[float, float]], ...] = ()
    actuator_rated_force_N: float | None = None


class LoadConstants(NamedTuple):
    """The floats the per-station solve reads, derived once from a geometry and its loads.

    Positions in m, masses in kg, inertias in kg m^2. The block's centre of mass and its point
    forces are written in the block's frame (beta = 0), as
    :attr:`~gear_kinematics.model.geometry.Geometry.block_offsets_mm` are.
    """

    ax_mm: float
    ay_mm: float
    cx_mm: float
    cy_mm: float
    gx_mm: float
    gy_mm: float
    b_mm: float          # BC, for the block's angle from B
    b2_mm2: float        # BC^2, for its rates
    grav_x: float
    grav_y: float
    m_block: float
    ocx: float           # centre of mass of the block, from C, block frame (m)
    ocy: float
    j_block_c: float     # the block's inertia about C
    k_cross: float       # sum over the block's point forces of o x P (block frame, N m)
    k_dot: float         # sum of o . P
    p_block_x: float     # sum of the block's point forces (N)
    p_block_y: float
    p_h_x: float         # the point force at H (N)
    p_h_y: float
    m_gh: float
    j_gh_g: float        # GH's inertia about G
    g2: float            # GH^2 (m^2)
    m_hi: float
    j_hi: float          # HI's inertia about its centre
    h2: float            # HI^2 (m^2)


def load_constants(geometry: Geometry, loads: Loads) -> LoadConstants:
    """The constants of :func:`loads_scalar` and :func:`solve_loads` for one mechanism.

    Raises
    ------
    ValueError
        For a point force on a joint that is not a mobile joint (the geometry file's loader
        refuses it first, with its key).
    """
    _check_joints(loads)
    cx, cy = geometry.C_mm
    wheel_down = solve_scalar(geometry, geometry.s0_mm)
    bx, by = wheel_down.position[_B]
    beta0 = math.atan2(by - cy, bx - cx)
    offsets = tuple((float(x), float(y)) for x, y in geometry.block_offsets_mm)
    return _constants(loads, geometry.A_mm, geometry.C_mm, geometry.G_mm, geometry.BC_mm,
                      geometry.GH_mm, geometry.HI_mm, offsets, math.cos(beta0),
                      math.sin(beta0))


def batch_load_constants(loads: Loads, *, A_mm: tuple[Any, Any], C_mm: tuple[Any, Any],
                         G_mm: tuple[Any, Any], BC_mm: Any, GH_mm: Any, HI_mm: Any,
                         block_offsets_mm: Sequence[tuple[Any, Any]],
                         wheel_down_B_mm: tuple[Any, Any]) -> LoadConstants:
    """:func:`load_constants` of many geometries at once, in arithmetic only.

    Every argument but ``loads`` may be an array (one value per geometry, shaped to broadcast
    against the stations, e.g. (geometries, 1)), real or complex: with an infinitesimal
    imaginary part in a parameter, the constants carry its complex-step derivative.
    ``block_offsets_mm`` are the block joints' offsets from C at beta = 0 in
    :data:`~gear_kinematics.model.topology.BLOCK_JOINTS` order, and ``wheel_down_B_mm`` is B
    at s = s0 (its direction from C fixes the block's frame, as in :func:`load_constants`).

    Raises
    ------
    ValueError
        As :func:`load_constants`.
    """
    _check_joints(loads)
    bx, by = wheel_down_B_mm
    # cos and sin of the wheel-down block angle from |B - C| = BC: complex-step safe.
    return _constants(loads, A_mm, C_mm, G_mm, BC_mm, GH_mm, HI_mm, block_offsets_mm,
                      (bx - C_mm[0]) / BC_mm, (by - C_mm[1]) / BC_mm)


def _check_joints(loads: Loads) -> None:
    for joint, _ in loads.point_forces_N:
        if joint not in MOBILE_JOINTS:
            raise ValueError(f'point force on {joint!r}: not a mobile joint '
                             f'({", ".join(MOBILE_JOINTS)})')


def _constants(loads: Loads, a: tuple[Any, Any], c: tuple[Any, Any], g: tuple[Any, Any],
               bc: Any, gh: Any, hi: Any, offsets: Sequence[tuple[Any, Any]], c0: Any,
               s0: Any) -> LoadConstants:
    """The constants from the geometry's numbers, floats or arrays alike (arithmetic only).

    ``c0``, ``s0`` are the cosine and sine of the block angle at wheel-down.
    """
    forces = dict(loads.point_forces_N)
    cx, cy = c
    cg = loads.block.cg_mm if loads.block.cg_mm is not None else c
    # The centre of mass turned back to beta = 0, the frame of the block offsets.
    dx, dy = (cg[0] - cx) * _M_PER_MM, (cg[1] - cy) * _M_PER_MM
    ocx, ocy = c0 * dx + s0 * dy, -s0 * dx + c0 * dy
    k_cross: Any = 0.0
    k_dot: Any = 0.0
    pbx: Any = 0.0
    pby: Any = 0.0
    for joint, (fx, fy) in forces.items():
        if joint in BLOCK_JOINTS:
            ox, oy = (v * _M_PER_MM for v in offsets[BLOCK_JOINTS.index(joint)])
            k_cross += ox * fy - oy * fx
            k_dot += ox * fx + oy * fy
            pbx += fx
            pby += fy
    phx, phy = forces.get(DYAD_JOINT, (0.0, 0.0))
    m_b, m_gh, m_hi = loads.block.mass_kg, loads.GH.mass_kg, loads.HI.mass_kg
    g2 = (gh * _M_PER_MM) ** 2
    h2 = (hi * _M_PER_MM) ** 2
    j_gh = loads.GH.inertia_kg_m2 if loads.GH.inertia_kg_m2 is not None else m_gh * g2 / 12.0
    j_hi = loads.HI.inertia_kg_m2 if loads.HI.inertia_kg_m2 is not None else m_hi * h2 / 12.0
    return LoadConstants(
        ax_mm=a[0], ay_mm=a[1], cx_mm=cx, cy_mm=cy, gx_mm=g[0], gy_mm=g[1], b_mm=bc,
        b2_mm2=bc ** 2,
        grav_x=loads.gravity_m_s2[0], grav_y=loads.gravity_m_s2[1],
        m_block=m_b, ocx=ocx, ocy=ocy,
        j_block_c=loads.block.inertia_kg_m2 + m_b * (ocx * ocx + ocy * ocy),
        k_cross=k_cross, k_dot=k_dot, p_block_x=pbx, p_block_y=pby, p_h_x=phx, p_h_y=phy,
        m_gh=m_gh, j_gh_g=j_gh + m_gh * g2 / 4.0, g2=g2, m_hi=m_hi, j_hi=j_hi, h2=h2)


def _newton_euler(k: LoadConstants, sd: Any, b: Any, i: Any, h: Any, vb: Any, vi: Any,
                  vh: Any, ab: Any, ai: Any, ah: Any) -> tuple[Any, ...]:
    """Forces and powers at stations: floats or arrays alike (arithmetic only).

    ``b``, ``i``, ``h`` are the (x, y) positions of B, I, H in mm, ``v*`` and ``a*`` their
    velocities and accelerations (mm/s, mm/s^2), ``sd`` is s_dot (mm/s). Returns F, R_A, R_C,
    R_G, the pin forces at H and I (each an (x, y) pair, N), and the actuator, external and
    kinetic powers (W).
    """
    mm = _M_PER_MM
    gvx, gvy = k.grav_x, k.grav_y
    # The block: cos and sin of beta, its rate and acceleration, from B (mm cancel out).
    wx, wy = b[0] - k.cx_mm, b[1] - k.cy_mm
    cb = wx / k.b_mm
    sb = wy / k.b_mm
    om_b = (wx * vb[1] - wy * vb[0]) / k.b2_mm2
    al_b = (wx * ab[1] - wy * ab[0]) / k.b2_mm2
    rcx = cb * k.ocx - sb * k.ocy                  # centre of mass from C (m)
    rcy = sb * k.ocx + cb * k.ocy
    om_b2 = om_b * om_b
    acx = -al_b * rcy - om_b2 * rcx
    acy = al_b * rcx - om_b2 * rcy
    # Rotated moments of the block's constant loads: (R o) x P = cos (o x P) - sin (o . P).
    grav_moment = k.m_block * (rcx * gvy - rcy * gvx)
    force_moment = cb * k.k_cross - sb * k.k_dot
    # The dyad: p = H - G, q = H - I (m).
    px, py = (h[0] - k.gx_mm) * mm, (h[1] - k.gy_mm) * mm
    qx, qy = (h[0] - i[0]) * mm, (h[1] - i[1]) * mm
    ahx, ahy = ah[0] * mm, ah[1] * mm
    aix, aiy = ai[0] * mm, ai[1] * mm
    a2x, a2y = 0.5 * (ahx + aix), 0.5 * (ahy + aiy)
    al_gh = (px * ahy - py * ahx) / k.g2
    al_hi = (qx * (ahy - aiy) - qy * (ahx - aix)) / k.h2
    # Moments of GH about G and of HI about I, each linear in Q, the force of GH on HI at H.
    mom_gh = 0.5 * k.m_gh * (px * gvy - py * gvx) - k.j_gh_g * al_gh
    mom_hi = (-(qx * k.p_h_y - qy * k.p_h_x)
              - 0.5 * k.m_hi * (qx * (gvy - a2y) - qy * (gvx - a2x)) + k.j_hi * al_hi)
    det = px * qy - py * qx
    qfx = (mom_gh * qx - px * mom_hi) / det
    qfy = (qy * mom_gh - py * mom_hi) / det
    sx = k.m_hi * (a2x - gvx) - qfx - k.p_h_x      # the force of the block on HI at I
    sy = k.m_hi * (a2y - gvy) - qfy - k.p_h_y
    rgx = k.m_gh * (0.5 * ahx - gvx) + qfx
    rgy = k.m_gh * (0.5 * ahy - gvy) + qfy
    # The block's moment about C gives F; its forces give R_C.
    ux, uy = b[0] - k.ax_mm, b[1] - k.ay_mm
    if not isinstance(ux, np.ndarray):
        s_len = math.hypot(ux, uy)
    elif np.iscomplexobj(ux):                    # hypot has no complex step; sqrt has
        s_len = np.sqrt(ux * ux + uy * uy)
    else:
        s_len = np.hypot(ux, uy)
    ux, uy = ux / s_len, uy / s_len
    rix, riy = (i[0] - k.cx_mm) * mm, (i[1] - k.cy_mm) * mm
    force = ((k.j_block_c * al_b - grav_moment + (rix * sy - riy * sx) - force_moment)
             / ((wx * uy - wy * ux) * mm))
    fax, fay = force * ux, force * uy
    rcx_n = k.m_block * (acx - gvx) - fax + sx - k.p_block_x
    rcy_n = k.m_block * (acy - gvy) - fay + sy - k.p_block_y
    # Powers: the actuator's, the loads' and the rate of the kinetic energy.
    vhx, vhy = vh[0] * mm, vh[1] * mm
    vix, viy = vi[0] * mm, vi[1] * mm
    v2x, v2y = 0.5 * (vhx + vix), 0.5 * (vhy + viy)
    om_gh = (px * vhy - py * vhx) / k.g2
    om_hi = (qx * (vhy - viy) - qy * (vhx - vix)) / k.h2
    actuator_power = force * (sd * mm)
    external_power = (om_b * (grav_moment + force_moment)
                      + 0.5 * k.m_gh * (gvx * vhx + gvy * vhy)
                      + k.m_hi * (gvx * v2x + gvy * v2y) + k.p_h_x * vhx + k.p_h_y * vhy)
    kinetic_power = (k.j_block_c * om_b * al_b + k.j_gh_g * om_gh * al_gh
                     + k.m_hi * (v2x * a2x + v2y * a2y) + k.j_hi * om_hi * al_hi)
    return (force, (fax, fay), (rcx_n, rcy_n), (rgx, rgy), (qfx, qfy), (-sx, -sy),
            actuator_power, external_power, kinetic_power)


class ScalarLoads(NamedTuple):
    """The forces at one station in plain floats: :func:`loads_scalar`'s result (N, W).

    ``reaction_N`` is in :data:`~gear_kinematics.model.topology.FIXED_JOINTS` order (A, C, G),
    ``pin_N`` in :data:`PIN_JOINTS` order (H, I).
    """

    actuator_force_N: float
    reaction_N: tuple[tuple[float, float], ...]
    pin_N: tuple[tuple[float, float], ...]
    actuator_power_W: float
    external_power_W: float
    kinetic_power_W: float


def loads_scalar(constants: LoadConstants, state: ScalarSolution) -> ScalarLoads:
    """The forces at one station from its kinematic state, in plain floats (no numpy call).

    ``constants`` is :func:`load_constants` of the geometry that ``state`` (from
    :func:`~gear_kinematics.model.kinematics.solve_scalar`) was solved for.
    """
    pos, vel, acc = state.position, state.velocity, state.acceleration
    out = _newton_euler(constants, state.s_dot_mm_s, pos[_B], pos[_I], pos[_H], vel[_B],
                        vel[_I], vel[_H], acc[_B], acc[_I], acc[_H])
    force, ra, rc, rg, ph, pi, p_act, p_ext, p_kin = out
    return ScalarLoads(force, (ra, rc, rg), (ph, pi), p_act, p_ext, p_kin)


def station_actuator_force(constants: LoadConstants, s_dot_mm_s: Any, position: Any,
                           velocity: Any, acceleration: Any) -> Any:
    """F (N) at stations of a kernel state, for floats, arrays or complex steps alike.

    ``position``, ``velocity``, ``acceleration`` are a
    :class:`~gear_kinematics.model.kernel.StationState`'s, shape (9, 2, *n), rows in
    :data:`~gear_kinematics.model.topology.STORAGE_ORDER`; ``constants`` (from
    :func:`batch_load_constants`) broadcast against the stations n. The arithmetic is
    :func:`solve_loads`'s, so a complex-step state gives dF exactly.
    """
    return _newton_euler(constants, s_dot_mm_s, position[_B], position[_I], position[_H],
                         velocity[_B], velocity[_I], velocity[_H], acceleration[_B],
                         acceleration[_I], acceleration[_H])[0]


@dataclass(frozen=True)
class LoadSolution:
    """The forces at N stations; shapes (N,) per quantity, (N, 2) per force (N, W).

    ``reaction_N`` maps each fixed joint (A, C, G) to the force of the ground on the
    mechanism there; ``pin_N`` maps H to the force of GH on HI and I to the force of HI on
    the block. The three powers are F s_dot (the actuator's), that of gravity and the point
    forces, and the rate of the kinetic energy, dT/dt.
    """

    s_mm: FloatArray
    s_dot_mm_s: FloatArray
    s_ddot_mm_s2: FloatArray
    actuator_force_N: FloatArray
    reaction_N: Mapping[str, FloatArray]
    pin_N: Mapping[str, FloatArray]
    actuator_power_W: FloatArray
    external_power_W: FloatArray
    kinetic_power_W: FloatArray

    def power_residual_W(self) -> FloatArray:
        """F s_dot + P_external - dT/dt at every station: zero to rounding (virtual power)."""
        residual: FloatArray = (self.actuator_power_W + self.external_power_W
                                - self.kinetic_power_W)
        return residual

    def power_balance_max_rel(self) -> float:
        """The largest virtual-power residual over the largest power term of the stroke.

        The scale is the largest magnitude of F s_dot, P_external or dT/dt at any station; a
        stroke with no power at all (no masses, no forces) gives 0.
        """
        scale = max(float(np.max(np.abs(p), initial=0.0)) for p in (
            self.actuator_power_W, self.external_power_W, self.kinetic_power_W))
        if scale == 0.0:
            return 0.0
        return float(np.max(np.abs(self.power_residual_W()), initial=0.0)) / scale


def solve_loads(geometry: Geometry, loads: Loads, s_mm: npt.ArrayLike,
                s_dot_mm_s: npt.ArrayLike = 0.0, s_ddot_mm_s2: npt.ArrayLike = 0.0
                ) -> LoadSolution:
    """The actuator force, the reactions and the dyad's pin forces at N stations.

    Parameters
    ----------
    geometry : Geometry
        The mechanism.
    loads : Loads
        Its masses and loads (the ``loads`` section of a geometry file).
    s_mm : array-like, shape (N,)
        Actuator length in mm (a scalar counts as one station).
    s_dot_mm_s, s_ddot_mm_s2 : array-like
        Its time derivatives (mm/s, mm/s^2), broadcast against ``s_mm``: s_ddot enters the
        inertial terms through the accelerations.

    Raises
    ------
    AssemblyError
        As :func:`~gear_kinematics.model.kinematics.solve`, at the first station where the
        linkage does not assemble.
    """
    k = load_constants(geometry, loads)
    s = np.atleast_1d(np.asarray(s_mm, dtype=float))
    if s.ndim != 1:
        raise ValueError(f's_mm must be a scalar or have shape (N,), got {np.shape(s_mm)}')
    sd = np.broadcast_to(np.asarray(s_dot_mm_s, dtype=float), s.shape)
    sdd = np.broadcast_to(np.asarray(s_ddot_mm_s2, dtype=float), s.shape)
    n = s.shape[0]
    force = np.empty(n)
    pairs = {name: np.empty((n, 2)) for name in (*FIXED_JOINTS, *PIN_JOINTS)}
    powers = np.empty((3, n))
    for start in range(0, n, _CHUNK):
        w = slice(start, start + _CHUNK)
        try:
            sol = solve(geometry, s[w], sd[w], sdd[w])
        except AssemblyError as exc:             # the station of the whole call, not the pass
            raise AssemblyError(start + exc.station, exc.s_mm,
                                exc.loop if exc.loop is not None else exc.reason) from None
        pos, vel, acc = sol.position.data, sol.velocity.data, sol.acceleration.data
        out = _newton_euler(k, sd[w], pos[_B], pos[_I], pos[_H], vel[_B], vel[_I], vel[_H],
                            acc[_B], acc[_I], acc[_H])
        force[w] = out[0]
        for name, (x, y) in zip((*FIXED_JOINTS, *PIN_JOINTS), out[1:6], strict=True):
            pairs[name][w, 0] = x
            pairs[name][w, 1] = y
        powers[:, w] = out[6:]
    return LoadSolution(
        s_mm=s, s_dot_mm_s=np.asarray(sd), s_ddot_mm_s2=np.asarray(sdd),
        actuator_force_N=force, reaction_N={j: pairs[j] for j in FIXED_JOINTS},
        pin_N={j: pairs[j] for j in PIN_JOINTS}, actuator_power_W=powers[0],
        external_power_W=powers[1], kinetic_power_W=powers[2])


def stroke_loads(geometry: Geometry, loads: Loads, stations: int = 500
                 ) -> tuple[FloatArray, LoadSolution]:
    """The forces at ``stations`` instants evenly spaced over [0, stroke_time_s], ends included.

    The law is the sweep's constant-rate stroke (Section 2.2): s = s0 + rate t, s_dot = rate,
    s_ddot = 0. Returns the times (s) and the forces there.
    """
    if stations < 2:
        raise ValueError(f'stations must be at least 2, got {stations}')
    t_s = np.linspace(0.0, geometry.stroke_time_s, stations)
    return t_s, solve_loads(geometry, loads, geometry.s_at(t_s), geometry.rate_mm_s, 0.0)
