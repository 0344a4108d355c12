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
from gear_kinematics.model.geometry import Geometry, SolverConstants
from gear_kinematics.model.topology import (
    ANGLES,
    BLOCK_JOINTS,
    DYAD_JOINT,
    MOBILE_JOINTS,
    STORAGE_ORDER,
)

FloatArray = npt.NDArray[np.float64]

#: The nine orientation angles of Table 2, in the order the sweep CSV uses.

# Row of each joint in the (9, 2, ...) arrays: the block joints first, then H.
_ROW = {name: i for i, name in enumerate(STORAGE_ORDER)}
_N_BLOCK = len(BLOCK_JOINTS)
_N_JOINTS = len(STORAGE_ORDER)
_N_ANGLES = len(ANGLES)
_ANGLE_ROW = {name: i for i, name in enumerate(ANGLES)}
_DEG = 180.0 / math.pi
_I_ROW = BLOCK_JOINTS.index('I')
_H_ROW = STORAGE_ORDER.index(DYAD_JOINT)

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


class _ScalarOps:
    """Plain-float operations: the per-message path, free of numpy call overhead."""

    sqrt = staticmethod(math.sqrt)
    atan2 = staticmethod(math.atan2)
    fabs = staticmethod(abs)

    @staticmethod
    def require(ok: Any, s: Any, reason: Loop) -> None:
        if not ok:
            raise AssemblyError(0, float(s), reason)

    @staticmethod
    def block(k: SolverConstants, cb: float, sb: float, bd: float, bdd: float
              ) -> tuple[list[tuple[float, float]], ...]:
        bd2 = bd * bd
        nbd = -bd
        nbdd = -bdd
        cx, cy = k.cx, k.cy
        pos: list[tuple[float, float]] = []
        vel: list[tuple[float, float]] = []
        acc: list[tuple[float, float]] = []
        add_pos, add_vel, add_acc = pos.append, vel.append, acc.append
        for ox, oy in k.offsets:
            rx = ox * cb - oy * sb
            ry = ox * sb + oy * cb
            add_pos((cx + rx, cy + ry))
            add_vel((nbd * ry, bd * rx))
            add_acc((nbdd * ry - bd2 * rx, bdd * rx - bd2 * ry))
        return pos, vel, acc

    @staticmethod
    def finish(rows: tuple[list[tuple[float, float]], ...], h: tuple[tuple[float, float], ...],
               angles: list[float], rates: list[float]
               ) -> tuple[list[tuple[float, float]], list[tuple[float, float]],
                          list[tuple[float, float]], list[float], list[float]]:
        pos, vel, acc = rows
        pos.append(h[0])
        vel.append(h[1])
        acc.append(h[2])
        return pos, vel, acc, angles, rates


class _ArrayOps:
    """Numpy operations over a leading stations axis, writing into preallocated outputs.

    One instance covers one window of stations: ``vectors`` are the (9, 2, *n) position,
    velocity and acceleration views and ``angle``, ``rate`` the (9, *n) views it fills (n the
    shape of the stations, (n,) for one geometry, (geometries, stations) for many). With
    ``ok`` (a boolean view of shape n), a loop that does not close is recorded there instead
    of raised, and the stations concerned are left to hold NaN (see :func:`solve_stations`).
    """

    sqrt = staticmethod(np.sqrt)
    atan2: Any = staticmethod(np.arctan2)     # Any: the complex-step subclass replaces them
    fabs: Any = staticmethod(np.abs)

    __slots__ = ('vectors', 'angle', 'rate', 'ok')

    def __init__(self, vectors: tuple[FloatArray, FloatArray, FloatArray], angle: FloatArray,
                 rate: FloatArray, ok: npt.NDArray[np.bool_] | None = None) -> None:
        self.vectors = vectors
        self.angle = angle
        self.rate = rate
        self.ok = ok

    def require(self, ok: Any, s: Any, reason: Loop) -> None:
        if self.ok is not None:
            self.ok &= ok
        elif not np.all(ok):
            station = int(np.argmin(ok))
            raise AssemblyError(station, float(s[station].real), reason)

    def block(self, k: SolverConstants, cb: FloatArray, sb: FloatArray, bd: FloatArray,
              bdd: FloatArray) -> tuple[FloatArray, ...]:
        # The operations of the scalar path, in its order (so the bits agree), but every
        # (8, n) product lands in an output row: rows not yet final serve as scratch, so no
        # (8, n) temporary is allocated.
        pos, vel, acc = self.vectors
        ox, oy = _offset_columns(k, cb.ndim)
        rx, ry = pos[:_N_BLOCK, 0], pos[:_N_BLOCK, 1]    # r = P - C until C is added last
        vx, vy, ax, ay = vel[:_N_BLOCK, 0], vel[:_N_BLOCK, 1], acc[:_N_BLOCK, 0], acc[:_N_BLOCK, 1]
        np.multiply(ox, cb, out=rx)
        rx -= np.multiply(oy, sb, out=ax)
        np.multiply(ox, sb, out=ry)
        ry += np.multiply(oy, cb, out=ax)
        bd2 = bd * bd
        np.multiply(rx, bd2, out=ay)
        np.multiply(ry, -bdd, out=ax)
        ax -= ay
        np.multiply(ry, bd2, out=vx)
        np.multiply(rx, bdd, out=ay)
        ay -= vx
        np.multiply(ry, -bd, out=vx)
        np.multiply(rx, bd, out=vy)
        rx += k.cx
        ry += k.cy
        return pos, vel, acc

    def finish(self, rows: tuple[FloatArray, ...], h: tuple[tuple[FloatArray, FloatArray], ...],
               angles: list[Any], rates: list[Any]) -> tuple[FloatArray, ...]:
        for full, (hx, hy) in zip(rows, h, strict=True):
            full[_H_ROW, 0] = hx
            full[_H_ROW, 1] = hy
        for i, (a, r) in enumerate(zip(angles, rates, strict=True)):
            self.angle[i] = a
            self.rate[i] = r
        return rows[0], rows[1], rows[2], self.angle, self.rate


