"""The node's recording split by duration and by size, over real Fast DDS.

The node runs in a child process in generate mode at 50 Hz with ``max_bag_duration_s`` or
``max_bag_size_bytes`` set (rosbag2's ``--max-bag-duration`` / ``--max-bag-size``). Each file
of the bag is read alone by mcap's indexed reader and analysed alone by ``gear-kinematics
analyze``; rosbags reads the whole bag. The probe's subscriptions to joint_states and
mechanism/joints are reliable and transient-local, as are the node's publishers here (a QoS
override), so the probe gets every message from the first on however late it matches: what
it received is what the bag must hold, message for message. Waits are for content (messages
received, files on disk), with generous deadlines.
"""

from __future__ import annotations

import collections
import itertools
from pathlib import Path
import signal
import subprocess
import sys
import time
from typing import Any

from lifecycle_msgs.msg import Transition
from mcap.reader import make_reader
from mcap.records import Footer, Message
from mcap.stream_reader import StreamReader
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from ros_harness import node_process, probe, START_S, WAIT_S
from rosbags.rosbag2 import Reader
from sensor_msgs.msg import JointState
from test_managed import LifecycleClient, MANAGED
from trajectory_msgs.msg import MultiDOFJointTrajectory
import yaml

from gear_kinematics.model.config import default_config_path

RATE_HZ = 50.0
PERIOD_NS = int(1e9 / RATE_HZ)
SAMPLES = 350  # about 7 s at RATE_HZ
COUNTED = {'/joint_states': JointState, '/mechanism/joints': MultiDOFJointTrajectory}
TOPICS = {'/joint_states', '/mechanism/joints', '/mechanism/markers', '/diagnostics',
          '/gear/position', '/actuator/length'}
PARAMS = {'rate_hz': RATE_HZ, 'hold_s': 0.5, 'loop': True, 'console_status': False,
          **{f'qos_overrides.{topic}.publisher.durability': 'transient_local'
             for topic in COUNTED}}


def _subscribe(p: Any) -> dict[str, list[int]]:
    """Every message's header stamp (ns) on the counted topics, as the probe receives it."""
    qos = QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
    received: dict[str, list[int]] = {topic: [] for topic in COUNTED}

    def keep(bucket: list[int]) -> Any:
        return lambda msg: bucket.append(msg.header.stamp.sec * 1_000_000_000
                                         + msg.header.stamp.nanosec)

    for topic, msg_type in COUNTED.items():
        p.node.create_subscription(msg_type, topic, keep(received[topic]), qos)
    return received


def _bag_info(bag: Path) -> dict[str, Any]:
    return yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']


def _read_file(path: Path) -> dict[str, Any]:
    """One file alone, through its summary: it fails here unless the file is complete."""
    with open(path, 'rb') as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None, path
        messages = collections.defaultdict(list)
        for _, channel, message in reader.iter_messages(log_time_order=False):
            messages[channel.topic].append((message.log_time, message.sequence))
        channels = {c.topic: dict(c.metadata) for c in summary.channels.values()}
        attachments = {a.name: a.data for a in reader.iter_attachments()}
        records = [yaml.safe_load(m.metadata['serialized_metadata'])
                   for m in reader.iter_metadata() if m.name == 'rosbag2']
    with open(path, 'rb') as stream:
        (footer,) = [r for r in StreamReader(stream).records if isinstance(r, Footer)]
    return {'count': summary.statistics.message_count, 'messages': messages,
            'channels': channels, 'attachments': attachments, 'records': records,
            'data_end': footer.summary_start}


def _recorded(bag: Path) -> dict[str, list[int]]:
    """Log times per topic of the whole bag, as rosbags reads it (in time order)."""
    out: dict[str, list[int]] = collections.defaultdict(list)
    with Reader(bag) as reader:
        for connection, log_ns, _ in reader.messages():
            out[connection.topic].append(log_ns)
    return out


def _wait_for_everything(p: Any, received: dict[str, list[int]], bag: Path) -> None:
    """Spin until the probe holds as many messages as the finished bag (reliable: all come)."""
    recorded = _recorded(bag)
    assert p.spin_until(lambda: all(len(received[t]) >= len(recorded[t]) for t in COUNTED),
                        WAIT_S), {t: (len(received[t]), len(recorded[t])) for t in COUNTED}


