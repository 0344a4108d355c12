"""`gear-kinematics analyze BAG [--config F] [--json]`: the report of an offline analysis."""

from __future__ import annotations

import argparse
from collections.abc import Sequence
import datetime
import json
from pathlib import Path
from typing import Any

from gear_kinematics.bag.reader import FileRead, READ_STREAMING
from gear_kinematics.cli.progress import progress
from gear_kinematics.model.topology import JOINT_NAMES
from gear_kinematics.offline.analyze import ActuatorForce, Analysis, analyze, read_mode
from gear_kinematics.offline.geometry_source import choose_geometry
from gear_kinematics.offline.recording import (
    DEG_PER_RAD,
    MM_PER_M,
    recording_bytes,
    TOPIC_JOINT_STATES,
    TOPIC_JOINTS,
    TOPIC_LENGTH,
)
from gear_kinematics.ros import diagnostics as health
from gear_kinematics.wire.si import NS_PER_S


def _utc(ns: int) -> str:
    moment = datetime.datetime.fromtimestamp(ns / NS_PER_S, tz=datetime.timezone.utc)
    return moment.isoformat(timespec='milliseconds').replace('+00:00', 'Z')


def _fmt(value: float | None, spec: str, unit: str = '') -> str:
    return 'n/a' if value is None else f'{value:{spec}}{unit}'


def _read_note(files: Sequence[FileRead]) -> list[str]:
    lines = []
    for f in files:
        if f.mode == READ_STREAMING:
            if f.complete:
                tail = 'read to the end of its data section'
            elif f.unreadable_bytes:
                tail = (f'read up to the first unreadable record; the last '
                        f'{f.unreadable_bytes} bytes were ignored')
            else:
                tail = 'every record was read, but the file ends without its data-end record'
            lines.append(f'  note: {Path(f.path).name}: streamed record by record, as '
                         f'{f.reason or "the indexed read was not possible"}; {tail}')
    return lines


def missing_note(missing: Sequence[str]) -> str:
    """The note on the files a ``--partial`` reading left out."""
    verb = 'is' if len(missing) == 1 else 'are'
    return (f'metadata.yaml lists {", ".join(missing)}, which {verb} missing: the other '
            'files were read (--partial)')


def _force_lines(f: ActuatorForce) -> list[str]:
    """The report's lines on the actuator force (joint_states' effort at actuator_ab)."""
    if f.min_N is None or f.max_N is None:
        head = '  actuator force F (effort of actuator_ab): none recorded'
    else:
        head = (f'  actuator force F (effort of actuator_ab, positive in compression): from '
                f'{f.min_N:.1f} N at s = {f.s_mm_at_min:.3f} mm (t = {f.t_s_at_min:.3f} s) to '
                f'{f.max_N:.1f} N at s = {f.s_mm_at_max:.3f} mm (t = {f.t_s_at_max:.3f} s), '
                f'{f.samples} messages')
    lines = [head]
    d = f.deviation
    if d is None or d.max_abs_error is None:
        lines.append(f'    against the model: not compared ({f.not_compared})')
    else:
        lines.append(f'    against the model at the recorded s, s_dot and s_ddot: largest '
                     f'|dF| {d.max_abs_error:.3e} N at t = {d.t_s:.3f} s ({d.samples} messages)')
    if f.rated_force_N is not None:
        levels = f.load_levels
        above = ('' if levels is None else
                 f": '{health.ACTUATOR_LOAD}' WARN (above it) {levels.warn_s:.3f} s")
        lines.append(f'    rated force {f.rated_force_N:g} N{above}')
    return lines


