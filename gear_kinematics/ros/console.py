"""The terminal status line (``console_status``): one line about once a second.

What the node is doing, for a person watching the terminal: the mode, the input (subscribe)
or publish (generate) rate, s in mm, the gear position, mu_H, the dyad and input levels and
the recording's message count::

    gear_kinematics: generate | publish 100.0 Hz | s 512.345 mm | IN_TRANSIT | mu_H 71.2 deg
    | dyad OK | input OK | recorded 2310 msgs

(one line). The node hands over values as it computes them (:meth:`StatusLine.sample`,
:meth:`StatusLine.set_status`), which only stores them; a daemon thread prints on a wall-clock
period, so a paused sim clock or a silent input still shows, and printing never runs on the
node's thread. Levels follow diagnostic_msgs: OK 0, WARN 1, ERROR 2, STALE 3.
"""

from __future__ import annotations

import threading
import time
from typing import NamedTuple, TextIO

from gear_kinematics.ros import diagnostics as health

PERIOD_S = 1.0


class _Sample(NamedTuple):
    s_mm: float
    mu_H_deg: float


class StatusLine:
    """Prints the node's status to ``stream`` every ``period_s`` until :meth:`close`.

    Parameters
    ----------
    mode : str
        'generate' (the rate shown is the publish rate) or 'subscribe' (the input rate).
    stream : TextIO
        Where to print, normally ``sys.stdout`` when it is a terminal.
    period_s : float
        Wall-clock seconds between lines.
    prefix : str
        Start of every line (the node's name).
    """

    def __init__(self, *, mode: str, stream: TextIO, period_s: float = PERIOD_S,
                 prefix: str = 'gear_kinematics') -> None:
        self.mode = mode
        self.prefix = prefix
        self._stream = stream
        self._period_s = period_s
        self._count = 0
        self._sample: _Sample | None = None
        self._levels: dict[str, int] = {}
        self._gear_position: str | None = None
        self._recorded: str | None = None
        self._last_count = 0
        self._last_time_s = time.monotonic()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name='status-line', daemon=True)
        self._thread.start()

    def sample(self, s_mm: float, mu_H_deg: float) -> None:
        """Note one solved sample (called once per sample by the node: only stores)."""
        self._sample = _Sample(s_mm, mu_H_deg)
        self._count += 1

    def set_status(self, status: health.Status) -> None:
        """Note a diagnostic status: its level, and the gear position or recorded count."""
        self._levels[status.name] = status.level
        values = dict(status.values)
        if status.name == health.INPUT and health.GEAR_POSITION_KEY in values:
            self._gear_position = values[health.GEAR_POSITION_KEY]
        elif status.name == health.RECORDER and 'messages_written' in values:
            self._recorded = values['messages_written']

    def line(self, now_s: float | None = None) -> str:
        """The status line now (``now_s`` on the monotonic clock); resets the rate window."""
        now = time.monotonic() if now_s is None else now_s
        count = self._count
        elapsed = now - self._last_time_s
        rate_hz = (count - self._last_count) / elapsed if elapsed > 0.0 else 0.0
        self._last_count, self._last_time_s = count, now
        sample = self._sample
        what = 'publish' if self.mode == 'generate' else 'input'
        parts = [f'{self.prefix}: {self.mode}', f'{what} {rate_hz:.1f} Hz']
        if sample is None:
            parts += ['s -- mm', self._gear_position or '--', 'mu_H -- deg']
        else:
            parts += [f's {sample.s_mm:.3f} mm', self._gear_position or '--',
                      f'mu_H {sample.mu_H_deg:.1f} deg']
        for label, name in (('dyad', health.DYAD), ('input', health.INPUT)):
            level = self._levels.get(name)
            parts.append(f'{label} {"--" if level is None else health.LEVEL_NAMES[level]}')
        parts.append('not recording' if self._recorded is None
                     else f'recorded {self._recorded} msgs')
        return ' | '.join(parts)

    def _run(self) -> None:
        while not self._stop.wait(self._period_s):
            try:
                self._stream.write(self.line() + '\n')
                self._stream.flush()
            except (OSError, ValueError):  # the terminal went away, or the stream was closed
                return

    def close(self) -> None:
        """Stop printing (waits for a line being printed to finish)."""
        self._stop.set()
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0 * self._period_s + 1.0)
