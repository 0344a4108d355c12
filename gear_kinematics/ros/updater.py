"""The node's diagnostics in diagnostic_updater's forms: its Updater and its topic statistics.

A port of ``diagnostic_updater`` (ros/diagnostics, branch ros2-jazzy, 4.0.0):
``_update_functions.py`` and ``include/diagnostic_updater/update_functions.hpp`` for the two
tasks, ``_publisher.py`` for the composite ``<topic> topic status`` and
``_diagnostic_status_wrapper.py`` for the way their summaries merge. The keys, the messages,
the levels and the window arithmetic are theirs, so that a rig's tooling that reads a
diagnostic_updater node reads this one too.

Pure Python: the caller passes every time in nanoseconds of the node clock (sim time
included), so there is one clock, and the tests need no ROS. ``tick`` is a counter increment
(the per-sample path); the arithmetic happens once per diagnostic period in ``run``.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass
import math
from typing import NamedTuple

from gear_kinematics.ros.diagnostics import ERROR, OK, Status, WARN
from gear_kinematics.wire.serialize import DiagnosticStatusData

# The keys, exactly as diagnostic_updater writes them (the trailing colons are theirs).
EVENTS_IN_WINDOW = 'Events in window'
EVENTS_SINCE_STARTUP = 'Events since startup'
WINDOW_DURATION = 'Duration of window (s)'
ACTUAL_FREQUENCY = 'Actual frequency (Hz)'
TARGET_FREQUENCY = 'Target frequency (Hz)'
MIN_FREQUENCY = 'Minimum acceptable frequency (Hz)'
MAX_FREQUENCY = 'Maximum acceptable frequency (Hz)'
EARLIEST_DELAY = 'Earliest timestamp delay:'
LATEST_DELAY = 'Latest timestamp delay:'
EARLIEST_ACCEPTABLE = 'Earliest acceptable timestamp delay:'
LATEST_ACCEPTABLE = 'Latest acceptable timestamp delay:'
LATE_COUNT = 'Late diagnostic update count:'
EARLY_COUNT = 'Early diagnostic update count:'
ZERO_COUNT = 'Zero seen diagnostic update count:'

FREQUENCY_MET = 'Desired frequency met'
FREQUENCY_LOW = 'Frequency too low.'
FREQUENCY_HIGH = 'Frequency too high.'
NO_EVENTS = 'No events recorded.'
STAMPS_OK = 'Timestamps are reasonable.'
NO_STAMPS = 'No data since last update.'
STAMPS_FUTURE = 'Timestamps too far in future seen.'
STAMPS_PAST = 'Timestamps too far in past seen.'
STAMP_ZERO = 'Zero timestamp seen.'

TOPIC_STATUS_SUFFIX = ' topic status'


class Summary(NamedTuple):
    """What one task's ``run`` gives: a level, a message and ordered key/value pairs."""

    level: int
    message: str
    values: tuple[tuple[str, str], ...]


def _f(value: float) -> str:
    """C's ``%f``, as diagnostic_updater formats every float."""
    return f'{value:f}'


@dataclass(frozen=True)
class FrequencyBounds:
    """The parameters of a FrequencyStatus (diagnostic_updater's ``FrequencyStatusParam``).

    Acceptable frequencies are ``min_hz * (1 - tolerance)`` to ``max_hz * (1 + tolerance)``;
    ``max_hz = math.inf`` sets no upper bound. The statistics cover the last ``window_size``
    calls of ``run`` (with a 1 s diagnostic period and the default 5: the last 5 s).

    Raises
    ------
    ValueError
        If a bound is negative or not a number, ``max_hz < min_hz``, ``tolerance`` is
        outside [0, 1) or ``window_size < 1``.
    """

    min_hz: float
    max_hz: float = math.inf
    tolerance: float = 0.1
    window_size: int = 5

    def __post_init__(self) -> None:
        if not (math.isfinite(self.min_hz) and self.min_hz >= 0.0):
            raise ValueError(f'minimum frequency {self.min_hz!r} Hz must be a finite number >= 0')
        if math.isnan(self.max_hz) or self.max_hz < self.min_hz:
            raise ValueError(f'maximum frequency {self.max_hz!r} Hz must be >= the minimum '
                             f'{self.min_hz!r} Hz')
        if not 0.0 <= self.tolerance < 1.0:
            raise ValueError(f'frequency tolerance {self.tolerance!r} must be in [0, 1)')
        if self.window_size < 1:
            raise ValueError(f'frequency window size {self.window_size!r} must be >= 1')


