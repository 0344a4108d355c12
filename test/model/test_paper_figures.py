"""The paper's own figures, recomputed from the model: Table 2 and Sections 3.1 and 3.4.

Every reference value below is a figure printed in Ciubotariu et al., Appl. Sci. 2026, 16,
8831, with the place it is printed. Table 2 is checked to +-0.02 (two units of its printed
0.01); the figures of Sections 3.1 and 3.4 are checked to half a unit of the last digit they
are printed with (the model, rounded as the paper rounds, gives the paper's figure) unless a
test's docstring explains why not.

The paper computed its curves on 500 stations (Section 2.2, Table 2: dt = 8/499 s), and its
event times are the stations of that grid, so they are read on ``stroke_sweep(g, 500)``; the
exact event time (root-found or on a fine grid) must then lie within one grid step of it.
"""

from __future__ import annotations

from collections.abc import Callable
import dataclasses
import math

import numpy as np
import pytest

import gear_kinematics as gk
from gear_kinematics.model.dyad import analyse_dyad, d2_extremes, min_span_mm
from gear_kinematics.model.sweep import COLUMNS, stroke_sweep, Sweep

GEOMETRY = gk.load_geometry()
STATIONS = 500                                  # Section 2.2 / Table 2, analytical model
DT_S = GEOMETRY.stroke_time_s / (STATIONS - 1)  # Table 2: dt = 16.03 ms
TABLE2_TOL = 0.02                               # two units of Table 2's printed 0.01

# Table 2, mobile joints: (x, y) in mm at t = 0 (wheel-down) and t = 8 s (retracted).
TABLE2_JOINTS_MM = {
    'B': ((259.31, -317.04), (90.51, -367.24)),     # Table 2, B at t = 0 / t = 8 s
    'H': ((378.88, -207.53), (345.50, -222.11)),    # Table 2, H at t = 0 / t = 8 s
    'I': ((420.43, -387.80), (161.20, -206.09)),    # Table 2, I at t = 0 / t = 8 s
    'J': ((290.16, -410.67), (184.13, -336.34)),    # Table 2, J at t = 0 / t = 8 s
    'D': ((331.69, -647.20), (420.64, -294.71)),    # Table 2, D at t = 0 / t = 8 s
    'E': ((403.50, -1056.22), (829.63, -222.72)),   # Table 2, E at t = 0 / t = 8 s
    'F': ((566.49, -1056.20), (829.53, -59.73)),    # Table 2, F at t = 0 / t = 8 s
    'K': ((566.48, -956.20), (729.53, -59.79)),     # Table 2, K at t = 0 / t = 8 s
    'L': ((566.50, -1156.20), (929.53, -59.67)),    # Table 2, L at t = 0 / t = 8 s
}

# Table 2, angular parameters in degrees at t = 0 and t = 8 s.
TABLE2_ANGLES_DEG = {
    'alpha': (36.37, 30.77),      # Table 2, alpha (direction of B->A)
    'beta': (61.55, 151.58),      # Table 2, beta (C->B)
    'delta': (9.96, 99.98),       # Table 2, delta (C->I)
    'epsilon': (120.82, 210.85),  # Table 2, epsilon (D->C)
    'nu': (119.09, 108.09),       # Table 2, nu (H->G)
    'lambda': (102.98, 355.03),   # Table 2, lambda (I->H), printed in [0, 360) at t = 8 s
    'gamma': (99.96, 189.98),     # Table 2, gamma (E->J)
    'tau': (0.01, 90.03),         # Table 2, tau (E->F)
    'sigma': (90.01, 180.03),     # Table 2, sigma (F->K)
}
LAMBDA_END_UNWRAPPED_DEG = -4.97  # Section 4: lambda ends at -4.97 deg once unwrapped


def _near_printed(value: float, printed: float, decimals: int) -> bool:
    """Whether ``value`` rounds to ``printed`` at ``decimals`` (ties on either side pass)."""
    return abs(value - printed) <= 0.5 * 10.0 ** -decimals + 1e-12


