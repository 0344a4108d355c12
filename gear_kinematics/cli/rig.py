"""The `gear-kinematics rig` subcommand: its options, and the run that prints the verdict.

Two runs: the fixed retract-and-extend cycle against the mock LVDT (:mod:`..rig.runner`), or,
with ``--scenario``, scripted scenarios (:mod:`..rig.scenario`), judged one testcase per
expectation and written as JUnit XML with ``--junit``.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import random
import sys
from typing import Any

from gear_kinematics.cli.argtypes import bounded
from gear_kinematics.errors import RigError, UsageError
from gear_kinematics.rig.progress import Progress
from gear_kinematics.rig.runner import (
    DEFAULT_MAX_LATENCY_MS,
    format_report,
    RigOptions,
    run_rig,
)
from gear_kinematics.rig.scenario import MAX_SPEED

_POSITIVE = bounded(float, low=0.0, low_open=True)
_NON_NEGATIVE = bounded(float, low=0.0)
_PROBABILITY = bounded(float, low=0.0, high=1.0, high_open=True, what='a probability')
#: The options of the fixed cycle: a scenario file says what it runs instead.
_CYCLE_OPTIONS = ('duration', 'rate', 'noise_mm', 'dropout', 'dropout_s', 'hold_s',
                  'max_latency_ms', 'config', 'seed')


def register(sub: Any, config_help: str) -> None:
    """Register `gear-kinematics rig`."""
    rig = sub.add_parser(
        'rig', help='run the node end to end with a mock actuator and monitor',
        description='The node end to end in a mock test rig: a mock LVDT on actuator/length, '
        'a monitor of every output, the recording analysed. The latency runs from the '
        "system clock just before each sample's publish to the middleware's received "
        "timestamp of its joint_states answer, so the rig's own work does not enter it. "
        'It reports each phase of the run on stderr as it happens (node started, primed, '
        'the stroke, done), and the summary on stdout. Exit 0 only if every check held. '
        'With --scenario it plays scripted scenarios instead and judges their expectations: '
        'exit 0 if every one held, 1 if one failed, 2 for a bad scenario file.')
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
    rig.add_argument('--scenario', metavar='PATH',
                     help='play a scenario file, or every *.yaml of a directory in name '
                     'order, each against a node of its own, and judge its expectations')
    rig.add_argument('--junit', metavar='FILE.xml',
                     help='with --scenario: write the verdicts as JUnit XML (a testsuite per '
                     'scenario, a testcase per expect step)')
    rig.add_argument('--speed', metavar='X', default=None,
                     type=bounded(float, low=0.0, high=MAX_SPEED, low_open=True),
                     help="with --scenario: run the node on sim time X times faster than real "
                     "time, the rig driving /clock (default: the file's speed, else 1)")
    rig.set_defaults(func=run, cycle_defaults={dest: rig.get_default(dest)
                                               for dest in _CYCLE_OPTIONS})


def run(args: argparse.Namespace) -> int:
    """Run the rig; exit 0 if every check held, 1 if one failed."""
    if args.scenario is None:
        for flag, value in (('--junit', args.junit), ('--speed', args.speed)):
            if value is not None:
                raise UsageError(f'rig: {flag} goes with --scenario')
    else:
        for dest, default in args.cycle_defaults.items():
            if getattr(args, dest) != default:
                raise UsageError(f'rig: --{dest.replace("_", "-")}: not with --scenario (the '
                                 'scenario file says what it runs)')
        # Every file is parsed before any node starts: a bad one exits 2 at once.
        from gear_kinematics.rig.scenario import load_scenarios
        scenarios = load_scenarios(args.scenario)
    if args.record and Path(args.record).exists() and any(Path(args.record).iterdir()):
        raise RigError(f'--record {args.record}: directory exists and is not empty')
    if not args.keep_domain:
        # A private domain on this host: the rig neither disturbs nor hears another graph.
        os.environ['ROS_DOMAIN_ID'] = str(random.SystemRandom().randint(1, 101))
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    if args.scenario is not None:
        return _run_scenarios(args, scenarios)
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


def _run_scenarios(args: argparse.Namespace, scenarios: list[Any]) -> int:
    """Play each scenario in turn; the JUnit file, then the summary; exit 0 or 1."""
    from gear_kinematics.rig.scenario_runner import run_scenario
    from gear_kinematics.rig.scenario_verdicts import format_results, write_junit
    progress = Progress(sys.stderr)
    results = []
    try:
        for scenario in scenarios:
            speed = args.speed or scenario.speed or 1.0
            record = None if not args.record else str(Path(args.record) / scenario.path.stem)
            results.append(run_scenario(scenario, speed=speed, record_dir=record,
                                        progress=progress))
    finally:
        progress.close()
    if args.junit:
        write_junit(results, args.junit)
    passed = all(result.passed for result in results)
    if args.json:
        print(json.dumps({'passed': passed,
                          'scenarios': [result.json_dict() for result in results]}))
    else:
        print(format_results(results))
    return 0 if passed else 1