#: Stations per pass of the vectorised kernel: small enough that its temporaries stay in
#: cache, large enough that the per-call overhead of numpy stays small.
_CHUNK = 8192


def _solve_arrays(k: SolverConstants, s: Any, sd: Any, sdd: Any,
                  ok: npt.NDArray[np.bool_] | None = None) -> tuple[Any, ...]:
    """Run the kernel over ``s`` in windows of about :data:`_CHUNK` stations into full outputs.

    ``s`` has shape (n,) or (rows, columns); then each window is a band of rows, and array
    constants of ``k`` (shape (rows, 1) or (rows, columns), see :func:`solve_stations`) are
    windowed with it. With ``ok``, failed loop closures are recorded there, not raised.
    """
    n = s.shape[0]
    shape = s.shape
    arrays = tuple(_array_constants(k))
    dtype = np.result_type(s, *arrays)
    vectors = (np.empty((_N_JOINTS, 2, *shape), dtype), np.empty((_N_JOINTS, 2, *shape), dtype),
               np.empty((_N_JOINTS, 2, *shape), dtype))
    angle = np.empty((_N_ANGLES, *shape), dtype)
    rate = np.empty((_N_ANGLES, *shape), dtype)
    scalars = np.empty((4, *shape), dtype)                      # d2, d2_rate, mu_h, mu_b
    ops_type = _ComplexStepOps if np.issubdtype(dtype, np.complexfloating) else _ArrayOps
    rows = max(1, _CHUNK // max(1, math.prod(shape[1:])))
    per_row = bool(arrays)
    try:
        for i in range(0, n, rows):
            w = slice(i, i + rows)
            ops = ops_type((vectors[0][:, :, w], vectors[1][:, :, w], vectors[2][:, :, w]),
                           angle[:, w], rate[:, w], None if ok is None else ok[w])
            out = _kernel(_window(k, w, n) if per_row else k, s[w], sd[w], sdd[w], ops)
            scalars[:, w] = out[5:]
    except AssemblyError:
        if n <= rows:
            raise
        # Report what one pass over all stations reports: the first station that fails the
        # first check (triangle ABC before the dyad), not the first failing window.
        _kernel(k, s, sd, sdd, ops_type(vectors, angle, rate))
        raise
    return (*vectors, angle, rate, scalars[0], scalars[1], scalars[2], scalars[3])


def _array_constants(k: SolverConstants) -> Iterator[Any]:
    """The constants of ``k`` that are arrays (per-station geometry), offsets included."""
    for name in k._fields:
        value = getattr(k, name)
        if isinstance(value, np.ndarray):
            yield value
    for pair in k.offsets:
        for value in pair:
            if isinstance(value, np.ndarray):
                yield value


def _window(k: SolverConstants, w: slice, n: int) -> SolverConstants:
    """``k`` with its per-row array constants cut to the rows ``w`` (scalars as they are)."""
    def cut(value: Any) -> Any:
        if isinstance(value, np.ndarray) and value.ndim and value.shape[0] == n:
            return value[w]
        return value

    fields = {name: cut(getattr(k, name)) for name in k._fields if name != 'offsets'}
    return k._replace(offsets=tuple((cut(x), cut(y)) for x, y in k.offsets), **fields)


def _offset_columns(k: SolverConstants, ndim: int) -> tuple[Any, Any]:
    """The block offsets as two (8, ...) arrays broadcasting against stations of ``ndim``."""
    if not isinstance(k.offsets[0][0], np.ndarray):    # one geometry: the same for every station
        shape = (-1, *(1,) * ndim)
        return (np.array([o[0] for o in k.offsets]).reshape(shape),
                np.array([o[1] for o in k.offsets]).reshape(shape))
    return (np.array(np.broadcast_arrays(*(o[0] for o in k.offsets))),
            np.array(np.broadcast_arrays(*(o[1] for o in k.offsets))))


def _atan2_complex_step(y: Any, x: Any) -> Any:
    """atan2 continued to complex arguments with an infinitesimal imaginary part.

    The real part is atan2 of the real parts; the imaginary part carries the first-order
    derivative, (x y' - y x') / (x^2 + y^2), as complex-step differentiation needs.
    """
    xr, yr = np.real(x), np.real(y)
    return np.arctan2(yr, xr) + 1j * ((xr * np.imag(y) - yr * np.imag(x)) / (xr * xr + yr * yr))


def _fabs_complex_step(z: Any) -> Any:
    """|z| continued to complex z with an infinitesimal imaginary part: z sign(Re z)."""
    return np.where(np.real(z) < 0.0, -z, z)


class _ComplexStepOps(_ArrayOps):
    """The array operations on complex inputs, for complex-step derivatives of the kernel."""

    __slots__ = ()
    atan2 = staticmethod(_atan2_complex_step)
    fabs = staticmethod(_fabs_complex_step)


class StationState(NamedTuple):
    """The raw kernel state at stations of shape n (see :func:`solve_stations`).

    Units as in :class:`Solution`. ``position``, ``velocity``, ``acceleration`` have shape
    (9, 2, *n), rows in :data:`STORAGE_ORDER`; ``angle_deg`` and ``angle_rate_deg_s`` (9, *n)
    in :data:`ANGLES` order; the rest shape n. ``ok`` is False where a loop did not close:
    every other value of such a station is meaningless (NaN or not) and must not be used.
    """

    position: Any
    velocity: Any
    acceleration: Any
    angle_deg: Any
    angle_rate_deg_s: Any
    d2_mm: Any
    d2_rate_mm_s: Any
    mu_H_deg: Any
    mu_B_deg: Any
    ok: npt.NDArray[np.bool_]


def solve_stations(constants: SolverConstants, s_mm: npt.ArrayLike,
                   s_dot_mm_s: npt.ArrayLike = 0.0, s_ddot_mm_s2: npt.ArrayLike = 0.0
                   ) -> StationState:
    """The kernel over many geometries at once, reporting (not raising) assembly failures.

    Parameters
    ----------
    constants : SolverConstants
        Constants of one geometry (floats), or of many: then each field may be an array that
        broadcasts against ``s_mm`` with the same number of dimensions, e.g. shape
        (geometries, 1) for stations of shape (geometries, stations). Complex values (an
        infinitesimal imaginary part in a parameter or in s) give complex-step derivatives.
    s_mm : array-like, shape (n,) or (geometries, stations)
        Actuator lengths in mm, real or complex.
    s_dot_mm_s, s_ddot_mm_s2 : array-like
        Their time derivatives (mm/s, mm/s^2), broadcast against ``s_mm``.

    Returns
    -------
    StationState
        With ``ok`` the mask of the stations at which both loops close.
    """
    s = np.asarray(s_mm)
    if s.ndim not in (1, 2):
        raise ValueError(f's_mm must have shape (n,) or (geometries, stations), got {s.shape}')
    for value in _array_constants(constants):
        if value.ndim != s.ndim:
            raise ValueError(f'array constants must have {s.ndim} dimensions like s_mm, '
                             f'got shape {value.shape}')
    sd = np.broadcast_to(np.asarray(s_dot_mm_s), s.shape)
    sdd = np.broadcast_to(np.asarray(s_ddot_mm_s2), s.shape)
    ok = np.ones(s.shape, dtype=bool)
    with np.errstate(over='ignore', invalid='ignore', divide='ignore'):
        state = _solve_arrays(constants, s, sd, sdd, ok)
    ok &= np.isfinite(s)
    return StationState._make((*state, ok))


def _kernel(k: SolverConstants, s: Any, sd: Any, sdd: Any, ops: Any) -> tuple[Any, ...]:
    """Evaluate the state for floats or arrays; see the module docstring for the equations."""
    sqrt = ops.sqrt
    # Triangle ABC (Eqs. 1-2): B on the circle (C, b) at distance s from A.
    s2 = s * s
    along = (s2 - k.b2 + k.d0 * k.d0) / (2.0 * k.d0)
    off2 = s2 - along * along
    ops.require((off2 > 0.0) & (s > 0.0), s, Loop.ABC)  # a length is positive
    off = k.sign_b * sqrt(off2)
    bx = k.ax + along * k.ux - off * k.uy
    by = k.ay + along * k.uy + off * k.ux
    wx = bx - k.cx
    wy = by - k.cy
    mx = bx - k.ax
    my = by - k.ay
    cr_b = wx * my - wy * mx                       # m . J w
    m_dot_w = mx * wx + my * wy
    bd = s * sd / cr_b                             # beta_dot, rad/s
    bdd = (sd * sd + s * sdd - bd * bd * (k.b2 - m_dot_w)) / cr_b
    cb = wx / k.b
    sb = wy / k.b
    rows = ops.block(k, cb, sb, bd, bdd)

    # Guiding dyad (Eqs. 13-14, 22-23): H on circle (G, g) at distance h from I.
    ix, iy = rows[0][_I_ROW]
    ivx, ivy = rows[1][_I_ROW]
    iax, iay = rows[2][_I_ROW]
    gix = ix - k.gx
    giy = iy - k.gy
    d2 = sqrt(gix * gix + giy * giy)
    along = (k.g2 - k.h2 + d2 * d2) / (2.0 * d2)
    off2 = k.g2 - along * along
    ops.require(off2 > 0.0, s, Loop.DYAD)
    off = k.sign_h * sqrt(off2)
    ux = gix / d2
    uy = giy / d2
    px = along * ux - off * uy                     # p = H - G
    py = along * uy + off * ux
    hx = k.gx + px
    hy = k.gy + py
    qx = hx - ix                                   # q = H - I
    qy = hy - iy
    cr_h = px * qy - py * qx                       # q . J p
    ed = (qx * ivx + qy * ivy) / cr_h              # eta_dot
    hvx = -ed * py
    hvy = ed * px
    rvx = hvx - ivx
    rvy = hvy - ivy
    ed2 = ed * ed
    edd = (qx * iax + qy * iay + ed2 * (qx * px + qy * py)
           - (rvx * rvx + rvy * rvy)) / cr_h
    hax = -edd * py - ed2 * px
    hay = edd * px - ed2 * py

    # Orientation angles (Eqs. 3-4, 11-12, 19-21, 28-29) and their rates, in degrees.
    beta = ops.atan2(wy, wx) * _DEG
    delta = beta + k.delta_off_deg
    gamma = delta + 90.0
    tau = gamma - k.psi_deg
    angles = [ops.atan2(-my, -mx) * _DEG,          # alpha: B->A
              beta,                                 # beta: C->B
              delta,                                # delta: C->I
              beta - k.phi_deg + 180.0,             # epsilon: D->C
              ops.atan2(-py, -px) * _DEG,           # nu: H->G
              ops.atan2(qy, qx) * _DEG,             # lambda: I->H
              gamma,                                # gamma: E->J
              tau,                                  # tau: E->F
              tau + 90.0]                           # sigma: F->K
    bd_deg = bd * _DEG                              # the block's rate, in deg/s
    rates = [bd * m_dot_w / s2 * _DEG,              # alpha_dot: d/dt atan2 of A - B
             bd_deg, bd_deg, bd_deg,                # beta, delta, epsilon turn with the block
             ed * _DEG,                             # nu turns with G->H
             (qx * rvy - qy * rvx) / k.h2 * _DEG,   # lambda_dot
             bd_deg, bd_deg, bd_deg]                # gamma, tau, sigma
    position, velocity, acceleration, angle, rate = ops.finish(
        rows, ((hx, hy), (hvx, hvy), (hax, hay)), angles, rates)
    d2_rate = (gix * ivx + giy * ivy) / d2
    mu_b = ops.atan2(ops.fabs(cr_b), m_dot_w) * _DEG     # between B->A and B->C
    mu_h = ops.atan2(ops.fabs(cr_h), px * qx + py * qy) * _DEG  # between H->G and H->I
    return position, velocity, acceleration, angle, rate, d2, d2_rate, mu_h, mu_b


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
        state = _solve_arrays(k, s, sd, sdd)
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
    pos, vel, acc, angle, rate, d2, d2_rate, mu_h, mu_b = _kernel(
        geometry.solver_constants, s_mm, s_dot_mm_s, s_ddot_mm_s2, _ScalarOps)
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
