"""One pass in bounded memory: split bags, missing files, log-time order, progress, memory.

``analyze``, ``compare`` and ``plot --bag`` read a recording once, chunk by chunk, keeping
running figures instead of columns. Here: a split bag written by rosbags' own rosbag2 Writer
reads as one recording; a file metadata.yaml lists but that is missing is a one-line error,
and ``--partial`` reads the others and names it; the figures equal a straightforward
computation over every message in memory, whatever the order the messages come in; a
terminal shows a progress bar, a pipe none; and peak memory does not grow with the
recording's length (the long recordings are synthesized as bench/bench_analyze.py does).
"""

from __future__ import annotations

import fcntl
import json
import math
import os
from pathlib import Path
import pty
import random
import re
import select
import struct
import subprocess
import sys
import termios
from typing import Any

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import numpy as np
import pytest
from rosbags.rosbag2 import Reader
from split_bags import write_rosbags_split
from test_analyze import (
    counts,
    GEOMETRY,
    length_msg,
    node_messages,
    readable_counts,
    run_json,
    stroke,
    write_mcap,
)

import gear_kinematics as gk
from gear_kinematics.cli.main import main
from gear_kinematics.offline.analyze import analyze, analyze_recording
from gear_kinematics.offline.recording import read_recording
from gear_kinematics.ros import diagnostics as health
from gear_kinematics.wire.si import JOINT_NAMES, joint_states_si, M_PER_MM

BENCH = Path(__file__).resolve().parents[2] / 'bench'
PYTHON = sys.executable
CHILD_ENV = {**os.environ, 'PYTHONPATH': str(Path(__file__).resolve().parents[2])}


def thirds(messages: list[Any]) -> list[list[Any]]:
    n = len(messages) // 3
    return [messages[:n], messages[n:2 * n], messages[2 * n:]]


def figures(result: dict[str, Any]) -> dict[str, Any]:
    """An analysis without what names the files and how they were read."""
    return {k: v for k, v in result.items() if k not in ('source', 'decoding', 'geometry')}


# --- split bags ------------------------------------------------------------------------

