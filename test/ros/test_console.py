"""The terminal status line: its content, how it is printed, and when the node prints it.

On a terminal the line is rewritten in place and one line is kept per gear position; on a
pipe each refresh is a plain line.

The node tests run `python -m gear_kinematics.ros.node` with its stdout on a pseudo-terminal
(the `pty` module) and on a pipe: the line appears on the terminal only.
"""

from __future__ import annotations

from collections.abc import Callable
import fcntl
import io
import os
import pty
import re
import select
import struct
import subprocess
import sys
import termios
import threading
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
import pytest
from ros_harness import probe, REPO

import gear_kinematics as gk
from gear_kinematics.ros import diagnostics as health
from gear_kinematics.ros.console import StatusLine, wanted

GEOMETRY = gk.load_geometry()
DEADLINE_S = 60.0
# The node's line: mode, rate, s, gear position, mu_H, dyad and input levels, recording.
LINE = re.compile(r'gear_kinematics: (generate|subscribe|command) \| '
                  r'(publish|input) [0-9.]+ Hz \| '
                  r's ([0-9.]+|--) mm \| (DOWN|IN_TRANSIT|UP|FAULT|--) \| '
                  r'mu_H ([0-9.]+|--) deg \| dyad (OK|WARN|ERROR|STALE|--) \| '
                  r'input (OK|WARN|ERROR|STALE|--) \| (not recording|recorded [0-9]+ msgs)')
CLEAR = '\x1b[K'  # erase to the end of the line


class _Lines(io.StringIO):
    """A stream that says when a line was written."""

    def __init__(self) -> None:
        super().__init__()
        self.written = threading.Event()

    def write(self, text: str) -> int:
        n = super().write(text)
        self.written.set()
        return n


class _Terminal(_Lines):
    """A stream that says it is a terminal (no file descriptor, so no known width)."""

    def isatty(self) -> bool:
        return True


LIMITS = health.limits(GEOMETRY)


def _status_line(**kwargs: Any) -> StatusLine:
    return StatusLine(limits=LIMITS, stream=io.StringIO(), period_s=3600.0, **kwargs)


def _line_after(status: StatusLine, count: int, sample: tuple[float, float, float, str],
                start_s: float, end_s: float) -> str:
    """The line at ``end_s`` after ``count`` equal samples since a line at ``start_s``."""
    try:
        status.line(now_s=start_s)
        for _ in range(count):
            status.sample(*sample)
        return status.line(now_s=end_s)
    finally:
        status.close()


def test_line_shows_every_field():
    """Rate from the samples over the window; s, mu_H, gear position, levels and the count.

    d2 = 300 mm is inside both dead centres of the Table 2 dyad (5.00 and 375.00 mm) and
    mu_H = 71.25 deg inside the gamma_min band [35, 145] deg (Section 3.4): dyad OK.
    """
    line = _line_after(_status_line(mode='generate', recorded=lambda: 1234), 250,
                       (512.3456, 300.0, 71.25, 'IN_TRANSIT'), 100.0, 102.5)
    assert line == ('gear_kinematics: generate | publish 100.0 Hz | s 512.346 mm | IN_TRANSIT '
                    '| mu_H 71.2 deg | dyad OK | input OK | recorded 1234 msgs')
    assert LINE.fullmatch(line)


@pytest.mark.parametrize(('mode', 'label'), [
    ('generate', 'publish'), ('command', 'publish'), ('subscribe', 'input')])
def test_rate_is_the_publish_rate_unless_the_node_subscribes(mode: str, label: str) -> None:
    """Generate and command modes sample the node's own actuator; subscribe has an input."""
    line = _line_after(_status_line(mode=mode), 40, (500.0, 300.0, 90.0, 'IN_TRANSIT'),
                       10.0, 12.0)
    assert line.startswith(f'gear_kinematics: {mode} | {label} 20.0 Hz | s 500.000 mm |')
    assert LINE.fullmatch(line)


def test_levels_from_the_geometry():
    """Levels worked out from the geometry's limits.

    At wheel-down (s0 = 443.593 mm, t = 0) mu_H = 163.9 deg > 145: dyad WARN (Section 3.4);
    beyond the stroke end the input is WARN; at the stretch dead centre the dyad is ERROR.
    """
    status = _status_line(mode='subscribe')
    try:
        status.sample(GEOMETRY.s0_mm, 371.30, 163.9, 'DOWN')
        assert 'dyad WARN | input OK' in status.line()
        status.sample(GEOMETRY.s_end_mm + 1.0, 300.0, 90.0, 'UP')
        assert 'dyad OK | input WARN' in status.line()
        status.sample(GEOMETRY.s0_mm, GEOMETRY.GH_mm + GEOMETRY.HI_mm, 179.9, 'DOWN')
        assert 'dyad ERROR' in status.line()
    finally:
        status.close()


