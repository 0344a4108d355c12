"""Exact sensitivities against central differences of the independent Newton solver.

The reference is :mod:`test_independent_solver`: the linkage written as 18 polynomial
constraints (Table 2's distances and fixed angles, none of the paper's equations), solved by
Newton's method. Its positions at parameter +- eps are differenced centrally, Richardson
extrapolated from eps and 2 eps (truncation O(eps^4)), and every derivative of
:func:`gear_kinematics.model.sensitivity.sensitivity` must agree to a relative 1e-6 where
the derivative is not tiny, on Table 2, on Table 2 with H on the other branch and on four
perturbed geometries, at the critical stations and mid-stroke.

The peak actuator force of a config with loads, max |F| over the stroke, is checked against
central differences of the whole loads pipeline
(:func:`~gear_kinematics.model.loads.stroke_loads` rerun on each perturbed geometry).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from test_independent_solver import _unpack, branch, CASES, newton, TABLE2

import gear_kinematics as gk
from gear_kinematics.model.config import default_config_path, LOADS_CONFIG_NAME
from gear_kinematics.model.dyad import analyse_dyad, d2_extremes
from gear_kinematics.model.loads import Loads, solve_loads, stroke_loads
from gear_kinematics.model.sensitivity import (
    critical_stations,
    parameter_values,
    PARAMETERS,
    peak_force_sensitivity,
    QUANTITIES,
    sensitivities,
    sensitivity,
)
from gear_kinematics.model.topology import STORAGE_ORDER

EPS = {'mm': 2e-3, 'deg': 2e-4}   # Richardson from eps and 2 eps; rounding ~1e-13 mm / eps
REL = 1e-6                        # the required agreement
TINY = 1e-4                       # below this fraction of a quantity's largest derivative


def _perturbed(geometry: gk.Geometry, name: str, delta: float) -> gk.Geometry:
    """``geometry`` with parameter ``name`` moved by ``delta`` (mm or degrees)."""
    if name[1:3] in ('_x', '_y'):
        field, axis = f'{name[0]}_mm', 0 if name[2] == 'x' else 1
        point = list(getattr(geometry, field))
        point[axis] += delta
        return dataclasses.replace(geometry, **{field: tuple(point)})
    return dataclasses.replace(geometry, **{name: getattr(geometry, name) + delta})


def _angle_at(vertex: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    u, v = a - vertex, b - vertex
    return np.degrees(np.arctan2(np.abs(u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]),
                                 u[:, 0] * v[:, 0] + u[:, 1] * v[:, 1]))


def newton_quantities(geometry: gk.Geometry, s_mm: np.ndarray, guess: np.ndarray
                      ) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """The issue's quantities from the Newton positions alone (Figure 2's definitions)."""
    x = newton(geometry, s_mm, guess)
    p = _unpack(x)
    A, C, G = (np.asarray(v, dtype=float)[None, :] for v in
               (geometry.A_mm, geometry.C_mm, geometry.G_mm))
    d2 = np.hypot(*(p['I'] - G).T)
    g, h = geometry.GH_mm, geometry.HI_mm
    return {
        'd2_mm': d2, 'mu_H_deg': _angle_at(p['H'], G, p['I']),
        'mu_B_deg': _angle_at(p['B'], A, C),
        'stretch_margin_mm': g + h - d2, 'fold_margin_mm': d2 - abs(g - h),
        'H_x_mm': p['H'][:, 0], 'H_y_mm': p['H'][:, 1],
        'F_x_mm': p['F'][:, 0], 'F_y_mm': p['F'][:, 1],
    }, x


def _stations(case: str) -> np.ndarray:
    geometry, _ = CASES[case]
    s = [st.s_mm for st in critical_stations(geometry)[:2]]     # wheel-down, min of d2
    return np.array([*s, 0.5 * (geometry.s0_mm + geometry.s_end_mm)])


def _start(case: str, s: np.ndarray) -> np.ndarray:
    s_path, x_path = branch(case)
    return np.array([np.interp(s, s_path, row) for row in x_path])


def newton_derivatives(case: str) -> tuple[dict[str, np.ndarray],
                                           dict[str, dict[str, np.ndarray]]]:
    """Values and Richardson central differences of every quantity at the case's stations."""
    geometry, _ = CASES[case]
    s = _stations(case)
    values, x0 = newton_quantities(geometry, s, _start(case, s))
    d: dict[str, dict[str, np.ndarray]] = {q: {} for q in QUANTITIES}
    for name in PARAMETERS:
        eps = EPS['deg'] if name.endswith('_deg') else EPS['mm']
        diffs = []
        for h in (eps, 2.0 * eps):
            sides = []
            for sign in (1.0, -1.0):
                if name == 's0_mm':      # the station moves with s0 (module docstring)
                    sides.append(newton_quantities(geometry, s + sign * h, x0)[0])
                else:
                    sides.append(newton_quantities(_perturbed(geometry, name, sign * h), s,
                                                   x0)[0])
            diffs.append({q: (sides[0][q] - sides[1][q]) / (2.0 * h) for q in QUANTITIES})
        for q in QUANTITIES:
            d[q][name] = (4.0 * diffs[0][q] - diffs[1][q]) / 3.0
    return values, d


