"""The one kernel of the closed form (Section 2.1), over plain floats, arrays or complex steps.

:func:`kernel` runs the loop closures of triangle ABC and of the guiding dyad and the rigid
block's rotation (the equations are in :mod:`gear_kinematics.model.kinematics`) on whatever
its ``ops`` object provides: :class:`ScalarOps` (Python floats and :mod:`math`, the node's
per-sample path), :class:`ArrayOps` (numpy over a leading stations axis, in windows that stay
in cache) or :class:`ComplexStepOps` (complex steps, for the exact sensitivities of
:mod:`gear_kinematics.model.sensitivity`). One kernel, so the three agree by construction.
"""

from __future__ import annotations

from collections.abc import Iterator
import math
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from gear_kinematics.errors import AssemblyError, Loop
from gear_kinematics.model.geometry import SolverConstants
from gear_kinematics.model.topology import ANGLES, BLOCK_JOINTS, DYAD_JOINT, STORAGE_ORDER

FloatArray = npt.NDArray[np.float64]

_N_BLOCK = len(BLOCK_JOINTS)
_N_JOINTS = len(STORAGE_ORDER)
_N_ANGLES = len(ANGLES)
_DEG = 180.0 / math.pi
_I_ROW = BLOCK_JOINTS.index('I')
_H_ROW = STORAGE_ORDER.index(DYAD_JOINT)


class ScalarOps:
    """Plain-float operations: the per-message path, free of numpy call overhead."""

    sqrt = staticmethod(math.sqrt)
    atan2 = staticmethod(math.atan2)
    fabs = staticmethod(abs)

    @staticmethod
    def require(ok: Any, s: Any, reason: Loop) -> None:
        """Raise AssemblyError for ``reason`` unless the loop closes (``ok``)."""
        if not ok:
            raise AssemblyError(0, float(s), reason)

    @staticmethod
    def block(k: SolverConstants, cb: float, sb: float, bd: float, bdd: float
              ) -> tuple[list[tuple[float, float]], ...]:
        """Positions, velocities, accelerations of the block joints at one station."""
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
        """The block rows with H appended, and the angles and rates, as the outputs."""
        pos, vel, acc = rows
        pos.append(h[0])
        vel.append(h[1])
        acc.append(h[2])
        return pos, vel, acc, angles, rates


class ArrayOps:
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
        """Raise AssemblyError for ``reason`` at the first station where ``ok`` is false."""
        if self.ok is not None:
            self.ok &= ok
        elif not np.all(ok):
            station = int(np.argmin(ok))
            raise AssemblyError(station, float(s[station].real), reason)

    def block(self, k: SolverConstants, cb: FloatArray, sb: FloatArray, bd: FloatArray,
              bdd: FloatArray) -> tuple[FloatArray, ...]:
        """Positions, velocities, accelerations of the block joints, into the outputs."""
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
        """H's rows and the angles and rates written into the outputs, returned."""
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


def solve_arrays(k: SolverConstants, s: Any, sd: Any, sdd: Any,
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
    ops_type = ComplexStepOps if np.issubdtype(dtype, np.complexfloating) else ArrayOps
    rows = max(1, _CHUNK // max(1, math.prod(shape[1:])))
    per_row = bool(arrays)
    try:
        for i in range(0, n, rows):
            w = slice(i, i + rows)
            ops = ops_type((vectors[0][:, :, w], vectors[1][:, :, w], vectors[2][:, :, w]),
                           angle[:, w], rate[:, w], None if ok is None else ok[w])
            out = kernel(_window(k, w, n) if per_row else k, s[w], sd[w], sdd[w], ops)
            scalars[:, w] = out[5:]
    except AssemblyError:
        if n <= rows:
            raise
        # Report what one pass over all stations reports: the first station that fails the
        # first check (triangle ABC before the dyad), not the first failing window.
        kernel(k, s, sd, sdd, ops_type(vectors, angle, rate))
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


class ComplexStepOps(ArrayOps):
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
        state = solve_arrays(constants, s, sd, sdd, ok)
    ok &= np.isfinite(s)
    return StationState._make((*state, ok))


def kernel(k: SolverConstants, s: Any, sd: Any, sdd: Any, ops: Any) -> tuple[Any, ...]:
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