def test_statuses_between_samples_hold_until_the_next_sample():
    """Stale input: STALE and FAULT, input rate 0; the next valid sample clears them."""
    status = _status_line(mode='subscribe')
    try:
        status.set_status(health.stale_input_status(GEOMETRY, None, 0.5))
        line = status.line()
        assert line == ('gear_kinematics: subscribe | input 0.0 Hz | s -- mm | FAULT | '
                        'mu_H -- deg | dyad -- | input STALE | not recording')
        status.sample(500.0, 300.0, 90.0, 'IN_TRANSIT')
        assert 'IN_TRANSIT | mu_H 90.0 deg | dyad OK | input OK' in status.line()
        status.set_status(health.input_status(GEOMETRY, 500.0, rejected='bad'))
        assert '| FAULT |' in status.line() and 'input ERROR' in status.line()
    finally:
        status.close()


def test_prints_on_its_own_thread_until_closed():
    """The thread writes whole lines to the stream; after close() it writes no more."""
    stream = _Lines()
    status = StatusLine(mode='generate', limits=LIMITS, stream=stream, period_s=0.01)
    status.sample(443.593, 371.30, 163.9, 'DOWN')  # Section 3.4: mu_H at t = 0
    assert stream.written.wait(DEADLINE_S)
    status.close()
    text = stream.getvalue()
    status_lines = text.splitlines()
    assert text.endswith('\n') and status_lines
    assert all(LINE.fullmatch(line) for line in status_lines), text
    assert 's 443.593 mm' in status_lines[-1] and 'mu_H 163.9 deg' in status_lines[-1]
    assert stream.getvalue() == text


def _refreshed(stream: io.StringIO, positions: list[str]) -> str:
    """What one refresh per entry of ``positions`` (a sample at that position) writes."""
    status = StatusLine(mode='generate', limits=LIMITS, stream=stream, period_s=3600.0)
    try:
        for position in positions:
            status.sample(500.0, 300.0, 90.0, position)
            status._refresh()
    finally:
        status.close()
    return stream.getvalue()


def test_terminal_line_is_rewritten_in_place():
    """Same position: each refresh is CR, the line, erase to end of line; no newline between."""
    text = _refreshed(_Terminal(), ['DOWN'] * 3)
    body, end = text[:-1], text[-1]
    assert end == '\n' and '\n' not in body  # the newline is close()'s
    refreshes = body.split('\r')
    assert refreshes[0] == '' and len(refreshes) == 4, text
    assert all(r.endswith(CLEAR) and LINE.fullmatch(r[:-len(CLEAR)]) for r in refreshes[1:])


def test_terminal_keeps_one_line_per_position_change():
    """DOWN, DOWN, IN_TRANSIT, UP: the last DOWN and IN_TRANSIT lines are kept, UP is open."""
    text = _refreshed(_Terminal(), ['DOWN', 'DOWN', 'IN_TRANSIT', 'IN_TRANSIT', 'UP'])
    kept = text.split('\n')
    assert len(kept) == 4 and kept[-1] == '', text  # 2 kept, the UP line, close()'s newline
    shown = [LINE.fullmatch(line.rsplit('\r', 1)[-1].removesuffix(CLEAR)) for line in kept[:-1]]
    assert [m and m[4] for m in shown] == ['DOWN', 'IN_TRANSIT', 'UP'], text
    assert kept[0].count('\r') == 2 and kept[1].count('\r') == 2 and kept[2].count('\r') == 1


def test_piped_lines_are_plain():
    """Not a terminal: one plain line per refresh, no carriage return or escape codes."""
    text = _refreshed(io.StringIO(), ['DOWN', 'DOWN', 'IN_TRANSIT'])
    assert '\r' not in text and '\x1b' not in text
    lines = text.split('\n')
    assert len(lines) == 4 and lines[-1] == '' and all(LINE.fullmatch(x) for x in lines[:-1])


def test_close_ends_the_in_place_line():
    """The printing thread writes in place; close() ends with one newline, only when needed."""
    stream = _Terminal()
    status = StatusLine(mode='generate', limits=LIMITS, stream=stream, period_s=0.01)
    status.sample(443.593, 371.30, 163.9, 'DOWN')
    assert stream.written.wait(DEADLINE_S)
    status.close()
    text = stream.getvalue()
    assert text.startswith('\r') and text.endswith(CLEAR + '\n') and text.count('\n') == 1
    status.close()
    assert stream.getvalue() == text  # a second close() adds nothing
    quiet = _Terminal()
    StatusLine(mode='generate', limits=LIMITS, stream=quiet, period_s=3600.0).close()
    assert quiet.getvalue() == ''  # nothing written in place, nothing to end


def test_terminal_line_is_cut_to_the_width():
    """On a 40-column pseudo-terminal the line is cut to 39 columns, so it never wraps."""
    controller, terminal = pty.openpty()
    fcntl.ioctl(terminal, termios.TIOCSWINSZ, struct.pack('HHHH', 24, 40, 0, 0))
    stream = open(terminal, 'w', closefd=True)
    try:
        status = StatusLine(mode='generate', limits=LIMITS, stream=stream, period_s=3600.0)
        status._refresh()
        status.close()
        text = _read_until(controller, re.compile('\n'), DEADLINE_S)
    finally:
        stream.close()
        os.close(controller)
    full = StatusLine(mode='generate', limits=LIMITS, stream=io.StringIO(), period_s=3600.0)
    full.close()
    assert text in ('\r' + full.line()[:39] + CLEAR + '\r\n',  # the terminal's ONLCR
                    '\r' + full.line()[:39] + CLEAR + '\n')


