"""Benchmark of ``gear-kinematics analyze`` on a one-hour recording of the node.

``python bench/bench_analyze.py [--minutes 60] [--repeat 3] [--keep DIR]``

1. Generates the recording the node makes in generate mode with ``loop`` on, at 100 Hz:
   ``actuator/length``, ``joint_states`` and ``mechanism/joints`` every tick (360 000 each
   per hour), ``mechanism/markers`` at 10 Hz, ``/diagnostics`` at 1 Hz and on every level
   change, ``gear/position`` on change; MCAP, zstd chunks of 1 MiB, as the Recorder writes.
   The values are the model's, solved vectorised; each topic's payload is serialized once by
   rosbags as a template and the value bytes of every message patched in with numpy at the
   offsets :func:`gear_kinematics.wire.cdr.cdr_layout` finds, so generation takes seconds.
   With ``--keep DIR`` the recording is written there once and reused by later runs.
2. Times ``python -m gear_kinematics.cli analyze BAG --json`` end to end, in a fresh
   process each time (interpreter start and imports included), ``--repeat`` times, and
   reports the median and the messages per second. Target: at most 30 s, an absolute
   budget, so the load average is printed next to it.
3. Times the phases in this process (reading and decoding, then the model and the
   comparison), and, as the comparison the bulk decoding was built to beat, mcap_ros2's
   per-message ``iter_decoded_messages`` over the first minute of the recording,
   extrapolated to the whole (the ratio of the two per-message costs is printed), and
   ``analyze`` once on the file cut at 90 % (a crashed recording: the streaming path).

With ``--soak 1,3`` it measures instead what the length of a recording costs: for each
number of hours it writes a split bag as ``ros2 bag record --max-bag-duration 3600`` would
(one ``<name>_<n>.mcap`` per hour, each written by rosbags' own rosbag2 Writer, MCAP storage
with zstd chunks, and one ``metadata.yaml`` listing them all), then times ``analyze --json``
on it in a fresh process and reads that process's peak RSS. Reading is one pass in bounded
memory, so the peak RSS of the longest should be at most 1.25 x the first's + 64 MiB, and the
time per hour the same for each.

The exit status is 0 whatever the verdict.
"""

from __future__ import annotations

import argparse
import json
import math
import os
from pathlib import Path
import platform
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from typing import Any

from calibration import calibration_line
from mcap.writer import CompressionType, Writer
import numpy as np
import numpy.typing as npt
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Rosbag2Writer
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode
from rosbags.typesys import get_typestore, Stores
import yaml

import gear_kinematics as gk
from gear_kinematics.offline.analyze import analyze_recording
from gear_kinematics.offline.recording import read_recording
from gear_kinematics.ros import diagnostics as health
from gear_kinematics.wire.cdr import cdr_layout
from gear_kinematics.wire.si import JOINT_NAMES, joint_states_si, M_PER_MM

RATE_HZ = 100
MARKER_EVERY = 10            # ticks: 10 Hz
DIAGNOSTIC_EVERY = 100       # ticks: 1 Hz
HOLD_S = 1.0
BLOCK = 6000                 # ticks generated and written at a time (one minute)
T0_NS = 1_750_000_000_000_000_000
TARGET_S = 30.0
BASELINE_S = 60.0            # recording seconds decoded by mcap_ros2 for the comparison
NODE = 'gear_kinematics'
STORE = get_typestore(Stores.ROS2_JAZZY)
T = STORE.types

FLOAT64 = 'std_msgs/msg/Float64'
JOINT_STATE = 'sensor_msgs/msg/JointState'
JOINTS = 'trajectory_msgs/msg/MultiDOFJointTrajectory'
MARKERS = 'visualization_msgs/msg/MarkerArray'
DIAGNOSTICS = 'diagnostic_msgs/msg/DiagnosticArray'
STRING = 'std_msgs/msg/String'
TOPICS = (('actuator/length', FLOAT64), ('joint_states', JOINT_STATE),
          ('mechanism/joints', JOINTS), ('mechanism/markers', MARKERS),
          ('/diagnostics', DIAGNOSTICS), ('gear/position', STRING))


# --- messages ----------------------------------------------------------------------------

