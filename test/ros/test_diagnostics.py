"""The node's diagnostic statuses (gear_kinematics.ros.diagnostics), without a ROS graph.

The node decides levels per sample with the cheap ``*_level`` functions and formats the
statuses only when it publishes them; both must agree everywhere along the stroke and beyond
it (Table 2 geometry, gamma_min of Section 3.4).
"""

from __future__ import annotations

import numpy as np
import pytest

import gear_kinematics as gk
from gear_kinematics.ros import diagnostics as health

GEOMETRY = gk.load_geometry()
LIMITS = health.limits(GEOMETRY)


def test_levels_agree_with_the_built_statuses():
    """input_level, dyad_level, transmission_b_level == the builders' levels, 2000 lengths."""
    g = GEOMETRY
    s_all = np.linspace(g.s0_mm - 5.0, g.s_end_mm + 5.0, 2000)
    ok = gk.assembles(g, s_all)
    seen = set()
    for s in s_all[ok]:
        sol = gk.solve(g, float(s))
        d2, mu_h, mu_b = float(sol.d2_mm), float(sol.mu_H_deg), float(sol.mu_B_deg)
        assert health.input_level(LIMITS, s) == health.input_status(g, s).level
        assert health.dyad_level(LIMITS, d2, mu_h) == health.dyad_status(g, d2, mu_h).level
        assert health.transmission_b_level(LIMITS, mu_b) == \
            health.transmission_b_status(g, mu_b).level
        seen.add((health.input_level(LIMITS, s), health.dyad_level(LIMITS, d2, mu_h)))
    # Beyond the stroke (WARN), and the dyad outside gamma_min near wheel-down (WARN).
    assert (health.WARN, health.WARN) in seen and (health.OK, health.OK) in seen


def test_dyad_dead_centres_are_errors():
    """d2 at or past g + h (stretch) or |g - h| (fold) is ERROR in both forms."""
    g = GEOMETRY
    for d2 in (g.GH_mm + g.HI_mm, g.GH_mm + g.HI_mm + 1.0, abs(g.GH_mm - g.HI_mm)):
        assert health.dyad_level(LIMITS, d2, 90.0) == health.ERROR
        assert health.dyad_status(g, d2, 90.0).level == health.ERROR
    assert health.dyad_level(LIMITS, 200.0, None) == health.ERROR


def test_overrun_status_warns_with_rates():
    """Skipped samples: WARN naming the overrun, received and processed rates, duty cycle."""
    status = health.overrun_status(window_s=2.0, received=8000, processed=3000, busy_s=1.9,
                                   callback_p50_us=42.0, input_depth=1000)
    values = dict(status.values)
    assert status.name == health.OVERRUN == 'Input overrun'
    assert status.level == health.WARN and 'overrun' in status.message
    assert float(values['received_hz']) == pytest.approx(4000.0)
    assert float(values['processed_hz']) == pytest.approx(1500.0)
    assert int(values['skipped']) == 5000
    assert float(values['duty_cycle']) == pytest.approx(0.95)
    assert float(values['callback_path_p50_us']) == pytest.approx(42.0)
    assert values['input_depth'] == '1000'
    calm = health.overrun_status(window_s=1.0, received=1000, processed=1000, busy_s=0.02,
                                 callback_p50_us=None, input_depth=1000)
    assert calm.level == health.OK and dict(calm.values)['callback_path_p50_us'] == 'nan'
