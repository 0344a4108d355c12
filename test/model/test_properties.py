"""Invariants of gk.solve over random geometries and stations (hypothesis).

Geometries are Table 2 with every length, angle and fixed joint moved at random, on either
assembly branch (Section 2.1, Figure 2); a station counts where gk.assembles says the
linkage closes. At every such station each constraint that defines the linkage holds, and
the velocities and accelerations are the time derivatives of those constraints. Outside the
assembling range, and for non-finite input, gk.solve raises instead of returning NaN
(no silent NaN).
"""

from __future__ import annotations

import dataclasses
import itertools
import math

from hypothesis import assume, given, settings
from hypothesis import strategies as st
import numpy as np
import numpy.typing as npt
import pytest

import gear_kinematics as gk
from gear_kinematics.model.config import geometry_from_mapping
from gear_kinematics.model.dyad import d2_extremes
from gear_kinematics.model.sweep import stroke_sweep

Array = npt.NDArray[np.float64]
TABLE2 = gk.load_geometry()
BLOCK = ('B', 'D', 'E', 'F', 'I', 'J', 'K', 'L')
SETTINGS = settings(max_examples=150, deadline=None)

finite = st.floats(allow_nan=False, allow_infinity=False)


@st.composite
def geometries(draw: st.DrawFn) -> gk.Geometry:
    """Table 2 with lengths within +-5 %, angles within +-5 deg, fixed joints within 20 mm.

    The dyad pair is also scaled by up to 1.8 and the branches drawn at random, so that
    both assembly branches of B and of H are exercised (B on its left branch needs a longer
    dyad than Table 2's).
    """
    def rel(value: float, by: float = 0.05) -> float:
        return value * (1.0 + draw(st.floats(-by, by)))

    def move(point: tuple[float, float], by: float = 20.0) -> tuple[float, float]:
        return (point[0] + draw(st.floats(-by, by)), point[1] + draw(st.floats(-by, by)))

    dyad = draw(st.floats(0.95, 1.8))
    return dataclasses.replace(
        TABLE2, A_mm=move(TABLE2.A_mm), C_mm=move(TABLE2.C_mm), G_mm=move(TABLE2.G_mm),
        BC_mm=rel(TABLE2.BC_mm), CD_mm=rel(TABLE2.CD_mm), CI_mm=rel(TABLE2.CI_mm),
        JE_mm=rel(TABLE2.JE_mm), EF_mm=rel(TABLE2.EF_mm), KL_mm=rel(TABLE2.KL_mm),
        GH_mm=dyad * rel(TABLE2.GH_mm), HI_mm=dyad * rel(TABLE2.HI_mm),
        theta_deg=TABLE2.theta_deg + draw(st.floats(-5, 5)),
        phi_deg=TABLE2.phi_deg + draw(st.floats(-5, 5)),
        psi_deg=TABLE2.psi_deg + draw(st.floats(-5, 5)),
        branch_B=draw(st.sampled_from(['left', 'right'])),
        branch_H=draw(st.sampled_from(['left', 'right'])))


@st.composite
def stations(draw: st.DrawFn, geometry: gk.Geometry) -> Array:
    """Actuator lengths across the whole range where triangle ABC closes, that assemble."""
    lo, hi = abs(geometry.AC_mm - geometry.BC_mm), geometry.AC_mm + geometry.BC_mm
    u = draw(st.lists(st.floats(0.0, 1.0), min_size=1, max_size=12))
    s = lo + np.asarray(u) * (hi - lo)
    s = s[gk.assembles(geometry, s)]
    assume(s.size > 0)
    return s


@st.composite
def cases(draw: st.DrawFn) -> tuple[gk.Geometry, gk.Solution]:
    """A geometry and its solution at assembling stations with random s_dot, s_ddot."""
    geometry = draw(geometries())
    s = draw(stations(geometry))
    n = s.size
    s_dot = np.array(draw(st.lists(st.floats(-200, 200), min_size=n, max_size=n)))
    s_ddot = np.array(draw(st.lists(st.floats(-2000, 2000), min_size=n, max_size=n)))
    return geometry, gk.solve(geometry, s, s_dot, s_ddot)


