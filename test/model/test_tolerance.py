"""Monte Carlo tolerance analysis and dyad sizing for a yield.

Fractions are checked against independent estimates of cases with known answers, within
4 binomial standard errors: the 3.70 mm stretch margin of Section 3.4 (taken from the
model, not typed in) against uniform and normal deviations of g and h; a length that may
come out non-positive; the Eq. (36) region of the corrective pair integrated on a grid. The
per-geometry reductions are checked against the one-geometry dyad analysis (bisection of
mu_H on a grid, Section 3.4) on Table 2 and on perturbed geometries. With loads, each
geometry's peak actuator force is checked against the loads pipeline on that geometry, and
its distribution against the first-order prediction of the exact sensitivities.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import math
from typing import Any

import numpy as np
import pytest
from test_independent_solver import CASES
import yaml

import gear_kinematics as gk
from gear_kinematics.model.config import config_from_mapping, default_config_path
from gear_kinematics.model.dyad import analyse_dyad, reach_for_angle_mm
from gear_kinematics.model.loads import LinkMass, stroke_loads
from gear_kinematics.model.sensitivity import parameter_values, PARAMETERS, sensitivity
from gear_kinematics.model.tolerance import (
    evaluate,
    JSON_KEYS,
    LOADS_JSON_KEYS,
    sample_parameters,
    size_dyad_for_yield,
    tolerance_analysis,
    Tolerances,
)

TABLE2 = gk.load_geometry()
TOLERANCES_MAPPING: dict[str, Any] = yaml.safe_load(
    default_config_path('landing_gear_tolerances.yaml').read_text())


def only(distribution: str, k_sigma: float = 3.0, **bounds: float) -> Tolerances:
    """Tolerances on the named parameters only."""
    full = dict.fromkeys(PARAMETERS, 0.0)
    full.update(bounds)
    return Tolerances(distribution, k_sigma, full)


def within_4_se(fraction: float, p: float, n: int) -> bool:
    return abs(fraction - p) <= 4.0 * math.sqrt(p * (1.0 - p) / n)


def normal_cdf(x: float) -> float:
    return 0.5 * (1.0 + math.erf(x / math.sqrt(2.0)))


def test_dead_centre_fraction_uniform_g_h_is_the_triangular_law() -> None:
    """GH, HI uniform +-t: the dyad reaches its stretch dead centre iff dg + dh <= -m.

    m is the wheel-down stretch margin of Section 3.4 (3.70 mm), from the model; dg + dh has
    the triangular density on [-2t, 2t], so P = (2t - m)^2 / (8 t^2).
    """
    m = analyse_dyad(TABLE2).stretch_margin_mm
    t, n = 2.5, 20_000
    report = tolerance_analysis(TABLE2, only('uniform', GH_mm=t, HI_mm=t), samples=n, seed=3,
                                stations=20)
    p = (2.0 * t - m) ** 2 / (8.0 * t * t)
    assert 0.02 < p < 0.05
    assert within_4_se(report.json_dict()['dead_centre_fraction'], p, n)
    # Every dead-centre geometry cannot assemble: counted, and left out of the distributions.
    assert report.assembly_failures == report.dead_centres > 0
    assert np.count_nonzero(report.outcomes.assembles) == n - report.assembly_failures
    kept = report.outcomes.stretch_margin_mm[report.outcomes.assembles]
    assert kept.min() > 0.0
    assert report.distributions['stretch_margin_mm']['min'] == kept.min()


def test_dead_centre_fraction_normal_g_is_the_normal_tail() -> None:
    """GH normal with sigma = t / k: P(dead centre) = Phi(-m / sigma), m from the model."""
    m = analyse_dyad(TABLE2).stretch_margin_mm
    t, k, n = 6.0, 3.0, 20_000
    report = tolerance_analysis(TABLE2, only('normal', k, GH_mm=t), samples=n, seed=5,
                                stations=20)
    assert within_4_se(report.json_dict()['dead_centre_fraction'], normal_cdf(-m * k / t), n)


def test_a_length_that_comes_out_non_positive_is_an_assembly_failure() -> None:
    """KL normal with sigma = 199 mm around 200 mm: P(KL <= 0) = Phi(-200/199), counted.

    KL only carries K and L (F is at its mid-span), so nothing else fails.
    """
    n = 20_000
    report = tolerance_analysis(TABLE2, only('normal', 1.0, KL_mm=199.0), samples=n, seed=7,
                                stations=10)
    assert report.dead_centres == 0
    assert within_4_se(report.json_dict()['assembly_failure_fraction'],
                       normal_cdf(-TABLE2.KL_mm / 199.0), n)


def test_criterion_violation_fraction_of_the_corrective_pair_is_the_eq36_area() -> None:
    """The corrective pair (Eq. 38) on the Eq. (36) boundary: the violating area is the answer.

    With GH, HI uniform +-t it violates the criterion where (1+c)/2 (g+h)^2 +
    (1-c)/2 (g-h)^2 < max d2^2: that area of the square, on a 2001 x 2001 grid, is the
    independent estimate.
    """
    report = analyse_dyad(TABLE2)
    pair = dataclasses.replace(TABLE2, GH_mm=report.corrective_g_mm,
                               HI_mm=report.corrective_h_mm)
    t, n = 1.0, 20_000
    out = tolerance_analysis(pair, only('uniform', GH_mm=t, HI_mm=t), samples=n, seed=11,
                             stations=20)
    grid = np.linspace(-t, t, 2001)
    dg, dh = np.meshgrid(grid, grid)
    g, h = pair.GH_mm + dg, pair.HI_mm + dh
    c = math.cos(math.radians(pair.gamma_min_deg))
    p = float(np.mean((1 + c) / 2 * (g + h) ** 2 + (1 - c) / 2 * (g - h) ** 2
                      < report.d2_max_mm ** 2))
    assert 0.3 < p < 0.7
    assert within_4_se(out.json_dict()['criterion_violation_fraction'], p, n)
    assert out.assembly_failures == 0


@pytest.mark.parametrize('case', ['table2', 'table2-H-right', 'perturbed-0', 'perturbed-1',
                                  'perturbed-2', 'perturbed-3'])
def test_per_geometry_reductions_match_the_dyad_analysis(case: str) -> None:
    """Section 3.4 per geometry: d2 margins, mu_H extremes and the time outside the band.

    The tolerance path finds the crossings in closed form; analyse_dyad bisects on a grid.
    On Table 2 this is the 0.168 s of the wheel-down violation (the paper rounds to 0.176 s
    on its 500-station grid).
    """
    geometry, _ = CASES[case]
    values = {p: np.array([v]) for p, v in parameter_values(geometry).items()}
    out = evaluate(geometry, values, 50)
    report = analyse_dyad(geometry)
    assert out.assembles[0]
    assert out.fold_margin_mm[0] == pytest.approx(report.fold_margin_mm, abs=1e-9)
    assert out.mu_H_max_deg[0] == pytest.approx(report.mu_H_max_deg, abs=1e-9)
    assert out.mu_H_min_deg[0] == pytest.approx(report.mu_H_min_deg, abs=1e-9)
    assert out.violation_time_s[0] == pytest.approx(report.violation_time_s, abs=1e-9)
    assert out.criterion_violated[0] == (not report.criterion_met)
    wheel_down = sensitivity(geometry, geometry.s0_mm).value['stretch_margin_mm']
    assert out.stretch_margin_mm[0] == pytest.approx(wheel_down, abs=1e-12)
    up = gk.solve(geometry, np.array([geometry.s_end_mm]))
    assert out.H_x_mm_at_up[0] == pytest.approx(up.position['H'][0, 0], abs=1e-9)
    assert out.F_y_mm_at_up[0] == pytest.approx(up.position['F'][0, 1], abs=1e-9)
    if case == 'table2':
        assert round(report.violation_time_s, 3) == 0.168          # Section 3.4


def test_first_order_worst_case_brackets_small_uniform_deviations() -> None:
    """Small uniform tolerances: the first-order worst case brackets every sample.

    The response is then linear to a good approximation: every sample lies inside
    nominal +- sum |dQ/dP| t (to second order), and the spread is the first-order one,
    sqrt(sum (dQ/dP sigma)^2), to a few per cent.
    """
    bounds = {p: (0.01 if p.endswith('_deg') else 0.05) for p in PARAMETERS}
    tol = Tolerances('uniform', 3.0, bounds)
    report = tolerance_analysis(TABLE2, tol, samples=5000, seed=2, stations=20)
    d = report.wheel_down_stretch_d
    first_order_std = math.sqrt(sum((d[p] * tol.sigma()[p]) ** 2 for p in PARAMETERS))
    for key in ('stretch_margin_mm', 'H_x_mm_at_up', 'F_y_mm_at_up', 'mu_H_max_deg'):
        dist, worst = report.distributions[key], report.worst_case[key]
        width = worst['high'] - worst['low']
        assert worst['low'] - 0.01 * width <= dist['min'] <= dist['max'] \
            <= worst['high'] + 0.01 * width, key
    assert report.distributions['stretch_margin_mm']['std'] == pytest.approx(
        first_order_std, rel=0.05)
    assert sum(report.contributions.values()) == pytest.approx(1.0, abs=1e-12)


def test_same_seed_same_json_and_blocks_do_not_matter() -> None:
    """Reproducible: the same seed gives the same JSON, whatever the block size."""
    config = config_from_mapping(TOLERANCES_MAPPING)
    a = tolerance_analysis(config.geometry, config.tolerances, samples=300, seed=9,
                           stations=30)
    b = tolerance_analysis(config.geometry, config.tolerances, samples=300, seed=9,
                           stations=30, block_stations=500)
    c = tolerance_analysis(config.geometry, config.tolerances, samples=300, seed=10,
                           stations=30)
    assert json.dumps(a.json_dict()) == json.dumps(b.json_dict())
    assert json.dumps(a.json_dict()) != json.dumps(c.json_dict())
    assert tuple(a.json_dict()) == JSON_KEYS


def test_issue_example_tolerances_keep_the_table2_verdicts() -> None:
    """The shipped tolerances keep Table 2's verdicts of Section 3.4.

    Table 2 still violates gamma_min at wheel-down in every sample (mu_H peaks 18.9 deg
    beyond 145 deg, against a spread of about 1 deg), for about the nominal 0.168 s, and none
    reaches a dead centre.
    """
    config = config_from_mapping(TOLERANCES_MAPPING)
    report = tolerance_analysis(config.geometry, config.tolerances, samples=2000, seed=0,
                                stations=50)
    nominal = analyse_dyad(config.geometry)
    j = report.json_dict()
    assert j['criterion_violation_fraction'] == 1.0
    assert j['violation_time_s']['p50'] == pytest.approx(nominal.violation_time_s, abs=0.005)
    assert j['stretch_margin_mm']['nominal'] == pytest.approx(nominal.stretch_margin_mm,
                                                              abs=1e-12)
    # A dead centre is possible to first order (worst low < 0) but needs ~7 sigma.
    assert j['worst_case']['stretch_margin_mm']['low'] < 0.0 < j['stretch_margin_mm']['p0_1']
    assert j['dead_centre_fraction'] == 0.0


def test_yield_sizing_meets_its_target_and_the_tolerance_analysis_agrees() -> None:
    """Eq. (38) under tolerances: the sized pair meets the criterion with the target yield.

    Checked twice: on the independent samples the sizing reports, and by the full Monte Carlo
    analysis of the sized pair (kernel mu_H over each stroke), both within 4 standard errors.
    The nominal Eq. (38) pair sits on the boundary: about half its samples fail.
    """
    config = config_from_mapping(TOLERANCES_MAPPING)
    target, n = 0.9, 20_000
    sizing = size_dyad_for_yield(config.geometry, config.tolerances, target, samples=n,
                                 seed=4)
    assert within_4_se(sizing.yield_, target, n)
    assert sizing.g_mm - sizing.h_mm == pytest.approx(config.geometry.GH_mm
                                                      - config.geometry.HI_mm, abs=1e-9)
    assert sizing.span_mm > sizing.nominal_span_mm
    assert within_4_se(sizing.nominal_yield, 0.5, n)
    sized = dataclasses.replace(config.geometry, GH_mm=sizing.g_mm, HI_mm=sizing.h_mm)
    mc = tolerance_analysis(sized, config.tolerances, samples=n, seed=21, stations=20)
    assert within_4_se(1.0 - mc.json_dict()['criterion_violation_fraction'], target, n)


def _with(**changes: Any) -> dict[str, Any]:
    data = copy.deepcopy(TOLERANCES_MAPPING)
    for dotted, value in changes.items():
        *path, key = dotted.split('__')
        node = data['tolerances']
        for part in path:
            node = node[part]
        node[key] = value
    return data


@pytest.mark.parametrize(('changes', 'message'), [
    ({'links_mm__BC': -0.1}, r'tolerances\.links_mm\.BC: a tolerance must be >= 0, got -0\.1'),
    ({'links_mm__BC': 130.0}, r'tolerances\.links_mm\.BC: 130\.0 mm is not smaller than the '
                              r'length BC_mm = 124\.496'),
    ({'actuator__s0_mm': 500.0}, r'tolerances\.actuator\.s0_mm: 500\.0 mm is not smaller'),
    ({'links_mm__XY': 0.1}, r"unknown parameter 'tolerances\.links_mm\.XY' \(expected BC"),
    ({'fixed_joints_mm__A': [0.1, -0.2]}, r'tolerances\.fixed_joints_mm\.A: a tolerance must'),
    ({'fixed_joints_mm__A': 0.1}, r'tolerances\.fixed_joints_mm\.A\[?.*expected a point'),
    ({'block_angles_deg__theta': 180.0}, r'theta: 180\.0 deg is not below 180 deg'),
    ({'distribution': 'gauss'}, r'tolerances\.distribution: expected normal or uniform, got'),
    ({'distribution': 'uniform'}, r'tolerances\.k_sigma: applies to distribution normal only'),
    ({'k_sigma': 0}, r'tolerances\.k_sigma: must be positive'),
    ({'width': 1}, r"unknown key 'tolerances\.width'"),
])
def test_bad_tolerances_are_one_line_errors(changes: dict[str, Any], message: str) -> None:
    """Section 'tolerances' is validated like the rest: one line naming key and value."""
    with pytest.raises(gk.ConfigError, match=message) as info:
        config_from_mapping(_with(**changes))
    assert '\n' not in str(info.value)


def test_all_zero_tolerances_and_a_missing_distribution_are_errors() -> None:
    """A section that varies nothing, or does not say how, is refused."""
    data = copy.deepcopy(TOLERANCES_MAPPING)
    data['tolerances'] = {'distribution': 'uniform', 'links_mm': {'BC': 0.0}}
    with pytest.raises(gk.ConfigError, match='every tolerance is 0'):
        config_from_mapping(data)
    data['tolerances'] = {'links_mm': {'BC': 0.1}}
    with pytest.raises(gk.ConfigError, match='missing key tolerances.distribution'):
        config_from_mapping(data)


def test_shipped_example_is_the_issue_text() -> None:
    """msg_configs/landing_gear_tolerances.yaml: Table 2 and its manufacturing tolerances."""
    config = config_from_mapping(TOLERANCES_MAPPING)
    assert config.geometry == TABLE2
    assert config.tolerances is not None
    tol = config.tolerances
    assert (tol.distribution, tol.k_sigma) == ('normal', 3.0)
    assert tol.bounds['A_x_mm'] == tol.bounds['G_y_mm'] == 0.2
    assert tol.bounds['JE_mm'] == 0.2 and tol.bounds['KL_mm'] == 0.1
    assert tol.bounds['theta_deg'] == 0.05 and tol.bounds['s0_mm'] == 0.2
    assert tol.sigma()['s0_mm'] == pytest.approx(0.2 / 3.0)
    assert gk.load_geometry(default_config_path('landing_gear_tolerances.yaml')) == TABLE2


def test_d_hi_boundary_is_eq36() -> None:
    """reach_for_angle_mm at 180 - gamma_min is the d2 of Eq. (36) at equality, elementwise."""
    g = np.array([190.0, 197.16])
    h = np.array([184.996, 192.15])
    c = math.cos(math.radians(35.0))
    assert np.allclose(reach_for_angle_mm(g, h, 145.0) ** 2, g * g + h * h + 2 * g * h * c)


def test_the_analysis_streams_over_blocks() -> None:
    """Memory: the full state of 2 x 10^6 geometry-stations (1.2 GB) never sits in memory.

    tracemalloc sees numpy's allocations; the peak stays within a few blocks' worth.
    """
    import tracemalloc
    config = config_from_mapping(TOLERANCES_MAPPING)
    samples, stations = 20_000, 100
    full_state_bytes = samples * stations * (3 * 18 + 2 * 9 + 4) * 8
    tracemalloc.start()
    try:
        tolerance_analysis(config.geometry, config.tolerances, samples=samples, seed=1,
                           stations=stations)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < full_state_bytes / 8


# --- the peak actuator force (a config with loads) ---------------------------------------------

LOADS_TOLERANCES_MAPPING: dict[str, Any] = yaml.safe_load(
    default_config_path('landing_gear_loads_tolerances.yaml').read_text())


def _sampled_geometry(values: dict[str, np.ndarray], i: int) -> gk.Geometry:
    """Sample i of sample_parameters as a Geometry of its own."""
    changes: dict[str, Any] = {f'{j}_mm': (float(values[f'{j}_x_mm'][i]),
                                          float(values[f'{j}_y_mm'][i])) for j in 'ACG'}
    changes.update({p: float(v[i]) for p, v in values.items() if p[1:3] not in ('_x', '_y')})
    return dataclasses.replace(TABLE2, **changes)


def test_shipped_loads_tolerances_file_is_both_examples() -> None:
    """msg_configs/landing_gear_loads_tolerances.yaml: Table 2, the shipped tolerances and loads.

    The same geometry, tolerances and loads as landing_gear_tolerances.yaml and
    landing_gear_loads.yaml, in one file.
    """
    config = config_from_mapping(LOADS_TOLERANCES_MAPPING)
    assert config.geometry == TABLE2
    assert config.tolerances == config_from_mapping(TOLERANCES_MAPPING).tolerances
    loads = gk.load_config(default_config_path('landing_gear_loads.yaml')).loads
    assert loads is not None and config.loads == loads


def test_peak_force_per_geometry_is_the_loads_pipeline() -> None:
    """Each sampled geometry's peak is max |F| of stroke_loads on that geometry, to 1e-12.

    The Monte Carlo solves the forces on its batched kernel state; the reference builds each
    geometry and runs `gear-kinematics loads`' own path over the same stations.
    """
    config = config_from_mapping(LOADS_TOLERANCES_MAPPING)
    assert config.tolerances is not None and config.loads is not None
    stations = 60
    values = sample_parameters(config.geometry, config.tolerances, 40, 3)
    out = evaluate(config.geometry, values, stations, config.loads)
    assert out.assembles.all()
    for i in range(40):
        _, forces = stroke_loads(_sampled_geometry(values, i), config.loads, stations)
        want = float(np.max(np.abs(forces.actuator_force_N)))
        assert out.actuator_force_peak_N[i] == pytest.approx(want, rel=1e-12), i
    assert np.isnan(evaluate(config.geometry, values, stations).actuator_force_peak_N).all()


def _first_order(report: Any, tolerances: Tolerances) -> tuple[float, float, float, float]:
    """MC mean and std of the peak, and their first-order predictions: nominal, sqrt(sum)."""
    d, sigma = report.force_peak_d, tolerances.sigma()
    dist = report.distributions['actuator_force_peak_N']
    std = math.sqrt(sum((d[p] * sigma[p]) ** 2 for p in PARAMETERS))
    return dist['mean'], dist['std'], dist['nominal'], std


@pytest.mark.parametrize('case', ['massless-dyad', 'tolerances-x0.05'])
def test_peak_force_distribution_is_the_first_order_prediction(case: str) -> None:
    """Where F is linear over the tolerances, the MC peak has mean nominal, std sqrt(sum).

    sqrt(sum (dF/dP sigma_P)^2) from the exact sensitivities; both within 4 sampling
    standard errors (std / sqrt(n) for the mean, std / sqrt(2 n) for the std). Linear: the
    shipped tolerances with massless dyad links, or the example loads with a twentieth of
    the shipped tolerances. The worst case brackets every sample.
    """
    config = config_from_mapping(LOADS_TOLERANCES_MAPPING)
    assert config.tolerances is not None and config.loads is not None
    tolerances, loads = config.tolerances, config.loads
    if case == 'massless-dyad':
        loads = dataclasses.replace(loads, GH=LinkMass(0.0), HI=LinkMass(0.0))
    else:
        tolerances = Tolerances('normal', 3.0, {p: 0.05 * t
                                                for p, t in tolerances.bounds.items()})
    n = 20_000
    report = tolerance_analysis(config.geometry, tolerances, samples=n, seed=1, stations=20,
                                loads=loads)
    mean, std, nominal, predicted = _first_order(report, tolerances)
    assert abs(mean - nominal) <= 4.0 * predicted / math.sqrt(n)
    assert abs(std - predicted) <= 4.0 * predicted / math.sqrt(2.0 * n)
    worst, dist = report.worst_case['actuator_force_peak_N'], report.distributions[
        'actuator_force_peak_N']
    assert worst['low'] <= dist['min'] <= dist['max'] <= worst['high']


def test_the_dyad_masses_curve_the_peak_force_at_the_shipped_tolerances() -> None:
    """Shipped example: the mean of the peak sits measurably below nominal (docs/loads.md).

    3.70 mm from its stretch dead centre at wheel-down, the dyad's weight loads I through
    pin forces that grow as the margin closes: F is curved over the tolerances, the mean is
    more than 4 standard errors below nominal and the std below its first-order value.
    """
    config = config_from_mapping(LOADS_TOLERANCES_MAPPING)
    assert config.tolerances is not None
    n = 20_000
    report = tolerance_analysis(config.geometry, config.tolerances, samples=n, seed=1,
                                stations=20, loads=config.loads)
    mean, std, nominal, predicted = _first_order(report, config.tolerances)
    assert nominal - mean > 4.0 * predicted / math.sqrt(n)
    assert predicted - std > 4.0 * predicted / math.sqrt(2.0 * n)


def test_the_peak_is_an_output_with_loads_only() -> None:
    """Without loads the report is as before (JSON_KEYS); with loads it adds the peak.

    The peak's distribution follows the others, its worst case joins worst_case and its
    variance shares (summing to 1) come last; the block size changes nothing.
    """
    config = config_from_mapping(LOADS_TOLERANCES_MAPPING)
    assert config.tolerances is not None
    plain = tolerance_analysis(config.geometry, config.tolerances, samples=300, seed=9,
                               stations=30)
    assert tuple(plain.json_dict()) == JSON_KEYS
    assert 'actuator_force_peak_N' not in plain.json_dict()['worst_case']
    assert plain.force_peak_d is None and plain.force_peak_contributions is None
    a = tolerance_analysis(config.geometry, config.tolerances, samples=300, seed=9,
                           stations=30, loads=config.loads)
    b = tolerance_analysis(config.geometry, config.tolerances, samples=300, seed=9,
                           stations=30, loads=config.loads, block_stations=500)
    assert json.dumps(a.json_dict()) == json.dumps(b.json_dict())
    j = a.json_dict()
    assert tuple(j) == LOADS_JSON_KEYS
    assert list(j)[:-3] == list(JSON_KEYS[:-2]) + ['actuator_force_peak_N']
    assert list(j['worst_case']) == [*plain.json_dict()['worst_case'], 'actuator_force_peak_N']
    assert sum(j['actuator_force_peak_N_contributions'].values()) == pytest.approx(1.0)
    for key in JSON_KEYS:                                  # the rest is as without loads
        assert key == 'worst_case' or j[key] == plain.json_dict()[key], key
    assert j['actuator_force_peak_N']['nominal'] == pytest.approx(9443.293, abs=1e-3)
