"""Benchmark of :class:`gear_kinematics.bag.writer.Recorder` (``python bench/bench_recorder.py``).

Three measurements on the node's realistic mix (per 1 kHz tick a JointState of 7 joints, a
MultiDOFJointTrajectory of the 9 mobile joints and the Float64 input; a MarkerArray of 14
markers at 10 Hz; a DiagnosticArray of 3 statuses at 1 Hz):

1. CDR serialization per message on the caller's thread, for each type: the recorder's
   :class:`~gear_kinematics.wire.serialize.ObjectSerializer` (rosbags' serializer, what
   ``write`` does with a message object), against ``rclpy.serialization.serialize_message``
   (fast, but its length is the rmw's estimate, 4 bytes long for a JointState with an empty
   sequence). Raw CDR given to ``write`` is recorded as it is: no serialization at all.
2. Throughput: the mix written as fast as the caller can, until ``close()`` has finished the
   file and metadata.yaml; messages/s and MB/s (CDR bytes, and file bytes after zstd).
3. The cost of ``write()`` on the caller's thread at the real 1 kHz pace, with the writer
   thread compressing and fsyncing alongside: median and p99 per topic, in us; once with
   message objects, once with their CDR bytes (what the node gives it, serialized once).
4. The cost of a split on the writer thread (finish the file, open the next, rewrite
   metadata.yaml): the writer thread's CPU (``RecorderStats.writer_cpu_s``) for the same
   messages written into one file and into ``SPLITS + 1`` files, interleaved rounds.

The machine is shared and noisy: comparisons run interleaved, in alternating order, over
several rounds, and the table reports medians and ratios of medians, never one bare time.
"""

from __future__ import annotations

from collections.abc import Callable
import gc
import math
import os
from pathlib import Path
import platform
import statistics
import sys
import tempfile
import time
from typing import Any

from builtin_interfaces.msg import Time
from calibration import calibration_line
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, Transform, Twist
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import ColorRGBA, Float64
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint
from visualization_msgs.msg import Marker, MarkerArray

from gear_kinematics.bag.writer import Recorder, TopicSpec
from gear_kinematics.model.topology import MOBILE_JOINTS
from gear_kinematics.wire.serialize import ObjectSerializer

ROUNDS = 7             # interleaved rounds per comparison; medians over them
CALLS = 400            # calls per candidate per round in measurement 1
THROUGHPUT_TICKS = 5000  # 5 s of the 1 kHz mix per throughput run
THROUGHPUT_RUNS = 5
PACED_S = 3.0          # measurement 3: seconds at the real 1 kHz pace
RATE_HZ = 1000.0
FIXED = ('A', 'C', 'G')
POOL = 500             # distinct messages per topic cycled through in measurement 2
SLOW = ('mechanism/markers', '/diagnostics')  # published every 100 / 1000 ticks
SPLITS = 20            # measurement 4: splits per recording
SPLIT_TICKS = 100      # measurement 4: ticks of the mix in each file

TOPICS = [
    TopicSpec('actuator/length', 'std_msgs/msg/Float64'),
    TopicSpec('joint_states', 'sensor_msgs/msg/JointState'),
    TopicSpec('mechanism/joints', 'trajectory_msgs/msg/MultiDOFJointTrajectory'),
    TopicSpec('mechanism/markers', 'visualization_msgs/msg/MarkerArray'),
    TopicSpec('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray'),
    TopicSpec('gear/position', 'std_msgs/msg/String', {'depth': 1,
                                                       'durability': 'transient_local'}),
]
TYPES = {t.name: t.type_name for t in TOPICS}


