"""The constant geometry of the linkage (Table 2), in the paper's mm and degrees.

The rigid block BC-CI-CD-JE-EF-KL turns about the fixed joint C. Every point of it is
therefore a constant offset, written in a frame that turns with the block, rotated by the
block angle beta (the direction of C->B). :attr:`Geometry.block_offsets_mm` holds those
offsets; they follow from Eqs. (7)-(10), (15)-(18) and (24)-(27) evaluated at beta = 0.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
import math
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from gear_kinematics.model.topology import BLOCK_JOINTS, MOBILE_JOINTS

__all__ = ['BLOCK_JOINTS', 'BRANCH_SIGN', 'Geometry', 'MOBILE_JOINTS', 'SolverConstants']

#: The assembly branch of a joint: the side of the directed line between its two circle
#: centres (A->C for B, G->I for H) that the joint lies on.
BRANCH_SIGN = {'left': 1.0, 'right': -1.0}


@dataclass(frozen=True)
class Geometry:
    """One mechanism of the Table 2 topology.

    Lengths are in mm, angles in degrees; the actuator law is s(t) = s0_mm + rate_mm_s * t
    over 0 <= t <= stroke_time_s. Build it with :func:`gear_kinematics.load_geometry`, which
    validates it, or directly for a geometry you have already checked.
    """

    A_mm: tuple[float, float]
    C_mm: tuple[float, float]
    G_mm: tuple[float, float]
    BC_mm: float
    CD_mm: float
    CI_mm: float
    JE_mm: float
    EF_mm: float
    GH_mm: float
    HI_mm: float
    KL_mm: float
    theta_deg: float
    phi_deg: float
    psi_deg: float
    s0_mm: float
    rate_mm_s: float
    stroke_time_s: float
    gamma_min_deg: float = 35.0
    branch_B: str = 'right'
    branch_H: str = 'left'
    down_tolerance_mm: float = 0.5   # gear/position DOWN within this of s0
    up_tolerance_mm: float = 0.5     # gear/position UP within this of the stroke end
    hysteresis_mm: float = 0.1       # extra travel needed to leave DOWN or UP

    @cached_property
    def block_offsets_mm(self) -> npt.NDArray[np.float64]:
        """Offsets from C of the block joints at beta = 0, shape (8, 2), in mm."""
        return _block_offsets_mm(self)

    @cached_property
    def solver_constants(self) -> SolverConstants:
        """The derived constants the solver reads on every call, computed once."""
        ax, ay = self.A_mm
        cx, cy = self.C_mm
        d0 = self.AC_mm
        return SolverConstants(
            ax=ax, ay=ay, cx=cx, cy=cy, gx=self.G_mm[0], gy=self.G_mm[1],
            ux=(cx - ax) / d0, uy=(cy - ay) / d0, d0=d0,
            b=self.BC_mm, b2=self.BC_mm ** 2, g2=self.GH_mm ** 2, h2=self.HI_mm ** 2,
            sign_b=BRANCH_SIGN[self.branch_B], sign_h=BRANCH_SIGN[self.branch_H],
            delta_off_rad=math.radians(self.theta_deg - self.phi_deg),
            delta_off_deg=self.theta_deg - self.phi_deg,
            phi_deg=self.phi_deg, psi_deg=self.psi_deg,
            offsets=tuple((float(x), float(y)) for x, y in self.block_offsets_mm),
        )

    @property
    def s_end_mm(self) -> float:
        """Actuator length at the end of the stroke, t = stroke_time_s, in mm."""
        return self.s0_mm + self.rate_mm_s * self.stroke_time_s

    @property
    def AC_mm(self) -> float:
        """The distance d0 = |AC| of Eq. (5), in mm."""
        return math.dist(self.A_mm, self.C_mm)

    @property
    def CJ_mm(self) -> float:
        """The dependent length CJ = CD cos(theta) (Section 2.1), in mm."""
        return self.CD_mm * math.cos(math.radians(self.theta_deg))

    @property
    def IJ_mm(self) -> float:
        """The dependent length IJ = CI - CJ (Table 2), in mm."""
        return self.CI_mm - self.CJ_mm

    def s_at(self, t_s: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """Actuator length s(t) in mm of the constant-rate law (Section 2.2), t in s."""
        return self.s0_mm + self.rate_mm_s * np.asarray(t_s, dtype=float)


class SolverConstants(NamedTuple):
    """Plain floats derived from a :class:`Geometry`, in mm and rad."""

    ax: float
    ay: float
    cx: float
    cy: float
    gx: float
    gy: float
    ux: float           # unit vector A->C
    uy: float
    d0: float           # |AC|, Eq. (5)
    b: float
    b2: float
    g2: float
    h2: float
    sign_b: float
    sign_h: float
    delta_off_rad: float  # theta - phi: delta = beta + delta_off, Eq. (11)
    delta_off_deg: float
    phi_deg: float
    psi_deg: float
    offsets: tuple[tuple[float, float], ...]


def _polar(r: Any, angle_rad: Any, xp: Any = math) -> tuple[Any, Any]:
    return r * xp.cos(angle_rad), r * xp.sin(angle_rad)


def block_offsets(g: Any, xp: Any = math) -> dict[str, tuple[Any, Any]]:
    """Offsets from C of the block joints at beta = 0, by joint name, in mm.

    ``g`` is a :class:`Geometry`, or anything with its BC_mm ... KL_mm and theta_deg, phi_deg,
    psi_deg attributes: with ``xp=numpy`` those may be arrays, real or complex (one value per
    sampled geometry, see :mod:`gear_kinematics.model.sensitivity`).
    """
    # v * (pi / 180) is math.radians(v) to the bit, and complex-safe (numpy's radians is not).
    theta, phi, psi = (v * (xp.pi / 180.0) for v in (g.theta_deg, g.phi_deg, g.psi_deg))
    delta = theta - phi                      # Eq. (11) at beta = 0: direction of CI
    tau = delta + xp.pi / 2 - psi            # Eq. (28): direction of EF
    sigma = tau + xp.pi / 2                  # Eq. (29): direction of FK
    b = (g.BC_mm, 0.0 * g.BC_mm)
    d = _polar(g.CD_mm, -phi, xp)            # Eqs. (7)-(8)
    i = _polar(g.CI_mm, delta, xp)           # Eqs. (9)-(10)
    j = _polar(g.CD_mm * xp.cos(theta), delta, xp)   # Eqs. (15)-(16): CJ = CD cos(theta)
    je = _polar(g.JE_mm, delta - xp.pi / 2, xp)  # Eqs. (17)-(18): JE is normal to CI
    e = (j[0] + je[0], j[1] + je[1])
    ef = _polar(g.EF_mm, tau, xp)
    f = (e[0] + ef[0], e[1] + ef[1])
    fk = _polar(g.KL_mm / 2, sigma, xp)      # F is at mid-span of KL
    k = (f[0] + fk[0], f[1] + fk[1])
    l_ = (f[0] - fk[0], f[1] - fk[1])
    return {'B': b, 'D': d, 'E': e, 'F': f, 'I': i, 'J': j, 'K': k, 'L': l_}


def _block_offsets_mm(g: Geometry) -> npt.NDArray[np.float64]:
    by_name = block_offsets(g)
    return np.array([by_name[name] for name in BLOCK_JOINTS], dtype=float)
