"""Monte Carlo tolerance analysis of the linkage, and dyad sizing for a yield.

N geometries are sampled from the ``tolerances`` section of the geometry file; each is
solved over its own stroke (from its own s0, for stroke_time_s at the rate) by the one
closed-form kernel, geometries and stations together
(:func:`gear_kinematics.model.kinematics.solve_stations`), streamed over blocks so that the
full state of N x M geometry-stations never sits in memory at once.

Per geometry the extremes of d2 are exact (the stroke's ends and the stationary points of
d2, :func:`gear_kinematics.model.dyad.d2_stationary_times_s`), and so is the time mu_H spends
outside [gamma_min, 180 - gamma_min]: the crossing times of its two boundaries are closed
form (:func:`gear_kinematics.model.dyad.reach_times_s`) and the kernel decides each interval
between them at its mid-point. A geometry that cannot assemble somewhere on the stroke (a
sampled length not positive, triangle ABC open at an end of the stroke, the dyad at or past
a dead centre, or any station failing in the kernel) is counted, and left out of the
distributions.

With the ``loads`` section of the geometry file, each geometry's peak actuator force max |F|
over its stroke's stations (:data:`~gear_kinematics.model.sensitivity.PEAK_FORCE`) is one
more distribution: the Newton-Euler solve of :mod:`gear_kinematics.model.loads` on the same
kernel state, the masses, the centre of mass at wheel-down and the loads held as the file
gives them.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
import math
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from gear_kinematics.model.dyad import (
    admissible_spans_mm,
    d2_extremes,
    d2_stationary_times_s,
    DeltaSweep,
    least_span_for_yield_mm,
    min_span_mm,
    reach_for_angle_mm,
    reach_times_s,
)
from gear_kinematics.model.geometry import Geometry
from gear_kinematics.model.kernel import solve_stations
from gear_kinematics.model.loads import Loads, station_actuator_force
from gear_kinematics.model.sensitivity import (
    batch_constants,
    batch_stroke_load_constants,
    critical_stations,
    parameter_values,
    PARAMETERS,
    PEAK_FORCE,
    peak_force_sensitivity,
    Station,
    station_sensitivities,
)
from gear_kinematics.model.topology import DYAD_JOINT, STORAGE_ORDER

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

DISTRIBUTIONS = ('normal', 'uniform')
#: The distributions reported, each with the sensitivity station and quantity that give its
#: first-order worst case.
DISTRIBUTION_KEYS = {
    'stretch_margin_mm': ('wheel_down', 'stretch_margin_mm'),
    'fold_margin_mm': ('d2_min', 'fold_margin_mm'),
    'mu_H_max_deg': ('mu_H_max', 'mu_H_deg'),
    'mu_H_min_deg': ('mu_H_min', 'mu_H_deg'),
    'H_x_mm_at_up': ('up', 'H_x_mm'),
    'F_y_mm_at_up': ('up', 'F_y_mm'),
}
#: The keys of `gear-kinematics tolerance --json`, in order.
JSON_KEYS = ('samples', 'seed', 'assembly_failure_fraction', 'dead_centre_fraction',
             'criterion_violation_fraction', 'violation_time_s', *DISTRIBUTION_KEYS,
             'worst_case', 'contributions')
#: The keys of `gear-kinematics tolerance --json` for a config with loads: the peak actuator
#: force's distribution after the others, and its variance shares last.
LOADS_JSON_KEYS = (*JSON_KEYS[:JSON_KEYS.index('worst_case')], PEAK_FORCE,
                   *JSON_KEYS[JSON_KEYS.index('worst_case'):], f'{PEAK_FORCE}_contributions')
#: Geometry-stations per kernel block: about 40 MB of full state.
BLOCK_STATIONS = 1 << 16

# The sampled lengths that must stay positive for a mechanism to be built at all.
_LENGTHS = ('BC_mm', 'CD_mm', 'CI_mm', 'JE_mm', 'EF_mm', 'GH_mm', 'HI_mm', 'KL_mm', 's0_mm')
_H_ROW = STORAGE_ORDER.index(DYAD_JOINT)
_F_ROW = STORAGE_ORDER.index('F')
_B_ROW = STORAGE_ORDER.index('B')
_BETA = 1                       # row of beta in the kernel's angle arrays (topology.ANGLES)
_N_BREAKS = 6                   # 0, T and at most four boundary crossings of mu_H


@dataclass(frozen=True)
class Tolerances:
    """The ``tolerances`` section of a geometry file.

    ``bounds`` maps every name of :data:`PARAMETERS` to its tolerance t (mm or degrees, 0 for
    a parameter that does not vary): a parameter is nominal + U(-t, t) for ``uniform``, and
    nominal + N(0, (t / k_sigma)^2) for ``normal``.
    """

    distribution: str
    k_sigma: float
    bounds: Mapping[str, float]

    def sigma(self) -> dict[str, float]:
        """The standard deviation of every parameter (mm or degrees)."""
        scale = self.k_sigma if self.distribution == 'normal' else math.sqrt(3.0)
        return {p: self.bounds[p] / scale for p in PARAMETERS}


def sample_parameters(geometry: Geometry, tolerances: Tolerances, samples: int, seed: int
                      ) -> dict[str, FloatArray]:
    """``samples`` geometries: parameter name -> array of shape (samples,), mm or degrees.

    The draws depend on the seed, the tolerances and ``samples`` only, in the order of
    :data:`PARAMETERS`, so the same seed gives the same geometries.
    """
    rng = np.random.default_rng(seed)
    nominal = parameter_values(geometry)
    out = {}
    for p in PARAMETERS:
        t = tolerances.bounds[p]
        if t == 0.0:
            out[p] = np.full(samples, nominal[p])
        elif tolerances.distribution == 'normal':
            out[p] = nominal[p] + rng.normal(0.0, t / tolerances.k_sigma, samples)
        else:
            out[p] = nominal[p] + rng.uniform(-t, t, samples)
    return out


class D2Range(NamedTuple):
    """Per sampled geometry: whether triangle ABC closes over the stroke, and d2's range."""

    abc_ok: BoolArray
    d2_max_mm: FloatArray
    d2_min_mm: FloatArray
    sweep: DeltaSweep
    t_stationary_s: FloatArray     # (G, 2): interior max and min of d2, 0 where not reached


