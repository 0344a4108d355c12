"""The node's actuator inputs: the stroke law, the commanded actuator, the rate estimator."""

from __future__ import annotations

import random

import pytest

import gear_kinematics as gk
from gear_kinematics.model.actuator import CommandedActuator, RateEstimator, StrokeLaw

GEOMETRY = gk.load_geometry()


def test_stroke_law_segments():
    """Section 2.2 law with holds: s0, then s0 + rate (t - hold), then the far end."""
    law = StrokeLaw(GEOMETRY, hold_s=1.0, loop=False)
    assert law.sample(0.5) == (GEOMETRY.s0_mm, 0.0, 0.0)
    s, sd, sdd = law.sample(1.0 + 4.0)
    assert s == pytest.approx(443.593 + 21.075 * 4.0) and sd == 21.075 and sdd == 0.0
    assert law.sample(9.5).s_mm == pytest.approx(612.193)   # Table 2, s at t = 8 s
    assert law.sample(100.0) == (pytest.approx(612.193), 0.0, 0.0)


def test_stroke_law_loop_retracts_and_repeats():
    """With loop the actuator comes back at the same rate, holds, and starts again."""
    law = StrokeLaw(GEOMETRY, hold_s=0.5, loop=True)
    assert law.period_s == pytest.approx(17.0)
    s, sd, _ = law.sample(0.5 + 8.0 + 0.5 + 2.0)
    assert sd == -21.075 and s == pytest.approx(612.193 - 21.075 * 2.0)
    assert law.sample(17.0 + 0.25).s_mm == pytest.approx(GEOMETRY.s0_mm)
    assert law.sample(17.0 + 0.5 + 1.0).s_mm == pytest.approx(law.sample(1.5).s_mm)


def test_estimator_first_sample_and_gap_give_zero_rates():
    """Both rates are zero at the first sample and at the first one after a long gap."""
    est = RateEstimator(window_s=0.05, reset_after_s=0.5)
    assert est.update(10.0, 500.0)[1:] == (0.0, 0.0)
    est.update(10.01, 500.2)
    assert est.update(11.0, 510.0)[1:] == (0.0, 0.0)


def test_estimator_zero_rates_when_the_window_shrinks_to_one_instant():
    """Samples at one instant (sim time paused) after older ones left: zero rates, no raise.

    The older samples leave the running sums with rounding only; a fit on those sums divided
    by zero (or gave rates of thousands of mm/s) before the window was checked for one
    instant.
    """
    rng = random.Random(3)
    for _ in range(3000):
        est = RateEstimator(window_s=0.05, reset_after_s=0.5)
        t = rng.uniform(0.0, 1000.0)
        count = rng.randint(3, 10)
        for i in range(count):
            est.update(t + i * 0.001 * rng.uniform(0.5, 1.5), 450.0 + i * 0.02)
        paused = t + count * 0.001 + rng.uniform(0.06, 0.3)
        samples = [est.update(paused, 451.0) for _ in range(6)]
        # three samples are kept: from the third on, all of them are at the paused instant
        assert [sample[1:] for sample in samples[2:]] == [(0.0, 0.0)] * 4


def test_estimator_exact_on_a_quadratic_stroke():
    """A constant-acceleration stroke is tracked without bias, even at irregular times."""
    est = RateEstimator(window_s=0.05)
    rng = random.Random(1)
    t = 0.0
    for _ in range(200):
        t += 0.001 * (1.0 + 0.5 * (rng.random() - 0.5))
        sample = est.update(t, 450.0 + 21.075 * t + 0.5 * 30.0 * t * t)
    assert sample.s_dot_mm_s == pytest.approx(21.075 + 30.0 * t, rel=1e-7)
    assert sample.s_ddot_mm_s2 == pytest.approx(30.0, rel=1e-5)