def _points(geometry: gk.Geometry, sol: gk.Solution) -> dict[str, Array]:
    """Every joint as (N, 2), the fixed ones broadcast."""
    n = sol.s_mm.shape[0]
    out = {name: np.asarray(sol.position[name]) for name in gk.MOBILE_JOINTS}
    for name in 'ACG':
        out[name] = np.broadcast_to(np.asarray(getattr(geometry, f'{name}_mm')), (n, 2))
    return out


def _norm(v: Array) -> Array:
    return np.linalg.norm(v, axis=-1)


def _dot(u: Array, v: Array) -> Array:
    return np.sum(u * v, axis=-1)


def _cross(u: Array, v: Array) -> Array:
    return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]


def _signed_angle_deg(u: Array, v: Array) -> Array:
    return np.degrees(np.arctan2(_cross(u, v), _dot(u, v)))


def _wrap(angle_deg: Array) -> Array:
    return (np.asarray(angle_deg) + 180.0) % 360.0 - 180.0


@SETTINGS
@given(cases())
def test_every_constraint_holds(case):
    """Section 2.1 and Figure 2: every distance and fixed angle of the linkage holds.

    |AB| = s; the block BC-CI-CD-JE-EF-KL keeps CB = b, CD = c, CI = d, CJ = c cos(theta)
    with J the foot of D on CI, JE = e normal to CI, EF = f, KF = LF = k / 2 with KL normal
    to EF, theta between CI and CD, phi between CB and CD, psi between JE and EF; the dyad
    keeps GH = g and HI = h; B and H lie on their configured assembly branches.
    """
    geometry, sol = case
    p = _points(geometry, sol)
    tol = 1e-8  # mm

    def length(a: str, b: str) -> Array:
        return _norm(p[b] - p[a])

    np.testing.assert_allclose(length('A', 'B'), sol.s_mm, rtol=0, atol=tol)
    for (a, b), expected in {
            ('C', 'B'): geometry.BC_mm, ('C', 'D'): geometry.CD_mm, ('C', 'I'): geometry.CI_mm,
            ('C', 'J'): geometry.CD_mm * math.cos(math.radians(geometry.theta_deg)),
            ('J', 'E'): geometry.JE_mm, ('E', 'F'): geometry.EF_mm,
            ('K', 'F'): geometry.KL_mm / 2, ('L', 'F'): geometry.KL_mm / 2,
            ('K', 'L'): geometry.KL_mm,
            ('G', 'H'): geometry.GH_mm, ('H', 'I'): geometry.HI_mm}.items():
        np.testing.assert_allclose(length(a, b), expected, rtol=0, atol=tol, err_msg=a + b)

    def vec(a: str, b: str) -> Array:
        return p[b] - p[a]

    ci = vec('C', 'I')
    for u, v, angle in ((vec('C', 'B'), vec('C', 'D'), -geometry.phi_deg),
                        (ci, vec('C', 'D'), -geometry.theta_deg),
                        (vec('E', 'J'), vec('E', 'F'), -geometry.psi_deg),
                        (vec('E', 'F'), vec('F', 'K'), 90.0)):
        np.testing.assert_allclose(_wrap(_signed_angle_deg(u, v) - angle), 0.0, atol=1e-9)
    unit_ci = ci / _norm(ci)[:, None]
    np.testing.assert_allclose(_cross(unit_ci, vec('C', 'J')), 0.0, atol=tol)  # J on CI
    np.testing.assert_allclose(_dot(unit_ci, vec('J', 'D')), 0.0, atol=tol)    # foot of D
    np.testing.assert_allclose(_dot(unit_ci, vec('J', 'E')), 0.0, atol=tol)    # JE normal
    np.testing.assert_allclose(p['K'] + p['L'], 2.0 * p['F'], rtol=0, atol=tol)

    side_b = np.sign(_cross(vec('A', 'C'), vec('A', 'B')))
    side_h = np.sign(_cross(vec('G', 'I'), vec('G', 'H')))
    assert np.all(side_b == (1.0 if geometry.branch_B == 'left' else -1.0))
    assert np.all(side_h == (1.0 if geometry.branch_H == 'left' else -1.0))


