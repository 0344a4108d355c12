"""An independent numeric solver checks the closed form of Section 2.1 (Eqs. 1-29).

The reference here uses none of the paper's equations and no circle intersection: it writes
the linkage as what Figure 2 and Table 2 define it to be, distances and fixed angles between
joints, as 18 polynomial constraints on the 18 coordinates of the nine mobile joints, and
solves them with Newton's method (Jacobian by complex-step differentiation of the
constraints), continued along the stroke from Table 2's printed wheel-down positions.

Velocities and accelerations are Richardson-extrapolated central differences *in time* of
the Newton positions, for actuator laws s(t) with known s_dot and s_ddot, so what is checked
is gk.solve's time-derivative path, s_ddot chain-rule term included.
"""

from __future__ import annotations

from collections.abc import Callable
import dataclasses
import functools
import math
from typing import NamedTuple

import numpy as np
import numpy.typing as npt
import pytest

import gear_kinematics as gk
from gear_kinematics.model.config import check_stroke
from gear_kinematics.model.dyad import analyse_dyad

Array = npt.NDArray[np.float64]
TABLE2 = gk.load_geometry()

#: The unknowns: the mobile joints, two coordinates each, in this order.
UNKNOWNS = ('B', 'D', 'I', 'J', 'E', 'F', 'K', 'L', 'H')

# Table 2, mobile joints at t = 0 (wheel-down), mm: the Newton start, near the right branch.
TABLE2_WHEEL_DOWN_MM = {
    'B': (259.31, -317.04), 'D': (331.69, -647.20), 'I': (420.43, -387.80),
    'J': (290.16, -410.67), 'E': (403.50, -1056.22), 'F': (566.49, -1056.20),
    'K': (566.48, -956.20), 'L': (566.50, -1156.20), 'H': (378.88, -207.53),
}
# Table 2, mobile joints at t = 8 s (retracted), mm.
TABLE2_RETRACTED_MM = {
    'B': (90.51, -367.24), 'D': (420.64, -294.71), 'I': (161.20, -206.09),
    'J': (184.13, -336.34), 'E': (829.63, -222.72), 'F': (829.53, -59.73),
    'K': (729.53, -59.79), 'L': (929.53, -59.67), 'H': (345.50, -222.11),
}

_COMPLEX_STEP = 1e-30
_NEWTON_TOL_MM = 1e-10
_FD_STEP_S = 1e-3        # Richardson on h and 2h: truncation O(h^4), rounding ~1e-5 mm/s^2
_BRANCH_STATIONS = 21    # continuation steps along the stroke, about 8 mm of s each
_TRACE_STATIONS = 41     # stations compared per actuator law


# --- the constraint system ---------------------------------------------------------------------

def _dot(u, v):
    return u[0] * v[0] + u[1] * v[1]


def _cross(u, v):
    return u[0] * v[1] - u[1] * v[0]


def _sub(p, q):
    return (p[0] - q[0], p[1] - q[1])


def _angle(u, v, angle_deg: float):
    """Zero when the angle from u to v is ``angle_deg``: |u||v| sin(angle(u, v) - angle)."""
    c, s = math.cos(math.radians(angle_deg)), math.sin(math.radians(angle_deg))
    return _cross(u, v) * c - _dot(u, v) * s