def _bisect(fun: Callable[[float], float], lo: float, hi: float) -> float:
    """Return a sign change of ``fun`` in [lo, hi], to machine precision in t."""
    f_lo = fun(lo)
    assert f_lo * fun(hi) < 0.0, 'no sign change to bisect'
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        f_mid = fun(mid)
        if (f_mid < 0.0) == (f_lo < 0.0):
            lo, f_lo = mid, f_mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def _state_at(t_s: float) -> gk.Solution:
    """Solve one instant of the Table 2 actuator law (the scalar path)."""
    return gk.solve(GEOMETRY, float(GEOMETRY.s_at(t_s)), GEOMETRY.rate_mm_s, 0.0)


def _wrap_deg(angle_deg: float) -> float:
    """Fold an angle difference into [-180, 180)."""
    return (angle_deg + 180.0) % 360.0 - 180.0


# Every number Table 2 prints for the fixed geometry (all to 0.001 mm or 0.001 deg), as the
# Geometry field it sets and the index of the coordinate for a point.
_TABLE2_INPUTS = (
    ('A_mm', 0), ('A_mm', 1), ('C_mm', 0), ('C_mm', 1), ('G_mm', 0), ('G_mm', 1),
    ('BC_mm', None), ('CI_mm', None), ('GH_mm', None), ('HI_mm', None),
    ('theta_deg', None), ('phi_deg', None), ('s0_mm', None), ('rate_mm_s', None),
)
_HALF_UNIT = 0.0005  # half the rounding unit of Table 2's inputs (0.001 mm, 0.001 deg)


def _nudged(geometry: gk.Geometry, field: str, index: int | None, delta: float
            ) -> gk.Geometry:
    value = getattr(geometry, field)
    if index is None:
        return dataclasses.replace(geometry, **{field: value + delta})
    point = list(value)
    point[index] += delta
    return dataclasses.replace(geometry, **{field: tuple(point)})


def _rounding_band(quantity: Callable[[gk.Geometry], float]) -> float:
    """Root-sum-square change of ``quantity`` when each Table 2 input moves by half a unit.

    The inputs are the fixed-joint coordinates, BC, CI, GH, HI, theta, phi, s0 and the rate
    (CD, JE, EF, KL and psi do not move H); each sensitivity is a central difference over
    +-0.0005, the rounding of the printed value.
    """
    total = 0.0
    for field, index in _TABLE2_INPUTS:
        up = quantity(_nudged(GEOMETRY, field, index, _HALF_UNIT))
        down = quantity(_nudged(GEOMETRY, field, index, -_HALF_UNIT))
        total += (0.5 * (up - down)) ** 2
    return math.sqrt(total)


def _peak_norm(geometry: gk.Geometry, which: str, joint: str) -> float:
    """Largest |velocity| or |acceleration| of a joint over the 500-station stroke."""
    sol = stroke_sweep(geometry, STATIONS).solution
    return float(np.max(np.linalg.norm(getattr(sol, which)[joint], axis=1)))


@pytest.fixture(scope='module')
def sweep() -> Sweep:
    return stroke_sweep(GEOMETRY, STATIONS)


@pytest.fixture(scope='module')
def ends() -> gk.Solution:
    return gk.solve(GEOMETRY, np.array([GEOMETRY.s0_mm, GEOMETRY.s_end_mm]),
                    GEOMETRY.rate_mm_s, 0.0)


# --- Table 2 ---------------------------------------------------------------------------------

@pytest.mark.parametrize('joint', sorted(TABLE2_JOINTS_MM))
@pytest.mark.parametrize('end', [0, 1], ids=['t=0', 't=8s'])
def test_table2_joint_position(ends, joint, end):
    """Table 2, mobile joints: each (x, y) at t = 0 and t = 8 s, to +-0.02 mm."""
    x, y = ends.position[joint][end]
    ref_x, ref_y = TABLE2_JOINTS_MM[joint][end]
    assert x == pytest.approx(ref_x, abs=TABLE2_TOL)
    assert y == pytest.approx(ref_y, abs=TABLE2_TOL)