def test_rosbags_split_bag_reads_as_one_recording(tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    """Three files in one metadata.yaml: counts are their sum, extremes over all of them.

    The stroke starts in the first file (s0) and ends in the last (s_end); the same messages
    in one file analyse to the same figures.
    """
    samples = stroke(6.0)
    messages = node_messages(samples)
    bag = write_rosbags_split(tmp_path / 'split', thirds(messages))
    assert sorted(p.name for p in bag.glob('*.mcap')) == [f'split_{i}.mcap' for i in range(3)]
    with Reader(bag) as reader:   # rosbags reads it as one bag too
        assert sum(1 for _ in reader.messages()) == len(messages)
    out = run_json(capsys, str(bag))
    assert out['messages_per_topic'] == counts(messages)
    assert out['read_mode'] == 'indexed' and out['complete'] is True
    assert out['start_time_ns'] == messages[0][2] and out['end_time_ns'] == messages[-1][2]
    assert out['s_min_mm'] == pytest.approx(GEOMETRY.s0_mm, abs=1e-9)
    assert out['s_max_mm'] == pytest.approx(samples[-1].s_mm, abs=1e-9)  # in the last file
    one = run_json(capsys, str(write_mcap(tmp_path / 'one.mcap', messages)))
    assert figures(out) == figures(one)
    assert main(['analyze', str(bag)]) == 0
    assert 'indexed read of 3 files' in capsys.readouterr().out


def test_a_torn_last_file_is_read_up_to_its_tear(tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    """A split bag killed in its last file: the whole files, then the last up to the cut.

    What is read of the cut file is what mcap's own stream reader yields before the cut.
    """
    messages = node_messages(stroke(45.0), extras=False)
    parts = thirds(messages)
    bag = write_rosbags_split(tmp_path / 'torn', parts)
    last = bag / 'torn_2.mcap'
    data = last.read_bytes()
    last.write_bytes(data[:len(data) // 2])
    out = run_json(capsys, str(bag))
    assert out['complete'] is False and out['read_mode'] == 'streaming'
    expected = counts(parts[0] + parts[1])
    for topic, n in readable_counts(last).items():
        expected[topic] += n
    assert out['messages_per_topic'] == dict(sorted(expected.items()))
    assert len(parts[0]) + len(parts[1]) < out['message_count'] < len(messages)


def error_line(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert captured.out == '' and len(captured.err.splitlines()) == 1, captured.err
    return captured.err.strip()


def test_a_missing_file_is_an_error_and_partial_reads_the_others(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """metadata.yaml lists split_1.mcap, gone: one line naming it (exit 2), for every tool.

    With --partial the other two files are read and the report names the missing one.
    """
    messages = node_messages(stroke(6.0))
    parts = thirds(messages)
    bag = write_rosbags_split(tmp_path / 'split', parts)
    (bag / 'split_1.mcap').unlink()
    for argv in (['analyze', str(bag)], ['compare', '--reference', str(bag)],
                 ['plot', '--bag', str(bag), '--out', str(tmp_path / 'png')]):
        line = error_line(argv, capsys)
        assert 'split_1.mcap' in line and 'missing' in line and '--partial' in line
    out = run_json(capsys, str(bag), '--partial')
    assert out['missing_files'] == ['split_1.mcap']
    assert out['message_count'] == len(parts[0]) + len(parts[2])
    assert main(['analyze', str(bag), '--partial']) == 0
    text = capsys.readouterr().out
    assert 'note: metadata.yaml lists split_1.mcap, which is missing' in text
    assert main(['compare', '--reference', str(bag), '--partial']) == 0
    assert 'split_1.mcap, which is missing' in capsys.readouterr().out
    whole = write_rosbags_split(tmp_path / 'whole', parts)
    assert 'missing_files' not in run_json(capsys, str(whole), '--partial')


# --- the figures, against every message in memory ------------------------------------------

def decoded(bag: Path) -> dict[str, list[tuple[int, Any]]]:
    """Every message of every file, decoded by mcap_ros2, sorted by log time (stable)."""
    out: dict[str, list[tuple[int, Any]]] = {}
    for path in sorted(bag.glob('*.mcap')):
        with open(path, 'rb') as stream:
            reader = make_reader(stream, decoder_factories=[DecoderFactory()])
            for _, channel, message, msg in reader.iter_decoded_messages(log_time_order=False):
                out.setdefault(channel.topic, []).append((message.log_time, msg))
    return {topic: sorted(rows, key=lambda r: r[0]) for topic, rows in out.items()}


def in_memory(bag: Path) -> dict[str, Any]:
    """The analysis computed at once over every message: what one pass must give exactly."""
    m = decoded(bag)
    length_t = np.array([t for t, _ in m['actuator/length']])
    s_m = np.array([msg.data for _, msg in m['actuator/length']])
    s_mm = s_m * 1000.0   # m to mm as the recording's reader converts (not / 1e-3)
    finite = np.isfinite(s_mm) & (s_mm > 0)
    ok = finite & gk.assembles(GEOMETRY, np.where(finite, s_mm, GEOMETRY.s0_mm))
    mu = np.asarray(gk.solve(GEOMETRY, s_mm[ok], np.zeros(int(ok.sum()))).mu_H_deg)
    with np.errstate(invalid='ignore'):
        d2 = gk.d2_mm(GEOMETRY, s_mm[finite])
    d2 = d2[np.isfinite(d2)]
    states = m['joint_states']
    state_t = np.array([t for t, _ in states])
    recorded = np.array([list(msg.position) for _, msg in states])
    s_dot = np.array([msg.velocity[0] for _, msg in states]) * 1000.0
    s_js = recorded[:, 0] * 1000.0
    sol = gk.solve(GEOMETRY, s_js, s_dot)
    model = joint_states_si(sol)[0]
    error = np.abs(np.remainder(recorded - model + math.pi, 2 * math.pi) - math.pi)
    k = np.searchsorted(length_t, state_t, side='right') - 1
    error[:, 0] = np.abs(recorded[:, 0] - np.where(k >= 0, s_m[np.maximum(k, 0)], np.nan))
    by_stamp = {msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec: i
                for i, (_, msg) in enumerate(states)}
    joints = m['mechanism/joints']
    joints_t = np.array([t for t, _ in joints])
    distance = np.empty((len(joints), len(gk.MOBILE_JOINTS)))
    for i, (_, msg) in enumerate(joints):
        row = by_stamp[msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec]
        for j, name in enumerate(gk.MOBILE_JOINTS):
            p = msg.points[0].transforms[j].translation
            model_xy = sol.position[name][row] * M_PER_MM
            distance[i, j] = np.hypot(p.x - model_xy[0], p.y - model_xy[1])
    start = min(rows[0][0] for rows in m.values())
    end = max(rows[-1][0] for rows in m.values())

    def worst(values: np.ndarray, t: np.ndarray) -> tuple[float, int, int]:
        finite = np.isfinite(values)
        i = int(np.argmax(np.where(finite, values, -1.0)))
        return float(values[i]), int(t[i]), int(np.count_nonzero(finite))

    levels: dict[str, list[tuple[int, int]]] = {}
    for t, msg in m['/diagnostics']:
        for status in msg.status:
            levels.setdefault(status.name.split(': ')[-1], []).append((t, status.level))

    def time_at(name: str, level: int) -> float:
        times = np.array([t for t, _ in levels[name]] + [end])
        held = np.maximum(np.diff(times), 0) / 1e9
        return float(np.sum(held[np.array([lv for _, lv in levels[name]]) == level]))

    return {
        'messages_per_topic': {t: len(rows) for t, rows in sorted(m.items())},
        'start_time_ns': start, 'end_time_ns': end, 'samples': int(s_mm.size),
        'samples_not_assembled': int(s_mm.size - ok.sum()),
        's_min_mm': float(s_mm[finite].min()), 's_max_mm': float(s_mm[finite].max()),
        'd2_min_mm': float(d2.min()), 'd2_max_mm': float(d2.max()),
        'mu_H_min_deg': float(mu.min()), 'mu_H_max_deg': float(mu.max()),
        'joint_states': {name: worst(error[:, j], state_t) for j, name in enumerate(JOINT_NAMES)},
        'joints': {name: worst(distance[:, j], joints_t)
                   for j, name in enumerate(gk.MOBILE_JOINTS)},
        'dyad_warn_s': time_at(health.DYAD, health.WARN),
        'dyad_error_s': time_at(health.DYAD, health.ERROR),
        'input_stale_s': time_at(health.INPUT, health.STALE),
    }


def irregular_messages(seed: int) -> list[tuple[str, str, int, Any]]:
    """The node's 20 s with deviations, a NaN and an unreachable length, some disorder."""
    messages = node_messages(stroke(20.0))
    rng = random.Random(seed)
    out = []
    for topic, type_name, log_ns, msg in messages:
        roll = rng.random()
        if topic == 'joint_states' and roll < 0.02:
            msg.position[rng.randrange(1, 7)] += rng.uniform(-0.01, 0.01)
        elif topic == 'mechanism/joints' and roll < 0.02:
            msg.points[0].transforms[rng.randrange(9)].translation.x += rng.uniform(0, 1e-3)
        elif topic == 'actuator/length' and roll < 0.005:
            msg = length_msg(math.nan if roll < 0.0025 else 5.0)
        # a little disorder, as threads racing to a recorder leave it (within a second)
        out.append((log_ns + (rng.randrange(-400, 400) * 1_000_000 if roll > 0.97 else 0),
                    (topic, type_name, log_ns, msg)))
    return [m for _, m in sorted(out, key=lambda p: p[0])]


@pytest.mark.parametrize('seed', [1, 2])
def test_figures_equal_a_computation_over_every_message_in_memory(
        seed: int, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Counts, span, stroke, dyad, each deviation (value, log time, samples), level times.

    Exactly (==, not approx): a split bag of many chunks, read in one pass, against the
    figures computed here over all its messages at once.
    """
    bag = write_rosbags_split(tmp_path / 'bag', thirds(irregular_messages(seed)))
    want = in_memory(bag)
    got = run_json(capsys, str(bag))
    for key in ('messages_per_topic', 'start_time_ns', 'end_time_ns', 'samples',
                'samples_not_assembled', 's_min_mm', 's_max_mm', 'd2_min_mm', 'd2_max_mm',
                'mu_H_min_deg', 'mu_H_max_deg', 'dyad_warn_s', 'dyad_error_s',
                'input_stale_s'):
        assert got[key] == want[key], key
    assert got['samples_not_assembled'] > 0
    for topic, key in (('joint_states', 'joint_states'), ('mechanism/joints', 'joints')):
        for name, (error, log_time, samples) in want[key].items():
            d = got['max_deviation'][topic][name]
            unit = 'm' if topic == 'mechanism/joints' or name == 'actuator_ab' else 'rad'
            assert (d[f'max_abs_error_{unit}'], d['log_time_ns'], d['samples']) == (
                error, log_time, samples), (topic, name)
    assert got['max_deviation']['mechanism/joints']['B']['max_abs_error_m'] > 1e-5


def shuffled(messages: list[Any], spread_s: float, seed: int) -> list[Any]:
    rng = random.Random(seed)
    return sorted(messages, key=lambda m: m[2] + rng.uniform(-spread_s, spread_s) * 1e9)


@pytest.mark.parametrize('spread_s', [0.3, 30.0])
def test_any_order_of_messages_gives_the_log_time_order_figures(
        spread_s: float, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Messages written out of log-time order, a little or by far more than the window.

    The figures are those of the same messages written in order (by far: read again whole).
    """
    messages = node_messages(stroke(40.0))
    ordered = run_json(capsys, str(write_mcap(tmp_path / 'in_order.mcap', messages)))
    path = write_mcap(tmp_path / 'shuffled.mcap', shuffled(messages, spread_s, 4),
                      chunk_size=8 * 1024)
    assert figures(run_json(capsys, str(path))) == figures(ordered)
    whole = analyze_recording(read_recording(path), GEOMETRY).json_dict()
    assert figures(whole) == figures(ordered)


def test_stamps_that_go_back_or_repeat(tmp_path: Path) -> None:
    """Stamps repeated, or scrambled: the pairing of the whole sorted recording still."""
    for name, stamp_of in (('repeat', lambda ns, k: (ns // 20_000_000) * 20_000_000),
                           ('scramble', lambda ns, k: ns - ((k * 7919) % 3000) * 10_000_000)):
        messages = node_messages(stroke(30.0), extras=False)
        for k, (topic, _, ns, msg) in enumerate(messages):
            if topic in ('joint_states', 'mechanism/joints'):
                stamp = stamp_of(ns, k // 3)
                msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 10**9)
        path = write_mcap(tmp_path / f'{name}.mcap', messages, chunk_size=8 * 1024)
        whole = analyze_recording(read_recording(path), GEOMETRY).json_dict()
        assert analyze(path, GEOMETRY).json_dict() == whole, name


# --- progress --------------------------------------------------------------------------

@pytest.fixture(scope='module')
def long_bags(tmp_path_factory: pytest.TempPathFactory) -> dict[int, Path]:
    """3 and 12 minutes of the node at 100 Hz, as bench/bench_analyze.py writes them."""
    sys.path.insert(0, str(BENCH))
    try:
        import bench_analyze
    finally:
        sys.path.remove(str(BENCH))
    out = {}
    for minutes in (3, 12):
        directory = tmp_path_factory.mktemp('bags') / f'run_{minutes}min'
        directory.mkdir()
        bench_analyze.generate(directory / f'{directory.name}_0.mcap', minutes)
        out[minutes] = directory
    return out


def under_pty(argv: list[str]) -> tuple[int, str, bytes]:
    """Run the command with stderr on a pseudo-terminal: exit status, stdout, the terminal."""
    leader, follower = pty.openpty()
    fcntl.ioctl(follower, termios.TIOCSWINSZ, struct.pack('HHHH', 24, 100, 0, 0))  # 100 columns
    child = subprocess.Popen([PYTHON, '-m', 'gear_kinematics.cli', *argv], env=CHILD_ENV,
                             stdout=subprocess.PIPE, stderr=follower, stdin=subprocess.DEVNULL)
    os.close(follower)
    seen = bytearray()
    while True:
        ready, _, _ = select.select([leader], [], [], 1.0)
        if ready:
            try:
                chunk = os.read(leader, 65536)
            except OSError:   # the child closed the terminal
                break
            if not chunk:
                break
            seen += chunk
        elif child.poll() is not None:
            break
    os.close(leader)
    assert child.stdout is not None
    out = child.stdout.read().decode()
    return child.wait(timeout=300), out, bytes(seen)


def piped(argv: list[str]) -> subprocess.CompletedProcess[str]:
    return subprocess.run([PYTHON, '-m', 'gear_kinematics.cli', *argv], env=CHILD_ENV,
                          capture_output=True, text=True, timeout=300, check=False)


def percentages(terminal: bytes) -> list[int]:
    return [int(p) for p in re.findall(rb'(\d+)%\|', terminal)]


def test_a_terminal_shows_an_updating_percentage(long_bags: dict[int, Path]) -> None:
    """On a terminal, analyze draws a tqdm bar on stderr, redrawn in place.

    It shows a percentage that grows, and a rate; stdout is the report the same command
    prints through a pipe.
    """
    bag = str(long_bags[12])
    code, out, terminal = under_pty(['analyze', bag])
    assert code == 0
    seen = percentages(terminal)
    assert len(set(seen)) >= 2 and seen == sorted(seen), seen
    assert b'\r' in terminal and b'B/s' in terminal
    plain = piped(['analyze', bag])
    assert plain.returncode == 0 and out == plain.stdout


def test_no_bar_through_a_pipe_or_with_json(long_bags: dict[int, Path]) -> None:
    """Piped: stderr empty (no carriage return); --json on a terminal: no bar either."""
    bag = str(long_bags[3])
    plain = piped(['analyze', bag, '--json'])
    assert plain.returncode == 0 and plain.stderr == '' and '\r' not in plain.stdout
    code, out, terminal = under_pty(['analyze', bag, '--json'])
    assert code == 0 and terminal == b'' and json.loads(out) == json.loads(plain.stdout)
    piped_compare = piped(['compare', '--reference', bag])
    assert piped_compare.returncode == 0 and '\r' not in piped_compare.stderr


def test_compare_and_plot_show_the_bar_too(long_bags: dict[int, Path], tmp_path: Path) -> None:
    """On a terminal, compare --reference BAG and plot --bag draw the bar while reading."""
    bag = str(long_bags[3])
    for argv in (['compare', '--reference', bag],
                 ['plot', '--bag', bag, '--out', str(tmp_path / 'png')]):
        code, out, terminal = under_pty(argv)
        assert code == 0 and percentages(terminal), argv
        assert '\r' not in out


# --- memory ----------------------------------------------------------------------------

# The command in a fresh process that reports the peak RSS of its own image (VmHWM): a
# child's ru_maxrss would include the RSS of the test process it was forked from.
MEASURED = ('import sys\n'
            'from gear_kinematics.cli.main import main\n'
            'assert main(sys.argv[1:]) == 0\n'
            'with open("/proc/self/status") as status:\n'
            '    sys.stderr.write([line for line in status if line.startswith("VmHWM")][0])\n')


def peak_rss_kib(argv: list[str]) -> int:
    """Peak RSS of the command, in KiB, in a process of its own."""
    done = subprocess.run([PYTHON, '-c', MEASURED, *argv], env=CHILD_ENV,
                          capture_output=True, text=True, timeout=600, check=False)
    assert done.returncode == 0, done.stderr
    return int(done.stderr.rsplit('VmHWM:', 1)[1].split()[0])


def test_peak_memory_does_not_grow_with_the_recording(long_bags: dict[int, Path]) -> None:
    """A recording 4 times longer (12 min against 3): peak RSS within 16 MiB of the short's.

    Holding the columns of every message (read_recording) would cost about 14 MiB per minute
    of such a recording, 126 MiB more here; in one pass only the chunk at hand and some
    seconds of rows are held. compare keeps one stroke of the 12 minutes.
    """
    short = peak_rss_kib(['analyze', str(long_bags[3]), '--json'])
    long = peak_rss_kib(['analyze', str(long_bags[12]), '--json'])
    assert long <= short + 16 * 1024, (short, long)
    compared = peak_rss_kib(['compare', '--reference', str(long_bags[12]), '--json'])
    assert compared <= short + 32 * 1024, (short, compared)


def test_analyze_of_a_long_recording_equals_it_read_whole(long_bags: dict[int, Path]) -> None:
    """The 12-minute recording in one pass and in columns: the same analysis."""
    bag = long_bags[12]
    streamed = analyze(bag, GEOMETRY).json_dict()
    assert streamed == analyze_recording(read_recording(bag), GEOMETRY).json_dict()