def _check_split_bag(bag: Path, received: dict[str, list[int]], **limits: Any) -> list[dict]:
    """Every file complete and self-described; one recording; what the probe received."""
    info = _bag_info(bag)
    names = info['relative_file_paths']
    assert len(names) >= 3 and names == [f'{bag.name}_{n}.mcap' for n in range(len(names))]
    assert sorted(p.name for p in bag.glob('*.mcap')) == sorted(names)
    geometry = default_config_path().read_bytes()
    files = []
    for name, entry in zip(names, info['files'], strict=True):
        f = _read_file(bag / name)
        assert entry['path'] == name and entry['message_count'] == f['count'] > 0
        assert set(f['channels']) == TOPICS
        assert all('offered_qos_profiles' in m for m in f['channels'].values())
        assert f['attachments'] == {'landing_gear.yaml': geometry}
        for record in f['records']:  # the one the file began with, and its own at the end
            parameters = yaml.safe_load(record['custom_data']['gear_kinematics.parameters'])
            assert {k: parameters[k] for k in limits} == limits
        assert f['records'][-1]['relative_file_paths'] == [name]
        files.append(f)
    # rosbags: the whole bag; the counted topics exactly as received, message for message.
    recorded = _recorded(bag)
    assert sum(len(v) for v in recorded.values()) == info['message_count'] == sum(
        f['count'] for f in files)
    for topic in COUNTED:
        assert recorded[topic] == sorted(received[topic]), topic  # generate: stamp = log time
    # At each boundary joint_states goes on: the next sequence number, within two periods.
    for before, after in itertools.pairwise(files):
        last_ns, last_seq = max(before['messages']['/joint_states'])
        first_ns, first_seq = min(after['messages']['/joint_states'])
        assert first_seq == last_seq + 1
        assert 0 < first_ns - last_ns < 2 * PERIOD_NS, first_ns - last_ns
    return files


