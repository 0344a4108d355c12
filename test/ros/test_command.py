"""Command mode, the transit monitor and fault injection over real rclpy and Fast DDS.

The node runs in its own process (`python -m gear_kinematics.ros.node`); an in-process probe
publishes the lever (gear/command, latched), sets parameters through the parameter services
and reads the outputs. The timing tests run the node on sim time, /clock driven by the test
10 ms at a time, each step waited for until the node has answered it: every tick of the
100 Hz law is then one sample at a known time, however loaded the machine. A command's node
time is the stamp of the /diagnostics array the node publishes the moment it takes it.
"""

from __future__ import annotations

from collections.abc import Callable
import math
from pathlib import Path
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
import pytest
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from ros_harness import (
    answered,
    node_process,
    probe,
    RELIABLE_INPUT,
    START_S,
    statuses,
    WAIT_S,
)
from rosbags.highlevel import AnyReader
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64, String
from trajectory_msgs.msg import MultiDOFJointTrajectory

import gear_kinematics as gk
from gear_kinematics.offline.analyze import analyze
from gear_kinematics.wire.si import state_si

GEOMETRY = gk.load_geometry()
S0, S_END, RATE = GEOMETRY.s0_mm, GEOMETRY.s_end_mm, GEOMETRY.rate_mm_s
STROKE_MM = S_END - S0
TRANSIT = 'gear_kinematics: Gear transit'
COMMAND = 'gear_kinematics: Gear command'
FAULT = 'gear_kinematics: Fault injection'
OK, WARN, ERROR = 0, 1, 2
RATE_HZ = 100.0
STEP_NS = 10_000_000                    # one /clock step: one sample of the 100 Hz law
TWO_SAMPLES_S = 2.0 / RATE_HZ
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


def _ns(stamp: Any) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def _time_msg(ns: int) -> Any:
    from builtin_interfaces.msg import Time
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


class Gear:
    """The node under test and what the probe sees of it."""

    def __init__(self, p: Any, node: Any, sim: bool) -> None:
        self.p, self.node = p, node
        self.js = p.subscribe(JointState, 'joint_states')
        self.joints = p.subscribe(MultiDOFJointTrajectory, 'mechanism/joints')
        self.diags = p.subscribe(DiagnosticArray, '/diagnostics')
        self.disagree: list[bool] = []
        self.positions: list[str] = []
        p.node.create_subscription(Bool, 'gear/disagree',
                                   lambda m: self.disagree.append(m.data), LATCHED)
        p.node.create_subscription(String, 'gear/position',
                                   lambda m: self.positions.append(m.data), LATCHED)
        self.lever = p.node.create_publisher(String, 'gear/command', LATCHED)
        self.params = AsyncParameterClient(p.node, 'gear_kinematics')
        self.sim_ns = 1_000_000_000
        self.clock = None
        if sim:
            from rosgraph_msgs.msg import Clock
            self._clock_type = Clock
            self.clock = p.node.create_publisher(Clock, '/clock', 10)

    def tick(self) -> None:
        self.sim_ns += STEP_NS
        assert self.clock is not None
        self.clock.publish(self._clock_type(clock=_time_msg(self.sim_ns)))

    def answered_to(self, sim_ns: int) -> bool:
        return bool(self.js) and _ns(self.js[-1][1].header.stamp) >= sim_ns

    def start(self) -> None:
        """Until the node is up, on the clock (sim) and on the lever and parameter services."""
        p = self.p
        if self.clock is not None:
            assert p.spin_until(lambda: self.clock.get_subscription_count() > 0, START_S)
            deadline = time.monotonic() + START_S
            while not self.js:
                self.tick()
                p.spin_for(0.02)
                assert time.monotonic() < deadline, self.node.output()
            self.step_until(lambda: self.answered_to(self.sim_ns), 1.0)
        else:
            assert p.spin_until(lambda: len(self.js) > 3, START_S), self.node.output()
        assert p.spin_until(lambda: self.lever.get_subscription_count() > 0, WAIT_S)
        assert self.params.wait_for_services(timeout_sec=START_S), self.node.output()
        answered(p, lambda: self.params.get_parameters(['fault.rate_scale']))

    def step_until(self, done: Callable[[], bool], sim_limit_s: float) -> None:
        """/clock 10 ms at a time, each step answered, until ``done()`` (or fail at the limit)."""
        limit_ns = self.sim_ns + int(sim_limit_s * 1e9)
        while not done():
            assert self.sim_ns < limit_ns, (self.positions, self.disagree)
            self.tick()
            assert self.p.spin_until(lambda: self.answered_to(self.sim_ns), WAIT_S), \
                self.node.output()

    def steps(self, seconds: float) -> None:
        end_ns = self.sim_ns + int(seconds * 1e9)
        self.step_until(lambda: self.sim_ns >= end_ns, seconds + 1.0)

    def set(self, name: str, value: Any) -> Any:
        """Set one parameter; its SetParametersResult."""
        return answered(self.p, lambda: self.params.set_parameters(
            [Parameter(name, value=value)])).results[0]

    def status_arrays(self, name: str) -> list[tuple[int, tuple[int, str, dict[str, str]]]]:
        """(stamp, status) of every array carrying ``name``, in order."""
        return [(_ns(a.header.stamp), statuses(a)[name]) for _, a in self.diags
                if name in statuses(a)]

    def command(self, text: str) -> int:
        """Publish the lever; the node time it was taken at (the clock paused meanwhile)."""
        before = len(self.diags)
        self.lever.publish(String(data=text))

        def taken() -> int | None:
            for _, array in self.diags[before:]:
                found = statuses(array).get(TRANSIT)
                if found is not None and found[2]['command'] == text:
                    return _ns(array.header.stamp)
            return None

        assert self.p.spin_until(lambda: taken() is not None, WAIT_S), self.node.output()
        taken_ns = taken()
        assert taken_ns is not None
        return taken_ns

    def at(self, s_mm: float) -> bool:
        """Whether the last joint_states is at ``s_mm`` (to a nanometre)."""
        return bool(self.js) and abs(self.js[-1][1].position[0] * 1e3 - s_mm) < 1e-6

    def samples(self, since_ns: int = 0) -> list[tuple[int, float, float]]:
        """(stamp, s mm, s_dot mm/s) of every joint_states from ``since_ns`` on."""
        return [(_ns(m.header.stamp), m.position[0] * 1e3, m.velocity[0] * 1e3)
                for _, m in self.js if _ns(m.header.stamp) >= since_ns]


