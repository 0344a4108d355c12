"""The diagnostic_updater forms (gear_kinematics.ros.updater) against the upstream behaviour.

Reference: ros/diagnostics, branch ros2-jazzy (4.0.0), diagnostic_updater/
``_update_functions.py`` (FrequencyStatus.run, TimeStampStatus.tick/run),
``include/diagnostic_updater/update_functions.hpp`` (the C++ twins: ``std::isfinite(max)``
for the maximum key), ``_publisher.py`` (``name + ' topic status'``) and
``_diagnostic_status_wrapper.py`` (``mergeSummary``). Times are nanoseconds, passed in.
"""

import math

import pytest

from gear_kinematics.ros import updater as u
from gear_kinematics.ros.diagnostics import ERROR, OK, Status, WARN

S = 1_000_000_000  # ns per s


def run_periods(status: u.FrequencyStatus, rate_hz: float, periods: int,
                start_ns: int, period_ns: int = S) -> tuple[list[u.Summary], int]:
    """Tick at ``rate_hz`` (integer events per period) and run once per period."""
    out = []
    now = start_ns
    per_period = round(rate_hz * period_ns / S)
    for _ in range(periods):
        for _ in range(per_period):
            status.tick()
        now += period_ns
        out.append(status.run(now))
    return out, now


def values(summary: u.Summary) -> dict[str, str]:
    return dict(summary.values)


def test_frequency_keys_exactly_as_diagnostic_updater():
    """FrequencyStatus.run adds these keys in this order, floats as '%f', ints as '%d'."""
    status = u.FrequencyStatus(u.FrequencyBounds(min_hz=10.0, max_hz=20.0), now_ns=0)
    (summary,), _ = run_periods(status, 15.0, 1, start_ns=0)
    assert summary.values == (
        ('Events in window', '15'),
        ('Events since startup', '15'),
        ('Duration of window (s)', '1.000000'),
        ('Actual frequency (Hz)', '15.000000'),
        ('Minimum acceptable frequency (Hz)', '9.000000'),   # min * (1 - 0.1)
        ('Maximum acceptable frequency (Hz)', '22.000000'),  # max * (1 + 0.1)
    )
    assert (summary.level, summary.message) == (OK, 'Desired frequency met')


def test_window_is_the_last_window_size_runs():
    """The ring of window_size (time, count) slots starts at construction and fills up.

    With window_size 5 and a 1 s period the window grows 1, 2, ..., 5 s and then slides
    (the slot overwritten is the one run window_size calls ago).
    """
    status = u.FrequencyStatus(u.FrequencyBounds(min_hz=1.0, window_size=5), now_ns=0)
    summaries, now = run_periods(status, 10.0, 7, start_ns=0)
    durations = [values(s)['Duration of window (s)'] for s in summaries]
    assert durations == ['1.000000', '2.000000', '3.000000', '4.000000', '5.000000',
                         '5.000000', '5.000000']
    assert [values(s)['Events in window'] for s in summaries] == [
        '10', '20', '30', '40', '50', '50', '50']
    assert values(summaries[-1])['Events since startup'] == '70'
    # the rate halves: the 5 s window averages 3 periods at 10 and 2 at 5 Hz -> 8 Hz
    more, _ = run_periods(status, 5.0, 2, start_ns=now)
    assert values(more[-1])['Actual frequency (Hz)'] == '8.000000'


def test_bounds_with_tolerance_and_the_three_messages():
    """Below min (1 - tol): WARN 'Frequency too low.'; above max (1 + tol): 'too high.'.

    The comparisons are strict: exactly min * (1 - tol) is still met.
    """
    bounds = u.FrequencyBounds(min_hz=10.0, max_hz=20.0, tolerance=0.1, window_size=1)
    cases = {9.0: (OK, 'Desired frequency met'), 8.0: (WARN, 'Frequency too low.'),
             22.0: (OK, 'Desired frequency met'), 23.0: (WARN, 'Frequency too high.'),
             0.0: (ERROR, 'No events recorded.')}
    for rate_hz, expected in cases.items():
        status = u.FrequencyStatus(bounds, now_ns=0)
        (summary,), _ = run_periods(status, rate_hz, 1, start_ns=0)
        assert (summary.level, summary.message) == expected, rate_hz


