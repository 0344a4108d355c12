"""Actuator inputs of the node: the stroke law, the commanded actuator, the rate estimator.

Pure Python, plain floats: the node calls them once per message.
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


#: The largest fault.rate_scale: the actuator at most twice as fast as its rate.
MAX_RATE_SCALE = 2.0


class CommandedActuator:
    """The actuator moved by the gear lever (command mode), with the faults a rig injects.

    It rests at s0 (the gear down) or, with ``up``, at the stroke end (the gear up).
    :meth:`command` sends it toward the stroke end (UP: the gear retracts, as in the stroke
    law) or back to s0 (DOWN) at ``|rate_mm_s| * rate_scale``; a new command mid-stroke
    reverses it from where it is. A jam length (:meth:`set_jam`) stops it on reaching that
    length, in either direction, and holds it there whatever it is commanded until the jam is
    cleared; then it goes on toward the commanded end. s_dot is +-rate x rate_scale while it
    moves and 0 at rest; s_ddot = 0.

    Closed form: every event (a command, a fault set or cleared) starts a segment from the
    length at that moment, and :meth:`sample` evaluates the segment, so a length does not
    depend on how often, or whether, the actuator was sampled before. Times are seconds on
    one clock; the first time given (to any method) is where the actuator starts, and a time
    before the latest event counts as that event's time.

    Raises
    ------
    ValueError
        From the constructor, :meth:`set_rate_scale` or :meth:`set_jam`: a rate scale outside
        (0, :data:`MAX_RATE_SCALE`] or a jam length outside the stroke.
    """

    def __init__(self, geometry: Geometry, *, up: bool = False, rate_scale: float = 1.0,
                 jam_at_mm: float | None = None) -> None:
        self.s0_mm = geometry.s0_mm
        self.s_end_mm = geometry.s_end_mm
        self.rate_mm_s = abs(geometry.rate_mm_s)
        self._stroke_mm = sorted((self.s0_mm, self.s_end_mm))
        self.up = up                       # the commanded end: True the stroke end, False s0
        self.rate_scale = self._checked_scale(rate_scale)
        self.jam_at_mm = self._checked_jam(jam_at_mm)
        self._t_s: float | None = None     # start of the current segment (None: no time yet)
        self._s_mm = self.s_end_mm if up else self.s0_mm   # length at its start
        self._stop_mm = self._s_mm         # where the segment ends: the target or the jam
        self._velocity_mm_s = 0.0          # signed; 0 at rest

    @property
    def target_mm(self) -> float:
        """The commanded end: the stroke end (UP) or s0 (DOWN)."""
        return self.s_end_mm if self.up else self.s0_mm

    def _checked_scale(self, rate_scale: float) -> float:
        if isinstance(rate_scale, bool) or not isinstance(rate_scale, (int, float)) \
                or not 0.0 < rate_scale <= MAX_RATE_SCALE:
            raise ValueError(f'rate scale must be in (0, {MAX_RATE_SCALE:g}], '
                             f'got {rate_scale!r}')
        return float(rate_scale)

    def _checked_jam(self, jam_at_mm: float | None) -> float | None:
        lo, hi = self._stroke_mm
        if jam_at_mm is not None and not lo <= jam_at_mm <= hi:
            raise ValueError(f'jam length must be within the stroke [{lo:.3f}, {hi:.3f}] mm, '
                             f'got {jam_at_mm!r}')
        return jam_at_mm

    def _at(self, t_s: float) -> tuple[float, float]:
        """Length and signed rate at ``t_s`` on the current segment."""
        if self._velocity_mm_s == 0.0 or self._t_s is None:
            return self._s_mm, 0.0
        s_mm = self._s_mm + self._velocity_mm_s * max(t_s - self._t_s, 0.0)
        if (s_mm - self._stop_mm) * self._velocity_mm_s >= 0.0:   # reached (or passed) it
            return self._stop_mm, 0.0
        return s_mm, self._velocity_mm_s

    def _restart(self, t_s: float) -> None:
        """A new segment from the length at ``t_s``, toward the commanded end or the jam."""
        if self._t_s is not None and t_s < self._t_s:
            t_s = self._t_s
        s_mm = self._at(t_s)[0]
        self._t_s, self._s_mm = t_s, s_mm
        target, jam = self.target_mm, self.jam_at_mm
        if s_mm == target or s_mm == jam:     # at the end, or held by the jam
            self._stop_mm, self._velocity_mm_s = s_mm, 0.0
            return
        direction = 1.0 if target > s_mm else -1.0
        stop = target
        if jam is not None and (jam - s_mm) * direction > 0.0 \
                and (target - jam) * direction >= 0.0:
            stop = jam                         # the jam is on the way
        self._stop_mm = stop
        self._velocity_mm_s = direction * self.rate_mm_s * self.rate_scale

    def command(self, t_s: float, up: bool) -> None:
        """The lever at ``t_s``: UP (``up``) toward the stroke end, DOWN back to s0."""
        self._restart(t_s)
        self.up = up
        self._restart(t_s)

    def set_rate_scale(self, t_s: float, rate_scale: float) -> None:
        """From ``t_s`` on, move at ``rate_scale`` times the rate."""
        scale = self._checked_scale(rate_scale)
        self._restart(t_s)
        self.rate_scale = scale
        self._restart(t_s)

    def set_jam(self, t_s: float, jam_at_mm: float | None) -> None:
        """From ``t_s`` on, stop on reaching ``jam_at_mm`` (None: clear the jam)."""
        jam = self._checked_jam(jam_at_mm)
        self._restart(t_s)
        self.jam_at_mm = jam
        self._restart(t_s)

    def sample(self, t_s: float) -> ActuatorSample:
        """The actuator at ``t_s``: its length, and its rate (0 at rest)."""
        if self._t_s is None:
            self._t_s = t_s
        s_mm, s_dot_mm_s = self._at(t_s)
        return ActuatorSample(s_mm, s_dot_mm_s, 0.0)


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
        if samples[0][0] == t_s:  # every sample at one instant (e.g. paused sim time): the
            return ActuatorSample(s_mm, 0.0, 0.0)  # running sums hold only rounding then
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
            if spread2 > 0.0 and det > 1e-9 * n * spread2 * spread2 * spread2:
                c1 = (n * (y1 * u4 - u3 * y2) - y0 * m12 + u2 * (u1 * y2 - y1 * u2)) / det
                c2 = (n * (u2 * y2 - y1 * u3) - u1 * (u1 * y2 - y1 * u2) + y0 * m13) / det
                return ActuatorSample(s_mm, c1 + 2.0 * c2 * un, 2.0 * c2)
        det = n * u2 - u1 * u1
        if not det > 1e-9 * n * u2:  # as good as one instant
            return ActuatorSample(s_mm, 0.0, 0.0)
        return ActuatorSample(s_mm, (n * y1 - u1 * y0) / det, 0.0)