@pytest.mark.parametrize('name', list(TABLE2_ANGLES_DEG))
@pytest.mark.parametrize('end', [0, 1], ids=['t=0', 't=8s'])
def test_table2_angle_modulo_360(ends, name, end):
    """Table 2, angular parameters: gk.solve's angle equals the table's modulo 360, +-0.02.

    Table 2 prints lambda at t = 8 s in [0, 360) as 355.03; gk.solve returns atan2 angles in
    (-180, 180], so the comparison is modulo 360.
    """
    model = float(ends.angle_deg[name][end])
    assert abs(_wrap_deg(model - TABLE2_ANGLES_DEG[name][end])) <= TABLE2_TOL


@pytest.mark.parametrize('name', list(TABLE2_ANGLES_DEG))
def test_table2_angle_unwrapped_along_the_sweep(sweep, name):
    """Table 2 and Section 3.1: the unwrapped sweep angles start and end at Table 2's values.

    Section 3.1 unwraps every angle so that it is continuous along the stroke. All nine then
    equal Table 2 directly, except lambda at t = 8 s: unwrapped it is -4.97 deg (Section 4),
    which Table 2 prints as 355.03 = -4.97 + 360.
    """
    column = sweep.table()[:, COLUMNS.index(f'{name}_deg')]
    start, end = TABLE2_ANGLES_DEG[name]
    if name == 'lambda':
        assert end - 360.0 == pytest.approx(LAMBDA_END_UNWRAPPED_DEG, abs=1e-9)
        end = LAMBDA_END_UNWRAPPED_DEG      # Section 4, lambda at t = 8 s
    assert column[0] == pytest.approx(start, abs=TABLE2_TOL)
    assert column[-1] == pytest.approx(end, abs=TABLE2_TOL)


def test_table2_lambda_decreases_monotonically(sweep):
    """Section 4: lambda decreases monotonically over the whole stroke, 102.98 to -4.97."""
    column = sweep.table()[:, COLUMNS.index('lambda_deg')]
    assert np.all(np.diff(column) < 0.0)


def test_table2_d2(ends):
    """Table 2, d2 = |GI| (Eq. 22): 371.30 mm at t = 0 and 206.85 mm at t = 8 s."""
    assert ends.d2_mm[0] == pytest.approx(371.30, abs=TABLE2_TOL)  # Table 2, d2 at t = 0
    assert ends.d2_mm[1] == pytest.approx(206.85, abs=TABLE2_TOL)  # Table 2, d2 at t = 8 s


def test_table2_dependent_lengths(ends):
    """Table 2: d0 = |AC| (Eq. 5), CJ and IJ (dependent) and KF = KL / 2.

    Table 2 prints CJ = 91.542 and IJ = 132.259 to 0.001 mm, but c cos(theta) of its own
    c = 257.003 and theta = 69.133 deg is 91.5444 (and IJ = d - CJ = 132.2566): 0.0024 mm
    away, slightly more than the 0.0023 mm that the rounding of theta and c can account for
    in the worst case. They are checked to Table 2's +-0.02 like every other entry.
    """
    assert GEOMETRY.AC_mm == pytest.approx(558.774, abs=0.0005)     # Table 2, d0
    assert GEOMETRY.CJ_mm == pytest.approx(91.542, abs=TABLE2_TOL)  # Table 2, CJ
    assert GEOMETRY.IJ_mm == pytest.approx(132.259, abs=TABLE2_TOL)  # Table 2, IJ
    for end in (0, 1):
        cj = np.linalg.norm(ends.position['J'][end] - np.asarray(GEOMETRY.C_mm))
        ij = np.linalg.norm(ends.position['J'][end] - ends.position['I'][end])
        kf = np.linalg.norm(ends.position['K'][end] - ends.position['F'][end])
        assert cj == pytest.approx(91.542, abs=TABLE2_TOL)     # Table 2, CJ
        assert ij == pytest.approx(132.259, abs=TABLE2_TOL)    # Table 2, IJ
        assert kf == pytest.approx(100.000, abs=1e-9)          # Table 2, KF = 100.000


