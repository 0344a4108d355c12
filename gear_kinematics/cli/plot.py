"""`gear-kinematics plot --out DIR`: the paper's figures as PNG files."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from gear_kinematics.cli.analyze import missing_note
from gear_kinematics.cli.compare import read_shown
from gear_kinematics.model.geometry import Geometry
from gear_kinematics.offline.compare import compare_reference, Comparison
from gear_kinematics.offline.figures import RECORDING, REFERENCE, write_figures
from gear_kinematics.offline.geometry_source import choose_geometry
from gear_kinematics.offline.reference import is_recording


def load_comparisons(geometry: Geometry, reference: str | None, bag: str | None,
                     namespace: str | None = None, *, partial: bool = False
                     ) -> tuple[list[Comparison], list[str]]:
    """The comparisons of Figures 13-15, and of each whether it is a reference or a recording.

    ``reference`` is a CSV or a recording, ``bag`` a recording (each read with a progress bar
    on a terminal); the default joints of compare are B, H and F, those of Figures 13-15.
    """
    comparisons, kinds = [], []
    if reference is not None:
        table = read_shown(reference, geometry, namespace=namespace, partial=partial,
                           quiet=False, desc='plot')
        _note_missing(table.source, table.missing_files)
        comparisons.append(compare_reference(geometry, table))
        kinds.append(RECORDING if is_recording(reference) else REFERENCE)
    if bag is not None:
        table = read_shown(bag, geometry, namespace=namespace, partial=partial, quiet=False,
                           desc='plot', recording=True)
        _note_missing(table.source, table.missing_files)
        comparisons.append(compare_reference(geometry, table))
        kinds.append(RECORDING)
    return comparisons, kinds


def _note_missing(source: str, missing: tuple[str, ...]) -> None:
    if missing:  # stdout stays one figure per line
        print(f'note: {source}: {missing_note(missing)}', file=sys.stderr)


def run(args: argparse.Namespace) -> int:
    """Run ``gear-kinematics plot``."""
    recording = args.bag
    if recording is None and args.reference is not None and is_recording(args.reference):
        recording = args.reference
    choice = choose_geometry(recording, args.config)
    geometry = choice.geometry
    comparisons, kinds = load_comparisons(geometry, args.reference, args.bag, args.namespace,
                                          partial=args.partial)
    for path in write_figures(geometry, args.out, comparisons, kinds).paths:
        print(path)
    if recording is not None:  # stdout stays one figure per line
        print(f'note: geometry: {choice.source}', file=sys.stderr)
    return 0


def register(sub: Any, config_help: str) -> None:
    """Add ``plot`` to the subparsers of :func:`gear_kinematics.cli.main.build_parser`."""
    parser = sub.add_parser(
        'plot', help='draw the figures of the paper as PNG files',
        description='Figures 7, 8, 9 and 11 and the dyad design domain from the model; with a '
        'reference CSV or a recording, Figures 13-15 compare it with the model (joints B, H, '
        'F; velocity offset found automatically, as in compare).')
    parser.add_argument('--out', metavar='DIR', required=True, help='directory of the PNGs')
    parser.add_argument('--config', metavar='F', help='geometry YAML (default: the one attached '
                        'to the --bag (or --reference) recording, else the packaged Table 2 '
                        'landing_gear.yaml)')
    parser.add_argument('--namespace', metavar='NS', help='the gear to draw (e.g. /left_gear) '
                        'when the recording holds several')
    parser.add_argument('--reference', metavar='F.csv',
                        help='reference CSV (or recording) to compare with the model')
    parser.add_argument('--bag', metavar='BAG', help='recording (rosbag2 directory or .mcap)')
    parser.add_argument('--partial', action='store_true', help="when a recording's "
                        'metadata.yaml lists files that are missing, read the others (a note '
                        'names the missing)')
    parser.set_defaults(func=run)