@pytest.mark.parametrize('case', list(CASES))
def test_derivatives_match_newton_central_differences(case: str) -> None:
    """Every dQ/dP equals the Newton solver's central difference to 1e-6 relative.

    Stations: wheel-down (t = 0), the exact minimum of d2 (Section 3.4) and mid-stroke.
    """
    geometry, _ = CASES[case]
    values, numeric = newton_derivatives(case)
    found = sensitivities(geometry, _stations(case))
    checked = 0
    for q in QUANTITIES:
        for k, sens in enumerate(found):
            assert sens.value[q] == pytest.approx(values[q][k], rel=1e-11, abs=1e-9), (q, k)
            scale = max(abs(float(numeric[q][p][k])) for p in PARAMETERS)
            for p in PARAMETERS:
                want = float(numeric[q][p][k])
                got = sens.d[q][p]
                if abs(want) > TINY * scale:
                    assert got == pytest.approx(want, rel=REL), (case, k, q, p)
                    checked += 1
                else:                    # tiny: agreement to 1e-6 of the quantity's scale
                    assert abs(got - want) <= REL * scale, (case, k, q, p)
    assert checked > 250     # of the 9 x 18 x 3, the rest are zero by structure or tiny


def test_wheel_down_stretch_margin_is_section_3_4() -> None:
    """Section 3.4: the wheel-down stretch margin is 3.70 mm, and g, h enter it with slope 1.

    The value is the dyad analysis's (max d2 is at wheel-down for Table 2); the paper prints
    3.70 mm.
    """
    sens = sensitivity(TABLE2, TABLE2.s0_mm)
    report = analyse_dyad(TABLE2)
    assert report.t_d2_max_s == 0.0
    assert sens.value['stretch_margin_mm'] == pytest.approx(report.stretch_margin_mm,
                                                            abs=1e-12)
    assert round(sens.value['stretch_margin_mm'], 2) == 3.70          # Section 3.4
    assert sens.d['stretch_margin_mm']['GH_mm'] == 1.0              # g + h - d2
    assert sens.d['stretch_margin_mm']['HI_mm'] == 1.0
    assert sens.d['fold_margin_mm']['GH_mm'] == -1.0                # d2 - (g - h), g > h
    assert sens.d['fold_margin_mm']['HI_mm'] == 1.0


def test_structure_of_the_linkage_shows_in_the_zeros() -> None:
    """Section 2.1: d2 depends on the driving loop and block only (Eq. 22), mu_B on ABC only.

    So the dyad's lengths never move d2, B's angle never feels G, the dyad or the block's
    far links, and F (on the block) never feels G or the dyad: those derivatives are 0.
    """
    for st in critical_stations(TABLE2):
        sens = sensitivity(TABLE2, st.s_mm)
        for p in ('GH_mm', 'HI_mm', 'CD_mm', 'JE_mm', 'EF_mm', 'KL_mm', 'psi_deg'):
            assert sens.d['d2_mm'][p] == 0.0, p
        for p in ('G_x_mm', 'G_y_mm', 'GH_mm', 'HI_mm', 'CI_mm', 'theta_deg', 'phi_deg'):
            assert sens.d['mu_B_deg'][p] == 0.0, p
        for p in ('G_x_mm', 'G_y_mm', 'GH_mm', 'HI_mm', 'CI_mm'):
            assert sens.d['F_x_mm'][p] == sens.d['F_y_mm'][p] == 0.0, p