def _columns(values: Mapping[str, npt.ArrayLike], rows: slice) -> dict[str, FloatArray]:
    return {p: np.asarray(values[p], dtype=float)[rows, None] for p in PARAMETERS}


def _d2_range(geometry: Geometry, col: Mapping[str, FloatArray], k: Any) -> D2Range:
    """Triangle ABC at both ends of each stroke, and the exact extremes of d2.

    Triangle ABC closes on an interval of s, so both ends decide it; d2 comes from the kernel
    at the ends and at its stationary points.
    """
    rate, t_end = geometry.rate_mm_s, geometry.stroke_time_s
    s0 = col['s0_mm']
    s_ends = np.hstack([s0, s0 + rate * t_end])
    lo, hi = np.abs(k.d0 - k.b), k.d0 + k.b
    buildable = np.all([col[p] > 0.0 for p in _LENGTHS], axis=0)
    abc_ok = (np.all((lo < s_ends) & (s_ends < hi), axis=1, keepdims=True) & buildable)[:, 0]
    ends = solve_stations(k, np.where(abc_ok[:, None], s_ends, k.d0))   # beta only needs ABC
    beta = np.radians(ends.angle_deg[_BETA])
    turn = beta[:, 1] - beta[:, 0]
    flat = {p: a[:, 0] for p, a in col.items()}
    off = np.radians(flat['theta_deg'] - flat['phi_deg'])
    gcx, gcy = flat['C_x_mm'] - flat['G_x_mm'], flat['C_y_mm'] - flat['G_y_mm']
    sweep = DeltaSweep(
        delta0_rad=beta[:, 0] + off, sweep_rad=np.mod(turn + np.pi, 2.0 * np.pi) - np.pi,
        zeta_rad=np.arctan2(gcy, gcx), R_mm=np.hypot(gcx, gcy), CI_mm=flat['CI_mm'],
        delta_off_rad=off, A_x_mm=flat['A_x_mm'], A_y_mm=flat['A_y_mm'],
        C_x_mm=flat['C_x_mm'], C_y_mm=flat['C_y_mm'], BC_mm=flat['BC_mm'],
        s0_mm=flat['s0_mm'], rate_mm_s=rate, stroke_time_s=t_end)
    stationary = np.nan_to_num(np.column_stack(d2_stationary_times_s(sweep)), nan=0.0)
    t = np.hstack([np.zeros_like(s0), np.full_like(s0, t_end), stationary])
    at = solve_stations(k, np.where(abc_ok[:, None], s0 + rate * t, k.d0))
    return D2Range(abc_ok, at.d2_mm.max(axis=1), at.d2_mm.min(axis=1), sweep, stationary)


