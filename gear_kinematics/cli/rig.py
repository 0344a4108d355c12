"""The `gear-kinematics rig` subcommand: its options, and the run that prints the verdict."""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import random
import sys
from typing import Any

from gear_kinematics.cli.argtypes import bounded
from gear_kinematics.errors import RigError
from gear_kinematics.rig.progress import Progress
from gear_kinematics.rig.runner import (
    DEFAULT_MAX_LATENCY_MS,
    format_report,
    RigOptions,
    run_rig,
)

_POSITIVE = bounded(float, low=0.0, low_open=True)
_NON_NEGATIVE = bounded(float, low=0.0)
_PROBABILITY = bounded(float, low=0.0, high=1.0, high_open=True, what='a probability')


def register(sub: Any, config_help: str) -> None:
    """Register `gear-kinematics rig`."""
    rig = sub.add_parser(
        'rig', help='run the node end to end with a mock actuator and monitor',
        description='The node end to end in a mock test rig: a mock LVDT on actuator/length, '
        'a monitor of every output, the recording analysed. The latency runs from the '
        "system clock just before each sample's publish to the middleware's received "
        "timestamp of its joint_states answer, so the rig's own work does not enter it. "
        'It reports each phase of the run on stderr as it happens (node started, primed, '
        'the stroke, done), and the summary on stdout. Exit 0 only if every check held.')
    rig.add_argument('--duration', metavar='S', type=_POSITIVE, default=None,
                     help='run time (default: one retract-extend cycle with its holds)')
    rig.add_argument('--rate', metavar='HZ', type=_POSITIVE, default=100.0,
                     help='mock sensor rate (default 100)')
    rig.add_argument('--noise-mm', metavar='SIGMA', type=_NON_NEGATIVE, default=0.0,
                     help='Gaussian noise on the length, mm (default 0)')
    rig.add_argument('--dropout', metavar='P', type=_PROBABILITY, default=0.0,
                     help='probability per sample that a dropout starts (default 0)')
    rig.add_argument('--dropout-s', metavar='S', type=_POSITIVE, default=0.8,
                     help='length of a dropout, s (default 0.8, beyond the 0.5 s timeout)')
    rig.add_argument('--hold-s', metavar='S', type=_NON_NEGATIVE, default=1.0,
                     help='hold at each end of the stroke, s (default 1)')
    rig.add_argument('--max-latency-ms', metavar='MS', type=_POSITIVE,
                     default=DEFAULT_MAX_LATENCY_MS,
                     help=f'p99 latency bound (default {DEFAULT_MAX_LATENCY_MS:g} ms)')
    rig.add_argument('--record', metavar='DIR',
                     help='recording directory (default recordings/rig-<timestamp>)')
    rig.add_argument('--config', metavar='F', help=config_help)
    rig.add_argument('--seed', type=int, default=None, help='seed of the noise and dropouts')
    rig.add_argument('--keep-domain', action='store_true',
                     help='use the current ROS_DOMAIN_ID instead of a private random one')
    rig.add_argument('--json', action='store_true', help='print the summary as JSON')
    rig.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the rig; exit 0 if every check held, 1 if one failed."""
    if args.record and Path(args.record).exists() and any(Path(args.record).iterdir()):
        raise RigError(f'--record {args.record}: directory exists and is not empty')
    if not args.keep_domain:
        # A private domain on this host: the rig neither disturbs nor hears another graph.
        os.environ['ROS_DOMAIN_ID'] = str(random.SystemRandom().randint(1, 101))
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    options = RigOptions(duration_s=args.duration, rate_hz=args.rate, noise_mm=args.noise_mm,
                         dropout=args.dropout, dropout_s=args.dropout_s, hold_s=args.hold_s,
                         max_latency_ms=args.max_latency_ms, record=args.record,
                         config=args.config, seed=args.seed)
    # Progress on stderr, always: stdout holds the summary only (with --json, one object).
    report = run_rig(options, Progress(sys.stderr))
    if args.json:
        print(json.dumps(report.json_dict()))
    else:
        print(format_report(report))
    return 0 if report.passed else 1
