"""The `gear-kinematics` command line: sweep and dyad (and, later, the offline tools).

Every error a user can cause prints one line, ``gear-kinematics: error: ...``, and exits 2.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
import contextlib
import json
import os
from pathlib import Path
import sys
from typing import NoReturn, TextIO

import numpy as np

from gear_kinematics.cli.argtypes import bounded
from gear_kinematics.cli.output import atomic_text_file
from gear_kinematics.cli.progress import is_terminal, Progress, progress
from gear_kinematics.errors import GearKinematicsError, UsageError
from gear_kinematics.model.config import load_geometry
from gear_kinematics.model.dyad import analyse_dyad, DyadReport
from gear_kinematics.model.geometry import Geometry
from gear_kinematics.model.sweep import COLUMNS, stroke_sweep_blocks

EXIT_USAGE = 2
PROG = 'gear-kinematics'


#: Above this many stations `sweep` shows a progress bar on a terminal.
SWEEP_PROGRESS_STATIONS = 100_000


def _write_sweep(stream: TextIO, geometry: Geometry, stations: int, bar: Progress) -> None:
    """The CSV of :data:`COLUMNS`, block after block: as :func:`numpy.savetxt` of the table."""
    stream.write(','.join(COLUMNS) + '\n')
    for block in stroke_sweep_blocks(geometry, stations):
        np.savetxt(stream, block, fmt='%.6f', delimiter=',')
        bar.update(block.shape[0])


def _cmd_sweep(args: argparse.Namespace) -> int:
    geometry = load_geometry(args.config)
    # The CSV on this very terminal would be torn by the bar's redraws.
    quiet = args.stations <= SWEEP_PROGRESS_STATIONS or (
        args.out is None and is_terminal(sys.stdout))
    with progress(args.stations, 'sweep', 'station', quiet=quiet) as bar:
        if args.out is None:
            _write_sweep(sys.stdout, geometry, args.stations, bar)
        else:
            with atomic_text_file(Path(args.out)) as stream:
                _write_sweep(stream, geometry, args.stations, bar)
    if args.out is not None:
        print(f'wrote {args.stations} stations to {args.out}', file=sys.stderr)
    return 0


def format_dyad_report(report: DyadReport) -> str:
    """The readable Section 3.4 report."""
    g, h = report.g_mm, report.h_mm
    verdict = 'met over the whole stroke' if report.criterion_met else (
        f'NOT met for {report.violation_time_s:.3f} s '
        f'({100 * report.violation_fraction:.2f} % of the stroke time): '
        + ', '.join(f'{a:.3f}-{b:.3f} s' for a, b in report.violation_intervals_s))
    return '\n'.join([
        f'Guiding dyad GH-HI: g = {g:.3f} mm, h = {h:.3f} mm (Section 3.4)',
        f'  d2 = |GI|: max {report.d2_max_mm:.2f} mm at t = {report.t_d2_max_s:.2f} s, '
        f'min {report.d2_min_mm:.2f} mm at t = {report.t_d2_min_s:.2f} s',
        f'  stretch dead centre g + h = {g + h:.2f} mm: margin {report.stretch_margin_mm:.2f} mm',
        f'  fold dead centre |g - h| = {abs(g - h):.2f} mm: margin '
        f'{report.fold_margin_mm:.2f} mm',
        f'  interior angle at H: {report.mu_H_min_deg:.1f} to {report.mu_H_max_deg:.1f} deg',
        f'  transmission-angle criterion gamma_min = {report.gamma_min_deg:g} deg '
        f'(mu_H within [{report.gamma_min_deg:g}, {180 - report.gamma_min_deg:g}] deg): '
        f'{verdict}',
        f'  corrective pair (Eq. 38, g - h = {g - h:.3f} mm held): g = '
        f'{report.corrective_g_mm:.2f} mm, h = {report.corrective_h_mm:.2f} mm, '
        f'min span {report.min_span_mm:.2f} mm',
    ])


def _cmd_dyad(args: argparse.Namespace) -> int:
    from gear_kinematics.cli import tolerance
    sizing = tolerance.dyad_tolerance(args) if tolerance.wants_tolerance(args) else None
    geometry = load_geometry(args.config) if sizing is None else sizing.geometry
    report = analyse_dyad(geometry, args.gamma_min)
    if args.plot:
        from gear_kinematics.offline.figures import plot_dyad_domain
        try:
            plot_dyad_domain(report, args.plot)
        except OSError as exc:
            raise UsageError(f'cannot write {args.plot}: {exc.strerror or exc}') from None
    if args.json:
        print(json.dumps({**report.json_dict(), **(sizing.json if sizing else {})}))
    else:
        print(format_dyad_report(report))
        if sizing is not None:
            print(sizing.text)
        if args.plot:
            print(f'  design domain plotted to {args.plot}')
    return 0


class _OneLineParser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors are one line (`--help` still shows the usage)."""

    def error(self, message: str) -> NoReturn:
        # 'gear-kinematics: error: tolerance: ...', as every other error a user can cause.
        command = self.prog[len(PROG):].strip()
        self.exit(EXIT_USAGE, f'{PROG}: error: {command + ": " if command else ""}{message}\n')


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every subcommand."""
    parser = _OneLineParser(
        prog=PROG, description='Closed-form kinematics of the landing-gear retraction linkage '
        '(Ciubotariu et al., Appl. Sci. 2026, 16, 8831).')
    sub = parser.add_subparsers(dest='command', required=True, metavar='COMMAND',
                                parser_class=_OneLineParser)
    config_help = 'geometry YAML (default: the packaged Table 2 landing_gear.yaml)'

    sweep = sub.add_parser('sweep', help='CSV of the full state over the stroke (Section 3.1)',
                           description='Solve N stations evenly spaced in time over the '
                           'stroke, s(t) = s0 + rate t, and write the full state as CSV.')
    sweep.add_argument('--config', metavar='F', help=config_help)
    sweep.add_argument('--stations', metavar='N', default=500,
                       type=bounded(int, low=2, what='a whole number'),
                       help='number of stations, ends included (default 500, as the paper)')
    sweep.add_argument('--out', metavar='F.csv', help='write to this file (default: stdout)')
    sweep.set_defaults(func=_cmd_sweep)

    dyad = sub.add_parser('dyad', help='guiding-dyad analysis (Section 3.4)',
                          description='Dead-centre margins, the interior angle at H, the '
                          'gamma_min criterion and the corrective pair of Eq. 38.')
    dyad.add_argument('--config', metavar='F', help=config_help)
    dyad.add_argument('--gamma-min', metavar='DEG', default=None,
                      type=bounded(float, low=0.0, high=90.0, low_open=True, high_open=True,
                                   what='a number of degrees'),
                      help='minimum transmission angle (default: dyad.gamma_min_deg)')
    dyad.add_argument('--json', action='store_true', help='print one JSON object')
    dyad.add_argument('--plot', metavar='F.png', help='draw the admissible (g, h) domain')
    from gear_kinematics.cli import tolerance
    tolerance.add_dyad_tolerance_flags(dyad)
    dyad.set_defaults(func=_cmd_dyad)

    # One module of cli/ per further command, each with register(commands, config_help).
    from gear_kinematics.cli import analyze, compare, loads, plot, recover, rig
    for command in (compare, plot, analyze, recover, rig, tolerance, loads):
        command.register(sub, config_help)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except GearKinematicsError as exc:
        print(f'{PROG}: error: {exc}', file=sys.stderr)
        return EXIT_USAGE
    except BrokenPipeError:  # e.g. `gear-kinematics sweep | head`
        with contextlib.suppress(OSError):
            sys.stdout = open(os.devnull, 'w')  # noqa: SIM115 - keep interpreter exit quiet
        return 0


if __name__ == '__main__':
    sys.exit(main())
