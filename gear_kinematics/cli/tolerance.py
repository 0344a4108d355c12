"""`gear-kinematics sensitivity`, `tolerance` and `dyad --tolerance`.

``sensitivity`` prints the exact first-order derivatives of the dyad's quantities with respect
to every geometry parameter (:mod:`gear_kinematics.model.sensitivity`); ``tolerance`` runs
the Monte Carlo analysis over the ``tolerances`` section of a geometry file
(:mod:`gear_kinematics.model.tolerance`); ``dyad --tolerance`` sizes the corrective pair of
Eq. 38 for a yield. With a ``loads`` section in the geometry file, ``sensitivity`` and
``tolerance`` also report the peak actuator force over the stroke, max |F|
(:data:`~gear_kinematics.model.sensitivity.PEAK_FORCE`). matplotlib is imported only when a
plot is asked for.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
import json
import math
from pathlib import Path
from typing import Any, NamedTuple

from gear_kinematics.cli.argtypes import bounded
from gear_kinematics.cli.loads import DEFAULT_STATIONS as LOADS_STATIONS
from gear_kinematics.cli.progress import progress
from gear_kinematics.errors import UsageError
from gear_kinematics.model.config import Config, load_config, TOLERANCES_CONFIG_NAME
from gear_kinematics.model.geometry import Geometry
from gear_kinematics.model.loads import Loads
from gear_kinematics.model.sensitivity import (
    PARAMETERS,
    PEAK_FORCE,
    peak_force_sensitivity,
    PeakForceSensitivity,
    QUANTITIES,
    scaled_sensitivities,
    Sensitivity,
    sensitivity,
    Station,
    station_sensitivities,
)
from gear_kinematics.model.tolerance import (
    size_dyad_for_yield,
    tolerance_analysis,
    ToleranceReport,
    Tolerances,
    YieldSizing,
)

DEFAULT_SAMPLES = 10_000
DEFAULT_STATIONS = 500
DEFAULT_YIELD = 0.9973            # the 3-sigma yield of a normal deviation
DEFAULT_SIZING_SAMPLES = 100_000
# The packaged Table 2 geometry with both its tolerances and the example loads.
LOADS_TOLERANCES_CONFIG_NAME = 'landing_gear_loads_tolerances.yaml'
_TOLERANCE_CONFIG_HELP = ('geometry YAML with a tolerances section (default: the packaged '
                          f'{TOLERANCES_CONFIG_NAME}); with a loads section too, as the '
                          f'packaged {LOADS_TOLERANCES_CONFIG_NAME}, it adds the peak '
                          'actuator force')


def _config_with_tolerances(path: str | None) -> tuple[Config, Tolerances]:
    config = load_config(path, default=TOLERANCES_CONFIG_NAME)
    if config.tolerances is None:
        raise UsageError(f'{path}: no tolerances section (see the packaged '
                         f'{TOLERANCES_CONFIG_NAME})')
    return config, config.tolerances


# --- sensitivity -------------------------------------------------------------------------------

#: A printed value below this fraction of its row's largest magnitude is rounding noise of
#: the complex step (an exact zero computed as 1e-15, or -0): it prints as 0.
NOISE_FRACTION = 1e-12
#: Stations closer than this (mm of actuator length) are one instant of the stroke.
_SAME_STATION_MM = 1e-9


def denoise(values: Sequence[float]) -> list[float]:
    """``values`` with every entry below :data:`NOISE_FRACTION` of the largest magnitude as +0."""
    scale = max((abs(v) for v in values if math.isfinite(v)), default=0.0)
    return [0.0 if v == 0.0 or abs(v) < NOISE_FRACTION * scale else v for v in values]


def _row(label: str, values: Sequence[float], widths: Sequence[int]) -> str:
    return f'{label:<14}' + ''.join(f'{v:>{w}.5g}' for v, w in zip(denoise(values), widths,
                                                                  strict=True))


def format_sensitivity(name: str, t_s: float | None, sens: Sensitivity,
                       same: Sequence[str] = ()) -> str:
    """One station's table: a row of values, then one row of derivatives per parameter.

    ``same`` names the other stations at this very instant, said once instead of a second
    table. Values below :data:`NOISE_FRACTION` of their row's scale print as 0.
    """
    when = '' if t_s is None else f't = {t_s:.3f} s, '
    widths = [max(len(q), 10) + 2 for q in QUANTITIES]
    lines = [f'station {name}: {when}s = {sens.s_mm:.3f} mm '
             '(derivatives per mm or per degree of the parameter)']
    lines += [f'{other} is the same station as {name} ({when}s = {sens.s_mm:.3f} mm): the '
              'table below is both' for other in same]
    lines += [f'{"":<14}' + ''.join(f'{q:>{w}}' for q, w in zip(QUANTITIES, widths,
                                                                 strict=True)),
              _row('value', [sens.value[q] for q in QUANTITIES], widths)]
    lines += [_row(f'd/d {p}', [sens.d[q][p] for q in QUANTITIES], widths) for p in PARAMETERS]
    return '\n'.join(lines)


def format_stations(found: Sequence[tuple[Station, Sensitivity]]) -> str:
    """The tables of the critical stations, one per distinct instant of the stroke."""
    groups: list[tuple[Station, Sensitivity, list[str]]] = []
    for station, sens in found:
        for first, _, same in groups:
            if abs(first.s_mm - station.s_mm) <= _SAME_STATION_MM:
                same.append(station.name)
                break
        else:
            groups.append((station, sens, []))
    return '\n\n'.join(format_sensitivity(st.name, st.t_s, se, same) for st, se, same in groups)


def format_peak_force(peak: PeakForceSensitivity) -> str:
    """The peak actuator force's table: its value, then its derivative per parameter.

    The derivatives share one unit (N per mm or per degree), so the noise floor is taken
    over the whole column: below :data:`NOISE_FRACTION` of its largest magnitude prints as 0.
    """
    width = len(PEAK_FORCE) + 2
    lines = [f'{PEAK_FORCE}: max |F| over the stroke at {peak.stations} stations (as the '
             f'loads command evaluates it), reached at t = {peak.t_s:.3f} s, s = '
             f'{peak.s_mm:.3f} mm (derivatives in N per mm or per degree of the parameter)',
             f'{"":<14}{PEAK_FORCE:>{width}}', _row('value', [peak.value], [width])]
    derivatives = denoise([peak.d[p] for p in PARAMETERS])
    lines += [f'{f"d/d {p}":<14}{v:>{width}.5g}'
              for p, v in zip(PARAMETERS, derivatives, strict=True)]
    return '\n'.join(lines)


def _peak_force(geometry: Geometry, loads: Loads | None) -> PeakForceSensitivity | None:
    return None if loads is None else peak_force_sensitivity(geometry, loads, LOADS_STATIONS)


def _tornado(geometry: Geometry, tolerances: Tolerances | None, sens: Sensitivity,
             path: str) -> Path:
    from gear_kinematics.offline.figures import plot_tornado
    bounds = None if tolerances is None else tolerances.bounds
    bars = scaled_sensitivities(sens, 'stretch_margin_mm', bounds)
    if bounds is None:
        label = 'd(stretch margin)/dP [mm per mm or per deg]'
    else:
        label = 'd(stretch margin)/dP x tolerance of P [mm]'
    return plot_tornado(bars, Path(path), xlabel=label,
                        title=f'Wheel-down stretch margin {sens.value["stretch_margin_mm"]:.2f} mm'
                        ': first-order sensitivities')


def run_sensitivity(args: argparse.Namespace) -> int:
    """Run ``gear-kinematics sensitivity``."""
    config = load_config(args.config)
    geometry = config.geometry
    peak = _peak_force(geometry, config.loads)
    out: dict[str, Any]
    if args.s_mm is not None:
        sens = sensitivity(geometry, args.s_mm)
        out = {'s_mm': sens.s_mm, 'quantities': sens.json_quantities()}
        text = format_sensitivity('at the given length', None, sens)
        wheel_down = sensitivity(geometry, geometry.s0_mm) if args.plot else None
    else:
        found = station_sensitivities(geometry)
        out = {'stations': [
            {'name': st.name, 's_mm': st.s_mm, 'quantities': se.json_quantities()}
            for st, se in found]}
        text = format_stations(found)
        wheel_down = found[0][1]
    if peak is not None:
        out[PEAK_FORCE] = peak.json_dict()
        text += '\n\n' + format_peak_force(peak)
    print(json.dumps(out) if args.json else text)
    if args.plot and wheel_down is not None:
        _tornado(geometry, config.tolerances, wheel_down, args.plot)
        if not args.json:
            print(f'tornado chart of the wheel-down stretch margin written to {args.plot}')
    return 0


# --- tolerance ---------------------------------------------------------------------------------

_LABELS = {
    'stretch_margin_mm': ('stretch margin at wheel-down', 'mm'),
    'fold_margin_mm': ('fold margin at min d2', 'mm'),
    'mu_H_max_deg': ('max mu_H', 'deg'),
    'mu_H_min_deg': ('min mu_H', 'deg'),
    'H_x_mm_at_up': ('H_x at wheel-up', 'mm'),
    'F_y_mm_at_up': ('F_y at wheel-up', 'mm'),
    PEAK_FORCE: ('peak actuator force max |F|', 'N'),
}


def _fmt(value: float | None, spec: str = '.3f') -> str:
    return 'n/a' if value is None else format(value, spec)


_DEAD_CENTRES = {'stretch_margin_mm': 'stretch', 'fold_margin_mm': 'fold'}


def _bound_notes(report: ToleranceReport) -> list[str]:
    """Say so where the first-order bound is past a dead centre that no sample reached."""
    if report.dead_centres:
        return []
    notes = []
    for key, which in _DEAD_CENTRES.items():
        low, d = report.worst_case[key]['low'], report.distributions[key]
        if low > 0.0 or d['min'] is None:
            continue
        label, unit = _LABELS[key]
        mean, std = d['mean'], d['std']
        far = (f'; 0 is {mean / std:.1f} std below the mean' if mean is not None and std
               else '')
        notes.append(
            f'  note: the worst low of the {label}, {low:.3f} {unit}, is past the {which} dead '
            f'centre (margin 0), yet no sampled geometry reaches it (the smallest sampled is '
            f'{d["min"]:.3f} {unit}{far}): the bound needs every parameter at its tolerance '
            'limit at once, each in its worst direction')
    return notes


def format_tolerance_report(report: ToleranceReport, config_name: str) -> str:
    """The readable summary of a Monte Carlo tolerance analysis."""
    tol = report.tolerances
    spread = (f'normal, tolerance = {tol.k_sigma:g} sigma' if tol.distribution == 'normal'
              else 'uniform within +- tolerance')
    n = report.samples
    vt = report.violation_time_s
    lines = [
        f'Tolerance analysis of {config_name}: {n} geometries ({spread}), seed {report.seed}, '
        f'{report.stations} stations each',
        f'  cannot assemble somewhere on the stroke: {report.assembly_failures} '
        f'({100 * report.assembly_failures / n:.2f} %), left out of the distributions',
        f'  dyad at or past a dead centre: {report.dead_centres} '
        f'({100 * report.dead_centres / n:.2f} %)',
        f'  mu_H outside the gamma_min band somewhere: {report.criterion_violations} '
        f'({100 * report.criterion_violations / n:.2f} %); time outside: mean '
        f'{_fmt(vt["mean"])} s, p50 {_fmt(vt["p50"])} s, p99 {_fmt(vt["p99"])} s, '
        f'max {_fmt(vt["max"])} s',
        '  the fractions above and mean to p99.9 below are of the sampled geometries; worst '
        'low/high is a first-order bound, not a sample:',
        '  nominal -+ the sum over the parameters of |dQ/dP| x tolerance of P (the exact '
        'sensitivities), every parameter at its tolerance limit at once',
        f'  {"quantity":<36}{"nominal":>10}{"mean":>10}{"std":>9}{"p0.1":>10}{"p99.9":>10}'
        f'{"worst low":>11}{"worst high":>11}',
    ]
    for key in report.distributions:
        label, unit = _LABELS[key]
        d = report.distributions[key]
        w = report.worst_case[key]
        lines.append(f'  {label + " [" + unit + "]":<36}{_fmt(d["nominal"]):>10}'
                     f'{_fmt(d["mean"]):>10}{_fmt(d["std"]):>9}{_fmt(d["p0_1"]):>10}'
                     f'{_fmt(d["p99_9"]):>10}{w["low"]:>11.3f}{w["high"]:>11.3f}')
    lines += _bound_notes(report)
    lines.append('  variance of the stretch margin (first order), largest shares: '
                 + _largest_shares(report.contributions))
    if report.force_peak_contributions is not None:
        lines += [
            '  variance of the peak actuator force (first order), largest shares: '
            + _largest_shares(report.force_peak_contributions),
            f'  the peak actuator force is max |F| over the {report.stations} stations of each '
            'geometry; the masses, the centre of mass at wheel-down and the loads are '
            'held as the file gives them']
    return '\n'.join(lines)


def _largest_shares(contributions: dict[str, float]) -> str:
    top = sorted(contributions.items(), key=lambda kv: -kv[1])[:5]
    return ', '.join(f'{p} {100 * v:.1f} %' for p, v in top)


def _tolerance_plots(report: ToleranceReport, geometry: Geometry, out: str) -> list[Path]:
    from gear_kinematics.offline.figures import (
        plot_mu_h_extremes_histogram,
        plot_stretch_margin_histogram,
        plot_tornado,
    )
    directory = Path(out)
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f'cannot create {directory}: {exc.strerror or exc}') from None
    o = report.outcomes
    ok = o.assembles
    nominal = report.distributions
    paths = [
        plot_stretch_margin_histogram(
            o.stretch_margin_mm[ok], directory / 'tolerance_stretch_margin.png',
            nominal_mm=float(nominal['stretch_margin_mm']['nominal'] or 0.0),
            samples=report.samples, failures=report.assembly_failures),
        plot_mu_h_extremes_histogram(
            o.mu_H_max_deg[ok], o.mu_H_min_deg[ok], directory / 'tolerance_mu_H_extremes.png',
            gamma_min_deg=geometry.gamma_min_deg, samples=report.samples,
            failures=report.assembly_failures),
        plot_tornado(
            {p: report.wheel_down_stretch_d[p] * report.tolerances.bounds[p]
             for p in PARAMETERS}, directory / 'tolerance_tornado.png',
            xlabel='d(stretch margin)/dP x tolerance of P [mm]',
            title='Wheel-down stretch margin: first-order sensitivities x tolerances'),
    ]
    return paths


def run_tolerance(args: argparse.Namespace) -> int:
    """Run ``gear-kinematics tolerance``."""
    config, tolerances = _config_with_tolerances(args.config)
    with progress(args.samples, 'tolerance', 'geometry', quiet=args.json) as bar:
        report = tolerance_analysis(config.geometry, tolerances, samples=args.samples,
                                    seed=args.seed, stations=args.stations,
                                    on_progress=bar.update, loads=config.loads)
    paths = _tolerance_plots(report, config.geometry, args.plot) if args.plot else []
    if args.json:
        print(json.dumps(report.json_dict()))
    else:
        print(format_tolerance_report(report, args.config or TOLERANCES_CONFIG_NAME))
        for path in paths:
            print(f'  plotted {path}')
    return 0


# --- dyad --tolerance --------------------------------------------------------------------------

def format_yield_sizing(sizing: YieldSizing, tolerances: Tolerances) -> str:
    """The lines `dyad --tolerance` adds to the dyad report."""
    spread = (f'normal, tolerance = {tolerances.k_sigma:g} sigma'
              if tolerances.distribution == 'normal' else 'uniform within +- tolerance')
    return '\n'.join([
        f'  under tolerances ({spread}; sized on {sizing.samples} samples, seed {sizing.seed}, '
        f'yield checked on {sizing.samples} more):',
        f'    pair for yield {sizing.yield_target:g} (Eq. 38, g - h = '
        f'{sizing.difference_mm:.3f} mm held): g = {sizing.g_mm:.2f} mm, h = '
        f'{sizing.h_mm:.2f} mm, span {sizing.span_mm:.2f} mm: yield {sizing.yield_:.5f} '
        f'+- {sizing.yield_se:.5f}',
        f'    nominal pair (Eq. 38 on the nominal geometry): g = {sizing.nominal_g_mm:.2f} mm, '
        f'h = {sizing.nominal_h_mm:.2f} mm, span {sizing.nominal_span_mm:.2f} mm: yield '
        f'{sizing.nominal_yield:.5f} +- {sizing.nominal_yield_se:.5f}',
    ])


_SIZING_FLAGS = {'yield_target': '--yield', 'samples': '--samples', 'seed': '--seed'}


def wants_tolerance(args: argparse.Namespace) -> bool:
    """Whether `dyad` sizes for a yield; its sizing flags without --tolerance are an error."""
    given = [flag for dest, flag in _SIZING_FLAGS.items() if getattr(args, dest) is not None]
    if given and not args.tolerance:
        raise UsageError(f'dyad: {", ".join(given)}: only with --tolerance')
    return bool(args.tolerance)


class DyadSizing(NamedTuple):
    """What `dyad --tolerance` adds to the dyad report: the geometry, and the pair for a yield."""

    geometry: Geometry
    json: dict[str, Any]
    text: str


def dyad_tolerance(args: argparse.Namespace) -> DyadSizing:
    """Size the dyad for a yield (``gear-kinematics dyad --tolerance``)."""
    yield_target = DEFAULT_YIELD if args.yield_target is None else args.yield_target
    samples = DEFAULT_SIZING_SAMPLES if args.samples is None else args.samples
    seed = 0 if args.seed is None else args.seed
    config, tolerances = _config_with_tolerances(args.config)
    geometry = config.geometry
    if args.gamma_min is not None:
        import dataclasses
        geometry = dataclasses.replace(geometry, gamma_min_deg=args.gamma_min)
    try:
        sizing = size_dyad_for_yield(geometry, tolerances, yield_target, samples=samples,
                                     seed=seed)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    return DyadSizing(geometry, {'tolerance': sizing.json_dict()},
                      format_yield_sizing(sizing, tolerances))


def add_dyad_tolerance_flags(dyad: argparse.ArgumentParser) -> None:
    """Add ``--tolerance``, ``--yield``, ``--samples`` and ``--seed`` to the dyad command."""
    dyad.add_argument('--tolerance', action='store_true',
                      help='size the corrective pair (Eq. 38, g - h held) to meet the criterion '
                      'with a yield under the tolerances of the config (default config: the '
                      f'packaged {TOLERANCES_CONFIG_NAME})')
    dyad.add_argument('--yield', dest='yield_target', metavar='Y', default=None,
                      type=bounded(float, low=0.0, high=1.0, low_open=True, high_open=True,
                                   what='a probability'),
                      help=f'with --tolerance: the yield to reach (default {DEFAULT_YIELD})')
    dyad.add_argument('--samples', metavar='N', default=None,
                      type=bounded(int, low=2, what='a whole number'),
                      help='with --tolerance: Monte Carlo samples for sizing, and as many to '
                      f'check the yield (default {DEFAULT_SIZING_SAMPLES})')
    dyad.add_argument('--seed', metavar='K', default=None,
                      type=bounded(int, low=0, what='a whole number'),
                      help='with --tolerance: random seed (default 0)')


def register(sub: Any, config_help: str) -> None:
    """Add ``sensitivity`` and ``tolerance`` to the subparsers of the command line."""
    sens = sub.add_parser(
        'sensitivity', help='exact first-order sensitivities of the dyad to every parameter',
        description='Complex-step derivatives of the closed form: d2, mu_H, mu_B, the '
        'stretch and fold margins and the positions of H and F, with respect to every '
        f'geometry parameter ({", ".join(PARAMETERS)}), per mm or per degree. Without '
        '--s-mm: at wheel-down, the minimum of d2 and the extremes of mu_H. For s0_mm the '
        'station moves with s0: the derivative is dQ/ds there. A config with a loads '
        f'section adds {PEAK_FORCE}, the peak actuator force max |F| over the stroke, and '
        'its derivatives.')
    sens.add_argument('--config', metavar='F', help=config_help)
    sens.add_argument('--s-mm', metavar='S', default=None,
                      type=bounded(float, low=0.0, low_open=True, what='a length in mm'),
                      help='one station at this actuator length (mm)')
    sens.add_argument('--json', action='store_true', help='print one JSON object')
    sens.add_argument('--plot', metavar='F.png',
                      help='tornado chart of the wheel-down stretch margin (scaled by the '
                      'tolerances when the config has them)')
    sens.set_defaults(func=run_sensitivity)

    tol = sub.add_parser(
        'tolerance', help='Monte Carlo tolerance analysis of the dyad margins',
        description='Sample geometries from the tolerances section of the config, solve '
        'each over its own stroke (full state, geometries and stations vectorised '
        'together) and report the fractions that cannot assemble, reach a dead centre or '
        'violate the gamma_min criterion, the distributions of the margins and extremes, '
        'the first-order worst case and the variance shares of the stretch margin. A config '
        f'with a loads section adds {PEAK_FORCE}, the peak actuator force max |F| over each '
        'stroke, with its worst case and variance shares.')
    tol.add_argument('--config', metavar='F', help=_TOLERANCE_CONFIG_HELP)
    tol.add_argument('--samples', metavar='N', default=DEFAULT_SAMPLES,
                     type=bounded(int, low=2, what='a whole number'),
                     help=f'number of sampled geometries (default {DEFAULT_SAMPLES})')
    tol.add_argument('--seed', metavar='K', default=0,
                     type=bounded(int, low=0, what='a whole number'),
                     help='random seed (default 0); the same seed gives the same output')
    tol.add_argument('--stations', metavar='M', default=DEFAULT_STATIONS,
                     type=bounded(int, low=2, what='a whole number'),
                     help=f'stations per stroke, ends included (default {DEFAULT_STATIONS})')
    tol.add_argument('--json', action='store_true', help='print one JSON object')
    tol.add_argument('--plot', metavar='DIR',
                     help='histograms of the stretch margin and of the extremes of mu_H, '
                     'and the tornado chart, as PNGs in DIR')
    tol.set_defaults(func=run_tolerance)