def test_estimator_robust_to_noise_and_jitter():
    """LVDT-like noise (0.01 mm) and arrival jitter (0.2 ms) at 1 kHz: s_dot within 2 %."""
    est = RateEstimator(window_s=0.05)
    rng = random.Random(2)
    errors = []
    for i in range(2000):
        t_true = i * 0.001
        arrival = t_true + abs(rng.gauss(0.0, 0.0002))
        sample = est.update(arrival, 450.0 + 21.075 * t_true + rng.gauss(0.0, 0.01))
        if i > 100:
            errors.append(abs(sample.s_dot_mm_s - 21.075))
    errors.sort()
    assert errors[len(errors) // 2] < 0.02 * 21.075
    assert errors[int(0.99 * len(errors))] < 0.1 * 21.075


def test_estimator_running_sums_match_a_direct_fit():
    """The running sums give the fit a direct least-squares solve gives over the same window.

    The reference refits every window from scratch with numpy (tau about the newest sample),
    over a stream with jitter, noise, gaps (resets) and time running backwards once.
    """
    import numpy as np
    est = RateEstimator(window_s=0.05, max_samples=64, reset_after_s=0.5)
    rng = random.Random(3)
    window: list[tuple[float, float]] = []
    t = 0.0
    for i in range(3000):
        t += 0.6 if i in (700, 1900) else (-0.01 if i == 1200 else 0.001 * (0.75 + rng.random()))
        s = 450.0 + 21.075 * t + 15.0 * t * t + rng.gauss(0.0, 0.01)
        got = est.update(t, s)
        if window and not 0.0 <= t - window[-1][0] <= 0.5:
            window = []
        window.append((t, s))
        while len(window) > 3 and t - window[0][0] > 0.05 or len(window) > 64:
            window.pop(0)
        if len(window) < 3:
            continue
        tau = np.array([w[0] for w in window]) - t
        c2, c1, _ = np.polyfit(tau, np.array([w[1] for w in window]) - s, 2)
        assert got.s_dot_mm_s == pytest.approx(c1, rel=1e-6, abs=1e-6), i
        assert got.s_ddot_mm_s2 == pytest.approx(2.0 * c2, rel=1e-4, abs=1e-3), i


STROKE_MM = GEOMETRY.s_end_mm - GEOMETRY.s0_mm


def test_commanded_actuator_rests_until_commanded():
    """From rest at s0 (DOWN) or the stroke end (UP); no command, no motion, s_dot = 0."""
    down = CommandedActuator(GEOMETRY)
    assert down.sample(3.0) == (GEOMETRY.s0_mm, 0.0, 0.0)
    assert down.sample(30.0) == (GEOMETRY.s0_mm, 0.0, 0.0)
    up = CommandedActuator(GEOMETRY, up=True)
    assert up.sample(3.0) == (GEOMETRY.s_end_mm, 0.0, 0.0)
    up.command(4.0, True)              # already there
    assert up.sample(40.0) == (GEOMETRY.s_end_mm, 0.0, 0.0)


def test_commanded_actuator_strokes_at_the_rate_both_ways():
    """UP extends at +rate to the stroke end in stroke_time_s; DOWN returns at -rate to s0."""
    act = CommandedActuator(GEOMETRY)
    act.sample(10.0)
    act.command(10.0, True)
    s, s_dot, s_ddot = act.sample(12.0)
    assert s == pytest.approx(GEOMETRY.s0_mm + 2.0 * GEOMETRY.rate_mm_s)
    assert s_dot == GEOMETRY.rate_mm_s and s_ddot == 0.0
    assert act.sample(10.0 + GEOMETRY.stroke_time_s) == (GEOMETRY.s_end_mm, 0.0, 0.0)
    assert act.sample(100.0) == (GEOMETRY.s_end_mm, 0.0, 0.0)
    act.command(100.0, False)
    s, s_dot, _ = act.sample(101.0)
    assert s == pytest.approx(GEOMETRY.s_end_mm - GEOMETRY.rate_mm_s) and \
        s_dot == -GEOMETRY.rate_mm_s
    assert act.sample(100.0 + GEOMETRY.stroke_time_s).s_mm == GEOMETRY.s0_mm


def test_commanded_actuator_reverses_from_where_it_is():
    """A DOWN mid-stroke turns it at s0 + rate x t_reversal; it is back that long after."""
    act = CommandedActuator(GEOMETRY)
    act.command(0.0, True)
    act.command(3.0, False)            # no sample in between: closed form all the same
    peak = GEOMETRY.s0_mm + 3.0 * GEOMETRY.rate_mm_s
    s, s_dot, _ = act.sample(3.5)
    assert s == pytest.approx(peak - 0.5 * GEOMETRY.rate_mm_s)
    assert s_dot == -GEOMETRY.rate_mm_s
    assert act.sample(6.0).s_mm == GEOMETRY.s0_mm


def test_commanded_actuator_rate_scale():
    """rate_scale scales the speed, also mid-stroke: the transit takes stroke / (rate x k)."""
    act = CommandedActuator(GEOMETRY, rate_scale=0.5)
    act.command(0.0, True)
    assert act.sample(1.0).s_dot_mm_s == 0.5 * GEOMETRY.rate_mm_s
    assert act.sample(2.0 * GEOMETRY.stroke_time_s).s_mm == GEOMETRY.s_end_mm
    assert act.sample(2.0 * GEOMETRY.stroke_time_s - 0.01).s_mm < GEOMETRY.s_end_mm
    act.command(100.0, False)
    act.set_rate_scale(101.0, 2.0)     # 0.5 rate for 1 s, then twice the rate
    s, s_dot, _ = act.sample(102.0)
    assert s == pytest.approx(GEOMETRY.s_end_mm - 2.5 * GEOMETRY.rate_mm_s)
    assert s_dot == -2.0 * GEOMETRY.rate_mm_s


def test_commanded_actuator_jam_holds_in_either_direction_until_cleared():
    """A jam stops it on reaching the jam length, whatever it is commanded; cleared, it goes on.

    Also on the way back: a jam set behind the actuator holds it when it comes back.
    """
    jam = GEOMETRY.s0_mm + 0.5 * STROKE_MM
    act = CommandedActuator(GEOMETRY, jam_at_mm=jam)
    act.command(0.0, True)
    assert act.sample(0.25 * GEOMETRY.stroke_time_s).s_dot_mm_s > 0.0
    assert act.sample(GEOMETRY.stroke_time_s) == (jam, 0.0, 0.0)
    act.command(9.0, False)            # held: no command moves a jammed actuator
    assert act.sample(20.0) == (jam, 0.0, 0.0)
    act.command(21.0, True)
    act.set_jam(22.0, None)            # cleared: on to the commanded end
    s, s_dot, _ = act.sample(23.0)
    assert s == pytest.approx(jam + GEOMETRY.rate_mm_s) and s_dot == GEOMETRY.rate_mm_s
    assert act.sample(40.0).s_mm == GEOMETRY.s_end_mm
    behind = GEOMETRY.s0_mm + 0.25 * STROKE_MM
    act.set_jam(41.0, behind)
    act.command(41.0, False)           # on the way down it meets the jam
    assert act.sample(60.0) == (behind, 0.0, 0.0)


def test_commanded_actuator_refuses_bad_faults():
    """A rate scale outside (0, 2] or a jam outside the stroke is a ValueError."""
    for scale in (0.0, -1.0, 2.5, 'fast', True):
        with pytest.raises(ValueError, match='rate scale'):
            CommandedActuator(GEOMETRY, rate_scale=scale)
    act = CommandedActuator(GEOMETRY)
    with pytest.raises(ValueError, match='rate scale'):
        act.set_rate_scale(0.0, 0.0)
    for jam in (GEOMETRY.s0_mm - 1.0, GEOMETRY.s_end_mm + 1.0):
        with pytest.raises(ValueError, match='within the stroke'):
            act.set_jam(0.0, jam)
    assert act.rate_scale == 1.0 and act.jam_at_mm is None   # a refused fault changes nothing


def test_commanded_actuator_negative_rate_geometry():
    """A geometry whose stroke shortens the actuator (rate < 0): UP goes to the shorter end."""
    import dataclasses
    short = dataclasses.replace(GEOMETRY, s0_mm=GEOMETRY.s_end_mm,
                                rate_mm_s=-GEOMETRY.rate_mm_s)
    act = CommandedActuator(short)
    act.command(0.0, True)
    s, s_dot, _ = act.sample(1.0)
    assert s == pytest.approx(short.s0_mm + short.rate_mm_s) and s_dot == short.rate_mm_s
    assert act.sample(short.stroke_time_s).s_mm == short.s_end_mm == pytest.approx(
        GEOMETRY.s0_mm)