def test_s0_derivative_vanishes_at_the_interior_minimum_of_d2() -> None:
    """Section 3.4: d2 is stationary at its interior minimum, so dd2/ds0 = dd2/ds = 0 there.

    Away from it, dQ/ds0 is dQ/ds at the station: checked against the closed form's own
    rate, d2_rate / s_dot.
    """
    ext = d2_extremes(TABLE2)
    at_min = sensitivity(TABLE2, float(TABLE2.s_at(ext.t_min_s)))
    wheel_down = sensitivity(TABLE2, TABLE2.s0_mm)
    assert abs(at_min.d['d2_mm']['s0_mm']) < 1e-9 * abs(wheel_down.d['d2_mm']['s0_mm'])
    rate = gk.solve(TABLE2, np.array([TABLE2.s0_mm]), 1.0)
    assert wheel_down.d['d2_mm']['s0_mm'] == pytest.approx(float(rate.d2_rate_mm_s[0]),
                                                           rel=1e-12)


def test_values_are_the_closed_form() -> None:
    """The complex-step pass's real part is gk.solve's state (Table 2, 50 stations)."""
    s = TABLE2.s_at(np.linspace(0.0, TABLE2.stroke_time_s, 50))
    found = sensitivities(TABLE2, s)
    r = gk.solve(TABLE2, s)
    for k, sens in enumerate(found):
        assert sens.value['H_x_mm'] == pytest.approx(r.position['H'][k, 0], abs=1e-10)
        assert sens.value['F_y_mm'] == pytest.approx(r.position['F'][k, 1], abs=1e-10)
        assert sens.value['mu_H_deg'] == pytest.approx(r.mu_H_deg[k], abs=1e-10)
        assert sens.value['mu_B_deg'] == pytest.approx(r.mu_B_deg[k], abs=1e-10)


def test_parameters_name_every_number_of_the_geometry() -> None:
    """The issue's 18 parameter names, read back from Table 2."""
    values = parameter_values(TABLE2)
    assert tuple(values) == PARAMETERS
    assert values['A_x_mm'] == 616.5 and values['G_y_mm'] == -41.5      # Table 2
    assert values['psi_deg'] == 99.949 and values['s0_mm'] == 443.593   # Table 2


def test_a_station_where_the_linkage_cannot_assemble_raises() -> None:
    """No derivative of a state that does not exist: AssemblyError names the loop."""
    with pytest.raises(gk.AssemblyError, match='triangle ABC'):
        sensitivity(TABLE2, 300.0)
    # 2 mm below s0, d2 grows by about 4.1 mm/mm past the 3.70 mm margin (Section 3.4).
    with pytest.raises(gk.AssemblyError, match='guiding dyad'):
        sensitivity(TABLE2, TABLE2.s0_mm - 2.0)


def _geometry_of(values: dict[str, float]) -> gk.Geometry:
    """A Geometry from parameter values (the inverse of parameter_values)."""
    changes: dict[str, object] = {
        f'{j}_mm': (values[f'{j}_x_mm'], values[f'{j}_y_mm']) for j in 'ACG'}
    changes.update({p: v for p, v in values.items() if p[1:3] not in ('_x', '_y')})
    return dataclasses.replace(TABLE2, **changes)


