"""Health of the live mechanism: the diagnostic statuses the node publishes (pure Python).

Levels follow diagnostic_msgs/DiagnosticStatus: OK 0, WARN 1, ERROR 2, STALE 3. Values are
in SI (m, rad), each key naming its unit; messages are for people and quote degrees.

Two costs: the ``*_level`` functions decide a level from a few comparisons against
:class:`Limits` (the node calls them once per sample), and the ``*_status`` builders format
the whole status (text and values), which the node only does when it publishes: at 1 Hz, or
when a level changes. A status that has not changed is not rebuilt per sample.
"""

from __future__ import annotations

import math
import statistics
import time
from typing import NamedTuple

from gear_kinematics.model.dyad import DyadReport
from gear_kinematics.model.geometry import Geometry
from gear_kinematics.presentation import LEVEL_NAMES as LEVEL_NAMES  # indexed by the level
from gear_kinematics.wire.si import M_PER_MM, RAD_PER_DEG

OK, WARN, ERROR, STALE = 0, 1, 2, 3

DYAD = 'Guiding dyad'
INPUT = 'Actuator input'
TRANSMISSION_B = 'Transmission angle at B'
RECORDER = 'Recorder'
OVERRUN = 'Input overrun'
GEAR_TRANSIT = 'Gear transit'
GEAR_COMMAND = 'Gear command'
FAULT_INJECTION = 'Fault injection'
ACTUATOR_LOAD = 'Actuator load'


class Status(NamedTuple):
    """One diagnostic status, before it becomes a message."""

    name: str
    level: int
    message: str
    values: tuple[tuple[str, str], ...]


def _fmt(value: float) -> str:
    return f'{value:.6g}'


class Limits(NamedTuple):
    """The thresholds the levels are decided by, from the geometry (mm and degrees)."""

    stroke_min_mm: float
    stroke_max_mm: float
    gamma_min_deg: float
    stretch_mm: float           # g + h: d2 at the stretch dead centre
    fold_mm: float              # |g - h|: d2 at the fold dead centre


def limits(geometry: Geometry) -> Limits:
    """The :class:`Limits` of a geometry (compute once, use per sample)."""
    lo, hi = sorted((geometry.s0_mm, geometry.s_end_mm))
    return Limits(lo, hi, geometry.gamma_min_deg, geometry.GH_mm + geometry.HI_mm,
                  abs(geometry.GH_mm - geometry.HI_mm))


def input_level(lim: Limits, s_mm: float) -> int:
    """OK within the stroke, WARN beyond it (a valid length; rejected ones are ERROR)."""
    return OK if lim.stroke_min_mm <= s_mm <= lim.stroke_max_mm else WARN


def dyad_level(lim: Limits, d2_mm: float, mu_H_deg: float | None) -> int:
    """ERROR at or past a dead centre, WARN outside the gamma_min band, else OK."""
    if mu_H_deg is None or d2_mm >= lim.stretch_mm or d2_mm <= lim.fold_mm:
        return ERROR
    gamma = lim.gamma_min_deg
    return WARN if mu_H_deg < gamma or mu_H_deg > 180.0 - gamma else OK


def transmission_b_level(lim: Limits, mu_B_deg: float) -> int:
    """OK within the gamma_min band, else WARN."""
    gamma = lim.gamma_min_deg
    return WARN if mu_B_deg < gamma or mu_B_deg > 180.0 - gamma else OK


def dyad_status(geometry: Geometry, d2_mm: float, mu_H_deg: float | None) -> Status:
    """The guiding dyad: WARN outside the gamma_min band, ERROR at or past a dead centre.

    ``mu_H_deg`` is None when the dyad cannot close, so there is no angle at H to report.
    """
    g, h, gamma = geometry.GH_mm, geometry.HI_mm, geometry.gamma_min_deg
    stretch_mm = g + h - d2_mm
    fold_mm = d2_mm - abs(g - h)
    lengths = (('d2_m', _fmt(d2_mm * M_PER_MM)),
               ('stretch_margin_m', _fmt(stretch_mm * M_PER_MM)),
               ('fold_margin_m', _fmt(fold_mm * M_PER_MM)))
    if mu_H_deg is None or stretch_mm <= 0.0 or fold_mm <= 0.0:
        side = 'stretch' if stretch_mm <= 0.0 else 'fold'
        return Status(DYAD, ERROR, f'{side} dead centre reached or passed: d2 = {d2_mm:.2f} mm,'
                      f' margin {min(stretch_mm, fold_mm):.2f} mm', lengths)
    margin_deg = min(mu_H_deg - gamma, 180.0 - gamma - mu_H_deg)
    if margin_deg < 0.0:
        level = WARN
        message = (f'transmission angle at H {mu_H_deg:.1f} deg is outside '
                   f'[{gamma:g}, {180 - gamma:g}] deg (gamma_min {gamma:g} deg)')
    else:
        level = OK
        message = f'transmission angle at H {mu_H_deg:.1f} deg within gamma_min {gamma:g} deg'
    return Status(DYAD, level, message, lengths + (
        ('mu_H_rad', _fmt(mu_H_deg * RAD_PER_DEG)),
        ('gamma_min_margin_rad', _fmt(margin_deg * RAD_PER_DEG)),
    ))