class FrequencyStatus:
    """The rate of an event over a sliding window of diagnostic periods.

    As diagnostic_updater's ``FrequencyStatus``: a ring of ``window_size`` (time, count)
    pairs, all set to the construction time; each ``run`` compares the count and the time
    with the oldest pair, then overwrites it. WARN ``Frequency too low.`` /
    ``Frequency too high.`` outside the bounds, ERROR ``No events recorded.`` when the window
    saw none, otherwise OK ``Desired frequency met``.

    Parameters
    ----------
    bounds : FrequencyBounds
        The acceptable band and the window size.
    now_ns : int
        The clock at construction (nanoseconds): the start of the first window.
    """

    def __init__(self, bounds: FrequencyBounds, now_ns: int) -> None:
        self.bounds = bounds
        self.count = 0
        self._times_ns = [now_ns] * bounds.window_size
        self._counts = [0] * bounds.window_size
        self._index = 0

    def clear(self, now_ns: int) -> None:
        """Reset the statistics, as if constructed at ``now_ns``."""
        self.count = 0
        self._times_ns = [now_ns] * self.bounds.window_size
        self._counts = [0] * self.bounds.window_size
        self._index = 0

    def tick(self) -> None:
        """Count one event."""
        self.count += 1

    def run(self, now_ns: int) -> Summary:
        """The status over the window that ends at ``now_ns``; advances the window.

        Call it once per diagnostic period, not on every publish: each call shifts the
        window by one slot. A window of zero duration (a paused sim clock) with events in it
        reports an infinite frequency, as the C++ ``events / window`` does; with no events the
        frequency is 0 (where C++ would divide 0 by 0).
        """
        b = self.bounds
        i = self._index
        events = self.count - self._counts[i]
        window_s = (now_ns - self._times_ns[i]) * 1e-9
        if events == 0:
            freq_hz = 0.0
        elif window_s > 0.0:
            freq_hz = events / window_s
        else:
            freq_hz = math.inf
        self._counts[i] = self.count
        self._times_ns[i] = now_ns
        self._index = (i + 1) % b.window_size

        lowest_hz = b.min_hz * (1.0 - b.tolerance)
        highest_hz = b.max_hz * (1.0 + b.tolerance)
        if events == 0:
            level, message = ERROR, NO_EVENTS
        elif freq_hz < lowest_hz:
            level, message = WARN, FREQUENCY_LOW
        elif freq_hz > highest_hz:
            level, message = WARN, FREQUENCY_HIGH
        else:
            level, message = OK, FREQUENCY_MET
        values = [(EVENTS_IN_WINDOW, str(events)), (EVENTS_SINCE_STARTUP, str(self.count)),
                  (WINDOW_DURATION, _f(window_s)), (ACTUAL_FREQUENCY, _f(freq_hz))]
        if b.min_hz == b.max_hz:
            values.append((TARGET_FREQUENCY, _f(b.min_hz)))
        if b.min_hz > 0.0:
            values.append((MIN_FREQUENCY, _f(lowest_hz)))
        if math.isfinite(b.max_hz):
            values.append((MAX_FREQUENCY, _f(highest_hz)))
        return Summary(level, message, tuple(values))