def test_batched_constants_solve_each_row_as_its_own_geometry() -> None:
    """One kernel pass over 6 geometries x 40 stations equals gk.solve of each geometry.

    The rows' constants (block offsets of Eqs. 7-18, 24-27 included) come from
    batch_constants, gk.solve's from the Geometry: the full state must agree.
    """
    from gear_kinematics.model.kernel import solve_stations
    from gear_kinematics.model.sensitivity import batch_constants
    rng = np.random.default_rng(13)
    nominal = parameter_values(TABLE2)
    rows = [{p: v + rng.uniform(-0.3, 0.3) for p, v in nominal.items()} for _ in range(6)]
    values = {p: np.array([[r[p]] for r in rows]) for p in PARAMETERS}
    t = np.linspace(0.0, TABLE2.stroke_time_s, 40)
    s = values['s0_mm'] + TABLE2.rate_mm_s * t
    state = solve_stations(batch_constants(TABLE2, values), s, TABLE2.rate_mm_s, 0.0)
    assert state.ok.all()
    for i, row in enumerate(rows):
        geometry = _geometry_of(row)
        r = gk.solve(geometry, geometry.s_at(t), geometry.rate_mm_s)
        assert np.allclose(state.position[:, :, i], r.position.data, rtol=0, atol=1e-9)
        assert np.allclose(state.velocity[:, :, i], r.velocity.data, rtol=0, atol=1e-9)
        assert np.allclose(state.acceleration[:, :, i], r.acceleration.data, rtol=0,
                           atol=1e-8)
        assert np.allclose(state.angle_deg[:, i], r.angle_deg.data, rtol=0, atol=1e-9)
        assert np.allclose(state.mu_H_deg[i], r.mu_H_deg, rtol=0, atol=1e-9)
    nominal_k = batch_constants(TABLE2, {p: np.array([v]) for p, v in nominal.items()})
    for name, want in TABLE2.solver_constants._asdict().items():
        got = getattr(nominal_k, name)
        if name == 'offsets':
            assert np.allclose(np.array(got)[..., 0], np.array(want), rtol=0, atol=1e-12)
        else:
            assert float(np.ravel(got)[0]) == pytest.approx(want, rel=1e-15, abs=1e-13), name


def test_a_failing_row_is_masked_not_raised() -> None:
    """solve_stations reports assembly failures in its mask; the other rows are intact."""
    from gear_kinematics.model.kernel import solve_stations
    from gear_kinematics.model.sensitivity import batch_constants
    nominal = parameter_values(TABLE2)
    values = {p: np.array([[v], [v]]) for p, v in nominal.items()}
    values['GH_mm'] = np.array([[nominal['GH_mm']], [nominal['GH_mm'] - 10.0]])   # past 3.70
    s = TABLE2.s0_mm + TABLE2.rate_mm_s * np.linspace(0.0, 1.0, 5)[None, :] + 0 * values['s0_mm']
    state = solve_stations(batch_constants(TABLE2, values), s)
    assert state.ok[0].all()
    assert not state.ok[1, 0]                     # at wheel-down the dyad cannot reach I
    r = gk.solve(TABLE2, s[0])
    assert np.allclose(state.position[:, :, 0], r.position.data, rtol=0, atol=1e-9)


# --- the peak actuator force (a config with loads) ---------------------------------------------

LOADS = gk.load_config(default_config_path(LOADS_CONFIG_NAME)).loads
assert LOADS is not None
#: Table 2's stroke 20 times faster: F is in tension there, its peak inertial (-121 kN).
FAST = dataclasses.replace(TABLE2, rate_mm_s=20.0 * TABLE2.rate_mm_s,
                           stroke_time_s=TABLE2.stroke_time_s / 20.0)
#: The example loads with the force at L pointing down: the peak moves to wheel-up.
DOWN_AT_L = dataclasses.replace(LOADS, point_forces_N=(('L', (0.0, -800.0)),))
PEAK_CASES = {
    'table2': (TABLE2, LOADS), 'table2-20x': (FAST, LOADS),
    'table2-down-at-L': (TABLE2, DOWN_AT_L), 'perturbed-1': (CASES['perturbed-1'][0], LOADS),
}
PEAK_STATIONS = 200
PEAK_REL = 1e-7                   # complex step against Richardson central differences


def _stroke_peak_N(geometry: gk.Geometry, loads: Loads) -> tuple[float, int]:
    """The peak |F| of stroke_loads and the station holding it: the loads pipeline itself."""
    _, forces = stroke_loads(geometry, loads, PEAK_STATIONS)
    magnitude = np.abs(forces.actuator_force_N)
    return float(magnitude.max()), int(np.argmax(magnitude))


