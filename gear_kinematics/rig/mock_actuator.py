"""The rig's mock actuator: actuator/length as an LVDT would send it, from its own thread.

The whole sample plan (law times, noisy lengths, dropouts) is drawn before the run from the
seed, so a run's input does not depend on how fast the machine is. Each length carries a tag,
:data:`TAG_STEP_M` times its index on the sample grid (at most 20 nm in a default run, far
below any tolerance of the node), so that every answer names its sample, in a hold too.

A thread publishes the plan paced by the monotonic clock, as ``bench/bench_node.py`` does:
the rig's monitor never delays a sample. A thread that wakes a little late publishes the late
samples at once; one that wakes more than :data:`LATE_SKIP_S` late (the machine stalled the
rig) sends only the newest sample due, as a sampled sensor would, and counts the others as
skipped: the rig's own stall never becomes a burst the node is blamed for. Each sample is
stamped on the system clock just before it is published, the clock of the middleware's
stamps the monitor compares it with.
"""

from __future__ import annotations

import bisect
from collections.abc import Sequence
import random
import threading
import time
from typing import Any, NamedTuple

from gear_kinematics.model.actuator import StrokeLaw
from gear_kinematics.wire.si import M_PER_MM

TAG_STEP_M = 1e-11          # the tag step; answers are matched to within a tenth of it
MATCH_TOLERANCE_M = 1e-12
LATE_SKIP_S = 0.05          # a sample due longer ago than this is skipped if a newer one is due


class PlannedSample(NamedTuple):
    """One sample the mock sensor sends."""

    t_law_s: float      # time since the start of the law, s
    s_m: float          # the length sent, noise included, m


class SamplePlan(NamedTuple):
    """Every sample of a run, and the dropouts (law-time intervals, s) that removed others."""

    samples: tuple[PlannedSample, ...]
    dropouts_s: tuple[tuple[float, float], ...]


def match_answers(samples: Sequence[PlannedSample], answered_m: Sequence[float]
                  ) -> list[int | None]:
    """The index of the sample each answer is at, in order; None where an answer fits none.

    A node may leave samples unanswered (behind, it solves the newest), never reorder them, so
    each answer is looked for from just after the previous match on.
    """
    out: list[int | None] = []
    next_i = 0
    for s_m in answered_m:
        found = next((i for i in range(next_i, len(samples))
                      if abs(samples[i].s_m - s_m) <= MATCH_TOLERANCE_M), None)
        out.append(found)
        if found is not None:
            next_i = found + 1
    return out


def plan_samples(law: StrokeLaw, *, duration_s: float, rate_hz: float, noise_mm: float,
                 dropout: float, dropout_s: float, seed: int | None) -> SamplePlan:
    """The samples of a run at ``rate_hz`` over ``duration_s``, drawn from ``seed``.

    Parameters
    ----------
    law : StrokeLaw
        The noise-free stroke.
    duration_s : float
        Law time of the last sample, at most, s.
    rate_hz : float
        Sensor rate, Hz.
    noise_mm : float
        Standard deviation of the Gaussian noise added to each length, mm.
    dropout : float
        Probability per sample that a dropout starts there (that sample is the first lost).
    dropout_s : float
        Length of a dropout, s.
    seed : int or None
        Seed of the noise and the dropouts.

    Returns
    -------
    SamplePlan
        The samples to send, in order, and the dropout intervals. The lengths are the law's,
        plus the noise, plus the tag ``i * TAG_STEP_M`` of grid index ``i``.
    """
    rng = random.Random(seed)
    samples: list[PlannedSample] = []
    dropouts: list[tuple[float, float]] = []
    dropout_until_s = -1.0
    n = int(duration_s * rate_hz + 1e-9) + 1
    for i in range(n):
        t_s = i / rate_hz
        if t_s >= dropout_until_s and dropout > 0.0 and rng.random() < dropout:
            dropout_until_s = t_s + dropout_s
            dropouts.append((t_s, dropout_until_s))
        if t_s >= dropout_until_s:
            s_mm = law.sample(t_s).s_mm + rng.gauss(0.0, noise_mm)
            samples.append(PlannedSample(t_s, s_mm * M_PER_MM + i * TAG_STEP_M))
    return SamplePlan(tuple(samples), tuple(dropouts))


class MockActuator:
    """Publishes a :class:`SamplePlan` on a Float64 publisher from its own thread.

    Parameters
    ----------
    publisher : rclpy.publisher.Publisher
        A ``std_msgs/msg/Float64`` publisher (publishing from a second thread is safe in
        rclpy).
    samples : sequence of PlannedSample
        What to send, in order.
    """

    def __init__(self, publisher: Any, samples: Sequence[PlannedSample]) -> None:
        from std_msgs.msg import Float64
        self._publisher = publisher
        self._messages = [Float64(data=sample.s_m) for sample in samples]
        self._times_s = [sample.t_law_s for sample in samples]
        self.sent_index: list[int] = []  # index in the plan of each sample sent
        self.sent_ns: list[int] = []     # system clock just before each publish, ns
        self.lag_s: list[float] = []     # how late each sample went out against the plan, s
        self._thread = threading.Thread(target=self._run, name='mock_actuator', daemon=True)

    def start(self) -> None:
        """Start publishing; the first sample goes out now (law time 0)."""
        self._thread.start()

    def join(self, timeout_s: float | None = None) -> bool:
        """Wait for the last sample to be sent; True if it was."""
        self._thread.join(timeout_s)
        return not self._thread.is_alive()

    def _run(self) -> None:
        times = self._times_s
        start = time.monotonic()
        i = 0
        while i < len(times):
            wait_s = start + times[i] - time.monotonic()
            if wait_s > 0.0:
                time.sleep(wait_s)
            now_s = time.monotonic() - start
            if now_s - times[i] > LATE_SKIP_S:
                i = max(i, bisect.bisect_right(times, now_s) - 1)   # the newest sample due
            self.lag_s.append(max(0.0, now_s - times[i]))
            self.sent_index.append(i)
            # The system clock, as the middleware's stamps the monitor compares it with.
            self.sent_ns.append(time.time_ns())
            self._publisher.publish(self._messages[i])
            i += 1