def residual(x, geometry: gk.Geometry, s_mm):
    """Evaluate the 18 constraints of the linkage, each zero when it holds, in mm^2.

    Parameters
    ----------
    x : array, shape (18, N), real or complex
        Coordinates of :data:`UNKNOWNS` in mm, x then y for each.
    geometry : Geometry
        The lengths and fixed angles (Table 2), nothing derived from them.
    s_mm : array, shape (N,)
        Actuator length |AB|.
    """
    p = {name: (x[2 * i], x[2 * i + 1]) for i, name in enumerate(UNKNOWNS)}
    A, C, G = geometry.A_mm, geometry.C_mm, geometry.G_mm
    B, D, J, E, F, K, L, H = (p[name] for name in 'BDJEFKLH')
    cb, cd, ci = _sub(B, C), _sub(D, C), _sub(p['I'], C)
    ej, ef = _sub(J, E), _sub(F, E)
    rows = [
        _dot(_sub(B, A), _sub(B, A)) - s_mm ** 2,             # |AB| = s, the actuator
        _dot(cb, cb) - geometry.BC_mm ** 2,                   # |CB| = b
        _dot(cd, cd) - geometry.CD_mm ** 2,                   # |CD| = c
        _angle(cb, cd, -geometry.phi_deg),                    # phi between CB and CD
        _dot(ci, ci) - geometry.CI_mm ** 2,                   # |CI| = d
        _angle(ci, cd, -geometry.theta_deg),                  # theta between CI and CD
        _cross(ci, _sub(J, C)),                               # J lies on CI ...
        _dot(_sub(D, J), ci),                                 # ... at the foot of D
        _dot(_sub(E, J), ci),                                 # JE is normal to CI
        _dot(ej, ej) - geometry.JE_mm ** 2,                   # |JE| = e
        _dot(ef, ef) - geometry.EF_mm ** 2,                   # |EF| = f
        _angle(ej, ef, -geometry.psi_deg),                    # psi between JE and EF
        K[0] + L[0] - 2.0 * F[0],                             # F at mid-span of KL
        K[1] + L[1] - 2.0 * F[1],
        _dot(_sub(K, L), _sub(K, L)) - geometry.KL_mm ** 2,   # |KL| = k
        _dot(_sub(K, F), ef),                                 # KL is normal to EF
        _dot(_sub(H, G), _sub(H, G)) - geometry.GH_mm ** 2,   # |GH| = g
        _dot(_sub(H, p['I']), _sub(H, p['I'])) - geometry.HI_mm ** 2,  # |HI| = h
    ]
    return np.array([np.broadcast_to(r, np.shape(s_mm)) for r in rows])


def _jacobian(x: Array, geometry: gk.Geometry, s_mm: Array) -> Array:
    """d(residual)/dx by complex step (exact to rounding: the constraints are polynomials)."""
    n = x.shape[1]
    jac = np.empty((n, 18, 18))
    xc = x.astype(complex)
    for k in range(18):
        xc[k] += 1j * _COMPLEX_STEP
        jac[:, :, k] = (residual(xc, geometry, s_mm).imag / _COMPLEX_STEP).T
        xc[k] = x[k]
    return jac


def newton(geometry: gk.Geometry, s_mm: Array, guess: Array) -> Array:
    """Solve :func:`residual` = 0 at every station from ``guess`` (18, N); returns (18, N)."""
    x = np.array(guess, dtype=float)
    s_mm = np.asarray(s_mm, dtype=float)
    for _ in range(40):
        r = residual(x, geometry, s_mm)
        step = np.linalg.solve(_jacobian(x, geometry, s_mm), r.T[..., None])[..., 0].T
        x -= step
        if np.max(np.abs(step)) < _NEWTON_TOL_MM:
            return x
    raise AssertionError('Newton did not converge')


def _pack(points: dict[str, tuple[float, float]]) -> Array:
    return np.array([c for name in UNKNOWNS for c in points[name]], dtype=float)[:, None]


def _unpack(x: Array) -> dict[str, Array]:
    """Joint name -> array of shape (N, 2), like Solution.position."""
    return {name: x[2 * i:2 * i + 2].T for i, name in enumerate(UNKNOWNS)}


# --- geometries, actuator laws, traces ---------------------------------------------------------

def _interpolate(a: gk.Geometry, b: gk.Geometry, w: float) -> gk.Geometry:
    """Move every number of geometry ``a`` a fraction ``w`` of the way to ``b``."""
    changes = {}
    for field in dataclasses.fields(gk.Geometry):
        va, vb = getattr(a, field.name), getattr(b, field.name)
        if isinstance(va, tuple):
            changes[field.name] = tuple(p + w * (q - p) for p, q in zip(va, vb, strict=True))
        elif isinstance(va, float):
            changes[field.name] = va + w * (vb - va)
    return dataclasses.replace(a, **changes)


def _reflect(point, a, b):
    """Mirror ``point`` in the line through a and b (an initial guess on the other branch)."""
    p, a, b = (np.asarray(v, dtype=float) for v in (point, a, b))
    u = (b - a) / np.linalg.norm(b - a)
    r = p - a
    return tuple(a + 2.0 * np.dot(r, u) * u - r)