@pytest.mark.parametrize('case', list(PEAK_CASES))
def test_peak_force_derivatives_match_finite_differences_of_stroke_loads(case: str) -> None:
    """The complex-step d max|F| / dP equals central differences of stroke_loads' peak.

    The reference is the whole loads pipeline (geometry -> load constants -> kinematics ->
    Newton-Euler) rerun on each perturbed geometry, s0 moving the whole stroke: Richardson
    from eps and 2 eps, agreement to 1e-7 of the largest derivative. The cases put the peak
    at wheel-down in compression, at wheel-down in tension (inertial, 20x stroke) and at
    wheel-up.
    """
    geometry, loads = PEAK_CASES[case]
    peak = peak_force_sensitivity(geometry, loads, PEAK_STATIONS)
    value, at = _stroke_peak_N(geometry, loads)
    assert peak.value == value
    assert peak.t_s == pytest.approx(geometry.stroke_time_s * at / (PEAK_STATIONS - 1),
                                     abs=1e-12)
    numeric = {}
    for name in PARAMETERS:
        eps = EPS['deg'] if name.endswith('_deg') else EPS['mm']
        diffs = []
        for h in (eps, 2.0 * eps):
            up, station_up = _stroke_peak_N(_perturbed(geometry, name, h), loads)
            down, station_down = _stroke_peak_N(_perturbed(geometry, name, -h), loads)
            assert station_up == station_down == at        # one station holds the peak
            diffs.append((up - down) / (2.0 * h))
        numeric[name] = (4.0 * diffs[0] - diffs[1]) / 3.0
    scale = max(abs(v) for v in numeric.values())
    for name in PARAMETERS:
        assert abs(peak.d[name] - numeric[name]) <= PEAK_REL * scale, (case, name)
    assert list(peak.json_dict()) == ['stations', 't_s', 's_mm', 'value', 'd']


def test_peak_force_cases_are_where_the_docstring_says() -> None:
    """The cases cover both signs of F and both ends of the stroke.

    Table 2: 9443.3 N in compression at wheel-down (docs/loads.md); 20x faster: about -121 kN,
    in tension, at wheel-down; with L's force pointing down, the peak is at wheel-up.
    """
    _, table2 = stroke_loads(TABLE2, LOADS, PEAK_STATIONS)
    assert np.argmax(np.abs(table2.actuator_force_N)) == 0
    assert round(float(table2.actuator_force_N[0]), 1) == 9443.3
    _, fast = stroke_loads(FAST, LOADS, PEAK_STATIONS)
    assert np.argmax(np.abs(fast.actuator_force_N)) == 0 and fast.actuator_force_N[0] < -1e5
    _, down = stroke_loads(TABLE2, DOWN_AT_L, PEAK_STATIONS)
    assert np.argmax(np.abs(down.actuator_force_N)) == PEAK_STATIONS - 1


def test_complex_step_forces_are_the_real_forces() -> None:
    """The complex pass's real part is solve_loads' F at every station, to rounding.

    The batch load constants (arrays, (B - C) / BC for the wheel-down frame) against
    load_constants (floats, cos and sin of atan2) and the kernel's state against solve's.
    """
    from gear_kinematics.model.kernel import solve_stations
    from gear_kinematics.model.loads import station_actuator_force
    from gear_kinematics.model.sensitivity import batch_constants, batch_stroke_load_constants
    t = np.linspace(0.0, TABLE2.stroke_time_s, 60)
    values = {p: np.array([[v + 1e-30j]]) for p, v in parameter_values(TABLE2).items()}
    k = batch_constants(TABLE2, values)
    state = solve_stations(k, values['s0_mm'] + TABLE2.rate_mm_s * t[None, :],
                           TABLE2.rate_mm_s, 0.0)
    b = STORAGE_ORDER.index('B')
    wheel_down = (state.position[b, 0, :, :1], state.position[b, 1, :, :1])   # s = s0
    lk = batch_stroke_load_constants(values, k, LOADS, wheel_down)
    force = station_actuator_force(lk, TABLE2.rate_mm_s, state.position, state.velocity,
                                   state.acceleration)[0]
    want = solve_loads(TABLE2, LOADS, TABLE2.s_at(t), TABLE2.rate_mm_s).actuator_force_N
    assert np.iscomplexobj(force)
    assert np.allclose(force.real, want, rtol=1e-12, atol=0.0)
