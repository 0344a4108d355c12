"""Soak benchmark: ``gear-kinematics analyze`` on split recordings of 1, 3 and 6 hours.

``python bench/bench_soak.py [--hours 1,3,6] [--keep DIR] [--repeat N]``

1. For each length, writes the recording the node makes in generate mode with ``loop`` on,
   at 100 Hz (bench/bench_analyze.py's message mix: ``actuator/length``, ``joint_states`` and
   ``mechanism/joints`` every tick, ``mechanism/markers`` at 10 Hz, ``/diagnostics`` at 1 Hz
   and on every level change, ``gear/position`` at the start; the values the model's), through
   the node's own :class:`~gear_kinematics.bag.writer.Recorder` with
   ``max_bag_duration_s=3600``: one ``<name>_<n>.mcap`` per hour and one ``metadata.yaml``,
   the geometry attached and the parameters in custom_data, as the node records. The log
   times are the recording's own (100 Hz of simulated time), so an hour is written in
   seconds. With ``--keep DIR`` each bag is written there once and reused by later runs.
2. Times ``python -m gear_kinematics.cli analyze BAG --json`` on each, in a fresh process
   (interpreter start and imports included), ``--repeat`` times, and reads that process's
   peak RSS (its VmHWM).
3. Reports time, messages per second and peak RSS against the length. Verdicts, from this
   run: the 3-hour bag's peak RSS at most 1.25 x the 1-hour bag's + 64 MiB, the 6-hour bag's
   at most 1.25 x the 3-hour bag's, and the time per hour of each length beside the
   shortest's (linear growth: a ratio near 1).

The calibration line comes first and last. The exit status is 0 whatever the verdicts.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import shutil
import statistics
import sys
import tempfile
import time
from typing import Any, Iterator

import bench_analyze as mix  # the node's message mix, synthesized
from calibration import calibration_line
import numpy as np

import gear_kinematics as gk
from gear_kinematics.bag import provenance
from gear_kinematics.bag.writer import Recorder, TopicSpec
from gear_kinematics.model.config import default_config_path

HOURS = (1, 3, 6)
SPLIT_S = 3600.0
QUEUE = 100_000          # the Recorder's queue here: written as fast as the writer takes it
RSS_FACTOR, RSS_SLACK_MIB = 1.25, 64.0
RELIABLE = {'depth': 1000, 'reliability': 'reliable'}
QOS = {'joint_states': RELIABLE, 'mechanism/joints': RELIABLE,
       'gear/position': {'depth': 1, 'durability': 'transient_local'}}
PER_TICK = ('actuator/length', 'joint_states', 'mechanism/joints')

def _messages(p: mix.Payloads, g: gk.Geometry, n_ticks: int
              ) -> Iterator[tuple[str, int, bytes]]:
    """(topic, log time ns, CDR) of ``n_ticks`` ticks of the node's mix, in log-time order."""
    last_level = None
    string = mix.T[mix.STRING](data='DOWN')
    for first in range(0, n_ticks, mix.BLOCK):
        ticks = np.arange(first, min(first + mix.BLOCK, n_ticks), dtype=np.int64)
        ns, payloads, levels = mix.block_payloads(p, g, ticks)
        blobs = {t: rows.tobytes() for t, rows in payloads.items()}
        sizes = {t: rows.shape[1] for t, rows in payloads.items()}
        for k, (tick, t_ns, level) in enumerate(zip(ticks.tolist(), ns.tolist(),
                                                    levels.tolist(), strict=True)):
            if tick == 0:
                yield 'gear/position', t_ns, bytes(mix.STORE.serialize_cdr(string, mix.STRING))
            for topic in PER_TICK:
                size = sizes[topic]
                yield topic, t_ns, blobs[topic][k * size:(k + 1) * size]
            if tick % mix.MARKER_EVERY == 0:
                size = sizes['mechanism/markers']
                yield 'mechanism/markers', t_ns, blobs['mechanism/markers'][
                    k * size:(k + 1) * size]
            if tick % mix.DIAGNOSTIC_EVERY == 0 or level != last_level:
                yield '/diagnostics', t_ns, mix.diagnostics_payload(t_ns, level)
                last_level = level


def write_soak(directory: Path, hours: int) -> dict[str, Any]:
    """Record ``hours`` of the mix through the Recorder, split every hour; what was written."""
    geometry_bytes = default_config_path().read_bytes()
    parameters = {'mode': 'generate', 'rate_hz': float(mix.RATE_HZ), 'loop': True,
                  'hold_s': 1.0, 'max_bag_duration_s': SPLIT_S, 'max_bag_size_bytes': 0}
    topics = [TopicSpec('/' + name.lstrip('/'), type_name, QOS.get(name))
              for name, type_name in mix.TOPICS]
    started = time.perf_counter()
    recorder = Recorder(directory, topics=topics, queue_size=QUEUE,
                        custom_data=provenance.custom_data(geometry_bytes, parameters),
                        attachments=[provenance.geometry_attachment(geometry_bytes, mix.T0_NS)],
                        max_bag_duration_s=SPLIT_S)
    if recorder.error:
        raise SystemExit(recorder.error)
    write, sent, dropped = recorder.write, 0, 0
    names = {name: '/' + name.lstrip('/') for name, _ in mix.TOPICS}
    try:
        for topic, t_ns, data in _messages(mix.Payloads(), gk.load_geometry(),
                                           hours * 3600 * mix.RATE_HZ):
            if not write(names[topic], data, t_ns):
                dropped += 1
            sent += 1
            if sent % 2000 == 0:
                # Keep the queue from filling: never drop, wait for the writer thread.
                while recorder.stats.queued > QUEUE // 2:
                    time.sleep(0.005)
    finally:
        recorder.close(timeout_s=None)
    stats = recorder.stats
    if recorder.error or dropped or stats.dropped:
        raise SystemExit(f'recording {directory} failed: {recorder.error or ""} '
                         f'({dropped + stats.dropped} dropped)')
    files = sorted(directory.glob('*.mcap'))
    return {'messages': sent, 'files': len(files), 'seconds': time.perf_counter() - started,
            'bytes': sum(f.stat().st_size for f in files)}