def _perturbed_geometries(count: int) -> list[gk.Geometry]:
    """Table 2 with lengths, angles, fixed joints and the stroke moved by a few per cent.

    Candidates are kept when they assemble over the whole stroke (the loader's check and
    gk.assembles) with a margin of at least 1 mm to the dyad's dead centres, so that the
    finite differences of the reference stay accurate.
    """
    rng = np.random.default_rng(20260904)
    kept: list[gk.Geometry] = []
    while len(kept) < count:
        def scale(value: float, rel: float = 0.03) -> float:
            return float(value * (1.0 + rng.uniform(-rel, rel)))

        def shift(point: tuple[float, float], by: float = 8.0) -> tuple[float, float]:
            return (float(point[0] + rng.uniform(-by, by)),
                    float(point[1] + rng.uniform(-by, by)))

        candidate = dataclasses.replace(
            TABLE2, A_mm=shift(TABLE2.A_mm), C_mm=shift(TABLE2.C_mm), G_mm=shift(TABLE2.G_mm),
            BC_mm=scale(TABLE2.BC_mm), CD_mm=scale(TABLE2.CD_mm), CI_mm=scale(TABLE2.CI_mm),
            JE_mm=scale(TABLE2.JE_mm), EF_mm=scale(TABLE2.EF_mm), GH_mm=scale(TABLE2.GH_mm),
            HI_mm=scale(TABLE2.HI_mm), KL_mm=scale(TABLE2.KL_mm),
            theta_deg=scale(TABLE2.theta_deg), phi_deg=scale(TABLE2.phi_deg),
            psi_deg=scale(TABLE2.psi_deg), s0_mm=scale(TABLE2.s0_mm, 0.01),
            rate_mm_s=scale(TABLE2.rate_mm_s))
        try:
            check_stroke(candidate)
        except gk.ConfigError:
            continue
        t = np.linspace(-2 * _FD_STEP_S, candidate.stroke_time_s + 2 * _FD_STEP_S, 801)
        report = analyse_dyad(candidate)
        if (gk.assembles(candidate, candidate.s_at(t)).all()
                and min(report.stretch_margin_mm, report.fold_margin_mm) > 1.0):
            kept.append(candidate)
    return kept


class Law(NamedTuple):
    """An actuator law: s(t) in mm and its first two time derivatives."""

    s: Callable[[Array], Array]
    s_dot: Callable[[Array], Array]
    s_ddot: Callable[[Array], Array]


def _law(geometry: gk.Geometry, kind: str) -> Law:
    s0, rate, T = geometry.s0_mm, geometry.rate_mm_s, geometry.stroke_time_s
    if kind == 'constant-rate':      # Section 2.2: s = s0 + rate t
        return Law(lambda t: s0 + rate * t, lambda t: np.full_like(t, rate),
                   lambda t: np.zeros_like(t))
    stroke, w = rate * T, math.pi / T   # a smooth start and stop over the same stroke
    return Law(lambda t: s0 + 0.5 * stroke * (1.0 - np.cos(w * t)),
               lambda t: 0.5 * stroke * w * np.sin(w * t),
               lambda t: 0.5 * stroke * w * w * np.cos(w * t))


CASES: dict[str, tuple[gk.Geometry, dict[str, tuple[float, float]]]] = {
    'table2': (TABLE2, TABLE2_WHEEL_DOWN_MM),
    'table2-H-right': (dataclasses.replace(TABLE2, branch_H='right'), {
        **TABLE2_WHEEL_DOWN_MM,
        'H': _reflect(TABLE2_WHEEL_DOWN_MM['H'], TABLE2.G_mm, TABLE2_WHEEL_DOWN_MM['I'])}),
    **{f'perturbed-{i}': (g, TABLE2_WHEEL_DOWN_MM)
       for i, g in enumerate(_perturbed_geometries(4))},
}
LAWS = ('constant-rate', 'cosine')


class Trace(NamedTuple):
    """The Newton reference along a stroke and the closed form at the same instants."""

    t_s: Array
    position: dict[str, Array]
    velocity: dict[str, Array]
    acceleration: dict[str, Array]
    shifted: dict[int, dict[str, Array]]   # positions at t + m h, m = -2, -1, 1, 2
    closed: gk.Solution