def _command_node(tmp_path: Path, sim: bool = True, **params: Any) -> Any:
    base = {'mode': 'command', 'rate_hz': RATE_HZ, 'console_status': False}
    if sim:
        base['use_sim_time'] = True
    return node_process(tmp_path, {**base, **params})


def _first_at(samples: list[tuple[int, float, float]], s_mm: float) -> int:
    """Stamp of the first sample at ``s_mm`` (to a nanometre)."""
    return next(t for t, s, _ in samples if abs(s - s_mm) < 1e-6)


def _assert_outputs_are_the_model(gear: Gear) -> None:
    """Every joint_states and mechanism/joints is the model's at its published s and s_dot."""
    by_stamp = {_ns(m.header.stamp): m for _, m in gear.joints}
    paired = 0
    for _, msg in gear.js:
        expected = state_si(gk.solve(GEOMETRY, msg.position[0] * 1e3, msg.velocity[0] * 1e3))
        np.testing.assert_allclose(msg.position, expected.joint_position, rtol=0, atol=1e-12)
        np.testing.assert_allclose(msg.velocity, expected.joint_velocity, rtol=0, atol=1e-12)
        cart = by_stamp.get(_ns(msg.header.stamp))
        if cart is None:
            continue
        got = np.array([[t.translation.x, t.translation.y] for t in cart.points[0].transforms])
        np.testing.assert_allclose(got, np.array(expected.position_m), rtol=0,
                                   atol=1e-12)
        paired += 1
    assert paired >= 0.9 * len(gear.js)


