"""`make run` as a new user runs it: in a terminal, ended by Ctrl-C.

The node must get the Ctrl-C alone (make reports no interrupt and ends with the node's
status, 0), and its last line must say where the recording is and how to analyse it; that
command must then work on it. A clone without the test-only Foxglove client must be able to
run it: `make -n run` plans no npm.
"""

from __future__ import annotations

import os
from pathlib import Path
import pty
import re
import select
import signal
import subprocess
import sys
import time

REPO = Path(__file__).resolve().parent.parent.parent
DEADLINE_S = 120.0


def _read_until(fd: int, pattern: str, seen: bytearray, timeout_s: float) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if re.search(pattern, seen.decode(errors='replace')):
            return True
        ready, _, _ = select.select([fd], [], [], 0.2)
        if ready:
            try:
                chunk = os.read(fd, 4096)
            except OSError:   # the child closed the terminal
                return bool(re.search(pattern, seen.decode(errors='replace')))
            if not chunk:
                break
            seen += chunk
    return bool(re.search(pattern, seen.decode(errors='replace')))


def test_make_run_in_a_terminal_ends_cleanly_on_ctrl_c(tmp_path):
    """Ctrl-C in `make run`: exit 0, no `***` line, one closing line naming the recording."""
    env = {**os.environ, 'RECORDINGS': str(tmp_path), 'FOXGLOVE_PORT': '0'}
    pid, fd = pty.fork()
    if pid == 0:   # the child: make, on the new terminal
        os.chdir(REPO)
        os.execvpe('make', ['make', '--no-print-directory', 'run'], env)
    seen = bytearray()
    try:
        assert _read_until(fd, r'recording to ', seen, DEADLINE_S), seen.decode()
        assert _read_until(fd, r'\| recorded [1-9]', seen, DEADLINE_S), seen.decode()
        os.write(fd, b'\x03')   # Ctrl-C, as typed: the terminal signals its foreground job
        _read_until(fd, r'analyze it with: .*\n', seen, DEADLINE_S)
        end = time.monotonic() + DEADLINE_S
        status = None
        while time.monotonic() < end:
            done, status = os.waitpid(pid, os.WNOHANG)
            if done:
                break
            _read_until(fd, r'\Z.', seen, 0.2)   # keep draining the terminal
        else:
            os.kill(pid, signal.SIGKILL)
            raise AssertionError(f'make run did not end: {seen.decode()}')
    finally:
        os.close(fd)
    text = re.sub(r'\x1b\[[0-9;]*m', '', seen.decode(errors='replace'))   # log colours
    assert status is not None and os.waitstatus_to_exitcode(status) == 0, text
    assert '***' not in text, text
    closing = [line for line in text.splitlines() if 'recording finished:' in line]
    assert len(closing) == 1, text
    match = re.search(r'recording finished: (\S+) \((\d+) messages, [\d.]+ s\); '
                      r'analyze it with: gear-kinematics analyze (\S+)', closing[0])
    assert match is not None, closing[0]
    assert match.group(1) == match.group(3) and int(match.group(2)) > 0
    bag = Path(match.group(1))
    assert bag.parent == tmp_path and (bag / 'metadata.yaml').exists()
    analysed = subprocess.run([sys.executable, '-m', 'gear_kinematics.cli', 'analyze', str(bag)],
                              capture_output=True, text=True, cwd=REPO, timeout=DEADLINE_S)
    assert analysed.returncode in (0, 1), analysed.stderr   # 1: a criterion not met
    assert 'joint_states' in analysed.stdout or 'messages' in analysed.stdout, analysed.stdout


def test_make_run_needs_no_npm(tmp_path):
    """Without test/js/node_modules, `make -n run` plans no npm (only the test target does)."""
    clone = tmp_path / 'clone'
    subprocess.run(['git', 'clone', '-q', '--no-hardlinks', str(REPO), str(clone)], check=True)
    for name in ('Makefile',):   # the working tree's Makefile, committed or not
        (clone / name).write_bytes((REPO / name).read_bytes())
    assert not (clone / 'test' / 'js' / 'node_modules').exists()
    def planned(target: str) -> list[list[str]]:
        """The words of each command `make -n target` would run."""
        out = subprocess.run(['make', '--no-print-directory', '-n', target], cwd=clone,
                             capture_output=True, text=True, check=True).stdout
        return [line.split() for line in out.splitlines()]

    assert not any('npm' in words for words in planned('run')), planned('run')
    assert any('npm' in words for words in planned('test'))