@dataclass(frozen=True)
class DelayBounds:
    """The parameters of a TimeStampStatus (diagnostic_updater's ``TimeStampStatusParam``).

    The delay of a sample is its receipt time minus its stamp, in seconds; acceptable
    delays are ``min_acceptable_s`` (negative: a stamp that far in the future) to
    ``max_acceptable_s``. The defaults are diagnostic_updater's, -1 s and 5 s.

    Raises
    ------
    ValueError
        If a bound is not finite or ``max_acceptable_s < min_acceptable_s``.
    """

    min_acceptable_s: float = -1.0
    max_acceptable_s: float = 5.0

    def __post_init__(self) -> None:
        lo, hi = self.min_acceptable_s, self.max_acceptable_s
        if not (math.isfinite(lo) and math.isfinite(hi)) or hi < lo:
            raise ValueError(f'timestamp delay bounds [{lo!r}, {hi!r}] s must be finite, '
                             'minimum first')


class TimeStampStatus:
    """The earliest and latest delay (receipt minus stamp) seen since the last ``run``.

    As diagnostic_updater's ``TimeStampStatus``: each ``run`` reports and then forgets the
    extremes; ERROR when one was outside the bounds or a zero stamp was seen (the last
    condition found names the message), WARN ``No data since last update.`` when no stamp
    arrived, otherwise OK; the counts of periods with late, early and zero stamps persist.
    """

    def __init__(self, bounds: DelayBounds | None = None) -> None:
        self.bounds = bounds if bounds is not None else DelayBounds()
        self.early_count = 0
        self.late_count = 0
        self.zero_count = 0
        self._zero_seen = False
        self._min_delay_s = 0.0
        self._max_delay_s = 0.0
        self._valid = False

    def tick(self, stamp_ns: int, now_ns: int) -> float | None:
        """Take one sample's stamp, received at ``now_ns``; returns its delay in s.

        A zero stamp (the sender never set it) has no delay: None.
        """
        if stamp_ns == 0:
            self._zero_seen = True
            return None
        delay_s = (now_ns - stamp_ns) * 1e-9
        if not self._valid or delay_s > self._max_delay_s:
            self._max_delay_s = delay_s
        if not self._valid or delay_s < self._min_delay_s:
            self._min_delay_s = delay_s
        self._valid = True
        return delay_s

    def run(self) -> Summary:
        """The status since the previous ``run``; then starts a new period."""
        b = self.bounds
        level, message = OK, STAMPS_OK
        if not self._valid:
            level, message = WARN, NO_STAMPS
        else:
            if self._min_delay_s < b.min_acceptable_s:
                level, message = ERROR, STAMPS_FUTURE
                self.early_count += 1
            if self._max_delay_s > b.max_acceptable_s:
                level, message = ERROR, STAMPS_PAST
                self.late_count += 1
            if self._zero_seen:
                level, message = ERROR, STAMP_ZERO
                self.zero_count += 1
        values = ((EARLIEST_DELAY, _f(self._min_delay_s)), (LATEST_DELAY, _f(self._max_delay_s)),
                  (EARLIEST_ACCEPTABLE, _f(b.min_acceptable_s)),
                  (LATEST_ACCEPTABLE, _f(b.max_acceptable_s)),
                  (LATE_COUNT, str(self.late_count)), (EARLY_COUNT, str(self.early_count)),
                  (ZERO_COUNT, str(self.zero_count)))
        self._valid = False
        self._min_delay_s = 0.0
        self._max_delay_s = 0.0
        self._zero_seen = False
        return Summary(level, message, values)


def merge_summaries(summaries: Iterable[Summary]) -> tuple[int, str]:
    """The level and message of a composite task (``DiagnosticStatusWrapper.mergeSummary``).

    The level is the highest; the messages of the non-OK summaries are joined with ``'; '``
    (all of them if every summary is OK), and an OK message is dropped once a worse one came.
    """
    level, message = OK, ''
    for summary in summaries:
        if (summary.level > OK) == (level > OK):
            message = f'{message}; {summary.message}' if message else summary.message
        elif summary.level > level:
            message = summary.message
        level = max(level, summary.level)
    return level, message


