"""The node's actuator inputs: the generated stroke law and the rate estimator."""

from __future__ import annotations

import random

import pytest

import gear_kinematics as gk
from gear_kinematics.model.actuator import RateEstimator, StrokeLaw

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
