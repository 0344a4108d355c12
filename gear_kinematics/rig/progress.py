"""The rig's progress lines: one per phase of a run, written and flushed as it happens.

A run is mostly waiting (the node's start-up and discovery, the stroke in real time, the
node's shutdown with its recording), so the rig says where it is::

    rig: node started (pid 19212)
    rig: connected after 0.69 s
    rig: primed after 0.70 s (first sample answered)
    rig: stroke running: 551 samples over 5.50 s at 100 Hz
    rig: stroke 1.0 of 5.5 s (retracting)
    ...
    rig: stroke sent: 551 samples in 5.50 s, 551 answers; stopping the node
    rig: node stopped (exit 0); reading the recording
    rig: done in 7.08 s: PASS

On a terminal the stroke's elapsed-time line is rewritten in place (a carriage return);
piped or redirected, every line is a plain line of its own, with no carriage return, so a
reader of the pipe (a CI log, a test) gets each line when it is written.
"""

from __future__ import annotations

import contextlib
import math
import time
from typing import TextIO

from gear_kinematics.model.actuator import StrokeLaw
from gear_kinematics.rig.mock_actuator import MockActuator

PREFIX = 'rig: '
STROKE_LINE_S = 1.0         # elapsed-time lines of the stroke, one per this many seconds
_CLEAR_TO_END = '\x1b[K'    # ANSI: erase the rest of the line (a shorter line over a longer)


def stroke_phase(law: StrokeLaw, t_s: float) -> str:
    """What the stroke law is doing at law time ``t_s``: the segment of its cycle."""
    t = t_s % law.period_s if law.period_s > 0.0 else 0.0
    hold, stroke = law.hold_s, law.stroke_time_s
    if t < hold:
        return 'holding down'
    if t < hold + stroke:
        return 'retracting'
    if t < 2.0 * hold + stroke:
        return 'holding up'
    return 'extending'


class Progress:
    """Writes the phase lines of a run to ``stream``; with None, writes nothing.

    Parameters
    ----------
    stream : TextIO or None
        Where to write (the command gives stderr, so that stdout holds only the report).
    in_place : bool, optional
        Rewrite :meth:`update` lines in place; default: when ``stream`` is a terminal.
    """

    def __init__(self, stream: TextIO | None, in_place: bool | None = None) -> None:
        self._stream = stream
        if in_place is None:
            in_place = stream is not None and _isatty(stream)
        self._in_place = in_place
        self._pending = False   # an in-place line is showing, its newline not written yet
        self.started_s = time.monotonic()

    def line(self, text: str) -> None:
        """One phase: a line of its own (over the in-place line, if one is showing)."""
        if self._pending:
            self._write(f'\r{PREFIX}{text}{_CLEAR_TO_END}\n')
            self._pending = False
        else:
            self._write(f'{PREFIX}{text}\n')

    def update(self, text: str) -> None:
        """A line the next one replaces on a terminal; piped, a plain line like the others."""
        if not self._in_place:
            self.line(text)
            return
        self._write(f'\r{PREFIX}{text}{_CLEAR_TO_END}')
        self._pending = True

    def close(self) -> None:
        """End an in-place line, so whatever is written next starts on a line of its own."""
        if self._pending:
            self._write('\n')
            self._pending = False

    def stroke(self, actuator: MockActuator, law: StrokeLaw, duration_s: float) -> float:
        """Run ``actuator`` to its last sample with a line a second; returns the seconds taken.

        The calling thread only waits and writes; the samples go out from the actuator's own
        thread, paced by its own clock, which no line delays.
        """
        start_s = time.monotonic()
        actuator.start()
        next_line_s = STROKE_LINE_S
        while not actuator.join(max(0.0, start_s + next_line_s - time.monotonic())):
            elapsed_s = time.monotonic() - start_s
            if elapsed_s >= next_line_s:
                self.update(f'stroke {elapsed_s:.1f} of {duration_s:.1f} s '
                            f'({stroke_phase(law, elapsed_s)})')
                next_line_s = (math.floor(elapsed_s / STROKE_LINE_S) + 1) * STROKE_LINE_S
        return time.monotonic() - start_s

    def elapsed_s(self) -> float:
        """Seconds since this progress began (the run's start)."""
        return time.monotonic() - self.started_s

    def _write(self, text: str) -> None:
        if self._stream is None:
            return
        # Progress is for the person watching: a closed stream must not end the run.
        with contextlib.suppress(OSError, ValueError):
            self._stream.write(text)
            self._stream.flush()


def _isatty(stream: TextIO) -> bool:
    try:
        return stream.isatty()
    except (OSError, ValueError):
        return False
