"""The transit monitor, the lever's statuses and the lever glue's pure parts (no ROS graph).

The monitor (ros/transit.py) is told commands and positions with their node times, in ns;
the statuses are ros/diagnostics.py's Gear transit, Gear command and Fault injection.
"""

from __future__ import annotations

import pytest

import gear_kinematics as gk
from gear_kinematics.ros import command
from gear_kinematics.ros import diagnostics as health
from gear_kinematics.ros.transit import TransitMonitor
from gear_kinematics.wire.serialize import string_cdr

GEOMETRY = gk.load_geometry()
S = 1_000_000_000


def test_no_command_nothing_to_monitor():
    """Before the first command: no disagree, whatever the position does, and no status."""
    monitor = TransitMonitor(9.6)
    monitor.position_changed('DOWN', 0)
    monitor.position_changed('IN_TRANSIT', 5 * S)
    assert not monitor.active and not monitor.check(100 * S)
    assert monitor.status(100 * S) is None


def test_transit_within_the_time_agrees():
    """UP at 1 s, UP reached at 9 s (limit 9.6 s): no disagree; the status gives the transit."""
    monitor = TransitMonitor(9.6)
    monitor.position_changed('DOWN', 0)
    assert monitor.command_received('UP', 1 * S)
    assert not monitor.check(1 * S)
    monitor.position_changed('IN_TRANSIT', 1 * S + S // 10)
    assert not monitor.check(10 * S)
    status = monitor.status(10 * S)
    assert status.level == health.OK and dict(status.values) == {
        'command': 'UP', 'position': 'IN_TRANSIT', 'transit_elapsed_s': '9',
        'transit_timeout_s': '9.6'}
    monitor.position_changed('UP', 9 * S)
    assert not monitor.check(20 * S)
    status = monitor.status(20 * S)
    assert status.level == health.OK
    assert status.message == 'commanded UP, UP (transit 8.0 s, limit 9.6 s)'
    assert dict(status.values)['transit_elapsed_s'] == '8'


def test_disagree_past_the_time_until_the_position_agrees():
    """Not UP within transit_timeout_s of the command: disagree, then agree once UP."""
    monitor = TransitMonitor(9.6)
    monitor.position_changed('DOWN', 0)
    monitor.command_received('UP', 0)
    monitor.position_changed('IN_TRANSIT', S // 10)
    assert not monitor.check(9_600_000_000)        # at the limit: still within it
    assert monitor.check(9_600_000_001)
    status = monitor.status(9_700_000_000)
    assert status.level == health.ERROR
    assert status.message == 'disagree: commanded UP, IN_TRANSIT for 9.7 s (limit 9.6 s)'
    monitor.position_changed('UP', 12 * S)
    assert not monitor.check(12 * S)
    assert monitor.status(12 * S).level == health.OK


def test_leaving_the_commanded_position_is_a_disagree_at_once():
    """UP reached, then IN_TRANSIT with no new command: disagree at once; back UP: agree."""
    monitor = TransitMonitor(9.6)
    monitor.position_changed('UP', 0)
    monitor.command_received('UP', 1 * S)
    assert not monitor.check(2 * S)
    monitor.position_changed('IN_TRANSIT', 3 * S)
    assert monitor.check(3 * S)
    status = monitor.status(3 * S + 300_000_000)
    assert status.level == health.ERROR
    assert status.message == ('disagree: commanded UP, IN_TRANSIT for 0.3 s after leaving UP '
                              'with no new command')
    monitor.position_changed('FAULT', 4 * S)       # stale or bad input: still away
    assert monitor.check(4 * S)
    monitor.position_changed('UP', 5 * S)
    assert not monitor.check(5 * S)


def test_a_new_command_restarts_the_time_the_same_one_does_not():
    """A reversal is a new command (its own time); UP again while going UP is not."""
    monitor = TransitMonitor(5.0)
    monitor.position_changed('DOWN', 0)
    monitor.command_received('UP', 0)
    monitor.position_changed('IN_TRANSIT', S // 10)
    assert not monitor.command_received('UP', 4 * S)
    assert monitor.check(5 * S + 1)                 # from the first UP
    assert monitor.command_received('DOWN', 6 * S)
    assert not monitor.check(10 * S)                # 4 s into the DOWN transit
    monitor.timeout_s = 3.0                         # set at run time: applies at once
    assert monitor.check(10 * S)
    monitor.position_changed('DOWN', 11 * S)
    assert not monitor.check(11 * S)
    assert monitor.status(11 * S).message == 'commanded DOWN, DOWN (transit 5.0 s, limit 3.0 s)'


def test_a_command_to_where_the_gear_is_agrees_at_once():
    """DOWN while DOWN: agreeing from the start, transit 0 s."""
    monitor = TransitMonitor(9.6)
    monitor.position_changed('DOWN', 0)
    monitor.command_received('DOWN', 2 * S)
    assert not monitor.check(50 * S)
    assert dict(monitor.status(50 * S).values)['transit_elapsed_s'] == '0'


def test_command_and_fault_statuses():
    """Gear command names a bad string, and Fault injection each active fault with its value."""
    ok = health.command_status('UP')
    assert (ok.name, ok.level, ok.message) == ('Gear command', health.OK, 'lever UP')
    bad = health.command_status('UP', rejected='SIDEWAYS')
    assert bad.level == health.ERROR
    assert bad.message == "lever command 'SIDEWAYS' ignored: expected UP or DOWN; still " \
                          'commanded UP'
    assert dict(bad.values) == {'command': 'UP', 'rejected': 'SIDEWAYS'}
    assert health.command_status(None, rejected='up').message == (
        "lever command 'up' ignored: expected UP or DOWN")
    none = health.fault_status(None, 1.0)
    assert (none.name, none.level, none.message) == ('Fault injection', health.OK,
                                                     'no fault injected')
    both = health.fault_status(500.0, 0.5)
    assert both.level == health.WARN
    assert both.message == 'fault injected: fault.jam_at_mm = 500 mm, fault.rate_scale = 0.5'
    assert dict(both.values) == {'fault.jam_at_mm': '500', 'fault.rate_scale': '0.5'}
    assert health.fault_status(None, 0.9).message == 'fault injected: fault.rate_scale = 0.9'


def test_lever_text_and_defaults():
    """A String payload's text; the default transit time is 1.2 x stroke_time_s."""
    assert command.lever_text(string_cdr('UP')) == 'UP'
    assert command.lever_text(string_cdr('')) == ''
    assert command.lever_text(string_cdr('bé')) == 'bé'
    assert command.lever_text(b'\x00\x01') == ''
    assert command.transit_timeout_s(GEOMETRY, 0.0) == pytest.approx(1.2 * 8.0)
    assert command.transit_timeout_s(GEOMETRY, 3.0) == 3.0


@pytest.mark.parametrize('value, problem', [
    (0.0, None), (500.0, None), (GEOMETRY.s0_mm, None), (GEOMETRY.s_end_mm, None),
    (700.0, 'expected 0 (no jam) or a length within the stroke [443.593, 612.193] mm, got '
            '700.0'),
    (100.0, 'expected 0 (no jam) or a length within the stroke [443.593, 612.193] mm, got '
            '100.0'),
])
def test_jam_must_be_within_the_stroke(value, problem):
    """fault.jam_at_mm: 0 (none) or a length within the stroke of the geometry."""
    assert command.jam_problem(GEOMETRY, value) == problem