def test_transit_times_at_the_rate_and_at_a_scaled_rate(tmp_path):
    """UP takes stroke / rate, DOWN at fault.rate_scale 0.5 stroke / (0.5 rate), two samples.

    On sim time: s follows s0 + rate (t - t_UP) at every sample (s_dot = +rate while it moves,
    0 at rest), gear/position runs DOWN, IN_TRANSIT, UP, IN_TRANSIT, DOWN, no disagree (the
    transit time 1.2 x stroke_time_s, then 20 s). The outputs are the model's at the published
    length. The recording holds the lever and the disagree, and analyze reports the time with
    the fault active: from the Fault injection WARN to the end.
    """
    bag = tmp_path / 'bag'
    with probe() as p, _command_node(tmp_path, record_path=str(bag)) as node:
        gear = Gear(p, node, sim=True)
        gear.start()
        up_ns = gear.command('UP')
        gear.step_until(lambda: gear.at(S_END) and gear.positions[-1:] == ['UP'], 12.0)
        gear.steps(0.5)
        for name, value in (('transit_timeout_s', 20.0), ('fault.rate_scale', 0.5)):
            result = gear.set(name, value)
            assert result.successful, result.reason
        assert p.spin_until(lambda: gear.status_arrays(FAULT)[-1][1][0] == WARN, WAIT_S)
        fault_ns = next(t for t, s in gear.status_arrays(FAULT) if s[0] == WARN)
        down_ns = gear.command('DOWN')
        gear.step_until(lambda: gear.at(S0) and gear.positions[-1:] == ['DOWN'], 20.0)
        gear.steps(0.5)
        assert node.alive()
        code, _ = node.stop()
    assert code == 0, node.output()
    samples = gear.samples()
    up_s = (_first_at(samples, S_END) - up_ns) * 1e-9
    assert up_s == pytest.approx(STROKE_MM / RATE, abs=TWO_SAMPLES_S)
    down_s = (_first_at(gear.samples(down_ns), S0) - down_ns) * 1e-9
    assert down_s == pytest.approx(STROKE_MM / (0.5 * RATE), abs=TWO_SAMPLES_S)
    for t_ns, s_mm, s_dot in samples:
        if t_ns < down_ns:
            expected = min(S0 + RATE * max(t_ns - up_ns, 0) * 1e-9, S_END)
            rate = RATE if S0 < expected < S_END else 0.0
        else:
            expected = max(S_END - 0.5 * RATE * (t_ns - down_ns) * 1e-9, S0)
            rate = -0.5 * RATE if S0 < expected < S_END else 0.0
        assert s_mm == pytest.approx(expected, abs=1e-6), t_ns
        assert s_dot == pytest.approx(rate, abs=1e-9), t_ns
    assert gear.positions == ['DOWN', 'IN_TRANSIT', 'UP', 'IN_TRANSIT', 'DOWN']
    assert gear.disagree == [False]
    _assert_outputs_are_the_model(gear)

    with AnyReader([bag]) as reader:
        recorded = {c.topic: [reader.deserialize(raw, c.msgtype).data
                              for _, _, raw in reader.messages([c])]
                    for c in reader.connections if c.topic in ('/gear/command', '/gear/disagree')}
    assert recorded == {'/gear/command': ['UP', 'DOWN'], '/gear/disagree': [False]}
    analysis = analyze(bag, GEOMETRY)
    assert analysis.fault_active_s == pytest.approx((analysis.end_time_ns - fault_ns) * 1e-9,
                                                    abs=1e-6)
    assert analysis.json_dict()['fault_active_s'] > STROKE_MM / (0.5 * RATE)


def test_reversal_then_a_jam_to_disagree_and_back_to_agree(tmp_path):
    """A reversal peaks at s0 + rate x t_reversal; a jam holds s and raises the disagree.

    UP, DOWN 3 s later: the peak is s0 + 3 s x rate (the samples within one of it) and the
    actuator is back at s0 that long after. A jam at mid-stroke, then UP: s stays within
    0.5 mm of the jam, and gear/disagree turns true at transit_timeout_s (default 1.2 x
    stroke_time_s) after the command, +-two samples, with the Gear transit ERROR. The jam
    cleared and DOWN: the gear is back DOWN and everything agrees again.
    """
    jam_mm = S0 + 0.5 * STROKE_MM
    timeout_s = 1.2 * GEOMETRY.stroke_time_s
    with probe() as p, _command_node(tmp_path) as node:
        gear = Gear(p, node, sim=True)
        gear.start()
        up_ns = gear.command('UP')
        gear.steps(3.0)
        reverse_ns = gear.command('DOWN')
        # DOWN is within down_tolerance_mm of s0: on to s0 itself
        gear.step_until(lambda: gear.at(S0) and gear.positions[-1:] == ['DOWN'], 6.0)
        peak = S0 + RATE * (reverse_ns - up_ns) * 1e-9
        reversal = gear.samples()
        assert max(s for _, s, _ in reversal) == pytest.approx(peak, abs=RATE / RATE_HZ)
        back_s = (_first_at(gear.samples(reverse_ns), S0) - reverse_ns) * 1e-9
        assert back_s == pytest.approx((reverse_ns - up_ns) * 1e-9, abs=TWO_SAMPLES_S)

        result = gear.set('fault.jam_at_mm', jam_mm)
        assert result.successful, result.reason
        assert p.spin_until(lambda: gear.status_arrays(FAULT)[-1][1][0] == WARN, WAIT_S)
        jam_up_ns = gear.command('UP')
        gear.step_until(lambda: gear.disagree[-1:] == [True], timeout_s + 1.0)
        # The disagree and the diagnostics that carry the ERROR are two topics: either may
        # arrive first. Wait for the status without moving the clock on.
        assert p.spin_until(lambda: any(s[0] == ERROR for _, s in gear.status_arrays(TRANSIT)),
                            WAIT_S)
        raised_ns, raised = next((t, s) for t, s in gear.status_arrays(TRANSIT)
                                 if s[0] == ERROR)
        assert (raised_ns - jam_up_ns) * 1e-9 == pytest.approx(timeout_s, abs=TWO_SAMPLES_S)
        assert raised[1].startswith('disagree: commanded UP, IN_TRANSIT for ')
        assert raised[1].endswith(f'(limit {timeout_s:.1f} s)')
        assert raised[2]['position'] == 'IN_TRANSIT'
        held = gear.samples(jam_up_ns + int(STROKE_MM / 2 / RATE * 1e9) + STEP_NS)
        assert held and all(abs(s - jam_mm) <= 0.5 and v == 0.0 for _, s, v in held)

        assert gear.set('fault.jam_at_mm', 0.0).successful
        gear.step_until(lambda: gear.positions[-1:] == ['UP'], 6.0)   # on to the commanded end
        gear.command('DOWN')
        gear.step_until(lambda: gear.positions[-1:] == ['DOWN'], 10.0)
        gear.steps(1.1)                                                # a periodic array too
        assert node.alive()
    assert gear.disagree == [False, True, False]
    assert gear.status_arrays(TRANSIT)[-1][1][0] == OK
    assert gear.status_arrays(FAULT)[-1][1][:2] == (OK, 'no fault injected')
    assert gear.positions[-1] == 'DOWN'
    _assert_outputs_are_the_model(gear)