def _stamp(tick: int) -> Time:
    return Time(sec=1_760_000_000 + tick // 1000, nanosec=(tick % 1000) * 1_000_000)


def joint_state(tick: int) -> JointState:
    """The 7-joint JointState of one tick."""
    msg = JointState()
    msg.header.stamp = _stamp(tick)
    msg.header.frame_id = 'gear_base'
    msg.name = [f'joint_{c}' for c in 'ABCDEFG']
    msg.position = [0.1 * i + 1e-4 * tick for i in range(7)]
    msg.velocity = [0.01 * i for i in range(7)]
    return msg  # effort empty, as the node sends it


def trajectory(tick: int) -> MultiDOFJointTrajectory:
    """The node's mechanism/joints message: the 9 mobile joints."""
    n = len(MOBILE_JOINTS)
    point = MultiDOFJointTrajectoryPoint(transforms=[Transform() for _ in range(n)],
                                         velocities=[Twist() for _ in range(n)],
                                         accelerations=[Twist() for _ in range(n)])
    for i, (t, v, a) in enumerate(zip(point.transforms, point.velocities,
                                      point.accelerations, strict=True)):
        t.rotation.w = 1.0
        t.translation.x, t.translation.y = 0.1 * i + 1e-5 * tick, -0.05 * i
        v.linear.x, v.linear.y = 0.01 * i, 0.02
        a.linear.x, a.linear.y = -0.001 * i, 0.0
    msg = MultiDOFJointTrajectory(joint_names=list(MOBILE_JOINTS), points=[point])
    msg.header.stamp = _stamp(tick)
    msg.header.frame_id = 'gear_base'
    return msg


def markers(tick: int) -> MarkerArray:
    """The node's 14 markers: links, joints and a label per joint."""
    def marker(marker_id: int, kind: int, ns: str) -> Marker:
        m = Marker(ns=ns, id=marker_id, type=kind, action=Marker.ADD)
        m.header.frame_id = 'gear_base'
        m.header.stamp = _stamp(tick)
        m.pose.orientation.w = 1.0
        return m

    names = FIXED + MOBILE_JOINTS
    lines = marker(0, Marker.LINE_LIST, 'links')
    lines.scale.x = 0.01
    lines.color = ColorRGBA(r=0.2, g=0.4, b=0.9, a=1.0)
    lines.points = [Point(x=0.01 * i, y=0.02 * i) for i in range(18)]
    joints = marker(1, Marker.SPHERE_LIST, 'joints')
    joints.scale.x = joints.scale.y = joints.scale.z = 0.03
    joints.points = [Point(x=0.01 * i, y=0.02 * i) for i in range(len(names))]
    texts = []
    for i, name in enumerate(names):
        text = marker(2 + i, Marker.TEXT_VIEW_FACING, 'labels')
        text.text = name
        text.scale.z = 0.05
        text.pose.position.x, text.pose.position.y, text.pose.position.z = 0.01 * i, 0.02, 0.03
        text.color = ColorRGBA(r=1.0, g=1.0, b=1.0, a=1.0)
        texts.append(text)
    return MarkerArray(markers=[lines, joints] + texts)


def diagnostics(tick: int) -> DiagnosticArray:
    """Three statuses with key-values, as the node's /diagnostics."""
    statuses = []
    for name in ('Actuator input', 'Guiding dyad', 'Transmission angle at B'):
        status = DiagnosticStatus(level=DiagnosticStatus.OK, name=f'gear_kinematics: {name}',
                                  message='ok', hardware_id='left_main_gear')
        status.values = [KeyValue(key='value_rad', value=f'{0.7 + 1e-6 * tick:.6g}'),
                         KeyValue(key='limit_rad', value='0.698132')]
        statuses.append(status)
    msg = DiagnosticArray(status=statuses)
    msg.header.stamp = _stamp(tick)
    return msg


def length(tick: int) -> Float64:
    """The actuator length input, m."""
    return Float64(data=0.4125 + 1e-6 * tick)


MAKERS: dict[str, Callable[[int], Any]] = {
    'joint_states': joint_state, 'mechanism/joints': trajectory, 'actuator/length': length,
    'mechanism/markers': markers, '/diagnostics': diagnostics}


def mix(tick: int) -> list[str]:
    """The topics published at ``tick`` of the 1 kHz loop."""
    topics = ['joint_states', 'mechanism/joints', 'actuator/length']
    if tick % 100 == 0:
        topics.append('mechanism/markers')
    if tick % 1000 == 0:
        topics.append('/diagnostics')
    return topics


def _per_call_us(fn: Callable[[], Any], calls: int) -> float:
    start = time.perf_counter_ns()
    for _ in range(calls):
        fn()
    return (time.perf_counter_ns() - start) / calls / 1e3


def measure_serialization() -> list[tuple[str, dict[str, float], int, int]]:
    """Median us per message of each way of making CDR, interleaved over ROUNDS rounds."""
    serializer = ObjectSerializer(dict.fromkeys(TYPES[t] for t in MAKERS))
    rows = []
    for topic, make in MAKERS.items():
        type_name = TYPES[topic]
        msg = make(3)
        candidates: dict[str, Callable[[], Any]] = {
            'recorder': lambda msg=msg, name=type_name: serializer.serialize(msg, name),
            'rclpy': lambda msg=msg: serialize_message(msg),
        }
        for fn in candidates.values():
            _per_call_us(fn, 50)  # warm up (code generation, type support import)
        samples: dict[str, list[float]] = {name: [] for name in candidates}
        for r in range(ROUNDS):
            order = list(candidates) if r % 2 == 0 else list(reversed(candidates))
            for name in order:
                samples[name].append(_per_call_us(candidates[name], CALLS))
        medians = {name: statistics.median(samples[name]) for name in candidates}
        exact = len(serializer.serialize(msg, type_name))
        rows.append((type_name, medians, exact, len(serialize_message(msg))))
    return rows


def measure_throughput(directory: Path) -> list[dict[str, float]]:
    """Write the mix flat out; time from the first write to close() returning."""
    # Varied content, as the node's: a pool of distinct messages, cycled (built beforehand,
    # so the time is the recorder's, not message construction).
    pool = {topic: [make(k) for k in range(0, POOL * 100, 100 if topic in SLOW else 1)][:POOL]
            for topic, make in MAKERS.items()}
    runs = []
    for run in range(THROUGHPUT_RUNS):
        bag = directory / f'throughput_{run}'
        count = 0
        gc.collect()
        start = time.perf_counter()
        with Recorder(bag, topics=TOPICS, queue_size=1_000_000) as recorder:
            start = time.perf_counter()
            for tick in range(THROUGHPUT_TICKS):
                t_ns = 1_760_000_000_000_000_000 + tick * 1_000_000
                for topic in mix(tick):
                    recorder.write(topic, pool[topic][tick % POOL], t_ns)
                    count += 1
            enqueued = time.perf_counter()
        done = time.perf_counter()
        stats = recorder.stats
        assert recorder.error is None and stats.dropped == 0, recorder.error
        runs.append({'messages': count, 'caller_s': enqueued - start, 'total_s': done - start,
                     'cdr_bytes': stats.bytes_written, 'file_bytes': stats.file_bytes})
    return runs


def measure_paced(directory: Path, raw: bool) -> tuple[dict[str, list[float]], Recorder,
                                                     float]:
    """write() timed call by call at the real 1 kHz pace, the writer thread running.

    With ``raw`` the messages are given as their CDR, serialized beforehand (as the node
    does, once for publishing and recording), else as message objects.
    """
    costs: dict[str, list[float]] = {topic: [] for topic in MAKERS}
    templates = {topic: make(0) for topic, make in MAKERS.items()}
    serializer = ObjectSerializer(TYPES.values())
    period_ns = int(1e9 / RATE_HZ)
    ticks = int(PACED_S * RATE_HZ)
    late = 0
    with Recorder(directory / f'paced_{"raw" if raw else "objects"}', topics=TOPICS
                  ) as recorder:
        next_ns = time.monotonic_ns()
        for tick in range(ticks):
            t_ns = time.time_ns()
            templates['actuator/length'].data = 0.4 + 1e-6 * tick  # the node reuses messages
            for topic in mix(tick):
                message = (serializer.serialize(templates[topic], TYPES[topic]) if raw
                           else templates[topic])
                start = time.perf_counter_ns()
                recorder.write(topic, message, t_ns)
                costs[topic].append((time.perf_counter_ns() - start) / 1e3)
            next_ns += period_ns
            delay = next_ns - time.monotonic_ns()
            if delay > 0:
                time.sleep(delay / 1e9)
            else:
                late += 1
    return costs, recorder, late / ticks


def measure_splits(directory: Path) -> tuple[float, float]:
    """The writer thread's CPU, s, for the same messages in one file and in SPLITS + 1 files.

    Each file's messages span 0.1 s of log time and the files begin 1 s apart, so that
    ``max_bag_duration_s=0.5`` begins a file with the first message of each.
    """
    pool = {topic: make(1) for topic, make in MAKERS.items()}
    samples: dict[bool, list[float]] = {False: [], True: []}
    for r in range(ROUNDS):
        for split in ((False, True) if r % 2 == 0 else (True, False)):
            bag = directory / f'splits_{r}_{int(split)}'
            with Recorder(bag, topics=TOPICS, queue_size=1_000_000,
                          max_bag_duration_s=0.5 if split else 0.0) as recorder:
                for file in range(SPLITS + 1):
                    for tick in range(SPLIT_TICKS):
                        t_ns = 1_760_000_000_000_000_000 + file * 10**9 + tick * 1_000_000
                        for topic in mix(tick):
                            recorder.write(topic, pool[topic], t_ns)
            stats = recorder.stats
            assert recorder.error is None and stats.files == (SPLITS + 1 if split else 1)
            samples[split].append(stats.writer_cpu_s)
    return statistics.median(samples[False]), statistics.median(samples[True])


def _p99(values: list[float]) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, math.ceil(0.99 * len(ordered)) - 1)]