@SETTINGS
@given(cases())
def test_angles_d2_and_transmission_angles_are_those_of_the_positions(case):
    """Table 2 angles (Eqs. 3-4, 11-12, 19-21, 28-29) are the directions they name.

    Also d2 = |GI| (Eq. 22), mu_H the angle at H between H->G and H->I and mu_B the angle
    at B between B->A and B->C (Section 3.1).
    """
    geometry, sol = case
    p = _points(geometry, sol)
    directions = {'alpha': ('B', 'A'), 'beta': ('C', 'B'), 'delta': ('C', 'I'),
                  'epsilon': ('D', 'C'), 'nu': ('H', 'G'), 'lambda': ('I', 'H'),
                  'gamma': ('E', 'J'), 'tau': ('E', 'F'), 'sigma': ('F', 'K')}
    for name, (a, b) in directions.items():
        d = p[b] - p[a]
        expected = np.degrees(np.arctan2(d[:, 1], d[:, 0]))
        np.testing.assert_allclose(_wrap(sol.angle_deg[name] - expected), 0.0, atol=1e-9,
                                   err_msg=name)
    for name in ('alpha', 'beta', 'nu', 'lambda'):   # atan2 angles: in (-180, 180]
        assert np.all((sol.angle_deg[name] > -180.0) & (sol.angle_deg[name] <= 180.0))
    np.testing.assert_allclose(sol.d2_mm, _norm(p['I'] - p['G']), rtol=0, atol=1e-9)
    for mu, (vertex, a, b) in ((sol.mu_H_deg, ('H', 'G', 'I')), (sol.mu_B_deg, ('B', 'A', 'C'))):
        u, v = p[a] - p[vertex], p[b] - p[vertex]
        expected = np.degrees(np.arccos(np.clip(_dot(u, v) / (_norm(u) * _norm(v)), -1, 1)))
        np.testing.assert_allclose(mu, expected, rtol=0, atol=1e-6)
        assert np.all((mu > 0.0) & (mu < 180.0))


# Rigid pairs: every two points of the block with C (fixed), and the two links of the dyad.
_RIGID = (list(itertools.combinations(('C',) + BLOCK, 2)) + [('G', 'H'), ('H', 'I')])


def _motion(geometry: gk.Geometry, sol: gk.Solution, which: str) -> dict[str, Array]:
    n = sol.s_mm.shape[0]
    out = {name: np.asarray(getattr(sol, which)[name]) for name in gk.MOBILE_JOINTS}
    for name in 'ACG':
        out[name] = np.zeros((n, 2))
    return out


@SETTINGS
@given(cases())
def test_velocities_are_derivatives_of_the_constraints(case):
    """Section 2.1, first derivative of each constraint: (P - Q).(vP - vQ) = 0.

    For every rigid pair (all pairs of the block with C, GH and HI) and, for the actuator,
    (B - A).vB = s s_dot; each residual is relative to the size of its terms.
    """
    geometry, sol = case
    p, v = _points(geometry, sol), _motion(geometry, sol, 'velocity')
    for a, b in _RIGID:
        r, dv = p[b] - p[a], v[b] - v[a]
        scale = _norm(r) * (_norm(v[a]) + _norm(v[b])) + 1e-9
        assert np.all(np.abs(_dot(r, dv)) <= 1e-11 * scale), a + b
    lhs = _dot(p['B'] - p['A'], v['B'])
    rhs = sol.s_mm * sol.s_dot_mm_s
    assert np.all(np.abs(lhs - rhs) <= 1e-11 * (_norm(p['B'] - p['A']) * _norm(v['B'])
                                                + np.abs(rhs)) + 1e-9)