def transmission_b_status(geometry: Geometry, mu_B_deg: float) -> Status:
    """The transmission angle at B between the actuator and the crank CB."""
    gamma = geometry.gamma_min_deg
    margin_deg = min(mu_B_deg - gamma, 180.0 - gamma - mu_B_deg)
    level = OK if margin_deg >= 0.0 else WARN
    verb = 'within' if level == OK else 'outside'
    return Status(TRANSMISSION_B, level,
                  f'transmission angle at B {mu_B_deg:.1f} deg {verb} '
                  f'[{gamma:g}, {180 - gamma:g}] deg', (
                      ('mu_B_rad', _fmt(mu_B_deg * RAD_PER_DEG)),
                      ('gamma_min_margin_rad', _fmt(margin_deg * RAD_PER_DEG)),
                  ))


def actuator_load_level(force_N: float, rated_force_N: float | None) -> int:
    """WARN when |F| exceeds the rated force (in compression or in tension), else OK."""
    return WARN if rated_force_N is not None and abs(force_N) > rated_force_N else OK


def actuator_load_status(force_N: float, rated_force_N: float | None) -> Status:
    """The actuator's force F (N, positive in compression) against its rated force.

    OK within the rating or with none set (``rated_force_N`` None: its value is ``nan``),
    WARN above it.
    """
    sense = 'compression' if force_N >= 0.0 else 'tension'
    values = (('force_N', _fmt(force_N)),
              ('rated_force_N', 'nan' if rated_force_N is None else _fmt(rated_force_N)))
    head = f'actuator force {force_N:.1f} N ({sense})'
    if rated_force_N is None:
        return Status(ACTUATOR_LOAD, OK, f'{head}, no rated force set', values)
    share = 100.0 * abs(force_N) / rated_force_N       # the rated force is positive
    if actuator_load_level(force_N, rated_force_N) == WARN:
        return Status(ACTUATOR_LOAD, WARN, f'{head} above the rated {rated_force_N:g} N '
                      f'({share:.1f} % of it)', values)
    return Status(ACTUATOR_LOAD, OK, f'{head}, {share:.1f} % of the rated {rated_force_N:g} N',
                  values)


DOWN, IN_TRANSIT, UP, FAULT = 'DOWN', 'IN_TRANSIT', 'UP', 'FAULT'
GEAR_POSITION_KEY = 'gear_position'


def gear_position(geometry: Geometry, s_mm: float, previous: str | None = None) -> str:
    """The gear position indication at a valid actuator length: DOWN, IN_TRANSIT or UP.

    DOWN within ``down_tolerance_mm`` of s0 (wheel-down), UP within ``up_tolerance_mm`` of
    the stroke end (wheel-up). Leaving DOWN or UP takes ``hysteresis_mm`` more, so that a
    noisy length at the threshold does not make the indication flicker. FAULT, for invalid
    or stale input, is the caller's call.
    """
    down_band = geometry.down_tolerance_mm
    up_band = geometry.up_tolerance_mm
    if previous == DOWN:
        down_band += geometry.hysteresis_mm
    elif previous == UP:
        up_band += geometry.hysteresis_mm
    if abs(s_mm - geometry.s0_mm) <= down_band:
        return DOWN
    if abs(s_mm - geometry.s_end_mm) <= up_band:
        return UP
    return IN_TRANSIT