def test_table2_actuator_law(sweep):
    """Table 2 and Section 2.2: s(t) = 443.593 + 21.075 t, from 443.593 to 612.193 mm.

    The extension stroke is 168.600 mm in T = 8.000 s at s_dot = 21.075 mm/s, s_ddot = 0.
    """
    table = sweep.table()
    t, s = table[:, COLUMNS.index('t_s')], table[:, COLUMNS.index('s_mm')]
    assert t[0] == 0.0 and t[-1] == pytest.approx(8.000, abs=1e-12)   # Table 2, T = 8.000 s
    assert s[0] == pytest.approx(443.593, abs=1e-9)                   # Table 2, s at t = 0
    assert s[-1] == pytest.approx(612.193, abs=1e-9)                  # Table 2, s at t = 8 s
    assert s[-1] - s[0] == pytest.approx(168.600, abs=1e-9)           # Table 2, stroke
    np.testing.assert_allclose(s, 443.593 + 21.075 * t, rtol=0, atol=1e-9)  # Table 2, s(t)
    np.testing.assert_array_equal(table[:, COLUMNS.index('s_dot_mm_s')], 21.075)  # Table 2
    np.testing.assert_array_equal(table[:, COLUMNS.index('s_ddot_mm_s2')], 0.0)   # Table 2


@pytest.mark.parametrize(('stations', 'dt_ms', 'ds_mm'), [
    (500, 16.03, 0.3379),    # Table 2, analytical model (Mathcad 15)
    (241, 33.33, 0.7025),    # Table 2, Linkage v.3.16.14
    (121, 66.67, 1.4050),    # Table 2, GIM v.2025.4
])
def test_table2_station_grids(stations, dt_ms, ds_mm):
    """Table 2, numerical parameters: N stations over the stroke give its dt and ds."""
    result = stroke_sweep(GEOMETRY, stations)
    dt = np.diff(result.t_s)
    ds = np.diff(result.solution.s_mm)
    assert len(result.t_s) == stations
    np.testing.assert_allclose(dt, dt[0], rtol=0, atol=1e-12)
    assert _near_printed(1000.0 * float(dt[0]), dt_ms, 2)
    assert _near_printed(float(ds[0]), ds_mm, 4)


# --- Section 3.1 -----------------------------------------------------------------------------

def test_alpha_limits_and_minimum(sweep):
    """Section 3.1 and Table 1: alpha 36.37 -> 30.77 deg, minimum 28.9 deg at t = 4.79 s.

    The minimum is read on the paper's 500-station grid: its argmin station is at 4.7936 s
    ("4.79"). The exact minimum (alpha on a fine grid around it) is at 4.7989 s, within one
    grid step of it: the paper's 4.79 s is the grid's figure.
    """
    alpha = sweep.solution.angle_deg['alpha']
    assert _near_printed(float(alpha[0]), 36.37, 2)     # Section 3.1, alpha_ext
    assert _near_printed(float(alpha[-1]), 30.77, 2)    # Section 3.1, alpha_ret
    k = int(np.argmin(alpha))
    assert _near_printed(float(alpha[k]), 28.9, 1)      # Section 3.1, minimum of alpha
    assert _near_printed(float(sweep.t_s[k]), 4.79, 2)  # Section 3.1, at t = 4.79 s
    assert 0 < k < STATIONS - 1                         # non-monotonic: an interior minimum

    fine_t = np.linspace(sweep.t_s[k - 1], sweep.t_s[k + 1], 20001)
    fine = gk.solve(GEOMETRY, GEOMETRY.s_at(fine_t), GEOMETRY.rate_mm_s, 0.0)
    t_exact = float(fine_t[np.argmin(fine.angle_deg['alpha'])])
    assert abs(t_exact - sweep.t_s[k]) <= DT_S
    assert float(np.min(fine.angle_deg['alpha'])) <= float(alpha[k])


