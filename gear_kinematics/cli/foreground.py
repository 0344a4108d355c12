"""Run a command as the terminal's foreground job: ``python -m gear_kinematics.cli.foreground``.

``make run`` starts the node through this, so that Ctrl-C reaches the node alone: the node
finishes its recording, prints where it is and exits 0, and make, which never sees the
signal, reports no interrupt. The command runs in a process group of its own that is made
the terminal's foreground group (what a shell's job control does), and the terminal is
handed back when it exits. Off a terminal the command just runs. The exit code is the
command's.

    python -m gear_kinematics.cli.foreground COMMAND [ARG ...]
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys


def run_in_foreground(command: list[str]) -> int:
    """Run ``command`` as the terminal's foreground process group; its exit code."""
    try:
        terminal = os.open('/dev/tty', os.O_RDWR)
    except OSError:  # no controlling terminal (piped, CI): nothing to hand over
        return subprocess.call(command)
    # Taking the terminal back from a background group would stop this process (SIGTTOU).
    signal.signal(signal.SIGTTOU, signal.SIG_IGN)
    previous = os.tcgetpgrp(terminal)
    try:
        child = subprocess.Popen(command, process_group=0)
        with contextlib.suppress(OSError):   # it may have exited already
            os.tcsetpgrp(terminal, child.pid)
        while True:
            try:
                code = child.wait()
                return 128 - code if code < 0 else code   # killed by a signal: as a shell
            except KeyboardInterrupt:   # only if this process got the signal too
                continue
    finally:
        with contextlib.suppress(OSError):
            os.tcsetpgrp(terminal, previous)
        os.close(terminal)


def main(argv: list[str] | None = None) -> int:
    """The command line: the command to run and its arguments."""
    command = sys.argv[1:] if argv is None else argv
    if not command:
        print('usage: python -m gear_kinematics.cli.foreground COMMAND [ARG ...]',
              file=sys.stderr)
        return 2
    return run_in_foreground(command)


if __name__ == '__main__':
    sys.exit(main())