def format_analysis(analysis: Analysis) -> str:
    """The readable report of ``analyze``."""
    a = analysis
    total = sum(a.messages_per_topic.values())
    width = max(len(t) for t in a.messages_per_topic)
    lines = [f'Recording {a.source} ({read_mode(a.files)} read of {len(a.files)} file'
             f'{"s" if len(a.files) != 1 else ""})']
    if a.missing_files:
        lines.append(f'  note: {missing_note(a.missing_files)}')
    lines += _read_note(a.files)
    if a.geometry_source:
        lines.append(f'  geometry: {a.geometry_source}')
    if a.namespace:
        lines.append(f'  namespace: {a.namespace}')
    topics = len(a.messages_per_topic)
    lines.append(f'  {total} messages on {topics} topic{"s" if topics != 1 else ""}:')
    lines += [f'    {topic:<{width}}  {count:>9}' for topic, count in
              a.messages_per_topic.items()]
    lines.append(f'  time: {_utc(a.start_time_ns)} to {_utc(a.end_time_ns)}, '
                 f'{a.duration_s:.3f} s (log times {a.start_time_s:.6f} to '
                 f'{a.end_time_s:.6f} s)')
    lines.append(f'  stroke: s = {_fmt(a.s_min_mm, ".3f")} to {_fmt(a.s_max_mm, ".3f")} mm '
                 f'from {a.samples} {a.length_topic} samples, {100 * a.stroke_fraction:.1f} % '
                 f'of the configured stroke [{a.stroke_min_mm:.3f}, {a.stroke_max_mm:.3f}] mm')
    if a.samples_not_assembled:
        lines.append(f'  {a.samples_not_assembled} of the lengths are not positive finite '
                     'numbers or cannot assemble the linkage: not solved, not compared')
    lines.append('  largest deviation from the model (at t from the start):')
    if not a.joint_states_deviation and not a.joints_deviation:
        lines.append('    no joint_states nor mechanism/joints to compare')
    for topic, deviations in ((TOPIC_JOINT_STATES, a.joint_states_deviation),
                              (TOPIC_JOINTS, a.joints_deviation)):
        if not deviations:
            continue
        lines.append(f'    {topic}:')
        for name, d in deviations.items():
            if d.max_abs_error is None:
                why = ('s is the station itself: no actuator/length to compare with'
                       if name == JOINT_NAMES[0] and a.length_topic == TOPIC_JOINT_STATES
                       else 'nothing to compare')
                lines.append(f'      {name:<12} n/a ({why})')
                continue
            scale, second = (MM_PER_M, 'mm') if d.unit == 'm' else (DEG_PER_RAD, 'deg')
            lines.append(f'      {name:<12} {d.max_abs_error:.3e} {d.unit:<3} = '
                         f'{d.max_abs_error * scale:.3e} {second:<3} at t = {d.t_s:.3f} s '
                         f'({d.samples} messages)')
    gamma = a.gamma_min_deg
    verdict = 'met' if a.criterion_met else 'NOT met'
    lines.append(f'  guiding dyad: d2 from {_fmt(a.d2_min_mm, ".2f")} to '
                 f'{_fmt(a.d2_max_mm, ".2f")} mm, mu_H from {_fmt(a.mu_H_min_deg, ".1f")} to '
                 f'{_fmt(a.mu_H_max_deg, ".1f")} deg; criterion gamma_min = {gamma:g} deg '
                 f'(mu_H within [{gamma:g}, {180 - gamma:g}] deg at every sample): {verdict}')
    if a.actuator_force is not None:
        lines += _force_lines(a.actuator_force)
    if a.dyad_levels is None:
        lines.append(f"  diagnostics: no '{health.DYAD}' status recorded")
    else:
        dyad = a.dyad_levels
        lines.append(f"  diagnostics '{health.DYAD}': WARN {dyad.warn_s:.3f} s, ERROR "
                     f'{dyad.error_s:.3f} s (OK {dyad.ok_s:.3f} s, {dyad.samples} statuses)')
    if a.input_levels is not None:
        i = a.input_levels
        lines.append(f"  diagnostics '{health.INPUT}': STALE {i.stale_s:.3f} s, ERROR "
                     f'{i.error_s:.3f} s, WARN {i.warn_s:.3f} s')
    if a.fault_levels is not None:
        lines.append(f"  diagnostics '{health.FAULT_INJECTION}': a fault injected for "
                     f'{a.fault_active_s:.3f} s (none for {a.fault_levels.ok_s:.3f} s)')
    if a.dyad_levels is not None or a.input_levels is not None or a.fault_levels is not None:
        lines.append('    (each level holds from the /diagnostics message carrying it to the '
                     'next carrying that status, the last to the end of the recording)')
    c = a.decoding
    lines.append(f'  decoding: {c.bulk} payloads in bulk ({c.verified} cross-checked against '
                 f'the generic decoder), {c.generic} one by one')
    return '\n'.join(lines)


def run(args: argparse.Namespace) -> int:
    """Run ``gear-kinematics analyze``."""
    choice = choose_geometry(args.bag, args.config)
    total = recording_bytes(args.bag, partial=args.partial)
    with progress(total, 'analyze', 'B', quiet=args.json) as bar:
        analysis = analyze(args.bag, choice.geometry, namespace=args.namespace,
                           geometry_source=choice.source, partial=args.partial,
                           on_progress=bar.update, loads=choice.loads)
    if args.json:
        print(json.dumps(analysis.json_dict()))
    else:
        print(format_analysis(analysis))
    return 0


def register(sub: Any, config_help: str) -> None:
    """Add ``analyze`` to the subparsers of :func:`gear_kinematics.cli.main.build_parser`."""
    parser = sub.add_parser(
        'analyze', help='check a recording against the model (offline, no ROS needed)',
        description='Read a recording of the node (rosbag2 directory or .mcap file), or any '
        f'recording with {TOPIC_LENGTH} or {TOPIC_JOINT_STATES}: messages per topic, time span, '
        'stroke covered, largest deviation of the recorded outputs from the model at the '
        'recorded actuator lengths, the guiding-dyad summary and the time in WARN and ERROR.')
    parser.add_argument('bag', metavar='BAG', help='rosbag2 directory or .mcap file')
    parser.add_argument('--config', metavar='F', help='geometry YAML (default: the one attached '
                        'to the recording, else the packaged Table 2 landing_gear.yaml)')
    parser.add_argument('--namespace', metavar='NS', help='the gear to analyse (e.g. '
                        '/left_gear) when the recording holds several')
    parser.add_argument('--partial', action='store_true', help='when metadata.yaml lists files '
                        'that are missing, read the others (the report names the missing)')
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    parser.set_defaults(func=run)
