"""Closed-form positions, velocities and accelerations of every mobile joint (Section 2.1).

The single input is the actuator length s = |AB|. Triangle ABC gives B and the block angle
beta (Eqs. 1-4); the rigid block turns about C with beta, so every block joint is a constant
offset rotated by beta (Eqs. 7-18, 24-27); the guiding dyad GH-HI closes on I and gives H
(Eqs. 13-14, 22-23).

Derivatives are exact, not numerical. Differentiating the loop closures |B - A| = s and
|H - I| = h once and twice gives (with J the +90 degree rotation, w = B - C, m = B - A,
p = H - G, q = H - I)::

    beta_dot  = s s_dot / (m . J w)
    beta_ddot = (s_dot^2 + s s_ddot - beta_dot^2 (b^2 - m . w)) / (m . J w)
    eta_dot   = q . I_dot / (q . J p)
    eta_ddot  = (q . I_ddot + eta_dot^2 q . p - |H_dot - I_dot|^2) / (q . J p)

where eta is the direction of G->H. A block joint P then moves with
P_dot = beta_dot J (P - C) and P_ddot = beta_ddot J (P - C) - beta_dot^2 (P - C), and
H_dot = eta_dot J p, H_ddot = eta_ddot J p - eta_dot^2 p. The denominators vanish exactly
at the dead centres of triangle ABC and of the dyad, which :func:`solve` refuses.

One kernel serves both the scalar call (plain floats and :mod:`math`, the node's per-message
path) and the vectorised call (numpy arrays over a leading stations axis).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass
import math
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from gear_kinematics.errors import AssemblyError, Loop
from gear_kinematics.model.geometry import Geometry
from gear_kinematics.model.kernel import kernel, ScalarOps, solve_arrays
from gear_kinematics.model.topology import (
    ANGLES,
    MOBILE_JOINTS,
    STORAGE_ORDER,
)

FloatArray = npt.NDArray[np.float64]

# Row of each joint in the (9, 2, ...) arrays: the block joints first, then H.
_ROW = {name: i for i, name in enumerate(STORAGE_ORDER)}
_ANGLE_ROW = {name: i for i, name in enumerate(ANGLES)}

REASON_ABC = Loop.ABC.value
REASON_DYAD = Loop.DYAD.value
REASON_INPUT = 'actuator length and its rates must be finite numbers'
REASON_OVERFLOW = 'velocities or accelerations overflow (s_dot_mm_s or s_ddot_mm_s2 too large)'


class JointArrays(Mapping[str, FloatArray]):
    """Read-only mapping joint name -> array of shape (N, 2) (or (2,) for a scalar call).

    A view into one array of shape (9, 2, N) (or (9, 2)), available as :attr:`data`, whose
    rows follow :data:`STORAGE_ORDER`.
    """

    __slots__ = ('data',)

    def __init__(self, data: FloatArray) -> None:
        self.data = data

    def __getitem__(self, name: str) -> FloatArray:
        view: FloatArray = self.data[_ROW[name]].T
        return view

    def __iter__(self) -> Iterator[str]:
        return iter(MOBILE_JOINTS)

    def __len__(self) -> int:
        return len(MOBILE_JOINTS)


class AngleArrays(Mapping[str, FloatArray]):
    """Read-only mapping angle name (:data:`ANGLES`) -> array of shape (N,) (or scalar)."""

    __slots__ = ('data',)

    def __init__(self, data: FloatArray) -> None:
        self.data = data

    def __getitem__(self, name: str) -> FloatArray:
        return self.data[_ANGLE_ROW[name]]  # type: ignore[no-any-return]

    def __iter__(self) -> Iterator[str]:
        return iter(ANGLES)

    def __len__(self) -> int:
        return len(ANGLES)


#: Row order of :attr:`JointArrays.data`.


@dataclass(frozen=True)
class Solution:
    """The full kinematic state at one or more stations.

    Shapes are (N,) per quantity and (N, 2) per joint vector for an array input of N stations;
    () and (2,) for a scalar input. Units are the paper's: mm, mm/s, mm/s^2, degrees, deg/s.
    Angles of atan2 origin (alpha, beta, nu, lambda) lie in (-180, 180]; the others are the
    linear functions of beta of Eqs. (11), (12), (21), (28), (29). Use :func:`unwrap_deg` to
    make them continuous along a stroke (Section 3.1).
    """

    s_mm: FloatArray
    s_dot_mm_s: FloatArray
    s_ddot_mm_s2: FloatArray
    position: JointArrays
    velocity: JointArrays
    acceleration: JointArrays
    angle_deg: AngleArrays
    angle_rate_deg_s: AngleArrays
    d2_mm: FloatArray
    d2_rate_mm_s: FloatArray
    mu_H_deg: FloatArray
    mu_B_deg: FloatArray


class ScalarSolution(NamedTuple):
    """The kinematic state at one station in plain floats: :func:`solve_scalar`'s result.

    The same quantities and units as :class:`Solution` (mm, mm/s, mm/s^2, degrees, deg/s);
    joint vectors are lists of (x, y) in :data:`STORAGE_ORDER` (the block joints, then H) and
    angles are lists in :data:`ANGLES` order.
    """

    s_mm: float
    s_dot_mm_s: float
    s_ddot_mm_s2: float
    position: list[tuple[float, float]]
    velocity: list[tuple[float, float]]
    acceleration: list[tuple[float, float]]
    angle_deg: list[float]
    angle_rate_deg_s: list[float]
    d2_mm: float
    d2_rate_mm_s: float
    mu_H_deg: float
    mu_B_deg: float


def unwrap_deg(angle_deg: npt.ArrayLike, axis: int = -1) -> FloatArray:
    """Unwrap angles in degrees along ``axis`` by multiples of 360 (Section 3.1)."""
    return np.unwrap(np.asarray(angle_deg, dtype=float), period=360.0, axis=axis)


def _check_finite(values: tuple[Any, ...], names: tuple[str, ...]) -> None:
    for value, name in zip(values, names, strict=True):
        finite = np.isfinite(value)
        if not np.all(finite):
            station = int(np.argmin(finite)) if np.ndim(finite) else 0
            bad = float(np.ravel(value)[station])
            raise AssemblyError(station, bad, f'{name} must be a finite number, got {bad!r}')


def solve(geometry: Geometry, s_mm: npt.ArrayLike, s_dot_mm_s: npt.ArrayLike = 0.0,
          s_ddot_mm_s2: npt.ArrayLike = 0.0) -> Solution:
    """Solve the linkage at one or many actuator lengths.

    Parameters
    ----------
    geometry : Geometry
        The mechanism (see :func:`gear_kinematics.load_geometry`).
    s_mm : float or array-like, shape (N,)
        Actuator length |AB| in mm.
    s_dot_mm_s, s_ddot_mm_s2 : float or array-like, shape (N,)
        Its first and second time derivatives, in mm/s and mm/s^2; broadcast against s_mm.

    Returns
    -------
    Solution
        Positions, velocities and accelerations of the nine mobile joints, the nine angles
        and their rates, d2, mu_H and mu_B. A scalar s_mm gives scalar quantities and (2,)
        vectors.

    Raises
    ------
    AssemblyError
        At the first station where an input is not finite, triangle ABC does not close or the
        guiding dyad cannot reach I. No NaN is ever returned in its place.
    """
    k = geometry.solver_constants
    if isinstance(s_mm, float) and isinstance(s_dot_mm_s, float) \
            and isinstance(s_ddot_mm_s2, float):
        return _scalar_as_solution(solve_scalar(geometry, s_mm, s_dot_mm_s, s_ddot_mm_s2))
    s_arr = np.asarray(s_mm, dtype=float)
    if s_arr.ndim == 0:
        return solve(geometry, float(s_arr), float(np.asarray(s_dot_mm_s)),
                     float(np.asarray(s_ddot_mm_s2)))
    if s_arr.ndim != 1:
        raise ValueError(f's_mm must be a scalar or have shape (N,), got {s_arr.shape}')
    sd_arr = np.broadcast_to(np.asarray(s_dot_mm_s, dtype=float), s_arr.shape)
    sdd_arr = np.broadcast_to(np.asarray(s_ddot_mm_s2, dtype=float), s_arr.shape)
    _check_finite((s_arr, sd_arr, sdd_arr), _RATE_NAMES)
    s, sd, sdd = s_arr, sd_arr, sdd_arr
    with np.errstate(over='ignore', invalid='ignore', divide='ignore'):  # checked below
        state = solve_arrays(k, s, sd, sdd)
    pos, vel, acc, angle, rate, d2, d2_rate, mu_h, mu_b = state
    _check_overflow(s, (acc, vel, rate, d2_rate))
    return Solution(
        s_mm=s, s_dot_mm_s=sd, s_ddot_mm_s2=sdd,
        position=JointArrays(pos), velocity=JointArrays(vel), acceleration=JointArrays(acc),
        angle_deg=AngleArrays(angle), angle_rate_deg_s=AngleArrays(rate),
        d2_mm=d2, d2_rate_mm_s=d2_rate, mu_H_deg=mu_h, mu_B_deg=mu_b)


def solve_scalar(geometry: Geometry, s_mm: float, s_dot_mm_s: float = 0.0,
                 s_ddot_mm_s2: float = 0.0) -> ScalarSolution:
    """Solve the linkage at one actuator length, in plain floats (the node's per-sample path).

    The kernel of :func:`solve` on Python floats and :mod:`math`, with no numpy call: the
    same operations, so the same bits as a scalar :func:`solve`.

    Parameters
    ----------
    geometry : Geometry
        The mechanism.
    s_mm, s_dot_mm_s, s_ddot_mm_s2 : float
        Actuator length (mm) and its first and second time derivatives (mm/s, mm/s^2).

    Raises
    ------
    AssemblyError
        As :func:`solve`: an input that is not finite, a loop that does not close
        (:attr:`~gear_kinematics.errors.AssemblyError.loop` says which), or rates that
        overflow.
    """
    if not (math.isfinite(s_mm) and math.isfinite(s_dot_mm_s) and math.isfinite(s_ddot_mm_s2)):
        _check_finite((s_mm, s_dot_mm_s, s_ddot_mm_s2), _RATE_NAMES)
    pos, vel, acc, angle, rate, d2, d2_rate, mu_h, mu_b = kernel(
        geometry.solver_constants, s_mm, s_dot_mm_s, s_ddot_mm_s2, ScalarOps)
    # One sum finds an inf or NaN among the rates (a sum of finite values that overflows is
    # an overflow too); positions and angles are finite for finite inputs.
    total = d2_rate + sum(rate)
    for x, y in vel:
        total += x + y
    for x, y in acc:
        total += x + y
    if not math.isfinite(total):
        raise AssemblyError(0, float(s_mm), REASON_OVERFLOW)
    return ScalarSolution(s_mm, s_dot_mm_s, s_ddot_mm_s2, pos, vel, acc, angle, rate, d2,
                          d2_rate, mu_h, mu_b)


def _scalar_as_solution(one: ScalarSolution) -> Solution:
    """A :class:`Solution` of 0-d and (2,) arrays holding one scalar station."""
    return Solution(
        s_mm=np.asarray(one.s_mm), s_dot_mm_s=np.asarray(one.s_dot_mm_s),
        s_ddot_mm_s2=np.asarray(one.s_ddot_mm_s2),
        position=JointArrays(np.array(one.position)),
        velocity=JointArrays(np.array(one.velocity)),
        acceleration=JointArrays(np.array(one.acceleration)),
        angle_deg=AngleArrays(np.array(one.angle_deg)),
        angle_rate_deg_s=AngleArrays(np.array(one.angle_rate_deg_s)),
        d2_mm=np.asarray(one.d2_mm), d2_rate_mm_s=np.asarray(one.d2_rate_mm_s),
        mu_H_deg=np.asarray(one.mu_H_deg), mu_B_deg=np.asarray(one.mu_B_deg))


_RATE_NAMES = ('s_mm', 's_dot_mm_s', 's_ddot_mm_s2')
_SUM_CHECK_SIZE = 4096  # above this, _check_overflow sums first (cheaper than isfinite)


def _check_overflow(s: Any, values: tuple[Any, ...]) -> None:
    """Raise at the first station whose rates overflowed: finite inputs, no silent inf/NaN."""
    for value in values:
        if value.size > _SUM_CHECK_SIZE:
            # One pass, no temporary: a NaN or inf anywhere makes the sum non-finite (a sum
            # that overflows from finite values only costs the exact check below).
            with np.errstate(over='ignore', invalid='ignore'):
                total = float(np.sum(value))
            if math.isfinite(total):
                continue
        finite = np.isfinite(value)
        if not finite.all():
            ok = finite.reshape(-1, *np.shape(s)).all(axis=0)
            station = int(np.argmin(ok)) if np.ndim(ok) else 0
            raise AssemblyError(station, float(np.ravel(s)[station]), REASON_OVERFLOW)


def assembles(geometry: Geometry, s_mm: npt.ArrayLike) -> npt.NDArray[np.bool_]:
    """Mask of the stations at which the linkage assembles (both loops close), shape (N,)."""
    k = geometry.solver_constants
    s = np.asarray(s_mm, dtype=float)
    with np.errstate(over='ignore', invalid='ignore', divide='ignore'):
        along = (s * s - k.b2 + k.d0 * k.d0) / (2.0 * k.d0)
        ok_b = (s * s - along * along > 0.0) & (s > 0.0)
        d2 = d2_mm(geometry, np.where(ok_b, s, k.d0))
        g, h = math.sqrt(k.g2), math.sqrt(k.h2)
        ok_h = (d2 < g + h) & (d2 > abs(g - h))
    return np.asarray(ok_b & ok_h & np.isfinite(s))


def beta_rad(geometry: Geometry, s_mm: npt.ArrayLike) -> FloatArray:
    """Block angle beta (direction of C->B, Eq. 4) in rad, for lengths where ABC closes."""
    k = geometry.solver_constants
    s = np.asarray(s_mm, dtype=float)
    along = (s * s - k.b2 + k.d0 * k.d0) / (2.0 * k.d0)
    off = k.sign_b * np.sqrt(s * s - along * along)
    bx = k.ax + along * k.ux - off * k.uy
    by = k.ay + along * k.uy + off * k.ux
    beta: FloatArray = np.arctan2(by - k.cy, bx - k.cx)
    return beta


def d2_mm(geometry: Geometry, s_mm: npt.ArrayLike) -> FloatArray:
    """Distance d2 = |GI| of Eq. (22) in mm; it depends on the driving loop only."""
    k = geometry.solver_constants
    delta = beta_rad(geometry, s_mm) + k.delta_off_rad
    ix = k.cx + geometry.CI_mm * np.cos(delta)
    iy = k.cy + geometry.CI_mm * np.sin(delta)
    return np.hypot(ix - k.gx, iy - k.gy)