def test_mu_B_limits_and_right_angle(sweep):
    """Section 3.1: mu_B 154.8 deg -> 59.2 deg, passing 90 deg at t = 4.79 s with min alpha.

    On the 500-station grid the station nearest to 90 deg is the alpha argmin station
    (4.7936 s). The exact crossing, by bisection, lies within one grid step of it and
    coincides with the exact alpha minimum: d(alpha)/dt vanishes where (B - A).(B - C) = 0,
    i.e. where mu_B = 90 deg.
    """
    mu_b = sweep.solution.mu_B_deg
    assert _near_printed(float(mu_b[0]), 154.8, 1)   # Section 3.1, mu_B at wheel-down
    assert _near_printed(float(mu_b[-1]), 59.2, 1)   # Section 3.1, mu_B at wheel-up
    k = int(np.argmin(np.abs(mu_b - 90.0)))
    assert _near_printed(float(sweep.t_s[k]), 4.79, 2)  # Section 3.1, 90 deg at t = 4.79 s
    assert k == int(np.argmin(sweep.solution.angle_deg['alpha']))  # "simultaneously"

    t_cross = _bisect(lambda t: float(_state_at(t).mu_B_deg) - 90.0,
                      float(sweep.t_s[k - 1]), float(sweep.t_s[k + 1]))
    assert abs(t_cross - sweep.t_s[k]) <= DT_S
    t_alpha = _bisect(lambda t: float(_state_at(t).angle_rate_deg_s['alpha']),
                      float(sweep.t_s[k - 1]), float(sweep.t_s[k + 1]))
    assert t_alpha == pytest.approx(t_cross, abs=1e-9)


def test_d2_single_minimum(sweep):
    """Section 3.1 and Table 2: d2 371.30 mm at t = 0, single minimum 170.80 mm at 5.82 s.

    d2 falls from its maximum at t = 0 to a single minimum and ends at 206.85 mm. Read on
    the 500-station grid; the exact minimum (dyad.d2_extremes) is 170.7966 mm at 5.8243 s,
    within one grid step.
    """
    d2 = sweep.solution.d2_mm
    assert int(np.argmax(d2)) == 0
    assert _near_printed(float(d2[0]), 371.30, 2)          # Section 3.1, max d2 at t = 0
    k = int(np.argmin(d2))
    assert _near_printed(float(d2[k]), 170.80, 2)          # Section 3.1, min d2
    assert _near_printed(float(sweep.t_s[k]), 5.82, 2)     # Section 3.1, at t = 5.82 s
    assert _near_printed(float(d2[-1]), 206.85, 2)         # Section 3.1, d2 at the end
    assert np.all(np.diff(d2[:k + 1]) < 0.0) and np.all(np.diff(d2[k:]) > 0.0)  # single

    exact = d2_extremes(GEOMETRY)
    assert _near_printed(exact.min_mm, 170.80, 2)          # Section 3.1, min d2
    assert abs(exact.t_min_s - sweep.t_s[k]) <= DT_S
    assert exact.min_mm <= float(d2[k]) and exact.t_max_s == 0.0


def test_mu_H_limits(sweep):
    """Section 3.1 (Figure 9): mu_H 163.9 deg, down to 54.2 deg at 5.82 s, ends at 66.9 deg.

    mu_H is the interior angle at H between GH and HI; its minimum is at the d2 minimum.
    """
    mu_h = sweep.solution.mu_H_deg
    assert _near_printed(float(mu_h[0]), 163.9, 1)      # Section 3.1, mu_H at the start
    k = int(np.argmin(mu_h))
    assert _near_printed(float(mu_h[k]), 54.2, 1)       # Section 3.1, minimum of mu_H
    assert _near_printed(float(sweep.t_s[k]), 5.82, 2)  # Section 3.1, at t = 5.82 s
    assert k == int(np.argmin(sweep.solution.d2_mm))
    assert _near_printed(float(mu_h[-1]), 66.9, 1)      # Section 3.1, mu_H at the end


