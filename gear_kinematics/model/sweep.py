"""The stroke sweep of Section 3.1 as a table: the columns of `gear-kinematics sweep`."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TextIO

import numpy as np
import numpy.typing as npt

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


@dataclass(frozen=True)
class Sweep:
    """A solved stroke: the times (s) of its stations and the :class:`Solution` there."""

    t_s: FloatArray
    solution: Solution

    def table(self) -> FloatArray:
        """The sweep as an array of shape (N, len(COLUMNS)); angles unwrapped (Section 3.1)."""
        sol = self.solution
        n = self.t_s.shape[0]
        cols: list[FloatArray] = [self.t_s, sol.s_mm, np.broadcast_to(sol.s_dot_mm_s, (n,)),
                                  np.broadcast_to(sol.s_ddot_mm_s2, (n,))]
        for p in MOBILE_JOINTS:
            cols += [sol.position[p][:, 0], sol.position[p][:, 1],
                     sol.velocity[p][:, 0], sol.velocity[p][:, 1],
                     sol.acceleration[p][:, 0], sol.acceleration[p][:, 1]]
        angles = unwrap_deg(sol.angle_deg.data, axis=1)
        cols += list(angles)
        cols += [sol.d2_mm, sol.mu_H_deg, sol.mu_B_deg]
        return np.column_stack(cols)

    def write_csv(self, stream: TextIO) -> None:
        """Write the table with a header line of :data:`COLUMNS`."""
        np.savetxt(stream, self.table(), fmt='%.6f', delimiter=',', header=','.join(COLUMNS),
                   comments='')


def stroke_sweep(geometry: Geometry, stations: int = 500) -> Sweep:
    """Solve ``stations`` instants evenly spaced over [0, stroke_time_s], ends included.

    The law is the constant-rate stroke of Section 2.2: s = s0 + rate t, s_dot = rate,
    s_ddot = 0.
    """
    if stations < 2:
        raise ValueError(f'stations must be at least 2, got {stations}')
    t_s = np.linspace(0.0, geometry.stroke_time_s, stations)
    return Sweep(t_s, solve(geometry, geometry.s_at(t_s), geometry.rate_mm_s, 0.0))
