"""`gear-kinematics recover DIR [--no-backup]`: re-index a recording cut short by a crash."""

from __future__ import annotations

import argparse
from typing import Any

from gear_kinematics.bag.metadata import METADATA_FILE
from gear_kinematics.bag.recover import recover, Recovery


def format_recovery(recovery: Recovery) -> str:
    """One line per file recovered, then the metadata file written."""
    lines = []
    for f in recovery.files:
        state = ('was complete' if f.was_complete else
                 f'discarded {f.discarded_bytes} unreadable bytes at the end')
        kept = f'; original kept as {f.backup.name}' if f.backup else ''
        lines.append(f'{f.path}: {f.message_count} messages on {len(recovery.topics)} topics '
                     f'recovered ({state}){kept}')
    lines.append(f'wrote {recovery.directory / METADATA_FILE}')
    return '\n'.join(lines)


def run(args: argparse.Namespace) -> int:
    """Run ``gear-kinematics recover``; a directory that is no bag raises BagError."""
    print(format_recovery(recover(args.directory, keep_original=not args.no_backup)))
    return 0


def register(sub: Any, config_help: str) -> None:
    """Add ``recover`` to the subparsers of :func:`gear_kinematics.cli.main.build_parser`."""
    parser = sub.add_parser(
        'recover', help='rebuild a complete, indexed bag from a truncated recording',
        description='Rewrite the .mcap of a rosbag2 directory from every record that is '
        'still readable (after a kill or a power loss) as a complete, indexed file, and '
        'write its metadata.yaml.')
    parser.add_argument('directory', metavar='DIR', help='the bag directory')
    parser.add_argument('--no-backup', action='store_true',
                        help='do not keep the original file as <name>.mcap.orig')
    parser.set_defaults(func=run)