def _time(ns: int = 0) -> Any:
    return T['builtin_interfaces/msg/Time'](sec=ns // 10**9, nanosec=ns % 10**9)


def _header(ns: int = 0) -> Any:
    return T['std_msgs/msg/Header'](stamp=_time(ns), frame_id='gear_base')


def _vector(x: float = 0.0, y: float = 0.0, z: float = 0.0) -> Any:
    return T['geometry_msgs/msg/Vector3'](x=x, y=y, z=z)


def _point(x: float = 0.0, y: float = 0.0) -> Any:
    return T['geometry_msgs/msg/Point'](x=x, y=y, z=0.0)


def _quaternion() -> Any:
    return T['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0)


def _duration() -> Any:
    return T['builtin_interfaces/msg/Duration'](sec=0, nanosec=0)


def _marker(marker_id: int, kind: int, ns: str, points: int, text: str = '') -> Any:
    empty = np.array([], dtype=np.uint8)
    return T['visualization_msgs/msg/Marker'](
        header=_header(), ns=ns, id=marker_id, type=kind, action=0,
        pose=T['geometry_msgs/msg/Pose'](position=_point(), orientation=_quaternion()),
        scale=_vector(0.03, 0.03, 0.03), color=T['std_msgs/msg/ColorRGBA'](
            r=0.9, g=0.5, b=0.1, a=1.0), lifetime=_duration(), frame_locked=False,
        points=[_point() for _ in range(points)], colors=[], texture_resource='',
        texture=T['sensor_msgs/msg/CompressedImage'](header=_header(), format='', data=empty),
        uv_coordinates=[], text=text, mesh_resource='',
        mesh_file=T['visualization_msgs/msg/MeshFile'](filename='', data=empty),
        mesh_use_embedded_materials=False)


def templates() -> dict[str, bytes]:
    """One payload per per-tick topic, as the node fills it (values patched in later)."""
    n = len(gk.MOBILE_JOINTS)
    js = T[JOINT_STATE](header=_header(), name=list(JOINT_NAMES),
                        position=np.zeros(len(JOINT_NAMES)),
                        velocity=np.zeros(len(JOINT_NAMES)), effort=np.zeros(0))
    twist = T['geometry_msgs/msg/Twist'](linear=_vector(), angular=_vector())
    point = T['trajectory_msgs/msg/MultiDOFJointTrajectoryPoint'](
        transforms=[T['geometry_msgs/msg/Transform'](translation=_vector(),
                                                     rotation=_quaternion())
                    for _ in range(n)],
        velocities=[twist] * n, accelerations=[twist] * n, time_from_start=_duration())
    joints = T[JOINTS](header=_header(), joint_names=list(gk.MOBILE_JOINTS), points=[point])
    names = ('A', 'C', 'G') + gk.MOBILE_JOINTS          # node.py: FIXED + MOBILE_JOINTS
    markers = T[MARKERS](markers=[_marker(0, 5, 'links', 18), _marker(1, 7, 'joints', 12)] + [
        _marker(2 + i, 9, 'labels', 0, name) for i, name in enumerate(names)])
    return {name: bytes(STORE.serialize_cdr(msg, type_name)) for name, type_name, msg in (
        ('actuator/length', FLOAT64, T[FLOAT64](data=0.0)),
        ('joint_states', JOINT_STATE, js), ('mechanism/joints', JOINTS, joints),
        ('mechanism/markers', MARKERS, markers))}


def _patch(rows: npt.NDArray[np.uint8], offset: int, values: npt.ArrayLike, dtype: str) -> None:
    """Write ``values`` (one row, or one scalar, per payload) at ``offset`` of every row."""
    data = np.ascontiguousarray(values, dtype=dtype).reshape(len(rows), -1)
    width = data.shape[1] * data.dtype.itemsize
    rows[:, offset:offset + width] = data.view(np.uint8)


def stroke_law(t_s: npt.NDArray[np.float64], g: gk.Geometry
               ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """The node's looping StrokeLaw, vectorised: s in mm and s_dot in mm/s."""
    period = 2.0 * (HOLD_S + g.stroke_time_s)
    t = np.fmod(t_s, period)
    s = np.full(t.shape, g.s0_mm)
    s_dot = np.zeros(t.shape)
    out = (t >= HOLD_S) & (t < HOLD_S + g.stroke_time_s)
    s[out] = g.s0_mm + g.rate_mm_s * (t[out] - HOLD_S)
    s_dot[out] = g.rate_mm_s
    held = t >= HOLD_S + g.stroke_time_s
    s[held] = g.s_end_mm
    back = t >= 2.0 * HOLD_S + g.stroke_time_s
    s[back] = g.s_end_mm - g.rate_mm_s * (t[back] - 2.0 * HOLD_S - g.stroke_time_s)
    s_dot[back] = -g.rate_mm_s
    return s, s_dot


class Payloads:
    """Template payloads and the offsets of their values, patched a block at a time."""

    def __init__(self) -> None:
        self.raw = templates()
        self.layouts = {topic: cdr_layout(STORE.fielddefs, type_name, self.raw[topic])
                        for topic, type_name in TOPICS if topic in self.raw}

    def rows(self, topic: str, n: int) -> npt.NDArray[np.uint8]:
        """``n`` copies of the topic's template, shape (n, payload bytes)."""
        template = np.frombuffer(self.raw[topic], np.uint8)
        return np.tile(template, (n, 1))

    def field(self, topic: str, *path: Any) -> int:
        """Byte offset of a field of the topic's payload."""
        return self.layouts[topic].fields[tuple(path)][0]

    def stamp(self, topic: str, rows: npt.NDArray[np.uint8], ns: npt.NDArray[np.int64],
              prefix: tuple[Any, ...] = ()) -> None:
        """Write header stamps (``ns``, one per row) into the rows."""
        _patch(rows, self.field(topic, *prefix, 'header', 'stamp', 'sec'), ns // 10**9, '<i4')
        _patch(rows, self.field(topic, *prefix, 'header', 'stamp', 'nanosec'), ns % 10**9,
               '<u4')


def block_payloads(p: Payloads, g: gk.Geometry, ticks: npt.NDArray[np.int64]
                   ) -> tuple[npt.NDArray[np.int64], dict[str, npt.NDArray[np.uint8]],
                              npt.NDArray[np.int64]]:
    """Log times, the per-tick payloads of a block of ticks, and the dyad levels."""
    ns = T0_NS + ticks * (10**9 // RATE_HZ)
    s_mm, s_dot = stroke_law(ticks / RATE_HZ, g)
    sol = gk.solve(g, s_mm, s_dot, 0.0)
    n = ticks.size
    out = {}
    rows = p.rows('actuator/length', n)
    _patch(rows, p.field('actuator/length', 'data'), s_mm * M_PER_MM, '<f8')
    out['actuator/length'] = rows

    rows = p.rows('joint_states', n)
    p.stamp('joint_states', rows, ns)
    position, velocity = joint_states_si(sol)
    _patch(rows, p.field('joint_states', 'position'), position, '<f8')
    _patch(rows, p.field('joint_states', 'velocity'), velocity, '<f8')
    out['joint_states'] = rows

    rows = p.rows('mechanism/joints', n)
    p.stamp('mechanism/joints', rows, ns)
    for i, name in enumerate(gk.MOBILE_JOINTS):
        for kind, source in (('transforms', sol.position), ('velocities', sol.velocity),
                             ('accelerations', sol.acceleration)):
            leaf = ('translation',) if kind == 'transforms' else ('linear',)
            for axis in (0, 1):
                offset = p.field('mechanism/joints', 'points', 0, kind, i, *leaf, 'xy'[axis])
                _patch(rows, offset, source[name][:, axis] * M_PER_MM, '<f8')
    out['mechanism/joints'] = rows

    rows = p.rows('mechanism/markers', n)
    for m in range(14):
        p.stamp('mechanism/markers', rows, ns, ('markers', m))
    out['mechanism/markers'] = rows
    gamma = g.gamma_min_deg
    mu = np.asarray(sol.mu_H_deg)
    levels = np.where((mu < gamma) | (mu > 180.0 - gamma), health.WARN, health.OK)
    return ns, out, levels


def diagnostics_payload(ns: int, dyad_level: int) -> bytes:
    """One /diagnostics message of the node's three statuses, serialized."""
    def status(name: str, level: int, values: tuple[tuple[str, str], ...]) -> Any:
        return T['diagnostic_msgs/msg/DiagnosticStatus'](
            level=level, name=f'{NODE}: {name}', message='generated', hardware_id='gear',
            values=[T['diagnostic_msgs/msg/KeyValue'](key=k, value=v) for k, v in values])
    msg = T[DIAGNOSTICS](header=_header(ns), status=[
        status(health.INPUT, health.OK, (('s_m', '0.5'), ('gear_position', 'IN_TRANSIT'))),
        status(health.DYAD, dyad_level, (('d2_m', '0.3'), ('mu_H_rad', '1.5'))),
        status(health.TRANSMISSION_B, health.OK, (('mu_B_rad', '1.2'),))])
    return bytes(STORE.serialize_cdr(msg, DIAGNOSTICS))


def generate(path: Path, minutes: float) -> dict[str, Any]:
    """Write the recording; return what was written (per topic) and how long it took."""
    g = gk.load_geometry()
    p = Payloads()
    n_ticks = int(round(minutes * 60 * RATE_HZ))
    counts = {topic: 0 for topic, _ in TOPICS}
    dyad_warn_ticks = 0
    started = time.perf_counter()
    with open(path, 'wb') as stream:
        writer = Writer(stream, chunk_size=1 << 20, compression=CompressionType.ZSTD)
        writer.start(profile='ros2', library='bench_analyze')
        channels = {}
        for topic, type_name in TOPICS:
            text = STORE.generate_msgdef(type_name, ros_version=2)[0]
            schema = writer.register_schema(type_name, 'ros2msg', text.encode())
            channels[topic] = writer.register_channel(topic, 'cdr', schema)
        ch_len, ch_js, ch_joints = (channels[t] for t in ('actuator/length', 'joint_states',
                                                          'mechanism/joints'))
        ch_markers, ch_diag = channels['mechanism/markers'], channels['/diagnostics']
        last_level = None
        add = writer.add_message
        for first in range(0, n_ticks, BLOCK):
            ticks = np.arange(first, min(first + BLOCK, n_ticks), dtype=np.int64)
            ns, payloads, levels = block_payloads(p, g, ticks)
            dyad_warn_ticks += int(np.count_nonzero(levels == health.WARN))
            blobs = {t: rows.tobytes() for t, rows in payloads.items()}
            sizes = {t: rows.shape[1] for t, rows in payloads.items()}
            b_len, b_js, b_joints, b_markers = (blobs[t] for t in (
                'actuator/length', 'joint_states', 'mechanism/joints', 'mechanism/markers'))
            z_len, z_js, z_joints, z_markers = (sizes[t] for t in (
                'actuator/length', 'joint_states', 'mechanism/joints', 'mechanism/markers'))
            for k, (tick, t_ns, level) in enumerate(zip(ticks.tolist(), ns.tolist(),
                                                        levels.tolist(), strict=True)):
                if tick == 0:
                    add(channels['gear/position'], t_ns, bytes(STORE.serialize_cdr(
                        T[STRING](data='DOWN'), STRING)), t_ns)
                    counts['gear/position'] += 1
                add(ch_len, t_ns, b_len[k * z_len:(k + 1) * z_len], t_ns)
                add(ch_js, t_ns, b_js[k * z_js:(k + 1) * z_js], t_ns)
                add(ch_joints, t_ns, b_joints[k * z_joints:(k + 1) * z_joints], t_ns)
                if tick % MARKER_EVERY == 0:
                    add(ch_markers, t_ns, b_markers[k * z_markers:(k + 1) * z_markers], t_ns)
                    counts['mechanism/markers'] += 1
                if tick % DIAGNOSTIC_EVERY == 0 or level != last_level:
                    add(ch_diag, t_ns, diagnostics_payload(t_ns, level), t_ns)
                    counts['/diagnostics'] += 1
                    last_level = level
            for topic in ('actuator/length', 'joint_states', 'mechanism/joints'):
                counts[topic] += int(ticks.size)
        writer.finish()
    return {'counts': counts, 'seconds': time.perf_counter() - started,
            'bytes': path.stat().st_size, 'dyad_warn_s_approx': dyad_warn_ticks / RATE_HZ}


def _hour_messages(p: Payloads, g: gk.Geometry, first_tick: int, n_ticks: int
                   ) -> Any:
    """(topic, log time, payload) of ``n_ticks`` ticks from ``first_tick``, in log-time order."""
    last_level = None
    for first in range(first_tick, first_tick + n_ticks, BLOCK):
        ticks = np.arange(first, min(first + BLOCK, first_tick + n_ticks), dtype=np.int64)
        ns, payloads, levels = block_payloads(p, g, ticks)
        rows = {t: payloads[t] for t in ('actuator/length', 'joint_states', 'mechanism/joints',
                                         'mechanism/markers')}
        for k, (tick, t_ns, level) in enumerate(zip(ticks.tolist(), ns.tolist(),
                                                    levels.tolist(), strict=True)):
            if tick == 0:
                yield 'gear/position', t_ns, bytes(STORE.serialize_cdr(T[STRING](data='DOWN'),
                                                                       STRING))
            for topic in ('actuator/length', 'joint_states', 'mechanism/joints'):
                yield topic, t_ns, rows[topic][k].tobytes()
            if tick % MARKER_EVERY == 0:
                yield 'mechanism/markers', t_ns, rows['mechanism/markers'][k].tobytes()
            if tick % DIAGNOSTIC_EVERY == 0 or level != last_level:
                yield '/diagnostics', t_ns, diagnostics_payload(t_ns, level)
                last_level = level


def generate_split(directory: Path, hours: int) -> dict[str, Any]:
    """A bag of ``hours`` one-hour files, each written by rosbags' rosbag2 Writer."""
    g = gk.load_geometry()
    p = Payloads()
    per_file = 3600 * RATE_HZ
    started = time.perf_counter()
    directory.mkdir(parents=True)
    infos, names = [], []
    for i in range(hours):
        staging = directory.parent / f'.{directory.name}_{i}'
        writer = Rosbag2Writer(staging, version=9, storage_plugin=StoragePlugin.MCAP)
        writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        with writer:
            connections = {topic: writer.add_connection(topic, type_name, typestore=STORE)
                           for topic, type_name in TOPICS}
            write = writer.write
            for topic, t_ns, data in _hour_messages(p, g, i * per_file, per_file):
                write(connections[topic], t_ns, data)
        names.append(f'{directory.name}_{i}.mcap')
        (staging / f'{staging.name}.mcap').rename(directory / names[-1])
        infos.append(yaml.safe_load((staging / 'metadata.yaml').read_text())[
            'rosbag2_bagfile_information'])
        shutil.rmtree(staging)
    info = dict(infos[0])
    start = infos[0]['starting_time']['nanoseconds_since_epoch']
    end = infos[-1]['starting_time']['nanoseconds_since_epoch'] + infos[-1]['duration'][
        'nanoseconds']
    counts: dict[str, dict[str, Any]] = {}
    for part in infos:
        for entry in part['topics_with_message_count']:
            name = entry['topic_metadata']['name']
            counts.setdefault(name, {**entry, 'message_count': 0})['message_count'] += entry[
                'message_count']
    info.update(duration={'nanoseconds': end - start},
                message_count=sum(part['message_count'] for part in infos),
                topics_with_message_count=list(counts.values()), relative_file_paths=names,
                files=[{'path': n, 'starting_time': part['starting_time'],
                        'duration': part['duration'], 'message_count': part['message_count']}
                       for n, part in zip(names, infos, strict=True)])
    (directory / 'metadata.yaml').write_text(yaml.safe_dump(
        {'rosbag2_bagfile_information': info}, sort_keys=False))
    return {'messages': info['message_count'], 'seconds': time.perf_counter() - started,
            'bytes': sum((directory / n).stat().st_size for n in names)}


# The analysis in a fresh process that reports its own image's peak RSS (VmHWM): a child's
# ru_maxrss would include the RSS of the fork of this (large) process before its exec.
_MEASURED = ('import sys\n'
             'from gear_kinematics.cli.main import main\n'
             'code = main(sys.argv[1:])\n'
             'with open("/proc/self/status") as status:\n'
             '    peak = [line for line in status if line.startswith("VmHWM")]\n'
             'sys.stderr.write("\\n" + peak[0])\n'
             'sys.exit(code)\n')


def analyze_once(path: Path) -> tuple[float, int, dict[str, Any]]:
    """Wall time and peak RSS (KiB) of one ``analyze --json`` in a fresh process; its JSON."""
    command = [sys.executable, '-c', _MEASURED, 'analyze', str(path), '--json']
    started = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - started
    if done.returncode != 0:
        raise SystemExit(f'analyze failed ({done.returncode}): {done.stderr.strip()}')
    peak_kb = int(done.stderr.rsplit('VmHWM:', 1)[1].split()[0])
    return wall, peak_kb, json.loads(done.stdout)


def soak(lengths: list[int], keep: str | None) -> None:
    """Split bags of each length: analyze's time and peak RSS against the length."""
    with tempfile.TemporaryDirectory(prefix='bench_soak_') as tmp:
        root = Path(keep) if keep else Path(tmp)
        rows = []
        for hours in lengths:
            directory = root / f'soak_{hours}h'
            if (directory / 'metadata.yaml').is_file():
                print(f'reusing {directory}')
            else:
                info = generate_split(directory, hours)
                print(f'generated {hours} h at {RATE_HZ} Hz in {hours} files: '
                      f'{info["messages"]} messages, {info["bytes"] / 1e6:.0f} MB, in '
                      f'{info["seconds"]:.0f} s (rosbags rosbag2 Writer)', flush=True)
            wall, peak_kb, result = analyze_once(directory)
            rows.append((hours, wall, peak_kb, result))
            print(f'  {hours} h: analyze {wall:.1f} s, {result["message_count"] / wall:,.0f} '
                  f'messages/s, peak RSS {peak_kb / 1024:.0f} MiB, load average '
                  f'{os.getloadavg()[0]:.2f}', flush=True)
        print(f'{"hours":>5} {"files":>5} {"messages":>10} {"analyze s":>9} {"s/hour":>7} '
              f'{"msg/s":>9} {"peak RSS MiB":>12}')
        for hours, wall, peak_kb, result in rows:
            print(f'{hours:>5} {hours:>5} '
                  f'{result["message_count"]:>10} {wall:>9.1f} {wall / hours:>7.1f} '
                  f'{result["message_count"] / wall:>9,.0f} {peak_kb / 1024:>12.0f}')
        first, last = rows[0], rows[-1]
        bound = 1.25 * first[2] / 1024 + 64
        print(f'peak RSS of {last[0]} h {last[2] / 1024:.0f} MiB <= 1.25 x {first[0]} h '
              f'({first[2] / 1024:.0f} MiB) + 64 = {bound:.0f} MiB: '
              f'{"PASS" if last[2] / 1024 <= bound else "FAIL"}')
        print(f'time per hour: {", ".join(f"{w / h:.1f} s ({h} h)" for h, w, _, _ in rows)}')


# --- timing ------------------------------------------------------------------------------

def time_cli(path: Path, repeat: int) -> tuple[list[float], dict[str, Any], int]:
    """Wall times of the CLI in fresh processes; its JSON; the peak RSS of the children."""
    command = [sys.executable, '-m', 'gear_kinematics.cli', 'analyze', str(path), '--json']
    times, result = [], {}
    for _ in range(repeat):
        started = time.perf_counter()
        done = subprocess.run(command, capture_output=True, text=True, check=False)
        times.append(time.perf_counter() - started)
        if done.returncode != 0:
            raise SystemExit(f'analyze failed ({done.returncode}): {done.stderr.strip()}')
        result = json.loads(done.stdout)
    peak_kb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return times, result, peak_kb


def time_phases(path: Path) -> dict[str, float]:
    """Read-and-decode and model-and-compare times, in this process."""
    started = time.perf_counter()
    recording = read_recording(path)
    read_s = time.perf_counter() - started
    started = time.perf_counter()
    analyze_recording(recording, gk.load_geometry())
    return {'read_decode_s': read_s, 'model_compare_s': time.perf_counter() - started}


def mcap_ros2_per_message_us(path: Path, seconds: float) -> tuple[float, int]:
    """Per-message cost of mcap_ros2's decoded iteration over the first ``seconds``."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    end_ns = T0_NS + int(seconds * 1e9)
    n = 0
    with open(path, 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        started = time.perf_counter()
        for _ in reader.iter_decoded_messages(ending_before=end_ns, log_time_order=False):
            n += 1
        elapsed = time.perf_counter() - started
    return 1e6 * elapsed / max(n, 1), n


def main() -> int:
    """Generate (or reuse) the recording, time analyze on it, print the numbers."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--minutes', type=float, default=60.0)
    parser.add_argument('--repeat', type=int, default=3)
    parser.add_argument('--keep', metavar='DIR', help='write the recording here once, reuse it')
    parser.add_argument('--soak', metavar='H,H', help='split bags of these many hours instead: '
                        'analyze time and peak RSS against the length (e.g. 1,3)')
    args = parser.parse_args()

    print(calibration_line(), flush=True)
    if args.soak:
        soak([int(h) for h in args.soak.split(',')], args.keep)
        return 0
    print(f'python {platform.python_version()}, numpy {np.__version__}, {os.cpu_count()} '
          f'CPUs, load average {os.getloadavg()[0]:.2f} (1 min) at start')
    with tempfile.TemporaryDirectory(prefix='bench_analyze_') as tmp:
        directory = Path(args.keep) if args.keep else Path(tmp) / 'bench_1h'
        path = directory / f'{directory.name}_0.mcap'
        if path.is_file():
            print(f'reusing {path} ({path.stat().st_size / 1e6:.1f} MB)')
        else:
            directory.mkdir(parents=True, exist_ok=True)
            info = generate(path, args.minutes)
            total = sum(info['counts'].values())
            print(f'generated {args.minutes:g} min at {RATE_HZ} Hz: {total} messages, '
                  f'{info["bytes"] / 1e6:.1f} MB, in {info["seconds"]:.1f} s')
            for topic, n in info['counts'].items():
                print(f'  {topic:<20} {n:>8}')

        times, result, peak_kb = time_cli(directory, args.repeat)
        load = os.getloadavg()[0]
        total = result['message_count']
        median = statistics.median(times)
        verdict = 'PASS' if median <= TARGET_S else 'FAIL'
        print(f'analyze (CLI, fresh process, --json) x{args.repeat}: median {median:.2f} s '
              f'(min {min(times):.2f}, max {max(times):.2f}); {total / median:,.0f} messages/s; '
              f'peak RSS {peak_kb / 1024:.0f} MiB; load average {load:.2f} after')
        print(f'  target <= {TARGET_S:.0f} s: {verdict} ({median / TARGET_S:.0%} of the budget)')
        d = result['decoding']
        print(f'  decoding: {d["bulk"]} bulk, {d["generic"]} generic, {d["verified"]} '
              f'cross-checked; read mode {result["read_mode"]}; dyad WARN '
              f'{result["dyad_warn_s"]:.1f} s, criterion met {result["criterion_met"]}')
        worst = max(v['max_abs_error_mm'] for v in result['max_deviation'][
            'mechanism/joints'].values())
        print(f'  largest mechanism/joints deviation {worst:.2e} mm over '
              f'{result["duration_s"]:.0f} s')

        cut = Path(tmp) / 'crashed.mcap'
        with open(path, 'rb') as source, open(cut, 'wb') as target:
            target.write(source.read(int(0.9 * path.stat().st_size)))
        crashed, crashed_result, _ = time_cli(cut, 1)
        print(f'analyze of the same file cut at 90 % (no summary: {crashed_result["read_mode"]}'
              f' read, complete {crashed_result["complete"]}): {crashed[0]:.2f} s for '
              f'{crashed_result["message_count"]} messages')
        cut.unlink()

        phases = time_phases(directory)
        print(f'in process: read and decode {phases["read_decode_s"]:.2f} s, model and '
              f'comparison {phases["model_compare_s"]:.2f} s')
        per_us, n = mcap_ros2_per_message_us(path, BASELINE_S)
        ours_us = 1e6 * phases['read_decode_s'] / total
        print(f'mcap_ros2 iter_decoded_messages over the first {BASELINE_S:.0f} s ({n} '
              f'messages): {per_us:.1f} us/message, so ~{per_us * total / 1e6:.0f} s for the '
              f'whole recording; analyze reads and decodes at {ours_us:.2f} us/message '
              f'({per_us / ours_us:.0f}x less)')
        if not math.isfinite(median):
            return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