def test_bad_inputs_refused_and_the_node_goes_on(tmp_path):
    """Lever strings other than UP/DOWN, bad fault values: refused or an ERROR; nothing stops.

    Each bad string is an ERROR in Gear command naming it, ignored and recorded; a rate scale
    of 0, -1 or a string and a jam outside the stroke are refused with a reason naming the
    parameter; then UP still moves the gear.
    """
    bag = tmp_path / 'bag'
    with probe() as p, _command_node(tmp_path, sim=False, record_path=str(bag)) as node:
        gear = Gear(p, node, sim=False)
        gear.start()
        for text in ('SIDEWAYS', 'up', ''):
            before = len(gear.diags)
            gear.lever.publish(String(data=text))

            def named(text: str = text, before: int = before) -> bool:
                return any(statuses(a).get(COMMAND, (None, ''))[1].startswith(
                    f'lever command {text!r} ignored') for _, a in gear.diags[before:])

            assert p.spin_until(named, WAIT_S), node.output()
        level, message, values = gear.status_arrays(COMMAND)[-1][1]
        assert level == ERROR and values == {'command': '', 'rejected': ''}
        refused = {value: gear.set('fault.rate_scale', value) for value in (0.0, -1.0, 'fast')}
        for value, result in refused.items():   # -1: outside the descriptor's range
            assert not result.successful, value
            assert 'fault.rate_scale' in result.reason, result.reason
        assert refused[0.0].reason == 'fault.rate_scale: expected a number in (0, 2], got 0.0'
        assert refused['fast'].reason == ("fault.rate_scale: expected a number in (0, 2], got "
                                          "'fast'")
        for jam in (700.0, S0 - 1.0):
            result = gear.set('fault.jam_at_mm', jam)
            assert not result.successful
            assert result.reason.startswith('fault.jam_at_mm: expected 0 (no jam) or a length '
                                            'within the stroke'), result.reason
        values = answered(p, lambda: gear.params.get_parameters(
            ['fault.rate_scale', 'fault.jam_at_mm'])).values
        assert (values[0].double_value, values[1].double_value) == (1.0, 0.0)
        assert node.alive()
        assert all(s == pytest.approx(S0) for _, s, _ in gear.samples())   # nothing moved
        gear.command('UP')
        assert p.spin_until(lambda: gear.samples()[-1][1] > S0 + 1.0, WAIT_S)
        assert gear.status_arrays(COMMAND)[-1][1][:2] == (OK, 'lever UP')
        assert node.alive()
        code, _ = node.stop()
    assert code == 0
    assert "lever command 'SIDEWAYS' ignored: expected UP or DOWN" in node.output()
    with AnyReader([bag]) as reader:
        (connection,) = [c for c in reader.connections if c.topic == '/gear/command']
        texts = [reader.deserialize(raw, connection.msgtype).data
                 for _, _, raw in reader.messages([connection])]
    assert texts == ['SIDEWAYS', 'up', '', 'UP']


