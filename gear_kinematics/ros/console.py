"""The terminal status line (``console_status``): one line about once a second.

What the node is doing, for a person watching the terminal: the mode, the input (subscribe)
or publish (generate, command) rate, s in mm, the gear position, mu_H, the dyad and input
levels and the recording's message count::

    gear_kinematics: generate | publish 100.0 Hz | s 512.346 mm | IN_TRANSIT | mu_H 71.2 deg
    | dyad OK | input OK | recorded 2310 msgs

(one line). On a terminal the line is rewritten in place (carriage return, the line, clear to
the end of the line) and one line is kept each time the gear position changes, so the
scrollback holds one line per position (the last of each); a line wider than the terminal is
cut to its width, as a wrapped line could not be rewritten. On anything else (a pipe, a file)
each refresh is a plain line of its own.

The node hands over what it has at hand per sample (:meth:`StatusLine.sample` only stores it)
and the statuses it raises between samples (:meth:`StatusLine.set_status`: stale or rejected
input, a dyad at a dead centre). A daemon thread prints on a wall-clock period and works the
levels out there, so a paused sim clock or a silent input still shows, and neither formatting
nor printing runs on the node's thread. Levels follow diagnostic_msgs: OK 0, WARN 1, ERROR 2,
STALE 3.
"""

from __future__ import annotations

from collections.abc import Callable
import os
import threading
import time
from typing import NamedTuple, TextIO

from gear_kinematics.ros import diagnostics as health

PERIOD_S = 1.0


#: The default of ``console_status``: on when stdout is a terminal.
AUTO = 'auto'


def wanted(value: object, stream: TextIO) -> bool:
    """Whether a ``console_status`` value asks for the line on ``stream``.

    ``'auto'`` (the default) means: when ``stream`` is a terminal.

    Raises
    ------
    ValueError
        For anything but True, False or 'auto'.
    """
    if value == AUTO:
        return stream.isatty()
    if isinstance(value, bool):
        return value
    raise ValueError(f'expected true, false or {AUTO!r} (on when stdout is a terminal), '
                     f'got {value!r}')


class _Sample(NamedTuple):
    s_mm: float
    d2_mm: float
    mu_H_deg: float
    gear_position: str | None


class _Raised(NamedTuple):
    """A status raised between samples; it holds until the next sample."""

    level: int
    gear_position: str | None


class StatusLine:
    """Prints the node's status to ``stream`` every ``period_s`` until :meth:`close`.

    Parameters
    ----------
    mode : str
        'generate' or 'command' (the rate shown is the publish rate: the node samples its own
        actuator) or 'subscribe' (the input rate).
    limits : health.Limits
        The geometry's thresholds, to work out the dyad and input levels of a sample.
    stream : TextIO
        Where to print, normally ``sys.stdout`` when it is a terminal. When
        ``stream.isatty()``, the line is rewritten in place; otherwise each refresh is a line.
    recorded : callable, optional
        Returns the number of messages recorded so far (None: not recording). Called from
        the printing thread.
    period_s : float
        Wall-clock seconds between lines.
    prefix : str
        Start of every line (the node's name).
    """

    def __init__(self, *, mode: str, limits: health.Limits, stream: TextIO,
                 recorded: Callable[[], int] | None = None, period_s: float = PERIOD_S,
                 prefix: str = 'gear_kinematics') -> None:
        self.mode = mode
        self.prefix = prefix
        self._limits = limits
        self._stream = stream
        self._recorded = recorded
        self._period_s = period_s
        self._count = 0
        self._sample: _Sample | None = None
        self._raised: dict[str, _Raised] = {}
        self._last_count = 0
        self._last_time_s = time.monotonic()
        self._in_place = stream.isatty()
        self._position = '--'  # the gear position of the last line()
        self._open_position: str | None = None  # that of the unfinished in-place line
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name='status-line', daemon=True)
        self._thread.start()

    def sample(self, s_mm: float, d2_mm: float, mu_H_deg: float,
               gear_position: str | None) -> None:
        """Note one solved sample (once per sample, on the node's thread: only stores)."""
        self._sample = _Sample(s_mm, d2_mm, mu_H_deg, gear_position)
        self._count += 1
        if self._raised:
            self._raised = {}

    def set_status(self, status: health.Status) -> None:
        """Note a status raised between samples (its level holds until the next sample)."""
        position = dict(status.values).get(health.GEAR_POSITION_KEY)
        self._raised = {**self._raised, status.name: _Raised(status.level, position)}

    def line(self, now_s: float | None = None) -> str:
        """The status line now (``now_s`` on the monotonic clock); resets the rate window."""
        now = time.monotonic() if now_s is None else now_s
        count = self._count
        elapsed = now - self._last_time_s
        rate_hz = (count - self._last_count) / elapsed if elapsed > 0.0 else 0.0
        self._last_count, self._last_time_s = count, now
        sample, raised = self._sample, self._raised
        levels: dict[str, int | None] = {health.DYAD: None, health.INPUT: None}
        position = None
        if sample is not None:
            levels[health.DYAD] = health.dyad_level(self._limits, sample.d2_mm, sample.mu_H_deg)
            levels[health.INPUT] = health.input_level(self._limits, sample.s_mm)
            position = sample.gear_position
        for name in levels:
            if name in raised:
                levels[name] = raised[name].level
        if health.INPUT in raised and raised[health.INPUT].gear_position is not None:
            position = raised[health.INPUT].gear_position
        self._position = position or '--'
        what = 'input' if self.mode == 'subscribe' else 'publish'
        parts = [f'{self.prefix}: {self.mode}', f'{what} {rate_hz:.1f} Hz',
                 's -- mm' if sample is None else f's {sample.s_mm:.3f} mm',
                 self._position,
                 'mu_H -- deg' if sample is None else f'mu_H {sample.mu_H_deg:.1f} deg']
        for label, name in (('dyad', health.DYAD), ('input', health.INPUT)):
            level = levels[name]
            parts.append(f'{label} {"--" if level is None else health.LEVEL_NAMES[level]}')
        parts.append('not recording' if self._recorded is None
                     else f'recorded {self._recorded()} msgs')
        return ' | '.join(parts)

    def _width(self) -> int | None:
        """The terminal's width in columns, None when unknown (no file descriptor)."""
        try:
            return os.get_terminal_size(self._stream.fileno()).columns or None
        except (OSError, ValueError):  # io.UnsupportedOperation is both
            return None

    def _refresh(self, now_s: float | None = None) -> None:
        """Print the line once: in place on a terminal, else as a line of its own."""
        line = self.line(now_s)
        if not self._in_place:
            self._stream.write(line + '\n')
        else:
            width = self._width()
            if width is not None:
                # The last column stays free: writing into it makes some terminals wrap.
                line = line[:max(width - 1, 1)]
            keep = self._open_position is not None and self._open_position != self._position
            self._stream.write(('\n' if keep else '') + '\r' + line + '\x1b[K')
            self._open_position = self._position
        self._stream.flush()

    def _run(self) -> None:
        while not self._stop.wait(self._period_s):
            try:
                self._refresh()
            except (OSError, ValueError):  # the terminal went away, or the stream was closed
                return

    def close(self) -> None:
        """Stop printing (waits for a line being printed to finish).

        An in-place line is ended with a newline, so what the terminal shows next starts on a
        line of its own.
        """
        self._stop.set()
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0 * self._period_s + 1.0)
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            return  # stuck in a write: a newline now could land inside that line
        if self._open_position is not None:
            self._open_position = None
            try:
                self._stream.write('\n')
                self._stream.flush()
            except (OSError, ValueError):
                pass
