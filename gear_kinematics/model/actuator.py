"""Actuator inputs of the node: the generated stroke law and the rate estimator.

Pure Python: the node calls both once per message.
"""

from __future__ import annotations

from collections import deque
import math
from typing import NamedTuple

from gear_kinematics.model.geometry import Geometry


class ActuatorSample(NamedTuple):
    """Actuator length and its time derivatives, in mm, mm/s and mm/s^2."""

    s_mm: float
    s_dot_mm_s: float
    s_ddot_mm_s2: float


class StrokeLaw:
    """The constant-rate stroke of Section 2.2, with holds at the ends.

    From t = 0 the actuator holds at s0 for ``hold_s``, extends at ``rate_mm_s`` for
    ``stroke_time_s`` (the gear retracts, wheel-up), holds at the far end, and then either
    stays there or, with ``loop``, retracts at the same rate (the gear extends, wheel-down),
    holds, and repeats. Within each segment s_ddot = 0, as in the paper's law.
    """

    def __init__(self, geometry: Geometry, hold_s: float, loop: bool) -> None:
        if not hold_s >= 0.0:
            raise ValueError(f'hold_s must be >= 0, got {hold_s!r}')
        self.s0_mm = geometry.s0_mm
        self.s_end_mm = geometry.s_end_mm
        self.rate_mm_s = geometry.rate_mm_s
        self.stroke_time_s = geometry.stroke_time_s
        self.hold_s = hold_s
        self.loop = loop

    @property
    def period_s(self) -> float:
        """Duration of one retract-and-extend cycle with its two holds, in s."""
        return 2.0 * (self.hold_s + self.stroke_time_s)

    def sample(self, t_s: float) -> ActuatorSample:
        """The actuator state at time ``t_s`` (s) since the start of the law."""
        t = max(t_s, 0.0)
        if self.loop:
            t = math.fmod(t, self.period_s)
        hold, stroke = self.hold_s, self.stroke_time_s
        if t < hold:
            return ActuatorSample(self.s0_mm, 0.0, 0.0)
        if t < hold + stroke:
            return ActuatorSample(self.s0_mm + self.rate_mm_s * (t - hold), self.rate_mm_s, 0.0)
        if not self.loop or t < 2.0 * hold + stroke:
            return ActuatorSample(self.s_end_mm, 0.0, 0.0)
        back = t - (2.0 * hold + stroke)
        return ActuatorSample(self.s_end_mm - self.rate_mm_s * back, -self.rate_mm_s, 0.0)


class RateEstimator:
    """Estimates s_dot and s_ddot of a sampled length by a sliding least-squares quadratic.

    Over the samples of the last ``window_s`` (at most ``max_samples``), it fits
    s(tau) = c0 + c1 tau + c2 tau^2 with tau the time before the newest sample and reports
    s_dot = c1, s_ddot = 2 c2 at tau = 0. Least squares over a window averages both the
    length noise and the jitter of the arrival times, with no lag bias for a constant-rate
    or constant-acceleration stroke. Two samples give a straight line (s_ddot = 0); the first
    sample, and the first after a gap longer than ``reset_after_s``, give zero rates.
    """

    def __init__(self, window_s: float = 0.05, max_samples: int = 64,
                 reset_after_s: float = 0.5) -> None:
        if not window_s > 0.0:
            raise ValueError(f'window_s must be positive, got {window_s!r}')
        self.window_s = window_s
        self.reset_after_s = reset_after_s
        self._samples: deque[tuple[float, float]] = deque(maxlen=max(max_samples, 3))

    def reset(self) -> None:
        """Forget every sample: the next one starts from zero rates."""
        self._samples.clear()

    def update(self, t_s: float, s_mm: float) -> ActuatorSample:
        """Add a sample taken at ``t_s`` (s) and return the estimate there."""
        samples = self._samples
        if samples and not (0.0 <= t_s - samples[-1][0] <= self.reset_after_s):
            samples.clear()  # a gap, or time running backwards (e.g. a sim-time reset)
        samples.append((t_s, s_mm))
        while len(samples) > 3 and t_s - samples[0][0] > self.window_s:
            samples.popleft()
        if len(samples) < 2:
            return ActuatorSample(s_mm, 0.0, 0.0)
        # Normal equations in tau = t - t_s (tau <= 0), fitting s - s_mm for conditioning.
        n = len(samples)
        t1 = t2 = t3 = t4 = y0 = y1 = y2 = 0.0
        for t_i, s_i in samples:
            tau = t_i - t_s
            tau2 = tau * tau
            s_i -= s_mm
            t1 += tau
            t2 += tau2
            t3 += tau2 * tau
            t4 += tau2 * tau2
            y0 += s_i
            y1 += s_i * tau
            y2 += s_i * tau2
        if n >= 3:
            det = n * (t2 * t4 - t3 * t3) - t1 * (t1 * t4 - t3 * t2) + t2 * (t1 * t3 - t2 * t2)
            if det > 1e-9 * n * t2 * t4:  # else fewer than three distinct instants
                c1 = (n * (y1 * t4 - t3 * y2) - y0 * (t1 * t4 - t3 * t2)
                      + t2 * (t1 * y2 - y1 * t2)) / det
                c2 = (n * (t2 * y2 - y1 * t3) - t1 * (t1 * y2 - y1 * t2)
                      + y0 * (t1 * t3 - t2 * t2)) / det
                return ActuatorSample(s_mm, c1, 2.0 * c2)
        det = n * t2 - t1 * t1
        if not det > 1e-9 * n * t2:  # every sample at one instant (e.g. paused sim time)
            return ActuatorSample(s_mm, 0.0, 0.0)
        return ActuatorSample(s_mm, (n * y1 - t1 * y0) / det, 0.0)