def topic_status_name(topic: str) -> str:
    """``<topic> topic status``, the name diagnostic_updater's TopicDiagnostic gives.

    The topic is the resolved name without its leading slash: ``actuator/length`` at the
    root namespace, ``left_gear/actuator/length`` under ``/left_gear``.
    """
    return topic.lstrip('/') + TOPIC_STATUS_SUFFIX


class TopicStatus:
    """A topic's composite status: its FrequencyStatus, and TimeStampStatus if stamped.

    As diagnostic_updater's ``HeaderlessTopicDiagnostic`` / ``TopicDiagnostic``: one
    status named :func:`topic_status_name`, the keys of both tasks, merged summaries.

    Parameters
    ----------
    topic : str
        The resolved topic name.
    frequency : FrequencyBounds
        The acceptable rate.
    delay : DelayBounds or None
        The acceptable delay of stamped messages; None for unstamped ones.
    now_ns : int
        The clock at construction, nanoseconds.
    """

    def __init__(self, topic: str, frequency: FrequencyBounds, delay: DelayBounds | None,
                 now_ns: int) -> None:
        self.name = topic_status_name(topic)
        self.frequency = FrequencyStatus(frequency, now_ns)
        self.stamps = TimeStampStatus(delay) if delay is not None else None

    def tick(self, count: int = 1) -> None:
        """Count ``count`` messages received."""
        self.frequency.count += count

    def stamp(self, stamp_ns: int, now_ns: int) -> float | None:
        """Judge one message's stamp; its delay in s (None for a zero stamp or unstamped)."""
        if self.stamps is None:
            return None
        return self.stamps.tick(stamp_ns, now_ns)

    def run(self, now_ns: int) -> Status:
        """The composite status at ``now_ns`` (call once per diagnostic period)."""
        parts = [self.frequency.run(now_ns)]
        if self.stamps is not None:
            parts.append(self.stamps.run())
        level, message = merge_summaries(parts)
        return Status(self.name, level, message,
                      tuple(kv for part in parts for kv in part.values))


class Updater:
    """The node's diagnostics, as diagnostic_updater's ``Updater`` publishes them.

    It holds the latest :class:`~gear_kinematics.ros.diagnostics.Status` of every task, in
    the order they were first set, and publishes them all as one array: at every period
    (:meth:`publish`, from the node's timer) and at once when a status changes level
    (diagnostic_updater's ``force_update``), so a fault is on /diagnostics when it happens.

    Parameters
    ----------
    prefix : str
        The node's name: each status is published as ``<prefix>: <name>``.
    hardware_id : str
        The ``hardware_id`` of every status.
    publish : callable
        ``publish(statuses)`` publishes one array of :class:`DiagnosticStatusData`.
    refresh : callable
        Called before each publication, to bring statuses built lazily up to date.
    """

    def __init__(self, prefix: str, hardware_id: str,
                 publish: Callable[[list[DiagnosticStatusData]], None],
                 refresh: Callable[[], None]) -> None:
        self._prefix = prefix
        self._hardware_id = hardware_id
        self._publish = publish
        self._refresh = refresh
        self.statuses: dict[str, Status] = {}
        self._published: dict[str, int] = {}

    def clear(self) -> None:
        """Forget every status (a new activation)."""
        self.statuses.clear()
        self._published.clear()

    def put(self, status: Status) -> None:
        """Hold ``status`` for the next publication."""
        self.statuses[status.name] = status

    def set(self, status: Status) -> None:
        """Hold ``status``, and publish now if its level is not the one last published."""
        self.statuses[status.name] = status
        if self._published.get(status.name) != status.level:
            self.publish()

    def published_level(self, name: str) -> int | None:
        """The level of ``name`` last published (None: never)."""
        return self._published.get(name)

    def publish(self) -> None:
        """Publish every status held now."""
        self._refresh()
        array = []
        for status in self.statuses.values():
            array.append(DiagnosticStatusData(status.level, f'{self._prefix}: {status.name}',
                                              status.message, self._hardware_id,
                                              status.values))
            self._published[status.name] = status.level
        if array:
            self._publish(array)