def test_H_reverses_at_3_04_s(sweep):
    """Sections 1, 3.1 and 3.3: H moves upward, then downward after t = 3.04 s.

    On the 500-station grid the y-velocity of H changes sign once, from + to -, between the
    stations at 3.030 s and 3.046 s, which bracket 3.04 s; the exact reversal, by bisection,
    is at 3.0445 s ("3.04"). H starts at (378.9, -207.5) mm.
    """
    assert _near_printed(float(sweep.solution.position['H'][0, 0]), 378.9, 1)   # Sec. 3.1
    assert _near_printed(float(sweep.solution.position['H'][0, 1]), -207.5, 1)  # Sec. 3.1
    vy = sweep.solution.velocity['H'][:, 1]
    change = np.flatnonzero(np.sign(vy[:-1]) != np.sign(vy[1:]))
    assert change.size == 1
    k = int(change[0])
    assert np.all(vy[:k + 1] > 0.0) and np.all(vy[k + 1:] < 0.0)   # upward, then downward
    assert sweep.t_s[k] <= 3.04 <= sweep.t_s[k + 1]                 # Section 3.1, 3.04 s
    t_rev = _bisect(lambda t: float(_state_at(t).velocity['H'][1]),
                    float(sweep.t_s[k]), float(sweep.t_s[k + 1]))
    assert _near_printed(t_rev, 3.04, 2)                             # Section 3.3, 3.04 s


@pytest.mark.parametrize(('joint', 'peak'), [
    ('B', 56.1),     # Section 3.2, peak acceleration of B
    ('F', 328.5),    # Section 3.2, peak acceleration of F
])
def test_peak_acceleration_of_B_and_F(sweep, joint, peak):
    """Section 3.2 (Figure 15): peak |a| of 56.1 mm/s^2 for B and 328.5 mm/s^2 for F.

    The accelerations peak at the start of the stroke and decrease towards the end; the
    peaks match to +-0.05 mm/s^2.
    """
    norm = np.linalg.norm(sweep.solution.acceleration[joint], axis=1)
    assert int(np.argmax(norm)) == 0
    assert norm[-1] < norm[0]
    assert norm[0] == pytest.approx(peak, abs=0.05)


def test_peak_acceleration_of_H_within_input_rounding():
    """Section 3.2: the peak acceleration of H, 4028.0 mm/s^2, within the rounding band.

    The model gives 4030.36 mm/s^2 at t = 0, where the dyad is only 3.70 mm from its stretch
    dead centre, so the figure is extremely sensitive to the rounding of Table 2's printed
    inputs (+-0.0005 mm, +-0.0005 deg). Perturbing each input by that half unit
    (dataclasses.replace) and summing the changes in quadrature gives a band of about
    8 mm/s^2; the paper's figure lies within it, though not within +-0.05.
    """
    model = _peak_norm(GEOMETRY, 'acceleration', 'H')
    band = _rounding_band(lambda g: _peak_norm(g, 'acceleration', 'H'))
    assert 5.0 < band < 12.0
    assert abs(model - 4028.0) <= band    # Section 3.2, peak acceleration of H


def test_speed_amplitude_of_H_within_input_rounding(sweep):
    """Section 3.3: the velocity amplitude of H, 320.35 mm/s, within the rounding band.

    The model's max |v_H| is 320.42 mm/s, at t = 0 (3.70 mm from the stretch dead centre).
    The root-sum-square change when each Table 2 input moves by half its rounding unit is
    about 0.23 mm/s; the paper's figure lies within it.
    """
    norm = np.linalg.norm(sweep.solution.velocity['H'], axis=1)
    assert int(np.argmax(norm)) == 0
    model = _peak_norm(GEOMETRY, 'velocity', 'H')
    band = _rounding_band(lambda g: _peak_norm(g, 'velocity', 'H'))
    assert 0.1 < band < 0.4
    assert abs(model - 320.35) <= band    # Section 3.3, velocity amplitude of H