def input_status(geometry: Geometry, s_mm: float, rejected: str | None = None,
                 previous_position: str | None = None) -> Status:
    """The actuator input: OK within the stroke, WARN beyond it, ERROR when impossible.

    Its values carry the gear position indication (:func:`gear_position`).
    """
    lo, hi = sorted((geometry.s0_mm, geometry.s_end_mm))
    position = (FAULT if rejected is not None
                else gear_position(geometry, s_mm, previous_position))
    values = (('s_m', _fmt(s_mm * M_PER_MM)), ('stroke_min_m', _fmt(lo * M_PER_MM)),
              ('stroke_max_m', _fmt(hi * M_PER_MM)), (GEAR_POSITION_KEY, position))
    if rejected is not None:
        return Status(INPUT, ERROR, rejected, values)
    if lo <= s_mm <= hi:
        return Status(INPUT, OK, f's = {s_mm:.3f} mm within the stroke', values)
    return Status(INPUT, WARN, f's = {s_mm:.3f} mm outside the stroke [{lo:.3f}, {hi:.3f}] mm',
                  values)


def stale_input_status(geometry: Geometry, age_s: float | None, timeout_s: float) -> Status:
    """STALE: no valid input within the timeout (``age_s`` None: none ever arrived)."""
    lo, hi = sorted((geometry.s0_mm, geometry.s_end_mm))
    message = ('no input received yet' if age_s is None or not math.isfinite(age_s)
               else f'no input for {age_s:.2f} s (timeout {timeout_s:g} s)')
    return Status(INPUT, STALE, message, (
        ('stroke_min_m', _fmt(lo * M_PER_MM)), ('stroke_max_m', _fmt(hi * M_PER_MM)),
        (GEAR_POSITION_KEY, FAULT)))


#: The lever's commands (gear/command).
LEVER_COMMANDS = (UP, DOWN)


def transit_status(command: str, position: str | None, elapsed_s: float, timeout_s: float,
                   *, disagree: bool, left: bool) -> Status:
    """The transit monitor: OK while the gear agrees or is within its time, else ERROR.

    ``elapsed_s`` is the time since the command (``left``: since the gear left the
    commanded position with no new command), or, once it agrees, the transit's time.
    """
    shown = position or 'no position yet'
    values = (('command', command), ('position', position or ''),
              ('transit_elapsed_s', _fmt(elapsed_s)), ('transit_timeout_s', _fmt(timeout_s)))
    if position == command:
        return Status(GEAR_TRANSIT, OK, f'commanded {command}, {shown} (transit '
                      f'{elapsed_s:.1f} s, limit {timeout_s:.1f} s)', values)
    if left:
        return Status(GEAR_TRANSIT, ERROR, f'disagree: commanded {command}, {shown} for '
                      f'{elapsed_s:.1f} s after leaving {command} with no new command',
                      values)
    head = 'disagree: ' if disagree else ''
    return Status(GEAR_TRANSIT, ERROR if disagree else OK, f'{head}commanded {command}, '
                  f'{shown} for {elapsed_s:.1f} s (limit {timeout_s:.1f} s)', values)


def command_status(command: str | None, rejected: str | None = None) -> Status:
    """The lever: OK naming the last command, ERROR naming a string that is no command.

    ``command`` is the last valid one (None: none yet); ``rejected`` a string just received
    that is neither UP nor DOWN, ignored.
    """
    values = (('command', command or ''),)
    if rejected is None:
        return Status(GEAR_COMMAND, OK, f'lever {command}', values)
    kept = f'; still commanded {command}' if command else ''
    return Status(GEAR_COMMAND, ERROR, f'lever command {rejected!r} ignored: expected '
                  f'{" or ".join(LEVER_COMMANDS)}{kept}', values + (('rejected', rejected),))


def fault_status(jam_at_mm: float | None, rate_scale: float) -> Status:
    """Fault injection: OK with none, else WARN naming each active fault with its value."""
    values = (('fault.jam_at_mm', _fmt(jam_at_mm or 0.0)),
              ('fault.rate_scale', _fmt(rate_scale)))
    faults = []
    if jam_at_mm is not None:
        faults.append(f'fault.jam_at_mm = {jam_at_mm:g} mm')
    if rate_scale != 1.0:
        faults.append(f'fault.rate_scale = {rate_scale:g}')
    if not faults:
        return Status(FAULT_INJECTION, OK, 'no fault injected', values)
    return Status(FAULT_INJECTION, WARN, f'fault injected: {", ".join(faults)}', values)