class Outcomes(NamedTuple):
    """Per sampled geometry (arrays of shape (G,)): what the tolerance analysis reports."""

    assembles: BoolArray
    dead_centre: BoolArray
    criterion_violated: BoolArray
    violation_time_s: FloatArray
    stretch_margin_mm: FloatArray     # at wheel-down
    fold_margin_mm: FloatArray        # at the minimum of d2
    mu_H_max_deg: FloatArray
    mu_H_min_deg: FloatArray
    H_x_mm_at_up: FloatArray
    F_y_mm_at_up: FloatArray
    actuator_force_peak_N: FloatArray   # max |F| over the stations; NaN without loads


def evaluate(geometry: Geometry, values: Mapping[str, npt.ArrayLike], stations: int,
             loads: Loads | None = None) -> Outcomes:
    """Solve sampled geometries over their strokes, full state, and reduce to :class:`Outcomes`.

    Parameters
    ----------
    geometry : Geometry
        The nominal mechanism: its rate, stroke time, gamma_min and assembly branches.
    values : mapping
        Every name of :data:`PARAMETERS` -> array of shape (G,), mm or degrees.
    stations : int
        Stations evenly spaced in time over each stroke, ends included (at least 2).
    loads : Loads, optional
        The masses and loads of the geometry file: then each geometry's peak actuator force
        over those stations is solved too (else it is NaN).
    """
    n = np.asarray(values['s0_mm']).shape[0]
    col = _columns(values, slice(0, n))
    k = batch_constants(geometry, col)
    rng = _d2_range(geometry, col, k)
    rate, t_end, gamma = geometry.rate_mm_s, geometry.stroke_time_s, geometry.gamma_min_deg
    g, h = col['GH_mm'][:, 0], col['HI_mm'][:, 0]
    diff = np.abs(g - h)
    d_hi = reach_for_angle_mm(g, h, 180.0 - gamma)          # Eq. (36) boundary
    d_lo = reach_for_angle_mm(g, h, gamma)                  # Eq. (37) boundary
    crossings = np.column_stack([*reach_times_s(rng.sweep, d_hi),
                                 *reach_times_s(rng.sweep, d_lo)])
    edges = np.sort(np.hstack([np.zeros((n, 1)), np.full((n, 1), t_end),
                               np.nan_to_num(crossings, nan=t_end)]), axis=1)
    mids = 0.5 * (edges[:, 1:] + edges[:, :-1])
    grid = np.broadcast_to(np.linspace(0.0, t_end, stations), (n, stations))
    t = np.hstack([grid, rng.t_stationary_s, mids])
    s = col['s0_mm'] + rate * t
    state = solve_stations(k, np.where(rng.abc_ok[:, None], s, k.d0), rate, 0.0)
    extremes = slice(0, stations + 2)
    dyad_ok = (rng.d2_max_mm < g + h) & (rng.d2_min_mm > diff)
    assembles = rng.abc_ok & dyad_ok & state.ok.all(axis=1)
    mu = state.mu_H_deg[:, extremes]
    mu_max, mu_min = mu.max(axis=1), mu.min(axis=1)
    mu_mid = state.mu_H_deg[:, stations + 2:]
    outside = (mu_mid > 180.0 - gamma) | (mu_mid < gamma)
    violation = np.where(assembles, np.sum(np.diff(edges, axis=1) * outside, axis=1), 0.0)
    peak = np.full(n, np.nan)
    if loads is not None:
        # B at wheel-down (the grid's first column, s = s0) fixes the centre of mass's frame.
        wheel_down = (state.position[_B_ROW, 0, :, :1], state.position[_B_ROW, 1, :, :1])
        lk = batch_stroke_load_constants(col, k, loads, wheel_down)
        grid_cols = np.s_[..., :stations]
        with np.errstate(all='ignore'):          # the rows that do not assemble, masked below
            force = station_actuator_force(lk, rate, state.position[grid_cols],
                                           state.velocity[grid_cols],
                                           state.acceleration[grid_cols])
        peak = np.where(assembles, np.max(np.abs(force), axis=1), np.nan)
    return Outcomes(
        assembles=assembles,
        dead_centre=rng.abc_ok & ~dyad_ok,
        criterion_violated=assembles & ((mu_max > 180.0 - gamma) | (mu_min < gamma)),
        violation_time_s=violation,
        stretch_margin_mm=g + h - state.d2_mm[:, 0],
        fold_margin_mm=rng.d2_min_mm - diff,
        mu_H_max_deg=mu_max, mu_H_min_deg=mu_min,
        # Copies, not views: a view would keep the block's whole state alive.
        H_x_mm_at_up=state.position[_H_ROW, 0, :, stations - 1].copy(),
        F_y_mm_at_up=state.position[_F_ROW, 1, :, stations - 1].copy(),
        actuator_force_peak_N=peak,
    )