def _bag(root: Path, hours: int) -> tuple[Path, dict[str, Any] | None]:
    """The bag of ``hours`` under ``root``, written unless a finished one is there."""
    directory = root / f'soak_{hours}h'
    done = root / f'soak_{hours}h.done'   # beside the bag: written once it is finished
    if done.is_file() and directory.is_dir():
        print(f'reusing {directory}', flush=True)
        return directory, json.loads(done.read_text())
    shutil.rmtree(directory, ignore_errors=True)
    info = write_soak(directory, hours)
    done.write_text(json.dumps(info))
    print(f'recorded {hours} h at {mix.RATE_HZ} Hz through the Recorder (max_bag_duration_s '
          f'{SPLIT_S:g}): {info["files"]} files, {info["messages"]:,} messages, '
          f'{info["bytes"] / 1e6:.0f} MB, in {info["seconds"]:.0f} s', flush=True)
    return directory, info


def run(hours: list[int], keep: str | None, repeat: int) -> None:
    """Write (or reuse) each bag, analyze it, print the table and the verdicts."""
    with tempfile.TemporaryDirectory(prefix='bench_soak_') as tmp:
        root = Path(keep) if keep else Path(tmp)
        root.mkdir(parents=True, exist_ok=True)
        rows = []
        for h in hours:
            directory, info = _bag(root, h)
            runs = [mix.analyze_once(directory) for _ in range(repeat)]
            walls = [r[0] for r in runs]
            wall = statistics.median(walls)
            peak_kb = max(r[1] for r in runs)
            result = runs[-1][2]
            files = len(list(directory.glob('*.mcap')))
            size = sum(f.stat().st_size for f in directory.glob('*.mcap'))
            rows.append((h, files, result['message_count'], size, wall, peak_kb))
            print(f'  {h} h: analyze {wall:.1f} s (median of {repeat}: {min(walls):.1f}-'
                  f'{max(walls):.1f}), '
                  f'{result["message_count"] / wall:,.0f} messages/s, peak RSS '
                  f'{peak_kb / 1024:.0f} MiB, load average {os.getloadavg()[0]:.2f}',
                  flush=True)
            if not keep:
                shutil.rmtree(directory)
    print('\n| hours | files | messages | bag (MB) | analyze (s) | s per hour | messages/s '
          '| peak RSS (MiB) |\n|---|---|---|---|---|---|---|---|')
    for h, files, messages, size, wall, peak_kb in rows:
        print(f'| {h} | {files} | {messages:,} | {size / 1e6:.0f} | {wall:.1f} | '
              f'{wall / h:.1f} | {messages / wall:,.0f} | {peak_kb / 1024:.0f} |')
    print()
    for (h0, _, _, _, _, rss0), (h1, _, _, _, _, rss1) in zip(rows, rows[1:], strict=False):
        slack = RSS_SLACK_MIB if h0 == 1 else 0.0  # 1 h -> 3 h: + 64 MiB; 3 h -> 6 h: none
        bound = RSS_FACTOR * rss0 / 1024 + slack
        print(f'peak RSS {h1} h {rss1 / 1024:.0f} MiB <= {RSS_FACTOR:g} x {h0} h '
              f'({rss0 / 1024:.0f} MiB){f" + {slack:g}" if slack else ""} = {bound:.0f} MiB: '
              f'{"PASS" if rss1 / 1024 <= bound else "FAIL"}')
    base = rows[0][4] / rows[0][0]
    print(f"time per hour against the {rows[0][0]} h bag's: " + ', '.join(
        f'{h} h {wall / h / base:.2f}' for h, _, _, _, wall, _ in rows))


def main() -> int:
    """Parse the options, run, print the calibration line before and after."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--hours', default=','.join(map(str, HOURS)),
                        help='recording lengths in hours, comma-separated (default 1,3,6)')
    parser.add_argument('--keep', metavar='DIR',
                        help='write the bags here once and reuse them in later runs')
    parser.add_argument('--repeat', type=int, default=1, help='analyze runs per bag')
    args = parser.parse_args()
    try:
        hours = sorted({int(h) for h in args.hours.split(',')})
    except ValueError:
        parser.error(f'--hours: expected whole hours like 1,3,6, got {args.hours!r}')
    if not hours or hours[0] < 1 or args.repeat < 1:
        parser.error('--hours must be >= 1 and --repeat >= 1')
    print(calibration_line(), flush=True)
    run(hours, args.keep, args.repeat)
    print(calibration_line(), flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