@functools.lru_cache(maxsize=None)
def branch(case: str) -> tuple[Array, Array]:
    """Continue the Newton solution along the stroke: s (M,) and coordinates (18, M).

    It starts from Table 2's printed wheel-down positions; a perturbed geometry is reached
    from Table 2 by a homotopy at t = 0, so the solution stays on the same assembly branch.
    """
    geometry, guess_points = CASES[case]
    start = TABLE2 if case.startswith('perturbed') else geometry
    x = newton(start, np.array([start.s0_mm]), _pack(guess_points))
    if case.startswith('perturbed'):
        for w in np.linspace(0.1, 1.0, 10):
            step = _interpolate(TABLE2, geometry, float(w))
            x = newton(step, np.array([step.s0_mm]), x)
    s = np.linspace(geometry.s0_mm, geometry.s_end_mm, _BRANCH_STATIONS)
    columns = [x[:, 0]]
    for k in range(1, len(s)):
        guess = columns[-1] if k == 1 else 2.0 * columns[-1] - columns[-2]
        columns.append(newton(geometry, s[k:k + 1], guess[:, None])[:, 0])
    return s, np.array(columns).T


@functools.lru_cache(maxsize=None)
def trace(case: str, kind: str) -> Trace:
    """Solve the stations of a law from the continued branch, then difference in time."""
    geometry, _ = CASES[case]
    law = _law(geometry, kind)
    s_path, x_path = branch(case)
    t = np.linspace(0.0, geometry.stroke_time_s, _TRACE_STATIONS)
    s = law.s(t)
    guess = np.array([np.interp(s, s_path, row) for row in x_path])
    x0 = newton(geometry, s, guess)
    h = _FD_STEP_S
    at = {m: newton(geometry, law.s(t + m * h), x0) for m in (-2, -1, 1, 2)}
    vel = (8.0 * (at[1] - at[-1]) - (at[2] - at[-2])) / (12.0 * h)
    acc = (16.0 * (at[1] + at[-1]) - (at[2] + at[-2]) - 30.0 * x0) / (12.0 * h * h)
    closed = gk.solve(geometry, s, law.s_dot(t), law.s_ddot(t))
    return Trace(t, _unpack(x0), _unpack(vel), _unpack(acc),
                 {m: _unpack(x) for m, x in at.items()}, closed)


def _case_ids() -> list[tuple[str, str]]:
    return [(case, kind) for case in CASES for kind in LAWS]


# --- tests ---------------------------------------------------------------------------------------

@pytest.mark.parametrize(('printed', 'station'), [
    (TABLE2_WHEEL_DOWN_MM, 0), (TABLE2_RETRACTED_MM, -1)], ids=['t=0', 't=8s'])
def test_constraints_alone_reproduce_table2(printed, station):
    """Table 2, mobile joints: solving the constraints alone gives the printed positions.

    The Newton solution of the distance/angle constraints (no closed form) lies within
    +-0.02 mm of every position Table 2 prints at t = 0 and t = 8 s; the printed positions
    at t = 8 s come from the continued solution along the stroke.
    """
    result = trace('table2', 'constant-rate')
    for joint, ref in printed.items():
        np.testing.assert_allclose(result.position[joint][station], ref, rtol=0, atol=0.02)


@pytest.mark.parametrize(('case', 'kind'), _case_ids())
def test_positions_match_closed_form(case, kind):
    """Section 2.1, Eqs. (1)-(29): every joint position agrees with Newton within 1e-6 mm.

    Checked on Table 2, on its other H assembly branch and on four geometries perturbed by a
    few per cent, for the constant-rate law of Section 2.2 and a smooth cosine law.
    """
    result = trace(case, kind)
    for joint in gk.MOBILE_JOINTS:
        np.testing.assert_allclose(result.closed.position[joint], result.position[joint],
                                   rtol=0, atol=1e-6, err_msg=joint)


@pytest.mark.parametrize(('case', 'kind'), _case_ids())
def test_velocities_match_finite_differences(case, kind):
    """Section 2.1, first time derivatives: each joint within 1e-5 of its amplitude.

    The amplitude is the largest |v| of that joint over the stroke (Section 2.3's
    normalisation); the reference differences the Newton positions in time.
    """
    result = trace(case, kind)
    for joint in gk.MOBILE_JOINTS:
        closed = result.closed.velocity[joint]
        amplitude = np.max(np.linalg.norm(closed, axis=1))
        error = np.max(np.linalg.norm(closed - result.velocity[joint], axis=1))
        assert error <= 1e-5 * amplitude, (joint, error, amplitude)