def evaluate_streamed(geometry: Geometry, values: Mapping[str, FloatArray], stations: int,
                      block_stations: int = BLOCK_STATIONS,
                      on_progress: Callable[[int], None] | None = None, *,
                      loads: Loads | None = None) -> Outcomes:
    """:func:`evaluate` over blocks of about ``block_stations`` geometry-stations.

    ``on_progress``, if given, is called after each block with the number of geometries it
    held.
    """
    n = values['s0_mm'].shape[0]
    rows = max(1, block_stations // (stations + 2 + _N_BREAKS - 1))
    parts = []
    for i in range(0, n, rows):
        parts.append(evaluate(geometry, {p: v[i:i + rows] for p, v in values.items()},
                              stations, loads))
        if on_progress is not None:
            on_progress(parts[-1].assembles.shape[0])
    return Outcomes(*(np.concatenate(arrays) for arrays in zip(*parts, strict=True)))


def _summary(values: FloatArray, nominal: float) -> dict[str, float | None]:
    if values.size == 0:
        return {'nominal': nominal, 'mean': None, 'std': None, 'p0_1': None, 'p99_9': None,
                'min': None, 'max': None}
    p = np.percentile(values, [0.1, 99.9])
    return {'nominal': nominal, 'mean': float(values.mean()),
            'std': float(values.std(ddof=1)) if values.size > 1 else 0.0,
            'p0_1': float(p[0]), 'p99_9': float(p[1]),
            'min': float(values.min()), 'max': float(values.max())}


@dataclass(frozen=True)
class ToleranceReport:
    """The result of :func:`tolerance_analysis`; :meth:`json_dict` gives the JSON."""

    samples: int
    seed: int
    stations: int
    tolerances: Tolerances
    assembly_failures: int
    dead_centres: int
    criterion_violations: int
    violation_time_s: dict[str, float | None]
    distributions: dict[str, dict[str, float | None]]
    worst_case: dict[str, dict[str, float]]
    contributions: dict[str, float]
    outcomes: Outcomes               # per sample, for the histograms
    wheel_down_stretch_d: dict[str, float]   # d(stretch margin)/dP at wheel-down
    # With loads: d(peak actuator force)/dP (N per mm or deg) and its variance shares.
    force_peak_d: dict[str, float] | None = None
    force_peak_contributions: dict[str, float] | None = None

    def json_dict(self) -> dict[str, Any]:
        """The object `gear-kinematics tolerance --json` prints.

        Exactly :data:`JSON_KEYS`, or :data:`LOADS_JSON_KEYS` when the analysis had loads.
        """
        n = self.samples
        out: dict[str, Any] = {
            'samples': n, 'seed': self.seed,
            'assembly_failure_fraction': self.assembly_failures / n,
            'dead_centre_fraction': self.dead_centres / n,
            'criterion_violation_fraction': self.criterion_violations / n,
            'violation_time_s': self.violation_time_s,
            **self.distributions,
            'worst_case': self.worst_case, 'contributions': self.contributions,
        }
        if self.force_peak_contributions is None:
            return {key: out[key] for key in JSON_KEYS}
        out[f'{PEAK_FORCE}_contributions'] = self.force_peak_contributions
        return {key: out[key] for key in LOADS_JSON_KEYS}


def sensitivity_stations(geometry: Geometry) -> tuple[Station, ...]:
    """The critical stations of :func:`critical_stations` and the end of the stroke ('up')."""
    return (*critical_stations(geometry),
            Station('up', geometry.stroke_time_s, geometry.s_end_mm))


def tolerance_analysis(geometry: Geometry, tolerances: Tolerances, *, samples: int = 10_000,
                       seed: int = 0, stations: int = 500,
                       block_stations: int = BLOCK_STATIONS,
                       on_progress: Callable[[int], None] | None = None,
                       loads: Loads | None = None) -> ToleranceReport:
    """Monte Carlo over ``samples`` geometries of ``stations`` each (see the module docstring).

    ``on_progress``, if given, is called as the sampled geometries are solved, with the number
    solved since its last call; the calls add up to ``samples``.

    Fractions are of all samples; the distributions, and the violation times (over the
    geometries that violate the criterion), are over the geometries that assemble. The
    worst case is nominal +- sum |dQ/dP| t_P from the exact sensitivities; the
    contributions are each parameter's share (dQ/dP sigma_P)^2 of the first-order variance
    of the wheel-down stretch margin.

    With ``loads`` the peak actuator force over each stroke's stations is one more
    distribution (:data:`~gear_kinematics.model.sensitivity.PEAK_FORCE`), with its worst case
    from :func:`~gear_kinematics.model.sensitivity.peak_force_sensitivity` at the same
    stations and its own variance shares.
    """
    if samples < 2:
        raise ValueError(f'samples must be at least 2, got {samples}')
    if stations < 2:
        raise ValueError(f'stations must be at least 2, got {stations}')
    values = sample_parameters(geometry, tolerances, samples, seed)
    out = evaluate_streamed(geometry, values, stations, block_stations, on_progress,
                            loads=loads)
    nominal_values = {p: np.array([v]) for p, v in parameter_values(geometry).items()}
    nominal = evaluate(geometry, nominal_values, stations, loads)
    ok = out.assembles
    keys = (*DISTRIBUTION_KEYS, PEAK_FORCE) if loads is not None else tuple(DISTRIBUTION_KEYS)
    distributions = {key: _summary(getattr(out, key)[ok], float(getattr(nominal, key)[0]))
                     for key in keys}
    times = out.violation_time_s[out.criterion_violated]
    violation: dict[str, float | None]
    if times.size:
        p50, p99 = np.percentile(times, [50.0, 99.0])
        violation = {'mean': float(times.mean()), 'p50': float(p50), 'p99': float(p99),
                     'max': float(times.max())}
    else:
        violation = {'mean': None, 'p50': None, 'p99': None, 'max': None}
    sens = {st.name: se for st, se in station_sensitivities(geometry,
                                                            sensitivity_stations(geometry))}
    worst = {}
    for key, (station, quantity) in DISTRIBUTION_KEYS.items():
        spread = sum(abs(sens[station].d[quantity][p]) * tolerances.bounds[p]
                     for p in PARAMETERS)
        centre = float(getattr(nominal, key)[0])
        worst[key] = {'low': centre - spread, 'high': centre + spread}
    d_stretch = dict(sens['wheel_down'].d['stretch_margin_mm'])
    sigma = tolerances.sigma()
    contributions = _shares(d_stretch, sigma)
    d_peak = peak_contributions = None
    if loads is not None:
        d_peak = dict(peak_force_sensitivity(geometry, loads, stations).d)
        spread = sum(abs(d_peak[p]) * tolerances.bounds[p] for p in PARAMETERS)
        centre = float(nominal.actuator_force_peak_N[0])
        worst[PEAK_FORCE] = {'low': centre - spread, 'high': centre + spread}
        peak_contributions = _shares(d_peak, sigma)
    return ToleranceReport(
        samples=samples, seed=seed, stations=stations, tolerances=tolerances,
        assembly_failures=int(np.count_nonzero(~ok)),
        dead_centres=int(np.count_nonzero(out.dead_centre)),
        criterion_violations=int(np.count_nonzero(out.criterion_violated)),
        violation_time_s=violation, distributions=distributions, worst_case=worst,
        contributions=contributions, outcomes=out, wheel_down_stretch_d=d_stretch,
        force_peak_d=d_peak, force_peak_contributions=peak_contributions)


def _shares(d: Mapping[str, float], sigma: Mapping[str, float]) -> dict[str, float]:
    """Each parameter's share (dQ/dP sigma_P)^2 of the first-order variance of Q."""
    parts = {p: (d[p] * sigma[p]) ** 2 for p in PARAMETERS}
    total = sum(parts.values())
    return {p: (v / total if total > 0.0 else 0.0) for p, v in parts.items()}


@dataclass(frozen=True)
class YieldSizing:
    """The corrective pair of Eq. (38), g - h held, sized to meet the criterion with a yield.

    ``yield_`` is checked on samples independent of those that sized the span, with its
    binomial standard error; the nominal Eq. (38) pair is evaluated on the same samples.
    """

    yield_target: float
    samples: int
    seed: int
    difference_mm: float
    g_mm: float
    h_mm: float
    span_mm: float
    sizing_yield: float
    yield_: float
    yield_se: float
    nominal_g_mm: float
    nominal_h_mm: float
    nominal_span_mm: float
    nominal_yield: float
    nominal_yield_se: float

    def json_dict(self) -> dict[str, Any]:
        """The ``tolerance`` object of `gear-kinematics dyad --tolerance --json`."""
        return {'yield_target': self.yield_target, 'samples': self.samples, 'seed': self.seed,
                'difference_mm': self.difference_mm, 'g_mm': self.g_mm, 'h_mm': self.h_mm,
                'span_mm': self.span_mm, 'yield': self.yield_, 'yield_se': self.yield_se,
                'nominal_g_mm': self.nominal_g_mm, 'nominal_h_mm': self.nominal_h_mm,
                'nominal_span_mm': self.nominal_span_mm, 'nominal_yield': self.nominal_yield,
                'nominal_yield_se': self.nominal_yield_se}


def _span_bounds(geometry: Geometry, values: Mapping[str, FloatArray], difference: float,
                 block_stations: int) -> tuple[FloatArray, FloatArray]:
    n = values['s0_mm'].shape[0]
    rows = max(1, block_stations // 4)
    nominal = parameter_values(geometry)
    lows, highs = [], []
    for i in range(0, n, rows):
        col = _columns(values, slice(i, i + rows))
        rng = _d2_range(geometry, col, batch_constants(geometry, col))
        low, high = admissible_spans_mm(
            rng.d2_max_mm, rng.d2_min_mm, col['GH_mm'][:, 0] - nominal['GH_mm'],
            col['HI_mm'][:, 0] - nominal['HI_mm'], difference, geometry.gamma_min_deg)
        lows.append(np.where(rng.abc_ok, low, np.inf))
        highs.append(high)
    return np.concatenate(lows), np.concatenate(highs)


def size_dyad_for_yield(geometry: Geometry, tolerances: Tolerances, yield_target: float, *,
                        samples: int = 100_000, seed: int = 0,
                        block_stations: int = BLOCK_STATIONS) -> YieldSizing:
    """The least span, g - h of the geometry held, meeting the criterion with a yield.

    The manufactured GH and HI deviate from the designed pair by their tolerances, and the
    rest of the mechanism moves d2's range: a sample meets the criterion for the spans of
    :func:`gear_kinematics.model.dyad.admissible_spans_mm`. The span is the least met by
    ``yield_target`` of ``samples`` geometries (seed ``seed``); the yield is then estimated
    on ``samples`` more, independent (seed ``seed + 1``).

    Raises
    ------
    ValueError
        If no span with this g - h reaches the yield.
    """
    if not 0.0 < yield_target < 1.0:
        raise ValueError(f'yield must lie in (0, 1), got {yield_target!r}')
    if samples < 2:
        raise ValueError(f'samples must be at least 2, got {samples}')
    difference = geometry.GH_mm - geometry.HI_mm
    low, high = _span_bounds(geometry, sample_parameters(geometry, tolerances, samples, seed),
                             difference, block_stations)
    span, sizing_yield = least_span_for_yield_mm(low, high, yield_target)
    if not math.isfinite(span):
        raise ValueError(f'no span with g - h = {difference:.3f} mm meets the criterion with '
                         f'yield {yield_target:g}: at best {sizing_yield:.4f}')
    check_low, check_high = _span_bounds(
        geometry, sample_parameters(geometry, tolerances, samples, seed + 1), difference,
        block_stations)
    nominal_span = min_span_mm(d2_extremes(geometry).max_mm, difference,
                               geometry.gamma_min_deg)

    def met(s: float) -> tuple[float, float]:
        y = float(np.mean((check_low <= s) & (s <= check_high)))
        return y, math.sqrt(y * (1.0 - y) / samples)

    achieved, se = met(span)
    nominal_yield, nominal_se = met(nominal_span)
    return YieldSizing(
        yield_target=yield_target, samples=samples, seed=seed, difference_mm=difference,
        g_mm=(span + difference) / 2.0, h_mm=(span - difference) / 2.0, span_mm=span,
        sizing_yield=sizing_yield, yield_=achieved, yield_se=se,
        nominal_g_mm=(nominal_span + difference) / 2.0,
        nominal_h_mm=(nominal_span - difference) / 2.0, nominal_span_mm=nominal_span,
        nominal_yield=nominal_yield, nominal_yield_se=nominal_se)
