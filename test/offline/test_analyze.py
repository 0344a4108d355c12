"""`analyze`: the offline check of a recording against the model.

The recordings are written here as the node would (the same topics, types and SI units, real
CDR from rosbags' serializer), from a stroke of the model; every expected value is computed
here, from the samples as written, without the module under test: the node's own scalar path
(:func:`gear_kinematics.wire.si.state_si`) makes the outputs, :mod:`gear_kinematics.model.dyad` and
:func:`gear_kinematics.d2_mm` the dyad extremes, and the diagnostic levels and times are
chosen by hand.
"""

from __future__ import annotations

import contextlib
import json
import math
from pathlib import Path
import random
from typing import Any, NamedTuple

from mcap.writer import CompressionType, Writer
import numpy as np
import pytest
from rosbags_messages import header, joint_state_msg, joints_msg, stamp, STORE, T, vector

import gear_kinematics as gk
from gear_kinematics.cli.main import main
from gear_kinematics.model.actuator import StrokeLaw
from gear_kinematics.model.dyad import interior_angle_deg
from gear_kinematics.offline import analyze
from gear_kinematics.offline.recording import read_recording
from gear_kinematics.ros import diagnostics as health
from gear_kinematics.wire.si import JOINT_NAMES, joint_states_si, M_PER_MM, state_si

GEOMETRY = gk.load_geometry()
RATE_HZ = 100.0
T0_NS = 1_700_000_000_000_000_000           # log time of the first sample
FLOAT64 = 'std_msgs/msg/Float64'
JOINT_STATE = 'sensor_msgs/msg/JointState'
JOINTS = 'trajectory_msgs/msg/MultiDOFJointTrajectory'
MARKERS = 'visualization_msgs/msg/MarkerArray'
DIAGNOSTICS = 'diagnostic_msgs/msg/DiagnosticArray'
STRING = 'std_msgs/msg/String'
NODE = 'gear_kinematics'
# Synthetic 'Guiding dyad' levels: (seconds after T0, level). Held to the next, the last to
# the end of the recording (the last sample, at (N - 1) / RATE_HZ).
DYAD_LEVELS = ((0.0, health.WARN), (1.25, health.OK), (4.0, health.ERROR),
               (4.5, health.OK), (6.0, health.WARN), (7.0, health.OK))
INPUT_LEVELS = ((0.0, health.STALE), (0.5, health.OK), (8.0, health.STALE), (8.75, health.OK))


class Sample(NamedTuple):
    """One update of the node: log time (ns), s (mm) and s_dot (mm/s)."""

    log_ns: int
    s_mm: float
    s_dot_mm_s: float


def stroke(seconds: float = 10.0, hold_s: float = 1.0) -> list[Sample]:
    """The node's generate mode: hold at s0, the stroke at the paper's rate, hold at the end."""
    law = StrokeLaw(GEOMETRY, hold_s, loop=False)
    out = []
    for i in range(int(seconds * RATE_HZ)):
        t = i / RATE_HZ
        sample = law.sample(t)
        out.append(Sample(T0_NS + round(t * 1e9), sample.s_mm, sample.s_dot_mm_s))
    return out


def length_msg(s_m: float) -> Any:
    return T[FLOAT64](data=s_m)


