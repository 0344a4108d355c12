"""Actuator inputs of the node: the generated stroke law and the rate estimator.

Pure Python, plain floats: the node calls both once per message.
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
    s(t) = c0 + c1 t + c2 t^2 and reports s_dot = c1 + 2 c2 t and s_ddot = 2 c2 at the newest
    sample. Least squares over a window averages both the length noise and the jitter of the
    arrival times, with no lag bias for a constant-rate or constant-acceleration stroke. Two
    samples give a straight line (s_ddot = 0); the first sample, and the first after a gap
    longer than ``reset_after_s``, give zero rates.

    The node calls :meth:`update` once per message, so its cost does not grow with the
    window: the normal equations' sums are kept running (a sample's terms added as it enters,
    taken away as it leaves), in times and lengths relative to a reference sample that is
    moved up to the oldest one, and the sums recomputed, about once per ``window_s`` (which
    also sheds the rounding the running sums gather).
    """

    def __init__(self, window_s: float = 0.05, max_samples: int = 64,
                 reset_after_s: float = 0.5) -> None:
        if not window_s > 0.0:
            raise ValueError(f'window_s must be positive, got {window_s!r}')
        self.window_s = window_s
        self.reset_after_s = reset_after_s
        self._max_samples = max(max_samples, 3)
        self._samples: deque[tuple[float, float]] = deque()
        self._t0 = self._s0 = 0.0
        self._sums = [0.0] * 7

    def reset(self) -> None:
        """Forget every sample: the next one starts from zero rates."""
        self._samples.clear()

    def _rebase(self) -> None:
        """Move the reference to the oldest sample and recompute the sums from the window."""
        samples = self._samples
        self._t0, self._s0 = t0, s0 = samples[0]
        u1 = u2 = u3 = u4 = y0 = y1 = y2 = 0.0
        for t_i, s_i in samples:
            u = t_i - t0
            uu = u * u
            y = s_i - s0
            u1 += u
            u2 += uu
            u3 += uu * u
            u4 += uu * uu
            y0 += y
            y1 += y * u
            y2 += y * uu
        self._sums = [u1, u2, u3, u4, y0, y1, y2]

    def update(self, t_s: float, s_mm: float) -> ActuatorSample:
        """Add a sample taken at ``t_s`` (s) and return the estimate there."""
        samples = self._samples
        if samples and not (0.0 <= t_s - samples[-1][0] <= self.reset_after_s):
            samples.clear()  # a gap, or time running backwards (e.g. a sim-time reset)
        samples.append((t_s, s_mm))
        if len(samples) == 1:
            self._rebase()
            return ActuatorSample(s_mm, 0.0, 0.0)
        t0, s0 = self._t0, self._s0
        u1, u2, u3, u4, y0, y1, y2 = self._sums
        u = t_s - t0
        uu = u * u
        y = s_mm - s0
        u1 += u
        u2 += uu
        u3 += uu * u
        u4 += uu * uu
        y0 += y
        y1 += y * u
        y2 += y * uu
        while len(samples) > 3 and t_s - samples[0][0] > self.window_s \
                or len(samples) > self._max_samples:
            old_t, old_s = samples.popleft()
            u = old_t - t0
            uu = u * u
            y = old_s - s0
            u1 -= u
            u2 -= uu
            u3 -= uu * u
            u4 -= uu * uu
            y0 -= y
            y1 -= y * u
            y2 -= y * uu
        self._sums = [u1, u2, u3, u4, y0, y1, y2]
        if t_s - t0 > 2.0 * self.window_s:  # the oldest sample is within window_s of t_s
            self._rebase()
            u1, u2, u3, u4, y0, y1, y2 = self._sums
        n = len(samples)
        un = t_s - self._t0
        if n >= 3:
            m11 = u2 * u4 - u3 * u3
            m12 = u1 * u4 - u3 * u2
            m13 = u1 * u3 - u2 * u2
            det = n * m11 - u1 * m12 + u2 * m13
            # Relative to the spread of the times about their mean, which the shift of the
            # reference does not change: below it, fewer than three distinct instants.
            spread2 = u2 - u1 * u1 / n
            if det > 1e-9 * n * spread2 * spread2 * spread2:
                c1 = (n * (y1 * u4 - u3 * y2) - y0 * m12 + u2 * (u1 * y2 - y1 * u2)) / det
                c2 = (n * (u2 * y2 - y1 * u3) - u1 * (u1 * y2 - y1 * u2) + y0 * m13) / det
                return ActuatorSample(s_mm, c1 + 2.0 * c2 * un, 2.0 * c2)
        det = n * u2 - u1 * u1
        if not det > 1e-9 * n * u2:  # every sample at one instant (e.g. paused sim time)
            return ActuatorSample(s_mm, 0.0, 0.0)
        return ActuatorSample(s_mm, (n * y1 - u1 * y0) / det, 0.0)
