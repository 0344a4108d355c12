"""The streamed `sweep` and the progress bar of long commands (`sweep`, `tolerance`).

`gear-kinematics sweep` writes the Section 3.1 table block by block: its CSV equals, byte for
byte, the whole stroke solved at once by :func:`gear_kinematics.solve` and formatted as the
documented CSV, and its peak memory does not grow with the number of stations. On a
terminal, `sweep` of more than 10^5 stations and `tolerance` draw a progress bar on stderr
(percentage, rate, time left); piped, or with ``--json``, they write no carriage return and
stdout is exactly the table or report.

The console script runs as a user runs it, with stderr on a pseudo-terminal (the `pty`
module) or on a pipe.
"""

from __future__ import annotations

import fcntl
import io
import os
from pathlib import Path
import pty
import re
import select
import struct
import subprocess
import sys
import termios
import time

import numpy as np
import pytest

import gear_kinematics as gk
from gear_kinematics.cli.progress import progress
from gear_kinematics.cli.tolerance import format_tolerance_report
from gear_kinematics.model.config import (
    default_config_path,
    load_config,
    TOLERANCES_CONFIG_NAME,
)
from gear_kinematics.model.kinematics import unwrap_deg
from gear_kinematics.model.sweep import _StreamedUnwrap, stroke_sweep, stroke_sweep_blocks
from gear_kinematics.model.tolerance import tolerance_analysis
from gear_kinematics.model.topology import ANGLES, MOBILE_JOINTS

CLI = Path(sys.executable).with_name('gear-kinematics')
TABLE2 = gk.load_geometry()
DEADLINE_S = 600.0              # the slowest run here is seconds alone; the machine is shared
MIB = 1 << 20
PERCENT = re.compile(r'(\d+)%\|')


def reference_csv(stations: int) -> str:
    """Section 3.1 as documented: every station solved at once, written by numpy.savetxt.

    Columns: t_s, s_mm, s_dot_mm_s, s_ddot_mm_s2; per mobile joint x, y, vx, vy, ax, ay; the
    angles unwrapped along the stroke; d2, mu_H, mu_B; '%.6f', comma separated.
    """
    t_s = np.linspace(0.0, TABLE2.stroke_time_s, stations)
    sol = gk.solve(TABLE2, TABLE2.s0_mm + TABLE2.rate_mm_s * t_s, TABLE2.rate_mm_s, 0.0)
    header = ['t_s', 's_mm', 's_dot_mm_s', 's_ddot_mm_s2']
    cols = [t_s, sol.s_mm, np.full(stations, TABLE2.rate_mm_s), np.zeros(stations)]
    for p in MOBILE_JOINTS:
        header += [f'{p}_{q}' for q in ('x_mm', 'y_mm', 'vx_mm_s', 'vy_mm_s', 'ax_mm_s2',
                                        'ay_mm_s2')]
        for arrays in (sol.position, sol.velocity, sol.acceleration):
            cols += [arrays[p][:, 0], arrays[p][:, 1]]
    header += [f'{a}_deg' for a in ANGLES]
    cols += [np.unwrap(sol.angle_deg[a], period=360.0) for a in ANGLES]
    header += ['d2_mm', 'mu_H_deg', 'mu_B_deg']
    cols += [sol.d2_mm, sol.mu_H_deg, sol.mu_B_deg]
    out = io.StringIO()
    np.savetxt(out, np.column_stack(cols), fmt='%.6f', delimiter=',', header=','.join(header),
               comments='')
    return out.getvalue()


def terminal_pair() -> tuple[int, int]:
    """A pseudo-terminal of 24 x 80 (a new one has no size): its controller and terminal."""
    controller, terminal = pty.openpty()
    fcntl.ioctl(terminal, termios.TIOCSWINSZ, struct.pack('HHHH', 24, 80, 0, 0))
    return controller, terminal


