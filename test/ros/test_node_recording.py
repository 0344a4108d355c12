"""The node's own recording (issue: MCAP recording), read back by independent readers.

The node runs in a child process over real Fast DDS; the bag it writes is read with
rosbags (strict CDR sizes) and with the mcap reader + mcap-ros2-support. Waits are for
content (messages received, records on disk), with generous deadlines.
"""

from __future__ import annotations

import collections
import logging
import math
from pathlib import Path
import signal
import subprocess
import sys
import warnings

from diagnostic_msgs.msg import DiagnosticArray
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader
from mcap_ros2.decoder import DecoderFactory
import pytest
from ros_harness import node_process, probe, RELIABLE_INPUT, START_S, statuses, WAIT_S
from rosbags.highlevel import AnyReader
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
import yaml

RECORDED_TOPICS = {'/joint_states', '/mechanism/joints', '/mechanism/markers', '/diagnostics',
                   '/gear/position', '/actuator/length'}


def _read_rosbags(bag: Path) -> dict[str, list]:
    out: dict[str, list] = collections.defaultdict(list)
    with AnyReader([bag]) as reader:
        for connection, t_ns, raw in reader.messages():
            out[connection.topic].append((t_ns, reader.deserialize(raw, connection.msgtype)))
    return out


def _read_mcap(path: Path) -> dict[str, list]:
    out: dict[str, list] = collections.defaultdict(list)
    with path.open('rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == 'ros2'
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            assert schema.encoding == 'ros2msg' and channel.message_encoding == 'cdr'
            assert 'offered_qos_profiles' in channel.metadata
            out[channel.topic].append((message.log_time, decoded))
    return out


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_generate_recording_round_trip(tmp_path, caplog, sig):
    """SIGINT or SIGTERM finishes a bag both readers accept, with no warning, as sent."""
    bag = tmp_path / 'bag'
    with probe() as p, node_process(tmp_path, {'record_path': str(bag), 'hold_s': 0.2,
                                               'rate_hz': 100.0}) as node:
        js = p.subscribe(JointState, 'joint_states')
        assert p.spin_until(lambda: len(js) > 150, START_S), node.output()
        code, _ = node.stop(sig)
    assert code == 0
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['storage_identifier'] == 'mcap'
    counts = {t['topic_metadata']['name']: t['message_count']
              for t in meta['topics_with_message_count']}
    assert set(counts) == RECORDED_TOPICS
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        caplog.set_level(logging.WARNING)
        by_rosbags = _read_rosbags(bag)
        by_mcap = _read_mcap(bag / meta['relative_file_paths'][0])
    assert not [r for r in caplog.records if r.levelno >= logging.WARNING]
    for topic in RECORDED_TOPICS:
        assert len(by_rosbags[topic]) == len(by_mcap[topic]) == counts[topic] > 0, topic
    assert meta['message_count'] == sum(counts.values())
    # Field by field: every joint_states the probe received is in the bag, identical.
    recorded = {(m.header.stamp.sec, m.header.stamp.nanosec): m
                for _, m in by_rosbags['/joint_states']}
    decoded = {(m.header.stamp.sec, m.header.stamp.nanosec): m
               for _, m in by_mcap['/joint_states']}
    for _, live in js:
        key = (live.header.stamp.sec, live.header.stamp.nanosec)
        for copy in (recorded[key], decoded[key]):
            assert list(copy.name) == list(live.name)
            assert list(copy.position) == list(live.position)
            assert list(copy.velocity) == list(live.velocity)
            assert copy.header.frame_id == live.header.frame_id
    # The recorded input is the law the outputs were solved at.
    lengths = [m.data for _, m in by_rosbags['/actuator/length']]
    assert [m.position[0] for _, m in by_rosbags['/joint_states']][:len(lengths)] == \
        pytest.approx(lengths[:len(by_rosbags['/joint_states'])], abs=1e-15)
    positions = [m.data for _, m in by_rosbags['/gear/position']]
    assert positions[0] == 'DOWN'


def test_subscribe_recording_keeps_bad_input(tmp_path):
    """The input stream is recorded as received, bad samples included; outputs only valid."""
    bag = tmp_path / 'bag'
    sent = [0.50, math.nan, 0.51, -1.0, 0.52]
    with probe() as p, node_process(tmp_path, {'mode': 'subscribe', **RELIABLE_INPUT,
                                               'record_path': str(bag)}) as node:
        pub = p.node.create_publisher(Float64, 'actuator/length', 100)
        js = p.subscribe(JointState, 'joint_states')
        assert p.spin_until(lambda: pub.get_subscription_count() > 0, START_S), node.output()
        for value in sent:
            pub.publish(Float64(data=value))
        # The three valid samples answered: the node has taken all five.
        assert p.spin_until(lambda: len(js) == 3, WAIT_S), node.output()
        code, _ = node.stop(signal.SIGINT)
    assert code == 0
    recorded = _read_rosbags(bag)
    inputs = [m.data for _, m in recorded['/actuator/length']]
    assert len(inputs) == len(sent)
    assert [v for v in inputs if not math.isnan(v)] == [v for v in sent if not math.isnan(v)]
    assert [m.position[0] for _, m in recorded['/joint_states']] == pytest.approx(
        [0.50, 0.51, 0.52], abs=1e-15)


def _streamed_log_times(mcap_path: Path) -> list[int]:
    """Log times of the messages readable from the start of a (growing or torn) MCAP file."""
    streamed = []
    with mcap_path.open('rb') as stream:
        try:
            for record in StreamReader(stream, skip_magic=False).records:
                if type(record).__name__ == 'Message':
                    streamed.append(record.log_time)
        except Exception:  # noqa: BLE001 - the torn tail of a killed writer ends the stream
            pass
    return streamed


def test_sigkill_then_recover(tmp_path):
    """After SIGKILL what was flushed stays readable; `recover` indexes the file.

    The recorder closes a chunk every flush interval: the test waits until the file holds a
    message past the 400th live joint_states (2 s at 200 Hz), kills the node, and finds that
    message still there. How far the file lags the live stream is the recorder benchmark's
    business, not a test's.
    """
    bag = tmp_path / 'bag'
    with probe() as p, node_process(tmp_path, {'record_path': str(bag), 'hold_s': 0.1,
                                               'rate_hz': 200.0}) as node:
        js = p.subscribe(JointState, 'joint_states')
        assert p.spin_until(lambda: len(js) > 400, START_S), node.output()
        mark = js[400][1].header.stamp
        mark_ns = mark.sec * 1_000_000_000 + mark.nanosec
        mcap_paths = list(bag.glob('*.mcap'))
        assert mcap_paths, node.output()

        def flushed_past_mark() -> bool:
            p.spin_for(0.1)
            return max(_streamed_log_times(mcap_paths[0]), default=0) >= mark_ns

        assert p.spin_until(flushed_past_mark, WAIT_S), node.output()
        node.process.send_signal(signal.SIGKILL)
        node.process.wait(timeout=WAIT_S)
    assert not (bag / 'metadata.yaml').exists()
    mcap_path = next(bag.glob('*.mcap'))
    streamed = _streamed_log_times(mcap_path)
    assert streamed and max(streamed) >= mark_ns
    result = subprocess.run([sys.executable, '-m', 'gear_kinematics.cli', 'recover', str(bag)],
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['message_count'] == len(streamed)
    with mcap_path.open('rb') as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None and summary.chunk_indexes
    assert summary.statistics.message_count == len(streamed)
    assert sum(len(v) for v in _read_rosbags(bag).values()) == len(streamed)


def test_unwritable_record_path_keeps_publishing(tmp_path):
    """An unwritable record path: one clear error line, an ERROR diagnostic, publishing on."""
    blocker = tmp_path / 'a_file'
    blocker.write_text('not a directory')
    with probe() as p, node_process(tmp_path, {'record_path': str(blocker / 'bag'),
                                               'rate_hz': 50.0}) as node:
        js = p.subscribe(JointState, 'joint_states')
        diags = p.subscribe(DiagnosticArray, '/diagnostics', depth=100)
        name = 'gear_kinematics: Recorder'
        assert p.spin_until(lambda: any(statuses(a).get(name, (None,))[0] == 2
                                        for _, a in diags), START_S), node.output()
        n = len(js)
        assert p.spin_until(lambda: len(js) > n + 10, WAIT_S)   # publishing goes on
        assert node.alive()
        code, _ = node.stop()
        out = node.output()
    assert code == 0
    errors = [line for line in out.splitlines() if '[ERROR]' in line]
    assert len(errors) == 1 and 'a_file' in errors[0], out
    assert 'Traceback' not in out


def test_offline_tools_on_a_node_recording(tmp_path):
    """analyze, compare and plot read the node's own recording (holds and all).

    Its outputs are the model at the recorded lengths, so analyze's deviations and compare's
    RMSE (Eq. 30) are at rounding level; compare keeps only the stroke at the law's rate.
    """
    import json
    bag = tmp_path / 'bag'
    with probe() as p, node_process(tmp_path, {'record_path': str(bag), 'hold_s': 0.3,
                                               'rate_hz': 100.0}) as node:
        js = p.subscribe(JointState, 'joint_states')
        assert p.spin_until(lambda: len(js) > 120, START_S), node.output()
        code, _ = node.stop(signal.SIGINT)
    assert code == 0

    def cli(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, '-m', 'gear_kinematics.cli', *args],
                              capture_output=True, text=True, timeout=300)

    analysis = cli('analyze', str(bag), '--json')
    assert analysis.returncode == 0, analysis.stderr
    report = json.loads(analysis.stdout)
    for group in report['max_deviation'].values():
        for deviation in group.values():
            error = deviation.get('max_abs_error_m', deviation.get('max_abs_error_rad'))
            assert error is not None and error < 1e-9
    assert report['mu_H_max_deg'] == pytest.approx(163.9, abs=0.05)  # wheel-down, Section 3.4
    assert report['dyad_warn_s'] > 0.0
    comparison = cli('compare', '--reference', str(bag), '--json')
    assert comparison.returncode == 0, comparison.stderr
    metrics = json.loads(comparison.stdout)
    assert metrics['samples'] > 50
    for joint in ('B', 'H', 'F'):
        for quantity in ('x', 'y', 'v', 'a'):
            assert metrics[joint][quantity]['rmse'] < 1e-6, (joint, quantity)
    figures = cli('plot', '--out', str(tmp_path / 'figs'), '--bag', str(bag))
    assert figures.returncode == 0, figures.stderr
    written = {Path(line).name for line in figures.stdout.split()}
    assert {'fig13_trajectories_compared.png', 'fig14_velocity_compared.png',
            'fig15_acceleration_compared.png'} <= written


def test_inputs_taken_in_a_batch_pair_with_their_own_outputs(tmp_path):
    """Bursts the node takes at once are recorded so that analyze pairs each output with its input.

    Bursts of 12 samples back to back (raw CDR, microseconds apart) are taken by the node in
    one wake-up and all solved (no more than MAX_BATCH_SOLVED waited). Each solved input is
    logged at a time of its own just before its outputs; with one log time for the whole
    batch, analyze paired the first outputs with the batch's last input and reported one
    sample step (0.1 mm here) as a deviation from the model.
    """
    import json

    from gear_kinematics.ros.node import MAX_BATCH_SOLVED
    from gear_kinematics.wire.encode import float64_cdr
    burst, bursts = 12, 20
    assert burst <= MAX_BATCH_SOLVED
    bag = tmp_path / 'bag'
    sent = [0.45 + 1e-4 * k for k in range(burst * bursts)]
    with probe() as p, node_process(tmp_path, {'mode': 'subscribe', **RELIABLE_INPUT,
                                               'record_path': str(bag),
                                               'input_timeout_s': 30.0}) as node:
        js = p.subscribe(JointState, 'joint_states')
        pub = p.node.create_publisher(Float64, 'actuator/length', 1000)
        assert p.spin_until(lambda: pub.get_subscription_count() > 0, START_S), node.output()
        prime = float64_cdr(0.445)
        assert p.spin_until(lambda: pub.publish(prime) or any(
            abs(m.position[0] - 0.445) < 1e-12 for _, m in js), START_S), node.output()
        for b in range(bursts):
            for s_m in sent[b * burst:(b + 1) * burst]:
                pub.publish(float64_cdr(s_m))
            last = sent[(b + 1) * burst - 1]
            assert p.spin_until(lambda last=last: any(abs(m.position[0] - last) < 1e-12
                                                      for _, m in js), WAIT_S), node.output()
        code, _ = node.stop(signal.SIGINT)
    assert code == 0
    answered = [m.position[0] for _, m in js if abs(m.position[0] - 0.445) > 1e-12]
    assert answered == pytest.approx(sent, abs=1e-12)   # every sample of every burst solved
    result = subprocess.run([sys.executable, '-m', 'gear_kinematics.cli', 'analyze', str(bag),
                             '--json'], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    for group in report['max_deviation'].values():
        for deviation in group.values():
            error = deviation.get('max_abs_error_m', deviation.get('max_abs_error_rad'))
            assert error is not None and error < 1e-9, report['max_deviation']