# --- Section 3.4 -----------------------------------------------------------------------------

def test_dead_centres_and_stretch_margin():
    """Section 3.4, Eqs. (34)-(35): max d2 371.30 mm is 3.70 mm below the stretch dead centre.

    3.70 mm is about 1 % of g + h = 375 mm; min d2 170.80 mm is far above |g - h| = 5 mm;
    the interior angle at H reaches 163.9 deg, a transmission-angle margin of 16.1 deg.
    """
    report = analyse_dyad(GEOMETRY)
    span = GEOMETRY.GH_mm + GEOMETRY.HI_mm
    assert _near_printed(span, 375.00, 2)                        # Section 3.4, 375.00 mm
    assert _near_printed(GEOMETRY.GH_mm - GEOMETRY.HI_mm, 5.004, 3)  # Section 3.4, g - h
    assert _near_printed(report.d2_max_mm, 371.30, 2)            # Eq. (34), max d2
    assert _near_printed(report.d2_min_mm, 170.80, 2)            # Eq. (35), min d2
    assert _near_printed(report.stretch_margin_mm, 3.70, 2)      # Section 3.4, 3.70 mm
    assert round(100.0 * report.stretch_margin_mm / span) == 1   # Section 3.4, about 1 %
    assert report.fold_margin_mm > 160.0                          # Section 3.4, wide margin
    assert _near_printed(report.mu_H_max_deg, 163.9, 1)          # Section 3.4, 163.9 deg
    assert _near_printed(180.0 - report.mu_H_max_deg, 16.1, 1)   # Section 3.4, 16.1 deg


@pytest.mark.parametrize('gamma_min', [30.0, 35.0, 40.0])
def test_analysed_pair_fails_every_threshold(gamma_min):
    """Section 3.4: the analysed pair fails all three thresholds (30, 35, 40 deg).

    Its transmission-angle margin is 16.1 deg, yet it reaches neither dead centre.
    """
    report = analyse_dyad(GEOMETRY, gamma_min)
    assert not report.criterion_met
    assert report.stretch_margin_mm > 0.0 and report.fold_margin_mm > 0.0


@pytest.mark.parametrize(('gamma_min', 'span', 'g', 'h', 'increase_pct'), [
    (30.0, 384.40, 194.70, 189.70, 2.51),   # Section 3.4, gamma_min = 30 deg
    (35.0, 389.31, 197.16, 192.15, 3.82),   # Section 3.4, gamma_min = 35 deg
    (40.0, 395.13, 200.07, 195.06, 5.37),   # Section 3.4, gamma_min = 40 deg
])
def test_minimum_span_eq38(gamma_min, span, g, h, increase_pct):
    """Section 3.4, Eq. (38): the minimum span at g - h = 5.004 mm, its pair and increase.

    Eq. (38) at the model's exact max d2 (371.2963 mm) gives 384.392, 389.312 and 395.121
    mm. The 35 deg figures round to the paper's; the 30 and 40 deg ones are 0.008-0.009 mm
    off (no single rounding of max d2 reproduces all nine printed figures), so spans and
    pairs are checked to one unit of their last printed digit, 0.01 mm. The increases are
    over the analysed span g + h = 374.996 mm, which the paper prints as 375.00; measured
    from exactly 375.00, the 30 deg increase would round to 2.50 %.
    """
    report = analyse_dyad(GEOMETRY, gamma_min)
    difference = GEOMETRY.GH_mm - GEOMETRY.HI_mm
    assert report.min_span_mm == min_span_mm(report.d2_max_mm, difference, gamma_min)
    assert report.min_span_mm == pytest.approx(span, abs=0.01)       # Section 3.4, span
    assert report.corrective_g_mm == pytest.approx(g, abs=0.01)      # Section 3.4, g
    assert report.corrective_h_mm == pytest.approx(h, abs=0.01)      # Section 3.4, h
    assert report.corrective_g_mm - report.corrective_h_mm == pytest.approx(difference)
    analysed_span = GEOMETRY.GH_mm + GEOMETRY.HI_mm
    increase = 100.0 * (report.min_span_mm / analysed_span - 1.0)
    assert _near_printed(increase, increase_pct, 2)                  # Section 3.4, increase