def test_console_status_values():
    """'auto' (the default) follows the stream; true and false say so; anything else fails."""
    assert wanted('auto', _Terminal()) is True
    assert wanted('auto', io.StringIO()) is False
    assert wanted(True, io.StringIO()) is True and wanted(False, _Terminal()) is False
    for bad in ('yes', 1, None):
        with pytest.raises(ValueError, match='true, false or'):
            wanted(bad, io.StringIO())


def _node_args(*params: str) -> list[str]:
    args = [sys.executable, '-m', 'gear_kinematics.ros.node', '--ros-args']
    for param in params:
        args += ['-p', param]
    return args


def _read_until(fd: int, pattern: re.Pattern[str], timeout_s: float) -> str:
    """Read a file descriptor until ``pattern`` shows up in what was read (or the deadline)."""
    seen = b''
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        ready, _, _ = select.select([fd], [], [], 0.1)
        if not ready:
            continue
        try:
            chunk = os.read(fd, 4096)
        except OSError:  # the pty closes with EIO when the child exits
            break
        if not chunk:
            break
        seen += chunk
        if pattern.search(seen.decode(errors='replace')):
            break
    return seen.decode(errors='replace')


def _diagnostics_span(p: Any, seconds: float) -> Callable[[], bool]:
    """Whether the node's /diagnostics (1 Hz) received so far span ``seconds`` of its clock."""
    received = p.subscribe(DiagnosticArray, '/diagnostics')

    def spanned() -> bool:
        stamps = [m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for _, m in received]
        return len(stamps) >= 2 and max(stamps) - min(stamps) >= seconds
    return spanned


def test_node_prints_status_on_a_terminal(tmp_path):
    """On a pseudo-terminal the node prints a status line about once a second (the default).

    It waits for a line with a non-zero recorded count (the recorder reports at 1 Hz), then
    for a second line.
    """
    controller, terminal = pty.openpty()
    node = subprocess.Popen(_node_args('hold_s:=0.2', f'record_path:={tmp_path / "rec"}'),
                            cwd=REPO, stdout=terminal, stderr=subprocess.PIPE,
                            stdin=subprocess.DEVNULL)
    os.close(terminal)
    try:
        text = _read_until(controller, re.compile(r'recorded [1-9][0-9]* msgs'), DEADLINE_S)
        text += _read_until(controller, LINE, DEADLINE_S)
    finally:
        node.terminate()
        _, err = node.communicate(timeout=30)
        os.close(controller)
    assert node.returncode == 0, err.decode()
    assert '\r' in text and CLEAR in text  # rewritten in place
    lines = [line.strip() for line in text.replace(CLEAR, '').splitlines() if line.strip()]
    assert len(lines) >= 2, text
    assert all(LINE.fullmatch(line) for line in lines), lines
    assert lines[-1].startswith('gear_kinematics: generate | publish ')
    assert re.search(r'recorded [1-9][0-9]* msgs', text)
    assert LINE.search(err.decode()) is None  # the line goes to stdout, the log to stderr


@pytest.mark.parametrize('stdout_kind, params', [
    ('pipe', ()),                                    # default: off, stdout is not a TTY
    ('pty', ('console_status:=false',)),             # switched off on a terminal
])
def test_node_quiet_without_terminal_or_when_off(tmp_path, stdout_kind, params):
    """No status line, only the log, on a pipe or with console_status:=false.

    The node runs until its 1 Hz diagnostics span 2.5 s of its clock, longer than two status
    periods, so a status line would have been printed by then.
    """
    with probe() as p:
        spanned = _diagnostics_span(p, 2.5)
        if stdout_kind == 'pty':
            controller, terminal = pty.openpty()
            stdout: Any = terminal
        else:
            stdout = subprocess.PIPE
        node = subprocess.Popen(_node_args('hold_s:=0.2', *params), cwd=REPO, stdout=stdout,
                                stderr=subprocess.PIPE, stdin=subprocess.DEVNULL)
        if stdout_kind == 'pty':
            os.close(terminal)
        try:
            assert p.spin_until(spanned, DEADLINE_S)
        finally:
            node.terminate()
            out, err = node.communicate(timeout=30)
    if stdout_kind == 'pty':
        out = _read_until(controller, LINE, 0.5).encode()
        os.close(controller)
    assert node.returncode == 0, err.decode()
    assert out.strip() == b'', out
    log = err.decode()
    assert 'generate mode, geometry' in log  # its log is there
    assert LINE.search(log) is None


def test_bad_console_status_is_a_start_error(tmp_path):
    """console_status neither true, false nor auto: one line naming it, exit status 2."""
    result = subprocess.run(_node_args('console_status:=maybe'), cwd=REPO, capture_output=True,
                            text=True, timeout=DEADLINE_S)
    assert result.returncode == 2
    lines = (result.stdout + result.stderr).strip().splitlines()
    assert len(lines) == 1 and 'console_status' in lines[0], lines
