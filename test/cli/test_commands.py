"""The command modules of cli/: one per offline command, one pattern, the same CLI as before.

Each of analyze, compare, plot and recover lives in its own module with ``register`` and
``run``; the program lists every command, each ``--help`` exits 0, and the library modules
no longer build parsers.
"""

from __future__ import annotations

import importlib
from pathlib import Path
import subprocess
import sys

import pytest

from gear_kinematics.bag.recover import RecoveredFile, Recovery
from gear_kinematics.cli.main import build_parser, main
from gear_kinematics.cli.recover import format_recovery

COMMANDS = ('analyze', 'compare', 'plot', 'recover')


@pytest.mark.parametrize('name', COMMANDS)
def test_each_command_module_registers_and_runs(name: str) -> None:
    """cli/<command>.py has register() and run(); the parser dispatches to that run."""
    module = importlib.import_module(f'gear_kinematics.cli.{name}')
    assert callable(module.register) and callable(module.run)
    argv = {'analyze': ['analyze', 'BAG'], 'compare': ['compare', '--reference', 'F.csv'],
            'plot': ['plot', '--out', 'DIR'], 'recover': ['recover', 'DIR']}[name]
    assert build_parser().parse_args(argv).func is module.run


def test_library_modules_hold_no_parsers() -> None:
    """Parsers and formatters left the library: no add_*_parser or cmd_* remains there."""
    for name in ('gear_kinematics.offline.analyze', 'gear_kinematics.offline.compare',
                 'gear_kinematics.offline.figures', 'gear_kinematics.bag.recover'):
        module = importlib.import_module(name)
        assert not [n for n in dir(module) if n.startswith(('add_', 'cmd_'))], name


@pytest.mark.parametrize('name', ('sweep', 'dyad', *COMMANDS, 'rig'))
def test_help_of_every_command_exits_0(name: str) -> None:
    """`gear-kinematics COMMAND --help`, as before the move."""
    done = subprocess.run([sys.executable, '-m', 'gear_kinematics.cli', name, '--help'],
                          capture_output=True, text=True, timeout=120, check=False)
    assert done.returncode == 0 and done.stderr == ''
    assert done.stdout.startswith(f'usage: gear-kinematics {name}')


def test_recover_report_lines(tmp_path: Path) -> None:
    """One line per file (complete or with the discarded tail), then the metadata written."""
    recovery = Recovery(tmp_path, (
        RecoveredFile(tmp_path / 'a_0.mcap', 10, 900, 0, True, None),
        RecoveredFile(tmp_path / 'a_1.mcap', 4, 300, 77, False, tmp_path / 'a_1.mcap.orig')),
        (), 14)
    assert format_recovery(recovery).splitlines() == [
        f'{tmp_path}/a_0.mcap: 10 messages on 0 topics recovered (was complete)',
        f'{tmp_path}/a_1.mcap: 4 messages on 0 topics recovered (discarded 77 unreadable '
        'bytes at the end); original kept as a_1.mcap.orig',
        f'wrote {tmp_path}/metadata.yaml']


def test_recover_of_a_missing_directory_is_one_line(tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    """The resolver's error, printed as the CLI's one line with exit status 2."""
    assert main(['recover', str(tmp_path / 'none')]) == 2
    captured = capsys.readouterr()
    assert captured.out == ''
    assert captured.err == (f'gear-kinematics: error: {tmp_path / "none"}: no such file or '
                            'directory\n')