@SETTINGS
@given(cases())
def test_accelerations_are_second_derivatives_of_the_constraints(case):
    """Section 2.1, second derivative: (P - Q).(aP - aQ) + |vP - vQ|^2 = 0 for rigid pairs.

    For the actuator, (B - A).aB + |vB|^2 = s_dot^2 + s s_ddot.
    """
    geometry, sol = case
    p = _points(geometry, sol)
    v, a = _motion(geometry, sol, 'velocity'), _motion(geometry, sol, 'acceleration')
    for j, k in _RIGID:
        r, dv, da = p[k] - p[j], v[k] - v[j], a[k] - a[j]
        scale = _norm(r) * (_norm(a[j]) + _norm(a[k])) + (_norm(v[j]) + _norm(v[k])) ** 2
        assert np.all(np.abs(_dot(r, da) + _dot(dv, dv)) <= 1e-10 * scale + 1e-9), j + k
    m = p['B'] - p['A']
    lhs = _dot(m, a['B']) + _dot(v['B'], v['B'])
    rhs = sol.s_dot_mm_s ** 2 + sol.s_mm * sol.s_ddot_mm_s2
    scale = _norm(m) * _norm(a['B']) + _dot(v['B'], v['B']) + np.abs(sol.s_dot_mm_s) ** 2 \
        + np.abs(sol.s_mm * sol.s_ddot_mm_s2)
    assert np.all(np.abs(lhs - rhs) <= 1e-10 * scale + 1e-9)


def _all_finite(sol: gk.Solution) -> bool:
    fields = [sol.s_mm, sol.s_dot_mm_s, sol.s_ddot_mm_s2, sol.d2_mm, sol.d2_rate_mm_s,
              sol.mu_H_deg, sol.mu_B_deg, sol.position.data, sol.velocity.data,
              sol.acceleration.data, sol.angle_deg.data, sol.angle_rate_deg_s.data]
    return all(bool(np.all(np.isfinite(f))) for f in fields)


# Inside the Table 2 range, its mirror image at negative s, anywhere near, any float.
lengths = st.one_of(st.floats(400.0, 700.0), st.floats(-700.0, -400.0),
                    st.floats(-1500.0, 1500.0), finite)


@SETTINGS
@given(geometry=st.one_of(st.just(TABLE2), geometries()), s=lengths, s_dot=finite,
       s_ddot=finite, vector=st.booleans())
def test_finite_solution_or_assembly_error(geometry, s, s_dot, s_ddot, vector):
    """No silent NaN: any finite input gives a finite Solution or raises.

    s is drawn inside and far outside the assembling range, s_dot and s_ddot over all
    finite floats, through the scalar and the vector path. A returned solution also keeps
    |AB| = s, so a length the mechanism cannot have (s <= 0) cannot slip through.
    """
    args = (np.array([s]), np.array([s_dot]), np.array([s_ddot])) if vector \
        else (s, s_dot, s_ddot)
    try:
        sol = gk.solve(geometry, *args)
    except gk.AssemblyError as exc:
        assert exc.station == 0 and (exc.s_mm == s or not math.isfinite(exc.s_mm))
        return
    assert _all_finite(sol)
    ab = np.linalg.norm(np.asarray(sol.position['B']) - np.asarray(geometry.A_mm))
    assert ab == pytest.approx(s, rel=1e-9, abs=1e-9)
    assert bool(np.all(gk.assembles(geometry, np.atleast_1d(s))))


@SETTINGS
@given(geometry=st.one_of(st.just(TABLE2), geometries()),
       s=st.lists(lengths, min_size=1, max_size=20))
