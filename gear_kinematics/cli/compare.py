"""`gear-kinematics compare --reference F`: the cross-verification table (Table 3) and notes."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from gear_kinematics.cli.analyze import missing_note
from gear_kinematics.cli.progress import progress
from gear_kinematics.errors import ReferenceDataError
from gear_kinematics.model.geometry import Geometry
from gear_kinematics.model.topology import MOBILE_JOINTS
from gear_kinematics.offline.compare import (
    compare_reference,
    Comparison,
    LABELS,
    LOCAL_FLOOR,
    OFFSET_SEARCH,
    PIVOT,
    QuantityComparison,
)
from gear_kinematics.offline.geometry_source import choose_geometry
from gear_kinematics.offline.recording import recording_bytes
from gear_kinematics.offline.reference import (
    is_recording,
    read_reference_bag,
    read_reference_csv,
    ReferenceTable,
)


def _fmt(value: float | None, digits: int) -> str:
    return '-' if value is None else f'{value:.{digits}f}'


def _excluded_note(name: str, item: QuantityComparison, offset: int) -> str:
    gone = item.missing_t_s
    where = ', '.join(f'{t:.3f}' for t in gone[:3]) + (', ...' if gone.size > 3 else '')
    text = f'{name}: {item.excluded} of {item.t_s.size} instants not compared'
    parts = []
    if gone.size:
        parts.append(f'{gone.size} empty/null/NaN reference cell(s) at t = {where} s')
    if item.quantity == 'v' and offset:
        parts.append(f'velocity offset {offset}')
    return text + (f' ({"; ".join(parts)})' if parts else '')


def format_comparison(comparison: Comparison, *, recording: bool = False) -> str:
    """Return the readable report: a table in the style of Table 3, then notes.

    ``recording``: the reference is a recording, whose samples are its recorded
    ``mechanism/joints`` messages; else a table (CSV) of reference instants.
    """
    c = comparison
    what = 'recorded samples' if recording else 'reference instants'
    lines = [f'Cross-verification against {c.source} (Section 2.3, Table 3): {c.samples} '
             f'{what}, t = {c.t_s[0]:.3f}-{c.t_s[-1]:.3f} s']
    search = c.velocity_offset
    if search.joint is not None:
        how = f'auto, by the velocity RMSE of joint {search.joint}' if search.auto else 'given'
        line = f'Velocity column offset: {search.offset} sample(s) ({how})'
        before, after = search.rmse_before_mm_s, search.rmse_after_mm_s
        if search.offset != 0 and before is not None and after is not None:
            factor = f', factor {before / after:.1f}' if after > 0.0 else ''
            line += (f'; RMSE of {search.joint} velocity {before:.3f} -> {after:.3f} mm/s'
                     f'{factor}')
        lines.append(line)
    header = (f'{"Joint":<6}{"Quantity":<15}{"Unit":<7}{"N":>5}{"RMSE":>10}{"e_max":>10}'
              f'{"max eps_i %":>13}{"mean eps_i %":>14}{"mean eps~ %":>13}{"max eps~ %":>12}')
    lines += ['', header, '-' * len(header)]
    notes = []
    for item in c.quantities:
        m = item.metrics
        lines.append(
            f'{item.joint:<6}{LABELS[item.quantity]:<15}{item.unit:<7}{m.samples:>5}'
            f'{m.rmse:>10.3f}{m.emax:>10.3f}{_fmt(m.max_local_pct, 2):>13}'
            f'{_fmt(m.mean_local_pct, 3):>14}{_fmt(m.mean_norm_pct, 3):>13}'
            f'{_fmt(m.max_norm_pct, 2):>12}')
        name = f'{item.joint} {LABELS[item.quantity]}'
        if item.excluded:
            notes.append(_excluded_note(name, item, c.velocity_offset.offset))
        if m.max_local_pct is not None and m.max_norm_pct is not None \
                and m.q_an_max_local is not None and m.max_local_pct > 10.0 * m.max_norm_pct:
            notes.append(f'{name}: max eps_i {m.max_local_pct:.2f} % at t = '
                         f'{m.t_max_local_s:.3f} s, where |q_an| = {abs(m.q_an_max_local):.3g} '
                         f'{item.unit} is {100 * abs(m.q_an_max_local) / m.amplitude:.2g} % of '
                         'the amplitude: Eq. 32 is ill-conditioned near zero (Section 3.3)')
        if m.local_excluded:
            notes.append(f'{name}: {m.local_excluded} sample(s) with |q_an| <= {LOCAL_FLOOR:g} '
                         'x amplitude have no local error eps_i')
    for joint, mode in c.velocity_mode.items():
        if mode == 'tangent':
            notes.append(f'{joint} velocity: the reference is signed; compared with the model '
                         f'velocity along the tangent of its path about {PIVOT[joint]} '
                         f'(sign {c.velocity_sign.get(joint, 1.0):+.0f})')
        elif mode == 'abs':
            notes.append(f'{joint} velocity: |v| compared on both sides (--abs-velocity)')
    lines += ['', 'eps_i: local error, Eq. 32 (max and mean); eps~: normalised by the amplitude '
              'max |q_an|, Eq. 33']
    lines += [f'note: {note}' for note in notes]
    return '\n'.join(lines)


def parse_joints(text: str) -> tuple[str, ...]:
    """Parse ``--joints B,H,F``."""
    names = tuple(name.strip() for name in text.split(',') if name.strip())
    if not names:
        raise ReferenceDataError(f'--joints: expected joint names such as B,H,F, got {text!r}')
    for name in names:
        if name not in MOBILE_JOINTS:
            raise ReferenceDataError(f'--joints: unknown joint {name!r} '
                                     f'(expected some of {",".join(MOBILE_JOINTS)})')
    return names


def parse_velocity_offset(text: str) -> int | str:
    """Parse ``--velocity-offset auto|N``."""
    if text.strip().lower() == 'auto':
        return 'auto'
    try:
        return int(text)
    except ValueError:
        raise ReferenceDataError(f'--velocity-offset: expected auto or a whole number of '
                                 f'samples, got {text!r}') from None


def read_shown(path: str, geometry: Geometry, *, namespace: str | None, partial: bool,
               quiet: bool, desc: str, recording: bool = False) -> ReferenceTable:
    """Read a reference (a recording with ``recording``, else whatever ``path`` is).

    A recording is read with a progress bar on a terminal (none when ``quiet``).
    """
    if not (recording or is_recording(path)):
        return read_reference_csv(path)
    total = recording_bytes(path, partial=partial)
    with progress(total, desc, 'B', quiet=quiet) as bar:
        return read_reference_bag(path, geometry, namespace=namespace, partial=partial,
                                  on_progress=bar.update)


def run(args: argparse.Namespace) -> int:
    """Run ``gear-kinematics compare``."""
    joints = parse_joints(args.joints) if args.joints is not None else None
    offset = parse_velocity_offset(args.velocity_offset)
    recording = is_recording(args.reference)
    choice = choose_geometry(args.reference if recording else None, args.config)
    geometry = choice.geometry
    table = read_shown(args.reference, geometry, namespace=args.namespace,
                       partial=args.partial, quiet=args.json, desc='compare',
                       recording=recording)
    comparison = compare_reference(geometry, table, joints=joints,
                                   abs_velocity=args.abs_velocity, velocity_offset=offset)
    missing = (f'note: {table.source}: {missing_note(table.missing_files)}'
               if table.missing_files else None)
    if args.json:
        print(json.dumps(comparison.json_dict()))
        if missing:
            print(missing, file=sys.stderr)
        for item in comparison.quantities:
            if item.excluded:
                name = f'{item.joint} {LABELS[item.quantity]}'
                print(f'note: {_excluded_note(name, item, comparison.velocity_offset.offset)}',
                      file=sys.stderr)
    else:
        print(f'Geometry: {choice.source}')
        if missing:
            print(missing)
        print(format_comparison(comparison, recording=recording))
    return 0


def register(sub: Any, config_help: str) -> None:
    """Add ``compare`` to the subparsers of :func:`gear_kinematics.cli.main.build_parser`."""
    parser = sub.add_parser(
        'compare', help='cross-verify against an external solver (Section 3.3, Table 3)',
        description='Compare the model, evaluated at the reference instants, with a reference '
        'CSV (t_s and P_x_mm, P_y_mm, P_v_mm_s, P_a_mm_s2 columns) or a recording: RMSE, e_max '
        'and the local and amplitude-normalised errors of Eqs. 30-33.')
    parser.add_argument('--reference', metavar='F.csv', required=True,
                        help='reference CSV, rosbag2 directory or .mcap file')
    parser.add_argument('--config', metavar='F', help='geometry YAML (default: the one attached '
                        'to a reference recording, else the packaged Table 2 '
                        'landing_gear.yaml)')
    parser.add_argument('--namespace', metavar='NS', help='the gear to compare (e.g. '
                        '/left_gear) when the reference recording holds several')
    parser.add_argument('--partial', action='store_true', help="when a reference bag's "
                        'metadata.yaml lists files that are missing, read the others (a note '
                        'names the missing)')
    parser.add_argument('--joints', metavar='B,H,F',
                        help='joints to compare (default: B, H and F, those the reference has)')
    parser.add_argument('--abs-velocity', action='store_true',
                        help='compare speeds |v| on both sides, as the paper does with GIM')
    parser.add_argument('--velocity-offset', metavar='auto|N', default='auto',
                        help='row offset of the reference velocity columns; auto (default) '
                        f'finds it in -{OFFSET_SEARCH}..{OFFSET_SEARCH} by the RMSE of joint B')
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    parser.set_defaults(func=run)