@pytest.mark.parametrize(('case', 'kind'), _case_ids())
def test_accelerations_match_finite_differences(case, kind):
    """Section 2.1, second time derivatives: each joint within 1e-5 of its amplitude.

    For the cosine law s_ddot is non-zero, so the s_ddot term of the chain rule is checked.
    """
    result = trace(case, kind)
    for joint in gk.MOBILE_JOINTS:
        closed = result.closed.acceleration[joint]
        amplitude = np.max(np.linalg.norm(closed, axis=1))
        error = np.max(np.linalg.norm(closed - result.acceleration[joint], axis=1))
        assert error <= 1e-5 * amplitude, (joint, error, amplitude)


def _direction_deg(frm: Array, to: Array) -> Array:
    d = np.asarray(to) - np.asarray(frm)
    return np.degrees(np.arctan2(d[..., 1], d[..., 0]))


def _angles_from_positions(result: Trace, geometry: gk.Geometry) -> dict[str, Array]:
    """Recompute the nine angles of Table 2 as directions between Newton positions."""
    p = result.position
    A, C, G = (np.asarray(v) for v in (geometry.A_mm, geometry.C_mm, geometry.G_mm))
    return {
        'alpha': _direction_deg(p['B'], A), 'beta': _direction_deg(C, p['B']),
        'delta': _direction_deg(C, p['I']), 'epsilon': _direction_deg(p['D'], C),
        'nu': _direction_deg(p['H'], G), 'lambda': _direction_deg(p['I'], p['H']),
        'gamma': _direction_deg(p['E'], p['J']), 'tau': _direction_deg(p['E'], p['F']),
        'sigma': _direction_deg(p['F'], p['K']),
    }


def _included_deg(vertex: Array, a: Array, b: Array) -> Array:
    u, v = a - vertex, b - vertex
    return np.degrees(np.arctan2(np.abs(u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]),
                                 u[:, 0] * v[:, 0] + u[:, 1] * v[:, 1]))


@pytest.mark.parametrize(('case', 'kind'), _case_ids())
def test_angles_d2_and_transmission_angles_match(case, kind):
    """Table 2 angles (Eqs. 3-4, 11-12, 19-21, 28-29), d2 (Eq. 22), mu_H and mu_B.

    Each is recomputed from the Newton positions as the direction or distance it is defined
    as; angles agree modulo 360 within 1e-7 deg, d2 within 1e-6 mm.
    """
    geometry = CASES[case][0]
    result = trace(case, kind)
    for name, reference in _angles_from_positions(result, geometry).items():
        diff = (result.closed.angle_deg[name] - reference + 180.0) % 360.0 - 180.0
        np.testing.assert_allclose(diff, 0.0, rtol=0, atol=1e-7, err_msg=name)
    p = result.position
    G = np.asarray(geometry.G_mm)
    np.testing.assert_allclose(result.closed.d2_mm, np.linalg.norm(p['I'] - G, axis=1),
                               rtol=0, atol=1e-6)
    np.testing.assert_allclose(result.closed.mu_H_deg, _included_deg(p['H'], G, p['I']),
                               rtol=0, atol=1e-7)
    A, C = np.asarray(geometry.A_mm), np.asarray(geometry.C_mm)
    np.testing.assert_allclose(result.closed.mu_B_deg, _included_deg(p['B'], A, C),
                               rtol=0, atol=1e-7)


@pytest.mark.parametrize(('case', 'kind'), _case_ids())
def test_angle_rates_match_finite_differences(case, kind):
    """Angle rates of gk.solve equal the time derivative of the Newton angles.

    The Newton angles are differenced in time at the same step as the positions (from the
    directions at t +- h, t +- 2h); each rate agrees within 1e-5 of its amplitude.
    """
    geometry, _ = CASES[case]
    result = trace(case, kind)
    h = _FD_STEP_S
    shifted = {m: _angles_from_positions(result._replace(position=p), geometry)
               for m, p in result.shifted.items()}
    for name in gk.ANGLES:
        # Unwrap across the small steps: the differences are far below 180 deg.
        d1 = (shifted[1][name] - shifted[-1][name] + 180.0) % 360.0 - 180.0
        d2 = (shifted[2][name] - shifted[-2][name] + 180.0) % 360.0 - 180.0
        reference = (8.0 * d1 - d2) / (12.0 * h)
        closed = result.closed.angle_rate_deg_s[name]
        amplitude = np.max(np.abs(closed))
        assert np.max(np.abs(closed - reference)) <= 1e-5 * amplitude, name