def test_ok_then_too_low_then_no_events_as_the_input_slows_and_stops():
    """The sequence the node test sees over DDS, here with exact numbers (window_size 2)."""
    status = u.FrequencyStatus(u.FrequencyBounds(min_hz=50.0, window_size=2), now_ns=0)
    fast, now = run_periods(status, 100.0, 3, start_ns=0)
    slow, now = run_periods(status, 10.0, 2, start_ns=now)
    stopped, _ = run_periods(status, 0.0, 2, start_ns=now)
    assert [s.message for s in fast + slow + stopped] == [
        # 2-period windows: (100 + 10) / 2 s = 55 Hz still meets 50 * 0.9; then 10 Hz;
        # the first empty period still holds the last slow one: (10 + 0) / 2 s = 5 Hz
        'Desired frequency met'] * 4 + ['Frequency too low.'] * 2 + ['No events recorded.']
    assert values(stopped[-1])['Actual frequency (Hz)'] == '0.000000'
    assert stopped[-1].level == ERROR


def test_optional_keys_follow_the_bounds():
    """Target key only when min == max; min key only when min > 0; max key only if finite."""
    def keys(bounds: u.FrequencyBounds) -> list[str]:
        status = u.FrequencyStatus(bounds, now_ns=0)
        return [k for k, _ in status.run(S).values]

    base = ['Events in window', 'Events since startup', 'Duration of window (s)',
            'Actual frequency (Hz)']
    assert keys(u.FrequencyBounds(min_hz=0.0)) == base
    assert keys(u.FrequencyBounds(min_hz=5.0)) == base + ['Minimum acceptable frequency (Hz)']
    assert keys(u.FrequencyBounds(min_hz=5.0, max_hz=5.0)) == base + [
        'Target frequency (Hz)', 'Minimum acceptable frequency (Hz)',
        'Maximum acceptable frequency (Hz)']


def test_zero_length_window_is_infinite_not_nan():
    """A paused sim clock: C++ computes events / 0 = inf (too high); no events gives 0 Hz."""
    status = u.FrequencyStatus(u.FrequencyBounds(min_hz=1.0, max_hz=10.0), now_ns=5 * S)
    status.tick()
    summary = status.run(5 * S)
    assert (summary.level, summary.message) == (WARN, 'Frequency too high.')
    assert values(summary)['Actual frequency (Hz)'] == 'inf'
    empty = u.FrequencyStatus(u.FrequencyBounds(min_hz=1.0), now_ns=5 * S).run(5 * S)
    assert values(empty)['Actual frequency (Hz)'] == '0.000000'
    assert not math.isnan(float(values(empty)['Actual frequency (Hz)']))


def test_clear_restarts_the_window_and_the_count():
    status = u.FrequencyStatus(u.FrequencyBounds(min_hz=1.0), now_ns=0)
    run_periods(status, 10.0, 3, start_ns=0)
    status.clear(10 * S)
    status.tick()
    summary = status.run(11 * S)
    assert values(summary)['Events since startup'] == '1'
    assert values(summary)['Duration of window (s)'] == '1.000000'


@pytest.mark.parametrize('kwargs, word', [
    ({'min_hz': -1.0}, 'minimum frequency -1.0'),
    ({'min_hz': math.nan}, 'minimum frequency nan'),
    ({'min_hz': 10.0, 'max_hz': 5.0}, 'maximum frequency 5.0'),
    ({'min_hz': 1.0, 'tolerance': 1.0}, 'tolerance 1.0'),
    ({'min_hz': 1.0, 'window_size': 0}, 'window size 0'),
])
def test_bad_frequency_bounds_name_the_value(kwargs, word):
    with pytest.raises(ValueError, match=word):
        u.FrequencyBounds(**kwargs)


def test_timestamp_keys_and_extremes_since_the_last_run():
    """TimeStampStatus: delay = now - stamp; min and max since the last run, then reset."""
    status = u.TimeStampStatus(u.DelayBounds(min_acceptable_s=-1.0, max_acceptable_s=5.0))
    assert status.tick(stamp_ns=10 * S, now_ns=10 * S + 20_000_000) == pytest.approx(0.02)
    status.tick(stamp_ns=11 * S, now_ns=11 * S + 5_000_000)
    status.tick(stamp_ns=12 * S, now_ns=12 * S + 250_000_000)
    summary = status.run()
    assert summary.values == (
        ('Earliest timestamp delay:', '0.005000'),
        ('Latest timestamp delay:', '0.250000'),
        ('Earliest acceptable timestamp delay:', '-1.000000'),
        ('Latest acceptable timestamp delay:', '5.000000'),
        ('Late diagnostic update count:', '0'),
        ('Early diagnostic update count:', '0'),
        ('Zero seen diagnostic update count:', '0'),
    )
    assert (summary.level, summary.message) == (OK, 'Timestamps are reasonable.')
    # nothing since: WARN, and the extremes are back to 0
    empty = status.run()
    assert (empty.level, empty.message) == (WARN, 'No data since last update.')
    assert values(empty)['Latest timestamp delay:'] == '0.000000'