def _analyze_alone(path: Path) -> None:
    result = subprocess.run([sys.executable, '-m', 'gear_kinematics.cli', 'analyze', str(path),
                             '--json'], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    assert yaml.safe_load(result.stdout)['max_deviation'], result.stdout


def test_split_by_duration(tmp_path):
    """max_bag_duration_s 2: a file a 2 s span; every file reads and analyses alone.

    rosbag2's rule: a message more than the duration after the file's first starts the next
    file, so no file spans more than 2 s and each next one begins just past it.
    """
    bag = tmp_path / 'run'
    with probe() as p, node_process(tmp_path, {**PARAMS, 'record_path': str(bag),
                                               'max_bag_duration_s': 2.0}) as node:
        received = _subscribe(p)
        assert p.spin_until(lambda: len(received['/joint_states']) >= SAMPLES, START_S), \
            node.output()
        code, _ = node.stop(signal.SIGINT)
        assert code == 0, node.output()
        _wait_for_everything(p, received, bag)
    files = _check_split_bag(bag, received, max_bag_duration_s=2.0)
    starts = []
    for f in files:
        times = [t for messages in f['messages'].values() for t, _ in messages]
        assert max(times) - min(times) <= 2_000_000_000
        starts.append(min(times))
    assert all(b - a > 2_000_000_000 for a, b in itertools.pairwise(starts))
    for name in _bag_info(bag)['relative_file_paths']:
        _analyze_alone(bag / name)


def test_managed_node_splits_its_activation_bag_by_size(tmp_path):
    """max_bag_size_bytes 80 kB, managed node: the activation's bag <record>/1 is split.

    Each finished file's data (before its summary) reaches the size and ends within about a
    chunk past it (the size grows as chunks are written, each 0.1 s here).
    """
    record = tmp_path / 'rec'
    limit = 80_000
    with probe() as p, node_process(tmp_path, {**PARAMS, 'record_path': str(record),
                                               'max_bag_size_bytes': limit},
                                    command=MANAGED) as node:
        received = _subscribe(p)
        lc = LifecycleClient(p)
        assert lc.transition(Transition.TRANSITION_CONFIGURE), node.output()
        assert lc.transition(Transition.TRANSITION_ACTIVATE), node.output()
        assert p.spin_until(lambda: len(received['/joint_states']) >= SAMPLES, START_S), \
            node.output()
        assert lc.transition(Transition.TRANSITION_DEACTIVATE), node.output()
        _wait_for_everything(p, received, record / '1')
        code, _ = node.stop()
    assert code == 0, node.output()
    files = _check_split_bag(record / '1', received, max_bag_size_bytes=limit)
    for f in files[:-1]:
        assert limit <= f['data_end'] < limit + 40_000, f['data_end']


def _streamed(path: Path) -> list[int]:
    """Log times of the messages readable from the start of a torn MCAP file."""
    out = []
    with path.open('rb') as stream:
        try:
            for record in StreamReader(stream).records:
                if isinstance(record, Message):
                    out.append(record.log_time)
        except Exception:  # noqa: BLE001 - the torn tail of a killed writer ends the stream
            pass
    return out


def test_sigkill_in_the_third_file_then_recover(tmp_path):
    """SIGKILL half way through the third file: recover repairs it and leaves the others.

    The first two files are finished (complete, listed with their counts in metadata.yaml,
    which lists the third too) and recover leaves their bytes as they are; the third is
    rewritten from every message flushed before the kill; metadata.yaml lists all three.
    """
    bag = tmp_path / 'run'
    third = bag / 'run_2.mcap'

    def half_way() -> bool:
        times = _streamed(third) if third.exists() else []
        return bool(times) and max(times) - min(times) >= 750_000_000

    with node_process(tmp_path, {**PARAMS, 'record_path': str(bag),
                                 'max_bag_duration_s': 1.5}) as node:
        deadline = time.monotonic() + START_S + WAIT_S
        while not half_way() and node.alive() and time.monotonic() < deadline:
            time.sleep(0.05)
        assert half_way(), node.output()
        node.process.send_signal(signal.SIGKILL)
        node.process.wait(timeout=WAIT_S)
    assert sorted(p.name for p in bag.glob('*.mcap')) == ['run_0.mcap', 'run_1.mcap',
                                                          'run_2.mcap']
    listed = _bag_info(bag)
    assert listed['relative_file_paths'] == ['run_0.mcap', 'run_1.mcap', 'run_2.mcap']
    finished = {name: (bag / name).read_bytes() for name in ('run_0.mcap', 'run_1.mcap')}
    streamed = _streamed(third)
    result = subprocess.run([sys.executable, '-m', 'gear_kinematics.cli', 'recover', str(bag)],
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    assert {name: (bag / name).read_bytes() for name in finished} == finished
    assert (bag / 'run_2.mcap.orig').exists() and not (bag / 'run_0.mcap.orig').exists()
    info = _bag_info(bag)
    assert info['relative_file_paths'] == ['run_0.mcap', 'run_1.mcap', 'run_2.mcap']
    counts = [_read_file(bag / name)['count'] for name in info['relative_file_paths']]
    assert counts[2] == len(streamed) > 0
    assert counts[:2] == [f['message_count'] for f in listed['files'][:2]]
    assert [f['message_count'] for f in info['files']] == counts
    assert sum(len(v) for v in _recorded(bag).values()) == info['message_count'] == sum(counts)


@pytest.mark.parametrize('params, line', [
    ({'max_bag_duration_s': -1.0}, 'max_bag_duration_s: expected a number >= 0, got -1.0'),
    ({'max_bag_duration_s': 'long'}, "max_bag_duration_s: expected a number >= 0, got 'long'"),
    ({'max_bag_size_bytes': -5}, 'max_bag_size_bytes: expected an integer >= 0, got -5'),
    ({'max_bag_size_bytes': 'big'}, "max_bag_size_bytes: expected an integer >= 0, got 'big'"),
    ({'max_bag_size_bytes': 1.5e6},
     'max_bag_size_bytes: expected an integer >= 0, got 1500000.0'),
])
def test_a_bad_limit_is_a_one_line_start_error(tmp_path, params, line):
    """A negative or non-numeric limit: `cannot start: <name>: ...`, one line, exit 2."""
    with node_process(tmp_path, {'record_path': str(tmp_path / 'bag'), **params}) as node:
        code = node.process.wait(timeout=START_S)
        out = node.output()
    assert code == 2, out
    fatal = [text for text in out.splitlines() if 'cannot start' in text]
    assert len(fatal) == 1 and fatal[0].split('cannot start: ', 1)[1] == line, out
    assert 'Traceback' not in out and not (tmp_path / 'bag').exists()