def markers_msg(log_ns: int) -> Any:
    marker = T['visualization_msgs/msg/Marker'](
        header=header(log_ns), ns='links', id=0, type=5, action=0,
        pose=T['geometry_msgs/msg/Pose'](
            position=T['geometry_msgs/msg/Point'](x=0.0, y=0.0, z=0.0),
            orientation=T['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0)),
        scale=vector(0.01), color=T['std_msgs/msg/ColorRGBA'](r=0.2, g=0.4, b=0.9, a=1.0),
        lifetime=T['builtin_interfaces/msg/Duration'](sec=0, nanosec=0), frame_locked=False,
        points=[], colors=[], texture_resource='', texture=T['sensor_msgs/msg/CompressedImage'](
            header=header(0), format='', data=np.array([], dtype=np.uint8)),
        uv_coordinates=[], text='', mesh_resource='',
        mesh_file=T['visualization_msgs/msg/MeshFile'](filename='', data=np.array(
            [], dtype=np.uint8)), mesh_use_embedded_materials=False)
    return T[MARKERS](markers=[marker])


def diagnostics_msg(log_ns: int, statuses: list[tuple[str, int]]) -> Any:
    return T[DIAGNOSTICS](header=header(log_ns), status=[
        T['diagnostic_msgs/msg/DiagnosticStatus'](
            level=level, name=f'{NODE}: {name}', message='', hardware_id='gear',
            values=[T['diagnostic_msgs/msg/KeyValue'](key='d2_m', value='0.2')])
        for name, level in statuses])


def level_at(levels: tuple[tuple[float, int], ...], t: float) -> int | None:
    current = None
    for start, level in levels:
        if t >= start:
            current = level
    return current


def node_messages(samples: list[Sample], *, lengths: bool = True, joint_states: bool = True,
                  joints: bool = True, extras: bool = True) -> list[tuple[str, str, int, Any]]:
    """What the node records in generate mode, one update per sample, all stamped alike.

    Diagnostics are at 1 Hz and whenever a synthetic level changes (as the node does).
    """
    out: list[tuple[str, str, int, Any]] = []
    last_dyad = last_input = None
    for i, sample in enumerate(samples):
        ns = sample.log_ns
        t = (ns - T0_NS) / 1e9
        state = state_si(gk.solve(GEOMETRY, sample.s_mm, sample.s_dot_mm_s, 0.0))
        if lengths:
            out.append(('actuator/length', FLOAT64, ns, length_msg(sample.s_mm * M_PER_MM)))
        if joint_states:
            out.append(('joint_states', JOINT_STATE, ns, joint_state_msg(
                ns, state.joint_position, state.joint_velocity)))
        if joints:
            out.append(('mechanism/joints', JOINTS, ns, joints_msg(
                ns, state.position_m, state.velocity_m_s, state.acceleration_m_s2)))
        if not extras:
            continue
        if i % 10 == 0:
            out.append(('mechanism/markers', MARKERS, ns, markers_msg(ns)))
        dyad, inputs = level_at(DYAD_LEVELS, t), level_at(INPUT_LEVELS, t)
        if i % 100 == 0 or dyad != last_dyad or inputs != last_input:
            out.append(('/diagnostics', DIAGNOSTICS, ns, diagnostics_msg(
                ns, [(health.INPUT, inputs), (health.DYAD, dyad),
                     (health.TRANSMISSION_B, health.ERROR)])))
            last_dyad, last_input = dyad, inputs
        if i == 0:
            out.append(('gear/position', STRING, ns, T[STRING](data='DOWN')))
    return out


def write_mcap(path: Path, messages: list[tuple[str, str, int, Any]], *,
               chunk_size: int = 64 * 1024, chunked: bool = True,
               compression: CompressionType = CompressionType.ZSTD,
               definitions: bool = True) -> Path:
    """A ROS 2 MCAP file, written with the mcap library and rosbags' CDR serializer.

    ``definitions`` False leaves the schemas' message definitions empty.
    """
    with open(path, 'wb') as stream:
        writer = Writer(stream, chunk_size=chunk_size, compression=compression,
                        use_chunking=chunked)
        writer.start(profile='ros2', library='test_analyze')
        schemas: dict[str, int] = {}
        channels: dict[str, int] = {}
        for topic, type_name, log_ns, msg in messages:
            if type_name not in schemas:
                text = STORE.generate_msgdef(type_name, ros_version=2)[0] if definitions else ''
                schemas[type_name] = writer.register_schema(type_name, 'ros2msg', text.encode())
            if topic not in channels:
                channels[topic] = writer.register_channel(topic, 'cdr', schemas[type_name])
            data = msg if isinstance(msg, bytes) else bytes(STORE.serialize_cdr(msg, type_name))
            writer.add_message(channels[topic], log_ns, data, log_ns)
        writer.finish()
    return path


def counts(messages: list[tuple[str, str, int, Any]]) -> dict[str, int]:
    out: dict[str, int] = {}
    for topic, *_ in messages:
        out[topic] = out.get(topic, 0) + 1
    return out


def run_json(capsys: pytest.CaptureFixture[str], *argv: str) -> dict[str, Any]:
    assert main(['analyze', *argv, '--json']) == 0
    captured = capsys.readouterr()
    assert captured.err == ''
    result: dict[str, Any] = json.loads(captured.out)
    return result


def hold_times(levels: tuple[tuple[float, int], ...], end_s: float) -> dict[int, float]:
    """Time at each level, each held to the next change and the last to ``end_s``."""
    out = {level: 0.0 for level in (0, 1, 2, 3)}
    for (start, level), nxt in zip(levels, [lv[0] for lv in levels[1:]] + [end_s],
                                   strict=True):
        out[level] += nxt - start
    return out


@pytest.fixture(scope='module')
def node_bag(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[Sample], Any]:
    """A rosbag2 directory written by the node's Recorder: 10 s at 100 Hz, every topic."""
    from gear_kinematics.bag.writer import Recorder, TopicSpec
    samples = stroke()
    messages = node_messages(samples)
    directory = tmp_path_factory.mktemp('bags') / 'node_run'
    types = dict.fromkeys((topic, type_name) for topic, type_name, _, _ in messages)
    with Recorder(directory, topics=[TopicSpec(t, n) for t, n in types],
                  queue_size=len(messages) + 1) as recorder:
        for topic, _, log_ns, msg in messages:
            assert recorder.write(topic, msg, log_ns)
    assert recorder.error is None and recorder.stats.dropped == 0
    return directory, samples, messages


# --- a complete recording of the node ----------------------------------------------------

def test_node_recording_every_value(node_bag: tuple[Path, list[Sample], Any],
                                    capsys: pytest.CaptureFixture[str]) -> None:
    """Counts, span, stroke, zero deviation, the dyad extremes and the level times."""
    directory, samples, messages = node_bag
    out = run_json(capsys, str(directory))
    assert out['read_mode'] == 'indexed' and out['complete'] is True
    assert out['messages_per_topic'] == counts(messages)
    assert out['message_count'] == len(messages)
    assert out['start_time_ns'] == samples[0].log_ns
    assert out['end_time_ns'] == samples[-1].log_ns
    assert out['duration_s'] == pytest.approx((samples[-1].log_ns - samples[0].log_ns) / 1e9)
    assert out['start_time_s'] == pytest.approx(samples[0].log_ns / 1e9)

    # The stroke: hold at s0 1 s, 8 s stroke, hold at the end: the whole stroke is covered.
    s_mm = np.array([s.s_mm * M_PER_MM for s in samples]) / M_PER_MM
    assert out['length_topic'] == 'actuator/length'
    assert out['samples'] == len(samples) and out['samples_not_assembled'] == 0
    assert out['s_min_mm'] == pytest.approx(min(s_mm), abs=1e-9)
    assert out['s_max_mm'] == pytest.approx(max(s_mm), abs=1e-9)
    assert out['s_min_mm'] == pytest.approx(GEOMETRY.s0_mm, abs=1e-9)
    assert out['s_max_mm'] == pytest.approx(GEOMETRY.s_end_mm, abs=1e-9)
    assert out['stroke_fraction'] == pytest.approx(1.0, abs=1e-12)

    # An exact recording: every output equals the model to rounding.
    dev = out['max_deviation']
    assert set(dev['joint_states']) == set(JOINT_NAMES)
    assert set(dev['mechanism/joints']) == set(gk.MOBILE_JOINTS)
    for name, d in dev['joint_states'].items():
        unit = 'm' if name == 'actuator_ab' else 'rad'
        assert d[f'max_abs_error_{unit}'] < 1e-12, name
        assert d['samples'] == len(samples)
    for name, d in dev['mechanism/joints'].items():
        assert d['max_abs_error_m'] < 1e-12 and d['max_abs_error_mm'] < 1e-9, name
        assert d['samples'] == len(samples)

    # Section 3.4: d2 and the interior angle at H over the same lengths.
    d2 = gk.d2_mm(GEOMETRY, s_mm)
    mu = interior_angle_deg(d2, GEOMETRY.GH_mm, GEOMETRY.HI_mm)
    assert out['d2_max_mm'] == pytest.approx(d2.max(), abs=1e-9)
    assert out['d2_min_mm'] == pytest.approx(d2.min(), abs=1e-9)
    assert out['mu_H_max_deg'] == pytest.approx(mu.max(), abs=1e-9)
    assert out['mu_H_min_deg'] == pytest.approx(mu.min(), abs=1e-9)
    gamma = GEOMETRY.gamma_min_deg
    assert out['criterion_met'] is bool(np.all((mu >= gamma) & (mu <= 180 - gamma)))
    assert out['criterion_met'] is False  # Table 2's mu_H starts at 163.9 deg > 145 deg

    end_s = (samples[-1].log_ns - T0_NS) / 1e9
    dyad = hold_times(DYAD_LEVELS, end_s)
    assert out['dyad_warn_s'] == pytest.approx(dyad[health.WARN], abs=1e-9)
    assert out['dyad_error_s'] == pytest.approx(dyad[health.ERROR], abs=1e-9)
    assert out['dyad_warn_s'] == pytest.approx(1.25 + (7.0 - 6.0), abs=1e-9)
    assert out['dyad_error_s'] == pytest.approx(0.5, abs=1e-9)
    inputs = hold_times(INPUT_LEVELS, end_s)
    assert out['input_stale_s'] == pytest.approx(inputs[health.STALE], abs=1e-9)
    assert out['input_stale_s'] == pytest.approx(0.5 + 0.75, abs=1e-9)
    decoding = out['decoding']
    assert decoding['generic'] == 0 and decoding['verified'] > 0
    assert decoding['bulk'] == 3 * len(samples)


def test_text_report(node_bag: tuple[Path, list[Sample], Any],
                     capsys: pytest.CaptureFixture[str]) -> None:
    """The readable report names every topic, the span, the stroke and the verdicts."""
    directory, samples, messages = node_bag
    assert main(['analyze', str(directory)]) == 0
    text = capsys.readouterr().out
    for topic, n in counts(messages).items():
        assert any(line.split() == [topic, str(n)] for line in text.splitlines()), topic
    assert f'{len(messages)} messages on {len(counts(messages))} topics' in text
    assert 'criterion gamma_min = 35 deg' in text and 'NOT met' in text
    assert "'Guiding dyad': WARN 2.250 s, ERROR 0.500 s" in text
    assert "'Actuator input': STALE 1.250 s" in text
    assert '100.0 % of the configured stroke' in text


def test_injected_deviation_is_found_with_its_time(tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    """A known error on one joint of each output topic is reported, where it is."""
    samples = stroke(4.0)
    messages = node_messages(samples, extras=False)
    k_js, k_joints = 157, 233
    js_error_rad, h_error_m = 0.01, 0.002
    patched = []
    for topic, type_name, log_ns, msg in messages:
        if topic == 'joint_states' and log_ns == samples[k_js].log_ns:
            msg.position[JOINT_NAMES.index('joint_c')] += js_error_rad
        if topic == 'mechanism/joints' and log_ns == samples[k_joints].log_ns:
            h = msg.points[0].transforms[gk.MOBILE_JOINTS.index('H')].translation
            h.x += 0.6 * h_error_m
            h.y -= 0.8 * h_error_m      # a 3-4-5 triangle: distance exactly h_error_m
        patched.append((topic, type_name, log_ns, msg))
    path = write_mcap(tmp_path / 'patched.mcap', patched)
    out = run_json(capsys, str(path))
    dev = out['max_deviation']
    joint_c = dev['joint_states']['joint_c']
    assert joint_c['max_abs_error_rad'] == pytest.approx(js_error_rad, rel=1e-9)
    assert joint_c['max_abs_error_deg'] == pytest.approx(math.degrees(js_error_rad), rel=1e-9)
    assert joint_c['t_s'] == pytest.approx(k_js / RATE_HZ, abs=1e-9)
    assert joint_c['log_time_ns'] == samples[k_js].log_ns
    h = dev['mechanism/joints']['H']
    assert h['max_abs_error_m'] == pytest.approx(h_error_m, rel=1e-9)
    assert h['max_abs_error_mm'] == pytest.approx(1000 * h_error_m, rel=1e-9)
    assert h['t_s'] == pytest.approx(k_joints / RATE_HZ, abs=1e-9)
    for name, d in dev['joint_states'].items():
        if name != 'joint_c':
            assert d[f'max_abs_error_{"m" if name == "actuator_ab" else "rad"}'] < 1e-12
    assert all(d['max_abs_error_m'] < 1e-12 for n, d in dev['mechanism/joints'].items()
               if n != 'H')


def test_actuator_ab_is_compared_with_the_input(tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    """joint_states reporting another s than its input: actuator_ab shows it, in m and mm."""
    samples = stroke(2.0)
    messages = node_messages(samples, extras=False)
    k = 42
    for topic, _, log_ns, msg in messages:
        if topic == 'actuator/length' and log_ns == samples[k].log_ns:
            msg.data += 1e-4
    out = run_json(capsys, str(write_mcap(tmp_path / 'input.mcap', messages)))
    d = out['max_deviation']['joint_states']['actuator_ab']
    assert d['max_abs_error_m'] == pytest.approx(1e-4, rel=1e-6)
    assert d['max_abs_error_mm'] == pytest.approx(0.1, rel=1e-6)
    assert d['t_s'] == pytest.approx(k / RATE_HZ, abs=1e-9)


# --- recordings from elsewhere -----------------------------------------------------------

def test_only_actuator_length(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A bare input stream: stroke and dyad from it, nothing to compare."""
    samples = stroke(5.0)[::3]   # 5 s at 33 Hz: 1 s hold, then 4 of the 8 stroke seconds
    messages = node_messages(samples, joint_states=False, joints=False, extras=False)
    out = run_json(capsys, str(write_mcap(tmp_path / 'lengths.mcap', messages)))
    assert out['messages_per_topic'] == {'actuator/length': len(samples)}
    s_mm = np.array([s.s_mm * M_PER_MM for s in samples]) / M_PER_MM
    assert out['s_max_mm'] == pytest.approx(s_mm.max(), abs=1e-9)
    fraction = (s_mm.max() - GEOMETRY.s0_mm) / (GEOMETRY.s_end_mm - GEOMETRY.s0_mm)
    assert out['stroke_fraction'] == pytest.approx(fraction, rel=1e-12)
    assert 0.45 < fraction < 0.55
    d2 = gk.d2_mm(GEOMETRY, s_mm)
    mu = interior_angle_deg(d2, GEOMETRY.GH_mm, GEOMETRY.HI_mm)
    assert out['d2_min_mm'] == pytest.approx(d2.min(), abs=1e-9)
    assert out['mu_H_min_deg'] == pytest.approx(mu.min(), abs=1e-9)
    assert out['max_deviation'] == {'joint_states': {}, 'mechanism/joints': {}}
    assert out['dyad_warn_s'] is None and out['input_stale_s'] is None


def test_only_joint_states_with_ros2_topic_names(tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    """`ros2 bag record` spells topics /joint_states: the stations are its actuator_ab."""
    samples = stroke(3.0)
    messages = [(f'/{topic}', *rest) for topic, *rest in node_messages(
        samples, lengths=False, joints=False, extras=False)]
    out = run_json(capsys, str(write_mcap(tmp_path / 'js.mcap', messages)))
    assert out['messages_per_topic'] == {'/joint_states': len(samples)}
    assert out['length_topic'] == 'joint_states' and out['samples'] == len(samples)
    s_mm = np.array([s.s_mm * M_PER_MM for s in samples]) / M_PER_MM
    assert out['s_min_mm'] == pytest.approx(s_mm.min(), abs=1e-9)
    assert out['s_max_mm'] == pytest.approx(s_mm.max(), abs=1e-9)
    js = out['max_deviation']['joint_states']
    assert js['actuator_ab']['max_abs_error_m'] is None  # s is the station itself
    assert all(js[n]['max_abs_error_rad'] < 1e-12 for n in JOINT_NAMES[1:])
    d2 = gk.d2_mm(GEOMETRY, s_mm)
    assert out['d2_max_mm'] == pytest.approx(d2.max(), abs=1e-9)


def test_lengths_that_cannot_assemble_are_counted_not_solved(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A NaN and a length far out of reach: left out of the model, counted, criterion not met."""
    samples = stroke(1.5)
    messages = node_messages(samples, joint_states=False, joints=False, extras=False)
    messages[10] = (*messages[10][:3], length_msg(math.nan))
    messages[20] = (*messages[20][:3], length_msg(5.0))   # 5 m: triangle ABC cannot close
    out = run_json(capsys, str(write_mcap(tmp_path / 'bad.mcap', messages)))
    assert out['samples'] == len(samples) and out['samples_not_assembled'] == 2
    assert out['s_max_mm'] == pytest.approx(5000.0)


def test_joints_without_joint_states_pair_with_the_input(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """No joint_states: each mechanism/joints is solved at the latest input before it."""
    samples = stroke(2.0)
    messages = node_messages(samples, joint_states=False, extras=False)
    out = run_json(capsys, str(write_mcap(tmp_path / 'joints.mcap', messages)))
    joints = out['max_deviation']['mechanism/joints']
    assert all(d['max_abs_error_m'] < 1e-12 and d['samples'] == len(samples)
               for d in joints.values())


def test_unstamped_outputs_pair_by_log_time(tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    """Header stamps all zero identify nothing: the pairing falls back to log time."""
    samples = stroke(2.0)
    messages = node_messages(samples, extras=False)
    for topic, _, _, msg in messages:
        if topic in ('joint_states', 'mechanism/joints'):
            msg.header.stamp = stamp(0)
    out = run_json(capsys, str(write_mcap(tmp_path / 'unstamped.mcap', messages)))
    joints = out['max_deviation']['mechanism/joints']
    assert all(d['max_abs_error_m'] < 1e-12 and d['samples'] == len(samples)
               for d in joints.values())


def test_split_bag_reads_every_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A directory of two .mcap files and no metadata.yaml: both, in name order."""
    messages = node_messages(stroke(2.0))
    half = len(messages) // 2
    directory = tmp_path / 'split'
    directory.mkdir()
    write_mcap(directory / 'split_0.mcap', messages[:half])
    write_mcap(directory / 'split_1.mcap', messages[half:])
    out = run_json(capsys, str(directory))
    assert out['messages_per_topic'] == counts(messages)
    assert out['start_time_ns'] == messages[0][2] and out['end_time_ns'] == messages[-1][2]


def test_schemas_without_definitions_use_jazzy_types(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """An MCAP whose schemas carry no definition is still decoded, by Jazzy's own types."""
    messages = node_messages(stroke(1.0))
    out = run_json(capsys, str(write_mcap(tmp_path / 'bare.mcap', messages,
                                          definitions=False)))
    assert out['messages_per_topic'] == counts(messages)
    assert out['decoding']['verified'] > 0 and out['dyad_warn_s'] is not None


def test_no_ros_runtime_needed(node_bag: tuple[Path, list[Sample], Any]) -> None:
    """The analysis runs in a process that never imports rclpy."""
    import subprocess
    import sys
    code = ('import sys\n'
            'from gear_kinematics.cli.main import main\n'
            f'assert main(["analyze", {str(node_bag[0])!r}, "--json"]) == 0\n'
            'assert "rclpy" not in sys.modules, "rclpy was imported"\n')
    done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          timeout=120, check=False)
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)['message_count'] == len(node_bag[2])


def test_positions_do_not_depend_on_s_dot() -> None:
    """The recorded s_dot is passed to the model; positions, d2 and mu_H ignore it."""
    s = GEOMETRY.s_at(np.linspace(0.0, 8.0, 101))
    slow, fast = gk.solve(GEOMETRY, s, 0.0), gk.solve(GEOMETRY, s, 3 * GEOMETRY.rate_mm_s)
    assert np.array_equal(slow.position.data, fast.position.data)
    assert np.array_equal(slow.angle_deg.data, fast.angle_deg.data)
    assert np.array_equal(slow.mu_H_deg, fast.mu_H_deg)


def test_joint_states_si_is_si_lower_pairs_vectorised() -> None:
    """The vectorised joint_states (what analyze compares with) against the node's scalar path.

    Both come from the topology's lower pairs (Section 2.1 directions of Table 2).
    """
    rng = np.random.default_rng(7)
    s = np.concatenate([GEOMETRY.s_at(rng.uniform(0.0, 8.0, 200)),
                        [GEOMETRY.s0_mm, GEOMETRY.s_end_mm]])
    positions, velocities = joint_states_si(gk.solve(GEOMETRY, s, GEOMETRY.rate_mm_s))
    scalar = [state_si(gk.solve(GEOMETRY, float(x), GEOMETRY.rate_mm_s, 0.0)) for x in s]
    assert positions.shape == velocities.shape == (s.size, len(JOINT_NAMES))
    assert np.max(np.abs(positions - [st.joint_position for st in scalar])) < 1e-12
    assert np.max(np.abs(velocities - [st.joint_velocity for st in scalar])) < 1e-12


def test_level_times_by_hand() -> None:
    """Zero-order hold over log time, the last level to the end, nothing before the first."""
    samples = [analyze.DiagnosticSample(ns, 'x', level) for ns, level in
               ((2_000_000_000, 1), (2_500_000_000, 2), (3_000_000_000, 1),
                (3_000_000_000, 0), (4_000_000_000, 2))]
    times = analyze.level_times_s(samples, 10_000_000_000)
    assert times.warn_s == pytest.approx(0.5)
    assert times.error_s == pytest.approx(0.5 + 6.0)
    assert times.ok_s == pytest.approx(1.0)
    assert times.stale_s == 0.0 and times.samples == 5


# --- decoding ----------------------------------------------------------------------------

def reference_decode(path: Path) -> dict[str, list[tuple[int, Any]]]:
    """Every message decoded by mcap_ros2, independently of the module under test."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    out: dict[str, list[tuple[int, Any]]] = {}
    with open(path, 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for _, channel, message, msg in reader.iter_decoded_messages(log_time_order=True):
            out.setdefault(channel.topic, []).append((message.log_time, msg))
    return out


def test_bulk_decoding_matches_a_full_decode_with_irregular_messages(tmp_path: Path) -> None:
    """Names reordered, a joint missing, another frame_id, extra padding, big-endian CDR.

    Each such payload misses the first template of its size and is decoded by a new template
    or one by one; the columns must equal mcap_ros2's decode of every message.
    """
    samples = stroke(2.0)
    messages = node_messages(samples, lengths=True, joint_states=True, joints=True,
                             extras=False)
    rng = random.Random(3)
    out = []
    for topic, type_name, log_ns, msg in messages:
        roll = rng.random()
        if topic == 'joint_states' and roll < 0.1:
            order = list(range(7))
            rng.shuffle(order)
            msg = joint_state_msg(log_ns, [msg.position[i] for i in order],
                                  [msg.velocity[i] for i in order],
                                  tuple(JOINT_NAMES[i] for i in order))
        elif topic == 'joint_states' and roll < 0.15:
            msg = joint_state_msg(log_ns, list(msg.position[1:]), list(msg.velocity[1:]),
                                  JOINT_NAMES[1:])
        elif topic == 'joint_states' and roll < 0.2:
            msg = joint_state_msg(log_ns, list(msg.position), list(msg.velocity),
                                  frame_id='gear_bas2')  # same length, other bytes
        elif topic == 'joint_states' and roll < 0.25:
            msg = bytes(STORE.serialize_cdr(msg, type_name)) + b'\0' * 4   # rclpy's padding
        elif topic == 'actuator/length' and roll < 0.1:
            msg = b'\x00\x00\x00\x00' + struct_be(msg.data)               # CDR_BE
        out.append((topic, type_name, log_ns, msg))
    path = write_mcap(tmp_path / 'irregular.mcap', out, chunk_size=16 * 1024)
    recording = read_recording(path)
    assert recording.decoding.generic > 0 and recording.decoding.bulk > 0
    reference = reference_decode(path)

    lengths = reference['actuator/length']
    assert recording.lengths is not None
    assert recording.lengths.log_time_ns.tolist() == [t for t, _ in lengths]
    assert recording.lengths.columns['data'][:, 0].tolist() == [m.data for _, m in lengths]

    states = reference['joint_states']
    assert recording.joint_states is not None
    expected = np.full((len(states), 7), np.nan)
    s_dot = np.full(len(states), np.nan)
    for i, (_, m) in enumerate(states):
        for name, p, v in zip(m.name, m.position, m.velocity, strict=True):
            expected[i, JOINT_NAMES.index(name)] = p
            if name == 'actuator_ab':
                s_dot[i] = v
    assert np.array_equal(recording.joint_states.columns['position'], expected, equal_nan=True)
    assert np.array_equal(recording.joint_states.columns['s_dot'][:, 0], s_dot, equal_nan=True)
    assert recording.joint_states.stamp_ns.tolist() == [
        m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for _, m in states]

    joints = reference['mechanism/joints']
    assert recording.joints is not None
    xy = np.array([[c for tr in m.points[0].transforms for c in (tr.translation.x,
                                                                tr.translation.y)]
                   for _, m in joints])
    assert np.array_equal(recording.joints.columns['xy'], xy)
    # The joints' motion only on request (compare's), read alike in bulk and one by one.
    assert 'vxy' not in recording.joints.columns
    motion = read_recording(path, motion=True).joints
    assert motion is not None and np.array_equal(motion.columns['xy'], xy)
    for column, vectors in (('vxy', 'velocities'), ('axy', 'accelerations')):
        expected = np.array([[c for v in getattr(m.points[0], vectors)
                              for c in (v.linear.x, v.linear.y)] for _, m in joints])
        assert np.any(expected != 0.0)
        assert np.array_equal(motion.columns[column], expected), column


def struct_be(value: float) -> bytes:
    import struct
    return struct.pack('>d', value)


def test_unchunked_file_is_streamed(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Messages outside chunks have no chunk index: the file is read record by record."""
    samples = stroke(1.0)
    messages = node_messages(samples, extras=False)
    path = write_mcap(tmp_path / 'flat.mcap', messages, chunked=False)
    out = run_json(capsys, str(path))
    assert out['read_mode'] == 'streaming' and out['complete'] is True
    assert out['messages_per_topic'] == counts(messages)


def test_lz4_and_uncompressed_chunks(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Every chunk compression the Recorder offers reads alike."""
    messages = node_messages(stroke(1.0), extras=False)
    for kind in (CompressionType.LZ4, CompressionType.NONE):
        path = write_mcap(tmp_path / f'{kind.name}.mcap', messages, compression=kind)
        out = run_json(capsys, str(path))
        assert out['read_mode'] == 'indexed' and out['messages_per_topic'] == counts(messages)


def readable_counts(path: Path) -> dict[str, int]:
    """Messages per topic that mcap's own stream reader yields before it meets the cut."""
    from mcap.records import Channel, Message
    from mcap.stream_reader import StreamReader
    topics: dict[int, str] = {}
    out: dict[str, int] = {}
    with open(path, 'rb') as stream, contextlib.suppress(Exception):
        for record in StreamReader(stream).records:
            if isinstance(record, Channel):
                topics[record.id] = record.topic
            elif isinstance(record, Message):
                topic = topics[record.channel_id]
                out[topic] = out.get(topic, 0) + 1
    return dict(sorted(out.items()))


def test_truncated_recording_is_streamed_up_to_the_cut(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A recording killed mid-write: no summary, a partial last chunk; the rest is analysed."""
    samples = stroke(3.0)
    messages = node_messages(samples)
    whole = write_mcap(tmp_path / 'whole.mcap', messages, chunk_size=16 * 1024)
    data = whole.read_bytes()
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(data[:int(0.6 * len(data))])
    out = run_json(capsys, str(cut))
    assert out['read_mode'] == 'streaming' and out['complete'] is False
    assert 0 < out['unreadable_bytes'] < 16 * 1024 + 1024
    assert out['messages_per_topic'] == readable_counts(cut)
    n = out['messages_per_topic']['actuator/length']
    assert 0.3 * len(samples) < n < 0.9 * len(samples)
    assert out['end_time_ns'] < samples[-1].log_ns
    assert all(d['max_abs_error_m'] < 1e-12
               for d in out['max_deviation']['mechanism/joints'].values())
    assert main(['analyze', str(cut)]) == 0
    text = capsys.readouterr().out
    assert 'streamed record by record' in text and 'no usable summary' in text


def test_corrupt_chunk_falls_back_to_streaming(tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    """A damaged chunk in a complete file: the indexed read fails, streaming stops there."""
    messages = node_messages(stroke(3.0), extras=False)
    path = write_mcap(tmp_path / 'damaged.mcap', messages, chunk_size=16 * 1024,
                      compression=CompressionType.NONE)
    data = bytearray(path.read_bytes())
    middle = len(data) // 2
    data[middle:middle + 64] = b'\xff' * 64
    path.write_bytes(bytes(data))
    out = run_json(capsys, str(path))
    assert out['read_mode'] == 'streaming' and out['complete'] is False
    assert out['message_count'] < len(messages)


# --- what cannot be analysed -------------------------------------------------------------

def error_line(capsys: pytest.CaptureFixture[str], *argv: str) -> str:
    assert main(['analyze', *argv]) == 2
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert captured.out == '' and len(lines) == 1, captured.err
    assert lines[0].startswith('gear-kinematics: error: ')
    return lines[0]


def test_bad_inputs_one_line_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Missing path, a directory that is no bag, no analysable topic, corrupt files."""
    assert 'no such file or directory' in error_line(capsys, str(tmp_path / 'missing'))
    empty = tmp_path / 'empty_dir'
    empty.mkdir()
    (empty / 'notes.txt').write_text('not a bag\n')
    assert 'not a bag' in error_line(capsys, str(empty))
    (empty / 'x.db3').write_bytes(b'SQLite format 3\0')
    assert 'sqlite3' in error_line(capsys, str(empty))

    others = node_messages(stroke(0.5))
    others = [m for m in others if m[0] not in ('actuator/length', 'joint_states')]
    line = error_line(capsys, str(write_mcap(tmp_path / 'others.mcap', others)))
    assert 'nothing to analyse' in line and 'actuator/length' in line

    garbage = tmp_path / 'garbage.mcap'
    garbage.write_bytes(bytes(random.Random(1).getrandbits(8) for _ in range(4096)))
    assert 'not an MCAP file' in error_line(capsys, str(garbage))
    empty_file = tmp_path / 'empty.mcap'
    empty_file.write_bytes(b'')
    assert 'not an MCAP file' in error_line(capsys, str(empty_file))
    after_magic = tmp_path / 'after_magic.mcap'
    after_magic.write_bytes(b'\x89MCAP0\r\n' + bytes(range(256)) * 8)
    assert 'holds no message' in error_line(capsys, str(after_magic))


def test_wrong_type_on_an_analysed_topic(tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    """actuator/length as a String: named, not guessed at."""
    messages = [('actuator/length', STRING, T0_NS, T[STRING](data='0.5'))]
    line = error_line(capsys, str(write_mcap(tmp_path / 'wrong.mcap', messages)))
    assert 'std_msgs/msg/String' in line and 'std_msgs/msg/Float64' in line


def test_config_option(node_bag: tuple[Path, list[Sample], Any], tmp_path: Path,
                       capsys: pytest.CaptureFixture[str]) -> None:
    """--config with a bad file is the config's one-line error."""
    directory, _, _ = node_bag
    bad = tmp_path / 'bad.yaml'
    bad.write_text('not: [a, geometry\n')
    error_line(capsys, str(directory), '--config', str(bad))
