"""`gear-kinematics loads`: the actuator force and the reactions at A, C and G over the stroke.

The stations are the sweep's (t from 0 to stroke_time_s, s = s0 + rate t, s_dot = rate,
s_ddot = 0); the forces are :func:`gear_kinematics.model.loads.solve_loads` of the config's
``loads`` section. matplotlib is imported only when a plot is asked for.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
import sys
from typing import Any

import numpy as np

from gear_kinematics.cli.argtypes import bounded
from gear_kinematics.cli.output import atomic_text_file
from gear_kinematics.errors import UsageError
from gear_kinematics.model.config import default_config_path, load_config, LOADS_CONFIG_NAME
from gear_kinematics.model.loads import LoadSolution, stroke_loads
from gear_kinematics.model.topology import FIXED_JOINTS

#: Columns of the loads CSV, in order.
COLUMNS = ('t_s', 's_mm', 'actuator_force_N',
           *(f'{j}_{axis}_N' for j in FIXED_JOINTS for axis in ('x', 'y')))
DEFAULT_STATIONS = 500
# Rows per savetxt call: the CSV of a million stations is written without its whole text.
_CSV_ROWS = 1 << 16


def _table(t_s: np.ndarray, solution: LoadSolution, rows: slice) -> np.ndarray:
    cols = [t_s[rows], solution.s_mm[rows], solution.actuator_force_N[rows]]
    for joint in FIXED_JOINTS:
        cols += [solution.reaction_N[joint][rows, 0], solution.reaction_N[joint][rows, 1]]
    return np.column_stack(cols)


def write_csv(path: Path, t_s: np.ndarray, solution: LoadSolution) -> None:
    """The CSV of :data:`COLUMNS`, through a temporary file: a failure leaves no torn file."""
    with atomic_text_file(path) as stream:
        stream.write(','.join(COLUMNS) + '\n')
        for start in range(0, t_s.shape[0], _CSV_ROWS):
            rows = slice(start, start + _CSV_ROWS)
            np.savetxt(stream, _table(t_s, solution, rows), fmt='%.6f', delimiter=',')


def summary(solution: LoadSolution, rated_force_N: float | None) -> dict[str, Any]:
    """The JSON object of ``loads --json``: the extremes of F and of each |R| over the stroke."""
    s, force = solution.s_mm, solution.actuator_force_N
    lo, hi = int(np.argmin(force)), int(np.argmax(force))
    reactions = {}
    for joint in FIXED_JOINTS:
        magnitude = np.hypot(solution.reaction_N[joint][:, 0], solution.reaction_N[joint][:, 1])
        at = int(np.argmax(magnitude))
        reactions[joint] = {'max_magnitude': float(magnitude[at]), 's_mm_at_max': float(s[at])}
    return {
        'stations': int(s.shape[0]),
        'actuator_force_N': {'min': float(force[lo]), 'max': float(force[hi]),
                             's_mm_at_min': float(s[lo]), 's_mm_at_max': float(s[hi])},
        'reaction_N': reactions,
        'power_balance_max_rel': solution.power_balance_max_rel(),
        'actuator_rated_force_N': rated_force_N,
    }


def format_summary(report: dict[str, Any], rate_mm_s: float, source: str) -> str:
    """The readable report of :func:`summary`."""
    force = report['actuator_force_N']
    lines = [
        f'Loads over the stroke: {report["stations"]} stations at s_dot = {rate_mm_s:g} mm/s '
        f'({source})',
        f'  actuator force F (positive in compression): min {force["min"]:.1f} N at s = '
        f'{force["s_mm_at_min"]:.3f} mm, max {force["max"]:.1f} N at s = '
        f'{force["s_mm_at_max"]:.3f} mm',
    ]
    rated = report['actuator_rated_force_N']
    if rated is not None:
        peak = max(abs(force['min']), abs(force['max']))
        verdict = 'within the rating' if peak <= rated else 'ABOVE the rating'
        lines.append(f'  rated force {rated:g} N: peak |F| {peak:.1f} N is '
                     f'{100.0 * peak / rated:.1f} % of it, {verdict}')
    for joint, r in report['reaction_N'].items():
        lines.append(f'  reaction at {joint}: max |R| {r["max_magnitude"]:.1f} N at s = '
                     f'{r["s_mm_at_max"]:.3f} mm')
    lines.append(f'  virtual power: largest residual {report["power_balance_max_rel"]:.1e} of '
                 'the largest power term')
    return '\n'.join(lines)


def run(args: argparse.Namespace) -> int:
    """Run ``gear-kinematics loads``."""
    path = Path(args.config) if args.config is not None else default_config_path(
        LOADS_CONFIG_NAME)
    config = load_config(path)
    if config.loads is None:
        raise UsageError(f'{path}: no loads section, so no forces to compute (see the packaged '
                         f'{LOADS_CONFIG_NAME})')
    geometry, loads = config.geometry, config.loads
    t_s, solution = stroke_loads(geometry, loads, args.stations)
    report = summary(solution, loads.actuator_rated_force_N)
    if args.csv is not None:
        write_csv(Path(args.csv), t_s, solution)
        print(f'wrote {args.stations} stations to {args.csv}', file=sys.stderr)
    if args.plot is not None:
        from gear_kinematics.offline.load_figures import plot_loads
        plot_loads(solution, Path(args.plot), rated_force_N=loads.actuator_rated_force_N)
        print(f'plotted the loads to {args.plot}', file=sys.stderr)
    if args.json:
        print(json.dumps(report))
    else:
        print(format_summary(report, geometry.rate_mm_s, args.config or LOADS_CONFIG_NAME))
    return 0


def register(sub: Any, config_help: str) -> None:
    """Add ``loads`` to the subparsers of :func:`gear_kinematics.cli.main.build_parser`."""
    parser = sub.add_parser(
        'loads', help='actuator force and reactions at A, C, G over the stroke',
        description='Solve the Newton-Euler equations of the block, GH and HI at N stations '
        'evenly spaced in time over the stroke, s(t) = s0 + rate t, with the masses, gravity '
        "and point forces of the config's loads section: the actuator force F (positive in "
        'compression) and the force of the ground on the mechanism at A, C and G.')
    parser.add_argument('--config', metavar='F', help='geometry YAML with a loads section '
                        f'(default: the packaged {LOADS_CONFIG_NAME})')
    parser.add_argument('--stations', metavar='N', default=DEFAULT_STATIONS,
                        type=bounded(int, low=2, what='a whole number'),
                        help=f'number of stations, ends included (default {DEFAULT_STATIONS})')
    parser.add_argument('--csv', metavar='F.csv', help='write the forces at every station')
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    parser.add_argument('--plot', metavar='F.png',
                        help='draw F(s) and |R_A|, |R_C|, |R_G| against s')
    parser.set_defaults(func=run)