def test_assembles_agrees_with_solve(geometry, s):
    """gk.assembles is the mask of the stations gk.solve accepts (Section 2.1).

    When the mask is all true, solve returns finite values; otherwise it raises an
    AssemblyError that names a failing station and its actuator length.
    """
    s = np.asarray(s)
    mask = gk.assembles(geometry, s)
    if mask.all():
        assert _all_finite(gk.solve(geometry, s, TABLE2.rate_mm_s, 0.0))
        return
    with pytest.raises(gk.AssemblyError) as info:
        gk.solve(geometry, s, TABLE2.rate_mm_s, 0.0)
    assert not mask[info.value.station]
    assert info.value.s_mm == s[info.value.station]


@pytest.mark.parametrize('vector', [False, True], ids=['scalar', 'vector'])
@pytest.mark.parametrize('s', [-TABLE2.s0_mm, -TABLE2.s_end_mm, 0.0, -0.0])
def test_non_positive_length_is_refused(s, vector):
    """Section 2.1: s = |AB| is a length. A non-positive s does not assemble and raises.

    Triangle ABC only sees s^2, so -s0 used to return the wheel-down state of +s0 with
    |AB| != s.
    """
    assert not gk.assembles(TABLE2, [s])[0]
    with pytest.raises(gk.AssemblyError) as info:
        gk.solve(TABLE2, np.array([s]) if vector else s, TABLE2.rate_mm_s, 0.0)
    assert info.value.station == 0 and info.value.s_mm == s


@pytest.mark.parametrize('vector', [False, True], ids=['scalar', 'vector'])
@pytest.mark.parametrize(('s_dot', 's_ddot'), [(1e200, 0.0), (1e153, 0.0), (0.0, 1e308),
                                               (-1e300, 1e300)])
def test_overflowing_rates_are_refused(s_dot, s_ddot, vector):
    """Fail loudly at the edge: finite rates whose velocities or accelerations overflow raise.

    They used to return inf or NaN accelerations silently.
    """
    args = [TABLE2.s0_mm, s_dot, s_ddot]
    if vector:
        args = [np.array([TABLE2.s0_mm, TABLE2.s0_mm]), np.array([1.0, s_dot]),
                np.array([0.0, s_ddot])]
    with pytest.raises(gk.AssemblyError) as info:
        gk.solve(TABLE2, *args)
    assert info.value.station == (1 if vector else 0)
    assert info.value.s_mm == TABLE2.s0_mm