def overrun_status(*, window_s: float, received: int, processed: int, busy_s: float,
                   callback_p50_us: float | None, input_depth: int) -> Status:
    """The input's overrun: WARN when samples arrived faster than the node solved them.

    The node takes every sample waiting and, when too many waited, solves only the newest, so
    its lag stays bounded; the samples it skipped are recorded but not solved.

    Parameters
    ----------
    window_s : float
        The span the counts cover, s.
    received, processed : int
        Input samples taken, and of them solved or rejected, in that span; the rest were
        skipped.
    busy_s : float
        Time spent handling input in that span, s (its share is the duty cycle).
    callback_p50_us : float or None
        Median time from taking the input to the last publish, us (None: no sample).
    input_depth : int
        The input subscription's queue depth (keep-last), samples.
    """
    skipped = received - processed
    span = max(window_s, 1e-9)
    received_hz, processed_hz = received / span, processed / span
    duty = busy_s / span
    values = (('received_hz', _fmt(received_hz)), ('processed_hz', _fmt(processed_hz)),
              ('skipped', str(skipped)), ('duty_cycle', _fmt(duty)),
              ('callback_path_p50_us', 'nan' if callback_p50_us is None
               else _fmt(callback_p50_us)),
              ('input_depth', str(input_depth)), ('window_s', _fmt(window_s)))
    if skipped > 0:
        return Status(OVERRUN, WARN,
                      f'input overrun: {skipped} of {received} samples skipped in '
                      f'{window_s:.2f} s (newest wins): received {received_hz:.0f} Hz, '
                      f'processed {processed_hz:.0f} Hz, duty cycle {100.0 * duty:.0f} %',
                      values)
    return Status(OVERRUN, OK, f'no input skipped: received {received_hz:.0f} Hz, duty cycle '
                  f'{100.0 * duty:.0f} %', values)


class InputWindow:
    """The input's counts over one diagnostic window (wall time), for the Input overrun status.

    Parameters
    ----------
    input_depth : int
        The input subscription's queue depth (keep-last), reported in the status.
    """

    #: Callback-path durations kept per window (the median is taken over them).
    MAX_PATH_SAMPLES = 100_000

    def __init__(self, input_depth: int) -> None:
        self.input_depth = input_depth
        self.window_p50s_us: list[float] = []   # each past window's callback-path median
        self._restart()

    def _restart(self) -> None:
        self.start_s = time.monotonic()
        self.received = 0
        self.processed = 0
        self.busy_ns = 0
        self.paths_ns: list[int] = []

    def took(self, took_ns: int) -> None:
        """One sample solved (or rejected): its callback path, ns."""
        self.processed += 1
        self.busy_ns += took_ns
        if len(self.paths_ns) < self.MAX_PATH_SAMPLES:
            self.paths_ns.append(took_ns)

    def status(self, *, reset: bool) -> Status:
        """The Input overrun status of the window so far; ``reset`` starts a new window."""
        paths = self.paths_ns
        p50_us = statistics.median(paths) * 1e-3 if paths else None
        status = overrun_status(
            window_s=time.monotonic() - self.start_s, received=self.received,
            processed=self.processed, busy_s=self.busy_ns * 1e-9, callback_p50_us=p50_us,
            input_depth=self.input_depth)
        if reset:
            if p50_us is not None:
                self.window_p50s_us.append(p50_us)
            self._restart()
        return status

    def callback_path_median_us(self) -> float | None:
        """Median over the windows so far of each one's callback-path median, us."""
        return statistics.median(self.window_p50s_us) if self.window_p50s_us else None


def dyad_note(report: DyadReport) -> str | None:
    """Why the dyad WARNs on this geometry's stroke (None: it meets gamma_min throughout)."""
    if report.criterion_met:
        return None
    spans = ', '.join(f'{a:.3f}-{b:.3f} s' for a, b in report.violation_intervals_s)
    return (f'dyad WARN expected: the pair GH {report.g_mm:g} mm, HI {report.h_mm:g} mm '
            f'misses gamma_min {report.gamma_min_deg:g} deg for '
            f'{report.violation_time_s:.3f} s of the stroke (t = {spans} after wheel-down; '
            'Section 3.4); see `gear-kinematics dyad` for the corrective pair')
