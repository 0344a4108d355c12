"""The live node over real rclpy and Fast DDS, the node in its own process (issue: live node).

Each test starts `python -m gear_kinematics.ros.node` as a child process and talks to it from an
in-process probe on its own rclpy context; conftest.py isolates the DDS domain. Every wait is
for the content the test needs, with a generous deadline (ros_harness.START_S, WAIT_S); rates
come from the node's own stamps, and the one time bounded is bounded by another time of the
same run.
"""

from __future__ import annotations

import math
from pathlib import Path
import signal
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
import pytest
from ros_harness import (
    answered,
    node_process,
    probe,
    RELIABLE_INPUT,
    START_S,
    statuses,
    WAIT_S,
)
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from trajectory_msgs.msg import MultiDOFJointTrajectory

import gear_kinematics as gk
from gear_kinematics.wire.si import JOINT_NAMES, state_si

GEOMETRY = gk.load_geometry()
DYAD = 'gear_kinematics: Guiding dyad'
INPUT = 'gear_kinematics: Actuator input'
OK, WARN, ERROR, STALE = 0, 1, 2, 3


def _wrap(angle: float) -> float:
    return math.atan2(math.sin(angle), math.cos(angle))


def _direction(frm: np.ndarray, to: np.ndarray) -> float:
    d = to - frm
    return math.atan2(d[1], d[0])