@pytest.mark.parametrize('bad', [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize('which', [0, 1, 2], ids=['s', 's_dot', 's_ddot'])
@pytest.mark.parametrize('vector', [False, True], ids=['scalar', 'vector'])
def test_non_finite_input_raises(bad, which, vector):
    """Fail loudly at the edge: NaN or infinite s, s_dot or s_ddot raises AssemblyError.

    On the vector path the error names the station that holds the bad value.
    """
    args = [TABLE2.s0_mm, TABLE2.rate_mm_s, 0.0]
    if vector:
        arrays = [np.full(5, v) for v in args]
        arrays[which][3] = bad
        with pytest.raises(gk.AssemblyError) as info:
            gk.solve(TABLE2, *arrays)
        assert info.value.station == 3
    else:
        args[which] = bad
        with pytest.raises(gk.AssemblyError):
            gk.solve(TABLE2, *args)


@SETTINGS
@given(geometry=geometries(), data=st.data())
def test_scalar_path_equals_vector_path(geometry, data):
    """Scalar and vectorised agree: a float station and a one-station array, the same state.

    The scalar path (math, the node's per-message call) and the vectorised path (numpy)
    share one kernel; their results agree to rounding and have shapes () / (2,) and
    (1,) / (1, 2).
    """
    s = float(data.draw(stations(geometry))[0])
    s_dot, s_ddot = data.draw(st.floats(-200, 200)), data.draw(st.floats(-2000, 2000))
    one = gk.solve(geometry, s, s_dot, s_ddot)
    vec = gk.solve(geometry, np.array([s]), np.array([s_dot]), np.array([s_ddot]))
    assert np.shape(one.d2_mm) == () and one.position['H'].shape == (2,)
    assert vec.d2_mm.shape == (1,) and vec.position['H'].shape == (1, 2)
    for name in gk.MOBILE_JOINTS:
        for which in ('position', 'velocity', 'acceleration'):
            a = getattr(one, which)[name]
            b = getattr(vec, which)[name][0]
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-9, err_msg=which + name)
    for name in gk.ANGLES:
        np.testing.assert_allclose(one.angle_deg[name], vec.angle_deg[name][0],
                                   rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(one.angle_rate_deg_s[name], vec.angle_rate_deg_s[name][0],
                                   rtol=1e-12, atol=1e-9)
    for field in ('d2_mm', 'd2_rate_mm_s', 'mu_H_deg', 'mu_B_deg'):
        np.testing.assert_allclose(getattr(one, field), getattr(vec, field)[0],
                                   rtol=1e-12, atol=1e-9)


def _mapping(geometry: gk.Geometry) -> dict:
    return {
        'fixed_joints_mm': {k: list(getattr(geometry, f'{k}_mm')) for k in 'ACG'},
        'links_mm': {k: getattr(geometry, f'{k}_mm')
                     for k in ('BC', 'CD', 'CI', 'JE', 'EF', 'GH', 'HI', 'KL')},
        'block_angles_deg': {'theta': geometry.theta_deg, 'phi': geometry.phi_deg,
                             'psi': geometry.psi_deg},
        'actuator': {'s0_mm': geometry.s0_mm, 'rate_mm_s': geometry.rate_mm_s,
                     'stroke_time_s': geometry.stroke_time_s},
        'dyad': {'gamma_min_deg': geometry.gamma_min_deg},
        'assembly': {'B': geometry.branch_B, 'H': geometry.branch_H},
    }


@settings(max_examples=60, deadline=None)
@given(geometry=geometries(), s0=st.floats(380.0, 560.0), rate=st.floats(-30.0, 30.0),
       data=st.data())
def test_loader_accepts_exactly_the_geometries_that_assemble(geometry, s0, rate, data):
    """A geometry the loader accepts assembles at every instant of its stroke (Section 2.2).

    geometry_from_mapping either raises ConfigError or returns a geometry whose whole stroke
    solves: the 500-station sweep and random instants in [0, T], where d2 stays within the
    exact extremes of dyad.d2_extremes.
    """
    assume(rate != 0.0)
    candidate = dataclasses.replace(geometry, s0_mm=s0, rate_mm_s=rate)
    try:
        loaded = geometry_from_mapping(_mapping(candidate))
    except gk.ConfigError:
        ends = np.array([candidate.s0_mm, candidate.s_end_mm])
        if gk.assembles(candidate, ends).all():
            # Then it was rejected for the dyad: it must fail somewhere inside the stroke.
            extremes = d2_extremes(candidate)
            t = np.concatenate([np.linspace(0.0, candidate.stroke_time_s, 4001),
                                [extremes.t_max_s, extremes.t_min_s]])
            assert not gk.assembles(candidate, candidate.s_at(t)).all()
        return
    assert loaded.solver_constants == candidate.solver_constants   # the same mechanism
    assert (loaded.s0_mm, loaded.rate_mm_s, loaded.stroke_time_s) == (
        candidate.s0_mm, candidate.rate_mm_s, candidate.stroke_time_s)
    sweep = stroke_sweep(loaded, 500)
    assert _all_finite(sweep.solution)
    t = np.array(data.draw(st.lists(st.floats(0.0, loaded.stroke_time_s), min_size=1,
                                    max_size=50)))
    sol = gk.solve(loaded, loaded.s_at(t), loaded.rate_mm_s, 0.0)
    extremes = d2_extremes(loaded)
    assert np.all(sol.d2_mm <= extremes.max_mm + 1e-9)
    assert np.all(sol.d2_mm >= extremes.min_mm - 1e-9)
