"""The stroke sweep of Section 3.1 as a table: the columns of `gear-kinematics sweep`.

:func:`stroke_sweep` solves every station at once; :func:`stroke_sweep_blocks` gives the same
table, bit for bit, as blocks of rows, so a sweep of any length runs in constant memory.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from gear_kinematics.errors import AssemblyError
from gear_kinematics.model.geometry import Geometry
from gear_kinematics.model.kinematics import Solution, solve, unwrap_deg
from gear_kinematics.model.topology import ANGLES, MOBILE_JOINTS

FloatArray = npt.NDArray[np.float64]

#: Columns of the sweep CSV, in order.
COLUMNS: tuple[str, ...] = (
    ('t_s', 's_mm', 's_dot_mm_s', 's_ddot_mm_s2')
    + tuple(f'{p}_{q}' for p in MOBILE_JOINTS
            for q in ('x_mm', 'y_mm', 'vx_mm_s', 'vy_mm_s', 'ax_mm_s2', 'ay_mm_s2'))
    + tuple(f'{a}_deg' for a in ANGLES)
    + ('d2_mm', 'mu_H_deg', 'mu_B_deg'))

#: Stations per block of :func:`stroke_sweep_blocks`: about 18 MB of table and as much of
#: solution, whatever the length of the sweep.
BLOCK_STATIONS = 1 << 15

_PERIOD_DEG = 360.0
_HALF_PERIOD_DEG = _PERIOD_DEG / 2.0


def _table(t_s: FloatArray, sol: Solution, angles_deg: FloatArray) -> FloatArray:
    """The columns of :data:`COLUMNS` side by side; ``angles_deg`` already unwrapped."""
    n = t_s.shape[0]
    cols: list[FloatArray] = [t_s, sol.s_mm, np.broadcast_to(sol.s_dot_mm_s, (n,)),
                              np.broadcast_to(sol.s_ddot_mm_s2, (n,))]
    for p in MOBILE_JOINTS:
        cols += [sol.position[p][:, 0], sol.position[p][:, 1],
                 sol.velocity[p][:, 0], sol.velocity[p][:, 1],
                 sol.acceleration[p][:, 0], sol.acceleration[p][:, 1]]
    cols += list(angles_deg)
    cols += [sol.d2_mm, sol.mu_H_deg, sol.mu_B_deg]
    return np.column_stack(cols)


@dataclass(frozen=True)
class Sweep:
    """A solved stroke: the times (s) of its stations and the :class:`Solution` there."""

    t_s: FloatArray
    solution: Solution

    def table(self) -> FloatArray:
        """The sweep as an array of shape (N, len(COLUMNS)); angles unwrapped (Section 3.1)."""
        return _table(self.t_s, self.solution, unwrap_deg(self.solution.angle_deg.data, axis=1))


def _check_stations(stations: int) -> None:
    if stations < 2:
        raise ValueError(f'stations must be at least 2, got {stations}')


def stroke_sweep(geometry: Geometry, stations: int = 500) -> Sweep:
    """Solve ``stations`` instants evenly spaced over [0, stroke_time_s], ends included.

    The law is the constant-rate stroke of Section 2.2: s = s0 + rate t, s_dot = rate,
    s_ddot = 0.
    """
    _check_stations(stations)
    t_s = np.linspace(0.0, geometry.stroke_time_s, stations)
    return Sweep(t_s, solve(geometry, geometry.s_at(t_s), geometry.rate_mm_s, 0.0))


class _StreamedUnwrap:
    """:func:`unwrap_deg` along axis 1, fed block after block, equal bit for bit to one call.

    The whole array's unwrap adds to each angle the running sum of the corrections (multiples
    of 360 degrees) of every step before it; the sum is carried from block to block in the
    same order of additions, so no block boundary changes a bit.
    """

    def __init__(self) -> None:
        self._last_deg: FloatArray | None = None     # the raw angles of the previous station
        self._total_deg: FloatArray | None = None    # the running sum of the corrections

    def __call__(self, angle_deg: FloatArray) -> FloatArray:
        p = np.asarray(angle_deg, dtype=float)
        first = self._last_deg is None
        previous = p[:, :1] if self._last_deg is None else self._last_deg
        dd = np.diff(np.concatenate([previous, p], axis=1), axis=1)
        if first:
            dd = dd[:, 1:]              # the first station has no step before it
        # The steps of np.unwrap(period=360): the step taken modulo 360 into
        # [-180, 180), +180 for a positive step of exactly half a turn, no correction for
        # a step below half a turn.
        ddmod = np.mod(dd + _HALF_PERIOD_DEG, _PERIOD_DEG) - _HALF_PERIOD_DEG
        np.copyto(ddmod, _HALF_PERIOD_DEG, where=(ddmod == -_HALF_PERIOD_DEG) & (dd > 0))
        correct = ddmod - dd
        np.copyto(correct, 0.0, where=np.abs(dd) < _HALF_PERIOD_DEG)
        out = p.copy()
        if first:
            total = np.cumsum(correct, axis=1)
            out[:, 1:] += total
        else:
            assert self._total_deg is not None
            total = np.cumsum(np.concatenate([self._total_deg, correct], axis=1), axis=1)[:, 1:]
            out += total
        if total.shape[1]:
            self._total_deg = total[:, -1:].copy()
        elif self._total_deg is None:
            self._total_deg = np.zeros((p.shape[0], 1))
        self._last_deg = p[:, -1:].copy()
        return out


def _times_s(geometry: Geometry, stations: int, start: int, stop: int) -> FloatArray:
    """Stations ``start`` to ``stop`` of ``np.linspace(0, stroke_time_s, stations)``.

    The same operations as linspace (index times the step, the last station exactly the end),
    so the same bits without the whole array.
    """
    step = geometry.stroke_time_s / (stations - 1)
    t_s = np.arange(start, stop, dtype=float) * step + 0.0
    if stop == stations:
        t_s[-1] = geometry.stroke_time_s
    return t_s


def stroke_sweep_blocks(geometry: Geometry, stations: int = 500,
                        block_stations: int = BLOCK_STATIONS) -> Iterator[FloatArray]:
    """The rows of ``stroke_sweep(geometry, stations).table()``, ``block_stations`` at a time.

    Each block is an array of shape (at most ``block_stations``, len(COLUMNS)); stacked, the
    blocks equal the whole table bit for bit, angles unwrapped across the block boundaries.
    Memory depends on ``block_stations``, not on ``stations``.

    Raises
    ------
    AssemblyError
        As :func:`stroke_sweep`, with the station counted from the start of the stroke; the
        blocks before it have been given.
    ValueError
        If ``stations`` is less than 2 or ``block_stations`` less than 1.
    """
    _check_stations(stations)
    if block_stations < 1:
        raise ValueError(f'block_stations must be at least 1, got {block_stations}')
    unwrap = _StreamedUnwrap()
    for start in range(0, stations, block_stations):
        stop = min(start + block_stations, stations)
        t_s = _times_s(geometry, stations, start, stop)
        try:
            sol = solve(geometry, geometry.s_at(t_s), geometry.rate_mm_s, 0.0)
        except AssemblyError as exc:
            raise AssemblyError(start + exc.station, exc.s_mm,
                                exc.loop if exc.loop is not None else exc.reason) from None
        yield _table(t_s, sol, unwrap(sol.angle_deg.data))