def test_corrective_pair():
    """Section 3.4: the corrective pair for gamma_min = 35 deg is g = 197.16, h = 192.15 mm.

    It meets the criterion over the entire stroke and keeps both dead centres unattainable.
    The model's pair (at full precision) is the boundary of Eq. (36): mu_H peaks at exactly
    180 - 35 deg.
    """
    report = analyse_dyad(GEOMETRY)
    assert _near_printed(report.corrective_g_mm, 197.16, 2)   # Section 3.4, corrective g
    assert _near_printed(report.corrective_h_mm, 192.15, 2)   # Section 3.4, corrective h
    corrected = analyse_dyad(GEOMETRY, g_mm=report.corrective_g_mm,
                             h_mm=report.corrective_h_mm)
    assert corrected.criterion_met
    assert corrected.violation_time_s == 0.0
    assert corrected.mu_H_max_deg == pytest.approx(145.0, abs=1e-9)
    assert corrected.stretch_margin_mm > 0.0 and corrected.fold_margin_mm > 0.0


def test_printed_corrective_pair_is_the_boundary_within_input_rounding():
    """Section 3.4: the printed pair (197.16, 192.15) "is the boundary geometry" for 35 deg.

    Rounded to 0.01 mm, the pair puts the peak of mu_H at 145.0017 deg, 0.0017 deg beyond
    the 145 deg limit, so taken literally the printed pair misses the criterion for 2e-5 s.
    That is inside the band that the rounding of Table 2's inputs alone gives the peak
    (root-sum-square of half-unit perturbations, about 0.005 deg): the paper's "meets the
    criterion" holds to its printed precision, not beyond.
    """
    def peak(geometry: gk.Geometry) -> float:
        return analyse_dyad(geometry, g_mm=197.16, h_mm=192.15).mu_H_max_deg

    band = _rounding_band(peak)
    assert abs(peak(GEOMETRY) - 145.0) <= band     # Section 3.4, the 35 deg boundary
    report = analyse_dyad(GEOMETRY, g_mm=197.16, h_mm=192.15)
    assert report.violation_time_s < 1e-4
    assert report.stretch_margin_mm > 0.0 and report.fold_margin_mm > 0.0


def test_violation_on_the_500_station_grid(sweep):
    """Section 3.4 and the Abstract: the 35 deg criterion fails over the first 0.176 s.

    That is "the first 2.2 % of the stroke". Both are figures of the 500-station grid:
    exactly 11 stations, the first 11, have mu_H > 180 - 35 deg; 11 dt = 0.17635 s
    ("0.176 s") and 11 / 500 = 2.2 %. The exact violation (analyse_dyad) ends at 0.1682 s
    (2.10 % of the stroke), between the last violating station and the next one, so within
    one station step below 11 dt.
    """
    bad = np.flatnonzero(sweep.solution.mu_H_deg > 180.0 - 35.0)
    np.testing.assert_array_equal(bad, np.arange(11))
    assert round(bad.size * DT_S, 3) == 0.176               # Section 3.4, first 0.176 s
    assert round(100.0 * bad.size / STATIONS, 1) == 2.2     # Section 3.4, 2.2 % of stroke

    report = analyse_dyad(GEOMETRY)
    assert len(report.violation_intervals_s) == 1
    start, stop = report.violation_intervals_s[0]
    assert start == 0.0 and stop == report.violation_time_s
    assert bad.size * DT_S - DT_S <= report.violation_time_s <= bad.size * DT_S
    assert sweep.t_s[bad[-1]] <= report.violation_time_s <= sweep.t_s[bad[-1] + 1]
    assert report.violation_fraction == pytest.approx(
        report.violation_time_s / GEOMETRY.stroke_time_s)
