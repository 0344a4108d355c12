"""A recording process for test_recorder: records until it is killed, or until a file limit.

``record_child.py DIR --mode kill`` writes ``actuator/length`` (Float64, data = tick number)
and ``joint_states`` every tick at ``--rate-hz``, prints ``ready`` once the bag is open, and
runs until it is killed; ``--max-bag-duration-s`` splits its recording. ``--mode fsize`` sets
RLIMIT_FSIZE to ``--limit-bytes`` (a full disk as the recorder sees it: writes fail with
EFBIG), writes ``--messages`` messages as fast as it can (waiting after the first half until
the writer has failed), closes, and prints one JSON line of what the recorder reported.
"""

import argparse
import json
import resource
import signal
import sys
import time

from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from gear_kinematics.bag.writer import Recorder, TopicSpec

TOPICS = [TopicSpec('actuator/length', 'std_msgs/msg/Float64'),
          TopicSpec('joint_states', 'sensor_msgs/msg/JointState')]


def _joint_state(tick: int) -> JointState:
    msg = JointState()
    msg.header.frame_id = 'gear_base'
    msg.name = [f'joint_{c}' for c in 'ABCDEFG']
    msg.position = [0.001 * tick + i for i in range(7)]
    return msg


def _kill_mode(args: argparse.Namespace) -> int:
    recorder = Recorder(args.directory, topics=TOPICS,
                        max_bag_duration_s=args.max_bag_duration_s)
    if recorder.error:
        print(json.dumps({'error': recorder.error}), flush=True)
        return 1
    print('ready', flush=True)
    period_ns = int(1e9 / args.rate_hz)
    next_ns = time.monotonic_ns()
    tick = 0
    while True:
        now_ns = time.time_ns()
        recorder.write('actuator/length', Float64(data=float(tick)), now_ns)
        recorder.write('joint_states', _joint_state(tick), now_ns)
        tick += 1
        next_ns += period_ns
        delay_ns = next_ns - time.monotonic_ns()
        if delay_ns > 0:
            time.sleep(delay_ns / 1e9)


def _fsize_mode(args: argparse.Namespace) -> int:
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails, EFBIG
    resource.setrlimit(resource.RLIMIT_FSIZE, (args.limit_bytes, args.limit_bytes))
    recorder = Recorder(args.directory, topics=TOPICS, flush_interval_s=0.05)
    queued = 0
    raised = None
    try:
        for tick in range(args.messages):
            queued += recorder.write('joint_states', _joint_state(tick), time.time_ns())
            if tick == args.messages // 2:
                # Wait for the writer thread to hit the limit (its flush every 0.05 s writes
                # this first half, over 80 kB), so that the second half is written after the
                # failure: a starved writer would otherwise take every message before its
                # first flush, and fail only then.
                deadline = time.monotonic() + 30.0
                while recorder.error is None and time.monotonic() < deadline:
                    time.sleep(0.01)
        recorder.close()
    except BaseException as exc:  # the point of the test: nothing may come out of here
        raised = repr(exc)
    stats = recorder.stats
    print(json.dumps({'error': recorder.error, 'raised': raised, 'queued': queued,
                      'written': sum(stats.written.values()), 'dropped': stats.dropped}),
          flush=True)
    return 0


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument('directory')
    parser.add_argument('--mode', choices=('kill', 'fsize'), required=True)
    parser.add_argument('--rate-hz', type=float, default=1000.0)
    parser.add_argument('--limit-bytes', type=int, default=200_000)
    parser.add_argument('--messages', type=int, default=4000)
    parser.add_argument('--max-bag-duration-s', type=float, default=0.0)
    args = parser.parse_args()
    return _kill_mode(args) if args.mode == 'kill' else _fsize_mode(args)


if __name__ == '__main__':
    sys.exit(main())