def main() -> int:
    """Run the four measurements and print their tables."""
    print(calibration_line(), flush=True)
    print(f'bench_recorder: Python {platform.python_version()}, {platform.machine()}, '
          f'{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f}')

    print("\n1. CDR per message on the caller's thread, us (median of "
          f'{ROUNDS} interleaved rounds)')
    print(f'{"type":44s} {"bytes":>5s} {"rclpy":>7s} {"recorder":>8s}  {"recorder/rclpy":>14s}')
    for type_name, m, exact, rclpy_len in measure_serialization():
        size = f'{exact}' if exact == rclpy_len else f'{exact}*'
        print(f'{type_name:44s} {size:>5s} {m["rclpy"]:7.1f} {m["recorder"]:8.1f}  '
              f'{m["recorder"] / m["rclpy"]:13.2f}x')
    print('  * rclpy alone wrote more bytes than the CDR holds (its length is the estimate)')
    print('  raw CDR given to write() is recorded as it is: no serialization on that path')

    with tempfile.TemporaryDirectory(prefix='bench_recorder_') as tmp:
        runs = measure_throughput(Path(tmp))
        total = statistics.median(r['messages'] / r['total_s'] for r in runs)
        caller = statistics.median(r['messages'] / r['caller_s'] for r in runs)
        cdr_mb = statistics.median(r['cdr_bytes'] / r['total_s'] / 1e6 for r in runs)
        file_mb = statistics.median(r['file_bytes'] / r['total_s'] / 1e6 for r in runs)
        ratio = statistics.median(r['cdr_bytes'] / r['file_bytes'] for r in runs)
        need = sum(len(mix(t)) for t in range(1000))  # messages per second of the mix
        print(f'\n2. Throughput, {THROUGHPUT_TICKS} ticks of the mix flat out, to close() '
              f'(median of {THROUGHPUT_RUNS} runs)')
        print(f"   {total:10.0f} messages/s  = {total / need:5.1f}x the mix's {need} "
              'messages/s')
        print(f'   {cdr_mb:10.2f} MB/s of CDR, {file_mb:.2f} MB/s to the file '
              f'(zstd {ratio:.1f}:1)')
        print(f'   {caller:10.0f} messages/s accepted by write() alone (serialize + enqueue)')

        for raw in (False, True):
            costs, recorder, late = measure_paced(Path(tmp), raw)
            stats = recorder.stats
            what = 'CDR bytes' if raw else 'message objects'
            print(f"\n3{'b' if raw else 'a'}. write() of {what} on the caller's thread at "
                  f'{RATE_HZ:.0f} Hz for {PACED_S:.0f} s, writer thread running (us)')
            print(f'   {"topic":20s} {"calls":>6s} {"median":>8s} {"p99":>8s} {"max":>8s}')
            for topic, values in costs.items():
                print(f'   {topic:20s} {len(values):6d} {statistics.median(values):8.1f} '
                      f'{_p99(values):8.1f} {max(values):8.1f}')
            per_tick = [a + b + c for a, b, c in zip(costs['joint_states'],
                                                     costs['mechanism/joints'],
                                                     costs['actuator/length'], strict=True)]
            print(f'   {"per 1 kHz tick":20s} {len(per_tick):6d} '
                  f'{statistics.median(per_tick):8.1f} {_p99(per_tick):8.1f} '
                  f'{max(per_tick):8.1f}   ({statistics.median(per_tick) / 10:.1f} % of the '
                  '1 ms period)')
            print(f'   dropped {stats.dropped}, error {recorder.error}, ticks late '
                  f'{100 * late:.1f} %')

        one, split = measure_splits(Path(tmp))
        print(f'\n4. A split on the writer thread: {SPLIT_TICKS} ticks of the mix in each of '
              f'{SPLITS + 1} files, against all of them in one file (median writer thread CPU '
              f'of {ROUNDS} rounds)')
        print(f'   one file {one * 1e3:.1f} ms, {SPLITS + 1} files {split * 1e3:.1f} ms: '
              f'{(split - one) / SPLITS * 1e3:.2f} ms of CPU per split')
    return 0


if __name__ == '__main__':
    sys.exit(main())