def _interior(at: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    u, v = a - at, b - at
    return math.atan2(abs(u[0] * v[1] - u[1] * v[0]), float(u @ v))


def _level(array, name: str):
    """The level of status ``name`` in a DiagnosticArray, None if the array lacks it."""
    return statuses(array).get(name, (None,))[0]


def _stamp_rate_hz(messages) -> float:
    """Messages per second of the node's own clock, from the first stamp to the last."""
    stamps = [_ns(m.header.stamp) for m in messages]
    return (len(stamps) - 1) / ((stamps[-1] - stamps[0]) * 1e-9)


def test_generate_mode_rate_and_values(tmp_path):
    """Generate mode: joint_states at rate_hz +-10 % of the node's clock, each matching the model.

    Values are checked at the published actuator length against the library (gk.solve,
    converted to SI), against the tests' independent Newton solver of the loop-closure
    constraints (test_independent_solver.py, no closed form), and by a geometric check of the
    published Cartesian positions alone (Table 2 distances, atan2 directions, interior angles).
    """
    rate_hz, window = 50.0, 100
    with probe() as p, node_process(tmp_path, {'rate_hz': rate_hz, 'hold_s': 0.2}) as node:
        js = p.subscribe(JointState, 'joint_states')
        joints = p.subscribe(MultiDOFJointTrajectory, 'mechanism/joints')
        assert p.spin_until(lambda: len(js) > 5, START_S), node.output()
        start = len(js)
        assert p.spin_until(lambda: len(js) >= start + window, WAIT_S), node.output()
        assert node.alive()
    measured_hz = _stamp_rate_hz([m for _, m in js[start:]])
    assert abs(measured_hz - rate_hz) <= 0.1 * rate_hz, measured_hz

    by_stamp = {(m.header.stamp.sec, m.header.stamp.nanosec): m for _, m in joints}
    g = GEOMETRY
    a_m, c_m, g_m = (np.array(xy) * 1e-3 for xy in (g.A_mm, g.C_mm, g.G_mm))
    checked = 0
    for _, msg in js[start:]:
        assert list(msg.name) == list(JOINT_NAMES)
        assert np.all(np.isfinite(msg.position)) and np.all(np.isfinite(msg.velocity))
        s_m = msg.position[0]
        sol = gk.solve(g, s_m * 1e3, msg.velocity[0] * 1e3)
        # Library: the same model at the published s.
        assert msg.position[2] == pytest.approx(math.radians(float(sol.angle_deg['beta'])),
                                                abs=1e-12)
        assert msg.position[6] == pytest.approx(math.radians(float(sol.mu_H_deg)), abs=1e-12)
        assert msg.position[4] == pytest.approx(math.radians(float(sol.mu_B_deg)), abs=1e-12)
        cart = by_stamp.get((msg.header.stamp.sec, msg.header.stamp.nanosec))
        if cart is None:  # its mechanism/joints twin was still in flight when spinning stopped
            continue
        assert list(cart.joint_names) == list(gk.MOBILE_JOINTS)
        pos = {name: np.array([t.translation.x, t.translation.y])
               for name, t in zip(cart.joint_names, cart.points[0].transforms, strict=True)}
        for name in gk.MOBILE_JOINTS:
            assert np.allclose(pos[name], sol.position[name] * 1e-3, atol=1e-12)
        # Independent: the published positions satisfy the linkage's distances ...
        assert np.linalg.norm(pos['B'] - a_m) == pytest.approx(s_m, abs=1e-9)      # |AB| = s
        assert np.linalg.norm(pos['B'] - c_m) == pytest.approx(g.BC_mm * 1e-3, abs=1e-9)
        assert np.linalg.norm(pos['H'] - g_m) == pytest.approx(g.GH_mm * 1e-3, abs=1e-9)
        assert np.linalg.norm(pos['H'] - pos['I']) == pytest.approx(g.HI_mm * 1e-3, abs=1e-9)
        assert np.linalg.norm(pos['I'] - c_m) == pytest.approx(g.CI_mm * 1e-3, abs=1e-9)
        # ... and the joint angles are the directions and interior angles of those positions.
        assert _wrap(msg.position[1] - _direction(a_m, pos['B'])) == pytest.approx(0, abs=1e-9)
        assert _wrap(msg.position[2] - _direction(c_m, pos['B'])) == pytest.approx(0, abs=1e-9)
        assert _wrap(msg.position[3] - _direction(g_m, pos['H'])) == pytest.approx(0, abs=1e-9)
        assert msg.position[4] == pytest.approx(_interior(pos['B'], a_m, c_m), abs=1e-9)
        assert msg.position[5] == pytest.approx(_interior(pos['I'], c_m, pos['H']), abs=1e-9)
        assert msg.position[6] == pytest.approx(_interior(pos['H'], g_m, pos['I']), abs=1e-9)
        checked += 1
    assert checked >= 0.9 * (len(js) - start)

    # The independent numeric check: Newton on the constraints at every published s. Its
    # folder is on sys.path only when pytest collected it, so this file runs alone too.
    model_tests = str(Path(__file__).resolve().parents[1] / 'model')
    if model_tests not in sys.path:
        sys.path.append(model_tests)
    from test_independent_solver import _unpack, branch, newton
    s_path, x_path = branch('table2')
    pairs = [(m, by_stamp[(m.header.stamp.sec, m.header.stamp.nanosec)]) for _, m in js[start:]
             if (m.header.stamp.sec, m.header.stamp.nanosec) in by_stamp]
    s_mm = np.array([m.position[0] * 1e3 for m, _ in pairs])
    guess = np.array([np.interp(s_mm, s_path, row) for row in x_path])
    reference = _unpack(newton(g, s_mm, guess))
    for name in gk.MOBILE_JOINTS:
        published = np.array([[t.translation.x, t.translation.y]
                              for _, cart in pairs
                              for n, t in zip(cart.joint_names, cart.points[0].transforms,
                                              strict=True) if n == name])
        assert np.max(np.abs(published * 1e3 - reference[name])) < 1e-6  # mm


def _collect_valid(js, s_m):
    return [m for _, m in js if abs(m.position[0] - s_m) < 1e-12]


def _feed_until_answered(p, pub, js, s_m, timeout_s=START_S):
    """Publish s_m until the node answers: the first samples can precede the match."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        pub.publish(Float64(data=s_m))
        if p.spin_until(lambda: _collect_valid(js, s_m), 0.3):
            return True
    return False


@pytest.mark.parametrize('bad_m, what', [
    (math.nan, 'nan'), (math.inf, 'inf'), (-math.inf, '-inf'), (-0.5, '-0.5'), (0.0, '0.0'),
    (0.30, '0.3'),      # triangle ABC does not close: s < |AC| - BC = 434.28 mm
    (0.70, '0.7'),      # triangle ABC does not close: s > |AC| + BC = 683.27 mm
    (0.436, '0.436'),   # ABC closes but d2 > g + h: the dyad is past its stretch dead centre
])
def test_subscribe_mode_bad_input(tmp_path, bad_m, what):
    """Subscribe mode: bad input never becomes a state; ERROR naming it, then recovery."""
    with probe() as p, node_process(tmp_path, {'mode': 'subscribe'}) as node:
        pub = p.node.create_publisher(Float64, 'actuator/length', 100)
        js = p.subscribe(JointState, 'joint_states')
        diags = p.subscribe(DiagnosticArray, '/diagnostics', depth=100)
        assert p.spin_until(lambda: pub.get_subscription_count() > 0
                            and p.node.count_publishers('joint_states') > 0, START_S)
        valid = (0.50, 0.51)
        assert _feed_until_answered(p, pub, js, valid[0]), node.output()
        n_diag = len(diags)
        pub.publish(Float64(data=bad_m))

        def error_named() -> bool:
            for _, arr in diags[n_diag:]:
                level, message, _ = statuses(arr).get(INPUT, (None, '', {}))
                if level == ERROR and what in message:
                    return True
            return False

        assert p.spin_until(error_named, WAIT_S), [statuses(a) for _, a in diags[n_diag:]]
        assert node.alive()
        n_diag = len(diags)  # before the valid sample: its OK may arrive before its answer
        pub.publish(Float64(data=valid[1]))
        assert p.spin_until(lambda: _collect_valid(js, valid[1]), WAIT_S)
        assert p.spin_until(lambda: any(_level(a, INPUT) == OK for _, a in diags[n_diag:]),
                            WAIT_S)
        assert node.alive()
        # Nothing was published for the bad sample: every answer is at a valid length.
        assert all(min(abs(m.position[0] - v) for v in valid) < 1e-12 for _, m in js)
        for _, msg in js:
            assert np.all(np.isfinite(msg.position)) and np.all(np.isfinite(msg.velocity))
        code, _ = node.stop()
    assert code == 0
    assert 'Traceback' not in node.output()


def test_dyad_error_at_dead_centre_input(tmp_path):
    """A length where triangle ABC closes but d2 > g + h raises the dyad status to ERROR."""
    with probe() as p, node_process(tmp_path, {'mode': 'subscribe', **RELIABLE_INPUT}) as node:
        pub = p.node.create_publisher(Float64, 'actuator/length', 100)
        diags = p.subscribe(DiagnosticArray, '/diagnostics', depth=100)
        assert p.spin_until(lambda: pub.get_subscription_count() > 0, START_S)
        pub.publish(Float64(data=0.436))
        assert p.spin_until(lambda: any(_level(a, DYAD) == ERROR for _, a in diags),
                            WAIT_S), node.output()
        status = next(statuses(a)[DYAD] for _, a in diags if _level(a, DYAD) == ERROR)
        assert 'stretch dead centre' in status[1]
        assert float(status[2]['stretch_margin_m']) < 0.0


def test_stale_input(tmp_path):
    """Subscribe mode: STALE with no input, OK while fed, STALE again after input_timeout_s."""
    with probe() as p, node_process(tmp_path, {'mode': 'subscribe',
                                               'input_timeout_s': 0.3}) as node:
        pub = p.node.create_publisher(Float64, 'actuator/length', 100)
        diags = p.subscribe(DiagnosticArray, '/diagnostics', depth=100)
        assert p.spin_until(lambda: any(_level(a, INPUT) == STALE for _, a in diags),
                            START_S), node.output()
        assert p.spin_until(lambda: pub.get_subscription_count() > 0, WAIT_S)
        js = p.subscribe(JointState, 'joint_states')
        fed_at = len(diags)
        assert _feed_until_answered(p, pub, js, 0.50), node.output()
        for i in range(25):
            pub.publish(Float64(data=0.50 + 1e-4 * i))
            p.spin_for(0.02)

        def after_ok(level: int) -> bool:
            """Whether ``level`` follows an OK in the arrays received since feeding began."""
            levels = [_level(a, INPUT) for _, a in diags[fed_at:]]
            return OK in levels and level in levels[levels.index(OK) + 1:]

        assert p.spin_until(lambda: OK in [_level(a, INPUT) for _, a in diags[fed_at:]],
                            WAIT_S), [statuses(a) for _, a in diags[fed_at:]]
        assert p.spin_until(lambda: after_ok(STALE), WAIT_S), [
            _level(a, INPUT) for _, a in diags[fed_at:]]
        assert node.alive()


def test_generate_mode_dyad_warn_at_wheel_down_then_ok(tmp_path):
    """Generate mode: WARN at wheel-down, OK once the gamma_min criterion holds.

    At wheel-down mu_H = 163.9 deg > 145 deg (Section 3.4); the criterion holds after the
    first 0.168 s of the stroke. The node runs on /clock, which the probe starts only once it
    hears the node: the law cannot run ahead of a probe that is slow to discover it.
    """
    from rosgraph_msgs.msg import Clock
    params = {'use_sim_time': True, 'hold_s': 1.5, 'rate_hz': 100.0}
    with probe() as p, node_process(tmp_path, params) as node:
        clock_pub = p.node.create_publisher(Clock, '/clock', 10)
        diags = p.subscribe(DiagnosticArray, '/diagnostics', depth=100)
        assert p.spin_until(lambda: clock_pub.get_subscription_count() > 0
                            and p.node.count_publishers('/diagnostics') > 0, START_S), \
            node.output()
        sim_ns = 1_000_000_000

        def drive_until(condition, sim_limit_s: float) -> None:
            """Tick /clock, 50 ms of sim time at a time, until ``condition()``."""
            nonlocal sim_ns
            limit_ns = sim_ns + int(sim_limit_s * 1e9)
            while not condition():
                assert sim_ns < limit_ns, [statuses(a).get(DYAD) for _, a in diags]
                sim_ns = _drive_clock(p, clock_pub, sim_ns, 0.05, real_step_s=0.005)

        def warned() -> bool:
            return any(_level(a, DYAD) == WARN for _, a in diags)

        # The 1.5 s hold at s0, then the stroke's first 0.168 s: WARN all along. It is sent
        # on the first sample and again in each 1 Hz array; /clock advances 50 ms at a time
        # until one arrives, and at most to 1.2 s into it, where it waits for the 1 Hz one.
        while not warned() and sim_ns < 2_200_000_000:
            sim_ns = _drive_clock(p, clock_pub, sim_ns, 0.05, real_step_s=0.005)
            p.spin_until(warned, 0.05)
        assert p.spin_until(warned, WAIT_S), [statuses(a).get(DYAD) for _, a in diags]
        # Not every array carries every status: look for the one with that name.
        warned_at = next(i for i, (_, a) in enumerate(diags) if _level(a, DYAD) == WARN)
        drive_until(lambda: any(_level(a, DYAD) == OK for _, a in diags[warned_at:]), 10.0)
        warn = statuses(diags[warned_at][1])[DYAD]
        assert math.degrees(float(warn[2]['mu_H_rad'])) == pytest.approx(163.9, abs=0.05)
        for _, arr in diags:
            for status in arr.status:
                assert status.name.startswith('gear_kinematics: ')
                assert status.hardware_id


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_signals_end_cleanly(tmp_path, sig):
    """SIGINT and SIGTERM end the node with exit 0, sooner than it took to start.

    The bound is relative to the same run: start-up (interpreter, imports, discovery, first
    messages) against shutdown, so a slow machine slows both.
    """
    with probe() as p, node_process(tmp_path, {'rate_hz': 200.0}) as node:
        js = p.subscribe(JointState, 'joint_states')
        assert p.spin_until(lambda: len(js) > 3, START_S), node.output()
        started_s = time.monotonic() - node.started
        code, took = node.stop(sig)
    assert code == 0
    assert took < started_s, (took, started_s)
    assert 'Traceback' not in node.output()


def test_bad_config_exits_with_one_line(tmp_path):
    """A bad config file at start: one clear log line, non-zero exit, no traceback."""
    bad = tmp_path / 'bad.yaml'
    bad.write_text('links_mm: {BC: -1}\n')
    with node_process(tmp_path, {'config': str(bad)}) as node:
        code = node.process.wait(timeout=START_S)
        out = node.output()
    assert code != 0
    assert 'Traceback' not in out
    lines = [line for line in out.splitlines() if line.strip()]
    assert len(lines) == 1, out
    assert str(bad) in lines[0] and 'fixed_joints_mm' in lines[0]


def test_integer_given_for_a_float_parameter(tmp_path):
    """`-p rate_hz:=25` is taken as 25.0 Hz (ROS alone would refuse an integer)."""
    with probe() as p, node_process(tmp_path, {'rate_hz': 25, 'hold_s': 0}) as node:
        js = p.subscribe(JointState, 'joint_states')
        assert p.spin_until(lambda: len(js) > 3, START_S), node.output()
        start = len(js)
        assert p.spin_until(lambda: len(js) >= start + 40, WAIT_S), node.output()
    assert _stamp_rate_hz([m for _, m in js[start:]]) == pytest.approx(25.0, rel=0.1)


def test_out_of_range_parameter_rejected_at_start(tmp_path):
    """A parameter outside its descriptor's range stops the node with a one-line reason."""
    with node_process(tmp_path, {'rate_hz': -5.0}) as node:
        code = node.process.wait(timeout=START_S)
        out = node.output()
    assert code != 0 and 'rate_hz' in out and 'Traceback' not in out


def test_sim_time_generate_follows_clock(tmp_path):
    """use_sim_time: the generated law follows /clock, and every stamp is sim time.

    /clock runs at 10x real time, paced by the wall clock. The full 8 s stroke (Table 2) must
    pass at the pace of /clock, not of the wall clock: the stroke's sim time over its wall
    time (as the probe received it) is at least a third of the ratio /clock itself kept in
    this run (a law on the wall clock would give 1). Then /clock pauses: the law stops with it.
    """
    from rosgraph_msgs.msg import Clock
    # A hold at s0 first, so the probe has samples at s0 even if it matched the node's
    # publisher only after the law started (volatile: it would miss the first ones).
    params = {'use_sim_time': True, 'hold_s': 0.3, 'rate_hz': 100.0}
    with probe() as p, node_process(tmp_path, params) as node:
        clock_pub = p.node.create_publisher(Clock, '/clock', 10)
        js = p.subscribe(JointState, 'joint_states')
        arrivals: list[float] = []
        p.node.create_subscription(JointState, 'joint_states',
                                   lambda m: arrivals.append(time.monotonic()), 1000)
        assert p.spin_until(lambda: clock_pub.get_subscription_count() > 0, START_S)
        sim_ns = 1_000_000_000
        while not js:  # until the node is on the clock, tick slowly
            clock_pub.publish(Clock(clock=_time_msg(sim_ns)))
            p.spin_for(0.02)
            sim_ns += 10_000_000
            assert sim_ns < 60_000_000_000, node.output()
        first_stamp_ns = _ns(js[0][1].header.stamp)
        # 10x real time: sim advances ten times the wall clock, published every ~1 ms.
        wall0, sim0 = time.monotonic(), sim_ns
        while sim_ns < sim0 + 8_500_000_000:
            sim_ns = sim0 + int(10.0 * (time.monotonic() - wall0) * 1e9)
            clock_pub.publish(Clock(clock=_time_msg(sim_ns)))
            p.spin_for(0.001)
        clock_ratio = (sim_ns - sim0) * 1e-9 / (time.monotonic() - wall0)
        # Paused: /clock stops, so does the law. First the answers to the last ticks arrive.
        p.spin_until(lambda: _ns(js[-1][1].header.stamp) >= sim_ns - 50_000_000, WAIT_S)
        n_paused = len(js)
        p.spin_for(1.0)
        paused_extra = len(js) - n_paused
        assert node.alive()
    stamps = [_ns(m.header.stamp) for _, m in js]
    s_mm = [m.position[0] * 1e3 for _, m in js]
    end = GEOMETRY.s_end_mm
    reached = next(i for i, s in enumerate(s_mm) if abs(s - end) < 1e-6)
    moving = next(i for i, s in enumerate(s_mm) if s > GEOMETRY.s0_mm + 1e-6)
    assert moving >= 1, s_mm[:3]                         # a sample of the hold came first
    stroke_wall_s = arrivals[reached] - arrivals[moving - 1]
    stroke_sim_s = (stamps[reached] - stamps[moving - 1]) * 1e-9
    # Table 2: 8 s, to within the coarsest /clock step the node saw.
    step_s = max(b - a for a, b in zip(stamps[moving - 1:reached], stamps[moving:reached + 1],
                                       strict=True)) * 1e-9
    assert abs(stroke_sim_s - GEOMETRY.stroke_time_s) <= step_s + 1e-3, (stroke_sim_s, step_s)
    assert stroke_sim_s / stroke_wall_s > clock_ratio / 3.0, (stroke_wall_s, clock_ratio)
    assert all(first_stamp_ns <= t <= sim_ns for t in stamps)  # sim stamps, not wall clock
    assert paused_extra <= 1                             # nothing moves while /clock pauses
    # The law in sim time: s = s0 + rate (t - t_move) once it moves, t_move (the end of the
    # hold) read off the first moving sample; every other sample must follow it.
    t_move_ns = stamps[moving] - (s_mm[moving] - GEOMETRY.s0_mm) / GEOMETRY.rate_mm_s * 1e9
    assert stamps[moving - 1] <= t_move_ns <= stamps[moving]
    for t, s in zip(stamps, s_mm, strict=True):
        expected = min(GEOMETRY.s0_mm + GEOMETRY.rate_mm_s * max(t - t_move_ns, 0.0) * 1e-9, end)
        assert s == pytest.approx(expected, abs=1e-6)


def _time_msg(ns: int):
    from builtin_interfaces.msg import Time
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def _ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def test_parameter_updates_validated(tmp_path):
    """Runtime parameter updates are validated.

    Read-only and out-of-range values are refused with a reason; a valid frame_id change
    takes effect on the next message.
    """
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient
    with probe() as p, node_process(tmp_path, {'rate_hz': 50.0}) as node:
        js = p.subscribe(JointState, 'joint_states')
        client = AsyncParameterClient(p.node, 'gear_kinematics')
        assert client.wait_for_services(timeout_sec=START_S), node.output()
        answered(p, lambda: client.get_parameters(['hold_s']))  # the way back, first

        def set_one(name, value):
            future = client.set_parameters([Parameter(name, value=value)])
            assert p.spin_until(future.done, WAIT_S)
            return future.result().results[0]

        refused = {name: set_one(name, value) for name, value in
                   (('mode', 'subscribe'), ('hold_s', -1.0), ('frame_id', ''),
                    ('rate_hz', 10.0))}
        for name, result in refused.items():
            assert not result.successful, name
            assert result.reason, name
        assert 'frame_id: must not be empty' in refused['frame_id'].reason
        assert set_one('frame_id', 'fuselage').successful
        assert p.spin_until(lambda: js and js[-1][1].header.frame_id == 'fuselage', WAIT_S)
        frames = [m.header.frame_id for _, m in js]
        # Once changed, it stays: no message after the first 'fuselage' has the old frame.
        assert set(frames[frames.index('fuselage'):]) == {'fuselage'}
        # And the numbers still come from the solve (the per-sample program is recompiled
        # for the new templates): each message's joints are the model's at its own length.
        for _, msg in js[frames.index('fuselage'):]:
            expected = state_si(gk.solve(GEOMETRY, msg.position[0] * 1e3,
                                         msg.velocity[0] * 1e3))
            np.testing.assert_allclose(msg.position, expected.joint_position, rtol=1e-12,
                                       atol=1e-12)


def _drive_clock(p, clock_pub, sim_ns: int, seconds: float, step_ns: int = 10_000_000,
                 real_step_s: float = 0.001) -> int:
    from rosgraph_msgs.msg import Clock
    end_ns = sim_ns + int(seconds * 1e9)
    while sim_ns < end_ns:
        sim_ns += step_ns
        clock_pub.publish(Clock(clock=_time_msg(sim_ns)))
        p.spin_for(real_step_s)
    return sim_ns


def test_gear_position_sequence_over_a_loop(tmp_path):
    """gear/position runs DOWN -> IN_TRANSIT -> UP -> IN_TRANSIT -> DOWN over one loop.

    Driven by /clock at 10x real time; the indication is latched (transient_local), so a
    subscriber that joins late still gets the current value.
    """
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import String
    params = {'use_sim_time': True, 'hold_s': 0.5, 'loop': True, 'rate_hz': 100.0}
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    with probe() as p, node_process(tmp_path, params) as node:
        clock_pub = p.node.create_publisher(Clock, '/clock', 10)
        positions: list[str] = []
        p.node.create_subscription(String, 'gear/position',
                                   lambda m: positions.append(m.data), latched)
        assert p.spin_until(lambda: clock_pub.get_subscription_count() > 0, START_S)
        sim_ns = 1_000_000_000
        while not positions:
            sim_ns = _drive_clock(p, clock_pub, sim_ns, 0.05, real_step_s=0.01)
            assert sim_ns < 60_000_000_000, node.output()
        sim_ns = _drive_clock(p, clock_pub, sim_ns, 2 * (0.5 + 8.0) + 0.2)
        full = ['DOWN', 'IN_TRANSIT', 'UP', 'IN_TRANSIT', 'DOWN']
        assert p.spin_until(lambda: positions[:5] == full, WAIT_S), positions
        late: list[str] = []
        p.node.create_subscription(String, 'gear/position', lambda m: late.append(m.data),
                                   latched)
        assert p.spin_until(lambda: late, WAIT_S)
        assert node.alive()
    assert late == [positions[-1]]


def test_gear_position_fault_on_bad_and_stale_input(tmp_path):
    """gear/position is FAULT with no input, on bad input and on stale input; it recovers.

    The input timeout is an hour until the bad input has been seen and recovered from, then
    set to 0.3 s (a runtime parameter): a loaded machine's pauses between the probe's
    samples cannot make the input stale in the middle of the sequence (seen with a
    0.3 s timeout from the start, a stale FAULT and a late DOWN before the recovery).
    """
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    with probe() as p, node_process(tmp_path, {'mode': 'subscribe',
                                               'input_timeout_s': 3600.0}) as node:
        pub = p.node.create_publisher(Float64, 'actuator/length', 100)
        positions: list[str] = []
        p.node.create_subscription(String, 'gear/position',
                                   lambda m: positions.append(m.data), latched)
        expected = ['FAULT', 'DOWN', 'FAULT', 'IN_TRANSIT', 'FAULT']
        assert p.spin_until(lambda: positions == expected[:1], START_S), node.output()
        assert p.spin_until(lambda: pub.get_subscription_count() > 0, WAIT_S)
        s0_m = GEOMETRY.s0_mm * 1e-3
        js = p.subscribe(JointState, 'joint_states')
        assert _feed_until_answered(p, pub, js, s0_m), node.output()
        # Each step waits for the indication it causes, by position in the sequence, so a
        # fast next change cannot hide it.
        assert p.spin_until(lambda: positions[:2] == expected[:2], WAIT_S), positions
        pub.publish(Float64(data=math.nan))
        assert p.spin_until(lambda: positions[:3] == expected[:3], WAIT_S), positions
        pub.publish(Float64(data=0.5))
        assert p.spin_until(lambda: positions[:4] == expected[:4], WAIT_S), positions
        client = AsyncParameterClient(p.node, 'gear_kinematics')
        assert client.wait_for_services(timeout_sec=WAIT_S), node.output()
        result = answered(p, lambda: client.set_parameters(
            [Parameter('input_timeout_s', value=0.3)])).results[0]
        assert result.successful, result.reason
        assert p.spin_until(lambda: positions[:5] == expected, WAIT_S), positions  # stale
        assert node.alive()
    assert positions == expected