def test_timestamp_errors_and_persistent_counts():
    """Past the bounds: ERROR, named by the last condition checked; counts persist.

    Past after future, zero after both, as the upstream summary() calls overwrite.
    """
    status = u.TimeStampStatus(u.DelayBounds(min_acceptable_s=-0.1, max_acceptable_s=0.5))
    status.tick(stamp_ns=2 * S, now_ns=1 * S)            # 1 s in the future
    summary = status.run()
    assert (summary.level, summary.message) == (ERROR, 'Timestamps too far in future seen.')
    status.tick(stamp_ns=2 * S, now_ns=1 * S)
    status.tick(stamp_ns=1 * S, now_ns=3 * S)            # 2 s late
    summary = status.run()
    assert summary.message == 'Timestamps too far in past seen.'
    assert values(summary)['Early diagnostic update count:'] == '2'
    assert values(summary)['Late diagnostic update count:'] == '1'
    assert status.tick(stamp_ns=0, now_ns=3 * S) is None
    status.tick(stamp_ns=3 * S, now_ns=3 * S)
    summary = status.run()
    assert (summary.level, summary.message) == (ERROR, 'Zero timestamp seen.')
    assert values(summary)['Zero seen diagnostic update count:'] == '1'


def test_merge_summaries_as_merge_summary():
    """Highest level; non-OK messages joined by '; '; OK ones dropped after a worse one."""
    ok1, ok2 = u.Summary(OK, 'a', ()), u.Summary(OK, 'b', ())
    warn, err = u.Summary(WARN, 'w', ()), u.Summary(ERROR, 'e', ())
    assert u.merge_summaries([ok1, ok2]) == (OK, 'a; b')
    assert u.merge_summaries([ok1, warn]) == (WARN, 'w')
    assert u.merge_summaries([warn, ok1]) == (WARN, 'w')
    assert u.merge_summaries([warn, err]) == (ERROR, 'w; e')


def test_topic_status_composite_name_and_keys():
    """TopicDiagnostic: '<topic> topic status', the frequency keys then the timestamp keys."""
    topic = u.TopicStatus('/left_gear/actuator/joint_state', u.FrequencyBounds(min_hz=1.0),
                          u.DelayBounds(), now_ns=0)
    assert topic.name == 'left_gear/actuator/joint_state topic status'
    assert u.topic_status_name('/actuator/length') == 'actuator/length topic status'
    topic.tick()
    assert topic.stamp(stamp_ns=S // 2, now_ns=S // 2 + 1_000_000) == pytest.approx(0.001)
    status = topic.run(S)
    keys = [k for k, _ in status.values]
    assert keys[:4] == ['Events in window', 'Events since startup', 'Duration of window (s)',
                        'Actual frequency (Hz)']
    assert 'Earliest timestamp delay:' in keys and 'Latest timestamp delay:' in keys
    assert (status.level, status.message) == (OK,
                                              'Desired frequency met; Timestamps are reasonable.')
    headerless = u.TopicStatus('/actuator/length', u.FrequencyBounds(min_hz=1.0), None, 0)
    headerless.tick()
    assert 'Latest timestamp delay:' not in dict(headerless.run(S).values)


def test_updater_publishes_on_period_and_on_level_change():
    """diagnostic_updater's Updater: all statuses each period, at once on a level change only.

    A status set at the level last published waits for the period; one whose level differs
    is published with every other status held (force_update). Each is named '<node>: <task>'.
    """
    arrays = []
    refreshed = []
    updater = u.Updater('gear_kinematics', 'hw', arrays.append,
                        refresh=lambda: refreshed.append(True))
    a = Status('A', OK, 'fine', (('k', 'v'),))
    updater.put(a)
    assert arrays == [] and updater.published_level('A') is None
    updater.set(Status('B', WARN, 'low', ()))           # a new level: published now
    assert [[(s.level, s.name, s.hardware_id) for s in array] for array in arrays] == [
        [(OK, 'gear_kinematics: A', 'hw'), (WARN, 'gear_kinematics: B', 'hw')]]
    assert arrays[0][0].values == (('k', 'v'),) and len(refreshed) == 1
    updater.set(Status('B', WARN, 'lower', ()))         # same level: waits for the period
    assert len(arrays) == 1
    updater.publish()                                     # the period
    assert len(arrays) == 2 and arrays[1][1].message == 'lower'
    updater.set(Status('A', ERROR, 'broken', ()))
    assert len(arrays) == 3 and updater.published_level('A') == ERROR
    updater.clear()
    updater.publish()
    assert len(arrays) == 3   # nothing held, nothing published