def on_terminal(*args: str, stdout: int = subprocess.DEVNULL) -> tuple[int, str]:
    """Run the console script with stderr on an 80-column pseudo-terminal: (exit code, text).

    The terminal is read while the command runs, so its output never blocks the command.
    """
    controller, terminal = terminal_pair()
    try:
        proc = subprocess.Popen([str(CLI), *args], stdin=subprocess.DEVNULL, stdout=stdout,
                                stderr=terminal)
    finally:
        os.close(terminal)
    chunks: list[bytes] = []
    deadline = time.monotonic() + DEADLINE_S
    try:
        while time.monotonic() < deadline:
            ready, _, _ = select.select([controller], [], [], 1.0)
            if not ready:
                continue
            try:
                data = os.read(controller, 65536)
            except OSError:          # EIO: the command has exited and closed the terminal
                break
            if not data:
                break
            chunks.append(data)
        code = proc.wait(timeout=max(1.0, deadline - time.monotonic()))
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        os.close(controller)
    return code, b''.join(chunks).decode('utf-8', 'replace')


def piped(*args: str) -> subprocess.CompletedProcess[str]:
    """Run the console script with stdout and stderr on pipes, as in ``cmd | tee``."""
    return subprocess.run([str(CLI), *args], capture_output=True, text=True, check=False,
                          timeout=DEADLINE_S)


def assert_bar(text: str, unit: str) -> None:
    """A tqdm bar that moved: several percentages going up, a rate in ``unit``/s, time left."""
    shown = [int(p) for p in PERCENT.findall(text)]
    assert len(set(shown)) >= 3, text
    assert shown == sorted(shown), shown
    assert '\r' in text                              # redrawn in place
    assert re.search(rf'{unit}/s|s/{unit}', text), text          # tqdm: the faster of the two
    assert re.search(r'\[\d\d:\d\d<\d\d:\d\d', text), text      # elapsed < time left


# --- the streamed table ------------------------------------------------------------------------

def test_sweep_csv_of_1e5_stations_is_the_stroke_solved_at_once():
    """Section 3.1: the CSV of 10^5 stations (four blocks) is, byte for byte, one solve."""
    done = piped('sweep', '--stations', '100000')
    assert done.returncode == 0 and done.stderr == ''
    assert done.stdout == reference_csv(100_000)


@pytest.mark.parametrize('stations,block', [(500, 1), (500, 7), (501, 250), (2, 1),
                                            (3, 2), (4097, 4096)])
def test_blocks_stack_to_the_whole_table(stations, block):
    """Section 3.1: the blocks, whatever their size, stack to the whole table bit for bit."""
    blocks = list(stroke_sweep_blocks(TABLE2, stations, block))
    assert all(b.shape[0] <= block for b in blocks)
    assert np.vstack(blocks).tobytes() == stroke_sweep(TABLE2, stations).table().tobytes()


def test_unwrap_carries_across_blocks():
    """Angles unwrapped block by block equal one unwrap, half turns and big jumps included."""
    rng = np.random.default_rng(7)
    angles = np.cumsum(rng.uniform(-400.0, 400.0, size=(3, 3000)), axis=1)
    angles[0, 100] = angles[0, 99] + 180.0              # exactly half a turn, both senses
    angles[1, 200] = angles[1, 199] - 180.0
    angles[2, 300:] = np.mod(angles[2, 300:], 360.0) - 180.0
    for block in (1, 2, 999, 3000):
        unwrap = _StreamedUnwrap()
        got = np.hstack([unwrap(angles[:, i:i + block]) for i in range(0, 3000, block)])
        assert got.tobytes() == unwrap_deg(angles, axis=1).tobytes(), block


# Runs a command and prints the peak resident memory of it (KiB on Linux). A child's peak
# starts at its parent's size when forked, even across exec: a small parent keeps that out.
PEAK_RSS = """
import resource, subprocess, sys
done = subprocess.run(sys.argv[1:], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL)
print(done.returncode, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)
"""


def test_sweep_memory_does_not_grow_with_the_stations():
    """10^6 stations (about 740 MB of CSV) run under 400 MiB of peak resident memory.

    The whole table alone would be 560 MB of floats. The peak is the kernel's count for the
    command (getrusage of the child), not a time.
    """
    done = subprocess.run([sys.executable, '-c', PEAK_RSS, str(CLI), 'sweep', '--stations',
                           '1000000'], capture_output=True, text=True, check=False,
                          timeout=DEADLINE_S)
    assert done.returncode == 0 and done.stderr == '', done.stderr
    code, peak_kib = (int(v) for v in done.stdout.split())
    assert code == 0
    assert peak_kib * 1024 / MIB <= 400.0, f'peak RSS {peak_kib / 1024:.0f} MiB'