@pytest.mark.parametrize('params, line', [
    ({'fault.jam_at_mm': 700.0},
     'fault.jam_at_mm: expected 0 (no jam) or a length within the stroke [443.593, 612.193] '
     'mm, got 700.0'),
    ({'fault.rate_scale': 0.0}, 'fault.rate_scale: expected a number in (0, 2], got 0.0'),
    ({'initial_position': 'HALF'}, "initial_position: expected 'DOWN' or 'UP', got 'HALF'"),
])
def test_bad_fault_at_start_is_one_line(tmp_path, params, line):
    """A fault the node cannot take, given at start: `cannot start: <name>: ...`, exit 2."""
    with node_process(tmp_path, {'mode': 'command', **params}) as node:
        code = node.process.wait(timeout=START_S)
        out = node.output()
    assert code == 2, out
    (fatal,) = [text for text in out.splitlines() if 'cannot start' in text]
    assert fatal.split('cannot start: ', 1)[1] == line


def test_initial_position_up_and_a_lever_set_before_the_node_started(tmp_path):
    """initial_position:=UP starts at the stroke end; a lever set before the node started counts.

    The lever is transient local: a DOWN published before the node started is its state,
    taken as soon as the node subscribes, and brings the gear down.
    """
    with probe() as p:
        lever = p.node.create_publisher(String, 'gear/command', LATCHED)
        lever.publish(String(data='DOWN'))
        with _command_node(tmp_path, sim=False, initial_position='UP') as node:
            gear = Gear(p, node, sim=False)
            assert p.spin_until(lambda: gear.js and gear.samples()[-1][1] < S_END - 1.0,
                                START_S), node.output()
            first = gear.samples()[0]
            assert first[1] == pytest.approx(S_END, abs=RATE * 0.5)   # within its first 0.5 s
            assert gear.samples()[-1][2] == pytest.approx(-RATE)
            assert gear.positions[0] == 'UP'
            assert node.alive()


def test_subscribe_mode_flags_an_actuator_that_does_not_follow_the_lever(tmp_path):
    """Subscribe mode: UP while the real actuator stays at s0: disagree after the transit time.

    The probe plays the actuator at s0 (transit_timeout_s 1 s, wall clock): the disagree turns
    true no sooner than 1 s after the command, the Gear transit status ERROR; the actuator
    then goes to the stroke end: the position is UP, the disagree false. Faults are refused
    in subscribe mode, with a reason.
    """
    params = {'mode': 'subscribe', 'transit_timeout_s': 1.0, 'console_status': False,
              **RELIABLE_INPUT}
    with probe() as p, node_process(tmp_path, params) as node:
        gear = Gear(p, node, sim=False)
        length = p.node.create_publisher(Float64, 'actuator/length', 100)
        s_m = [S0 * 1e-3]

        def feed_until(done: Callable[[], bool], timeout_s: float = WAIT_S) -> bool:
            end = time.monotonic() + timeout_s
            while time.monotonic() < end and not done():
                length.publish(Float64(data=s_m[0]))
                p.spin_for(0.02)
            return done()

        assert feed_until(lambda: len(gear.js) > 3, START_S), node.output()
        assert feed_until(lambda: gear.positions[-1:] == ['DOWN'])
        assert p.spin_until(lambda: gear.lever.get_subscription_count() > 0, WAIT_S)
        assert gear.params.wait_for_services(timeout_sec=WAIT_S)
        assert not gear.status_arrays(TRANSIT) and not gear.disagree   # no command yet
        gear.lever.publish(String(data='UP'))
        sent = time.monotonic()
        assert feed_until(lambda: gear.disagree[-1:] == [True]), gear.disagree
        assert time.monotonic() - sent >= 1.0
        assert feed_until(lambda: any(s[0] == ERROR for _, s in gear.status_arrays(TRANSIT)))
        level, message, values = next(s for _, s in gear.status_arrays(TRANSIT)
                                      if s[0] == ERROR)
        assert message.startswith('disagree: commanded UP, DOWN for ')
        assert values['transit_timeout_s'] == '1'
        assert gear.disagree == [False, True]
        result = answered(p, lambda: gear.params.set_parameters(
            [Parameter('fault.jam_at_mm', value=500.0)])).results[0]
        assert not result.successful
        assert result.reason == ('fault.jam_at_mm: faults are injected in command mode only '
                                 '(mode is subscribe)')
        s_m[0] = S_END * 1e-3
        assert feed_until(lambda: gear.disagree[-1:] == [False]), gear.disagree
        assert gear.positions[-1] == 'UP'
        assert node.alive()
    assert math.isclose(gear.samples()[-1][1], S_END, abs_tol=1e-9)