def test_sweep_out_leaves_no_file_when_it_cannot_finish(tmp_path):
    """A failed `sweep --out F` leaves neither F nor its temporary file: one line, exit 2."""
    missing = tmp_path / 'no' / 'such' / 'dir' / 'sweep.csv'
    done = piped('sweep', '--out', str(missing))
    assert done.returncode == 2 and done.stdout == ''
    assert done.stderr.startswith('gear-kinematics: error: cannot write ')
    assert done.stderr.count('\n') == 1
    out = tmp_path / 'sweep.csv'
    assert piped('sweep', '--stations', '300000', '--out', str(out)).returncode == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ['sweep.csv']


# --- progress ----------------------------------------------------------------------------------

def test_sweep_shows_progress_on_a_terminal():
    """`sweep --stations 300000 > F` on a terminal: an updating percentage on stderr."""
    code, text = on_terminal('sweep', '--stations', '300000')
    assert code == 0
    assert_bar(text, 'station')


def test_short_sweep_shows_no_progress():
    """At 10^5 stations or fewer the sweep is quick: no bar, even on a terminal."""
    code, text = on_terminal('sweep', '--stations', '100000')
    assert code == 0 and text == ''


def test_sweep_through_a_pipe_has_no_progress_and_the_same_table(tmp_path):
    """Piped, `sweep --stations 300000` writes no carriage return; stdout is the table."""
    done = piped('sweep', '--stations', '300000')
    assert done.returncode == 0
    assert done.stderr == '' and '\r' not in done.stdout
    assert done.stdout == reference_csv(300_000)
    out = tmp_path / 'sweep.csv'
    to_file = piped('sweep', '--stations', '300000', '--out', str(out))
    assert to_file.stdout == '' and '\r' not in to_file.stderr
    assert to_file.stderr == f'wrote 300000 stations to {out}\n'
    assert out.read_text() == done.stdout


def test_tolerance_shows_progress_on_a_terminal_and_its_report_unchanged():
    """`tolerance` counts its sampled geometries on the terminal; stdout is the report."""
    read, write = os.pipe()
    with os.fdopen(read, 'rb') as stdout:
        try:
            code, text = on_terminal('tolerance', '--samples', '3000', stdout=write)
        finally:
            os.close(write)
        report = stdout.read().decode()
    assert code == 0
    assert_bar(text, 'geometry')
    config = load_config(default_config_path(TOLERANCES_CONFIG_NAME))
    assert config.tolerances is not None
    analysis = tolerance_analysis(config.geometry, config.tolerances, samples=3000, seed=0,
                                  stations=500)
    assert report == format_tolerance_report(analysis, TOLERANCES_CONFIG_NAME) + '\n'


def test_tolerance_json_and_pipe_show_no_progress():
    """With --json on a terminal, or piped, `tolerance` writes nothing on stderr."""
    code, text = on_terminal('tolerance', '--samples', '3000', '--json')
    assert code == 0 and text == ''
    done = piped('tolerance', '--samples', '3000')
    assert done.returncode == 0 and done.stderr == '' and '\r' not in done.stdout


def test_progress_helper_draws_only_on_a_terminal():
    """progress(): nothing on a non-terminal stream nor when quiet; on a terminal, a bar.

    The bar starts at 0 % with its rate in the unit, and is erased when the block ends.
    """
    quiet = io.StringIO()
    with progress(10, 'work', 'item', stream=quiet) as bar:
        bar.update(4)
        bar.update(6)
        assert not bar.shown
    assert quiet.getvalue() == ''
    controller, terminal = terminal_pair()
    stream = open(terminal, 'w', closefd=True)      # noqa: SIM115 - closed below
    try:
        with progress(10, 'work', 'item', stream=stream, quiet=True) as bar:
            bar.update(10)
            assert not bar.shown
        with progress(10, 'work', 'item', stream=stream) as bar:
            assert bar.shown
            bar.update(10)
        stream.flush()
        text = b''
        while select.select([controller], [], [], 1.0)[0]:
            text += os.read(controller, 65536)
    finally:
        stream.close()
        os.close(controller)
    drawn = text.decode()
    assert re.search(r'work: +0%\|.*item/s', drawn), drawn
    assert drawn.endswith('\r'), drawn             # erased: the next line starts clean
