"""The running figures of ``analyze``: what one gear's rows add up to, block by block.

:class:`AnalysisGear` takes a gear's rows in log-time order (a
:class:`~gear_kinematics.offline.ordering.Paired`, fed by
:class:`~gear_kinematics.offline.ordering.Ordered`) and keeps counts, extremes and the
deviations' maxima, never the rows: :class:`Series` the stations of one series of actuator
lengths (the model solved at each block's assembled stations), :class:`Maxima` the largest
deviation of each output and where it first occurs. Every figure is the one the whole
recording, sorted by log time, gives at once: maxima are taken first-wins over blocks in
that order, and the choices that depend on the whole recording (whether any length
assembles, whether the joint_states stamps are unique) are kept open by following each
outcome until the end (:data:`PAIRINGS`).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from gear_kinematics.errors import AnalysisError, AssemblyError
from gear_kinematics.model.geometry import Geometry
from gear_kinematics.model.kernel import solve_arrays
from gear_kinematics.model.kinematics import (
    assembles,
    d2_mm,
    FloatArray,
    REASON_OVERFLOW,
    Solution,
    solve,
)
from gear_kinematics.model.loads import Loads, solve_loads
from gear_kinematics.model.topology import JOINT_NAMES, MOBILE_JOINTS
from gear_kinematics.offline.decode import IntArray, MM_PER_M
from gear_kinematics.offline.ordering import Paired, Rows
from gear_kinematics.wire.si import joint_states_si, M_PER_MM

#: How a mechanism/joints message is paired, by what the whole recording turns out to hold:
#: (by stamp, by the latest length, by the latest state) -- by stamp when joint_states exist
#: with unique stamps and some assemble, by length when some length assembles, by state when
#: some state does; the first that finds a partner decides.
PAIRINGS = tuple((p, a, b) for b in (False, True) for a in (False, True)
                 for p in ((False, True) if b else (False,)))
_BLOCK = 1 << 16  # joints rows compared at a time (the pairings multiply the temporaries)
# B's x and y in a joints row's per-joint vectors (MOBILE_JOINTS order).
_B_COLUMNS = slice(2 * MOBILE_JOINTS.index('B'), 2 * MOBILE_JOINTS.index('B') + 2)


class Maxima:
    """The largest finite value of each column over rows in order, first occurrence winning.

    ``error`` holds -1 where no finite value came; ``log_time_ns`` the row's log time;
    ``samples`` the number of finite values.
    """

    def __init__(self, shape: tuple[int, ...]) -> None:
        self.error = np.full(shape, -1.0)
        self.log_time_ns = np.zeros(shape, dtype=np.int64)
        self.samples = np.zeros(shape, dtype=np.int64)

    def add(self, error: FloatArray, log_time_ns: IntArray) -> None:
        """Rows of errors, shape (n, *shape), in order after every row added before."""
        if not log_time_ns.size:
            return
        ok = np.isfinite(error)
        masked = np.where(ok, error, -1.0)
        at = np.argmax(masked, axis=0)
        best = np.take_along_axis(masked, at[None], axis=0)[0]
        better = best > self.error
        self.error = np.where(better, best, self.error)
        self.log_time_ns = np.where(better, log_time_ns[at], self.log_time_ns)
        self.samples += np.count_nonzero(ok, axis=0)


class Series:
    """The stations of one series of actuator lengths: counts, extremes and the dyad.

    Stations are the lengths that are positive, finite and assemble the linkage; the model
    is solved at them block by block (:meth:`add`). ``solved`` counts them; ``error`` is the
    AnalysisError the model raised at one of them (the first, as over the whole series).
    """

    def __init__(self) -> None:
        self.samples = 0
        self.solved = 0
        self.s_min_mm: float | None = None
        self.s_max_mm: float | None = None
        self.d2_min_mm: float | None = None
        self.d2_max_mm: float | None = None
        self.d2_closed = 0   # finite stations where triangle ABC closes (d2 exists)
        self.mu_min_deg: float | None = None
        self.mu_max_deg: float | None = None
        self.mu_within = True
        # First station (in the series) and s where acc, vel, rate, d2_rate overflowed.
        self._overflow: list[tuple[int, float] | None] = [None] * 4

    @property
    def error(self) -> AnalysisError | None:
        """What the model raised over the whole series, if anything."""
        for found in self._overflow:
            if found is not None:
                bad = AssemblyError(found[0], found[1], REASON_OVERFLOW)
                return AnalysisError(f'the model cannot be evaluated at a recorded length: {bad}')
        return None

    def add(self, geometry: Geometry, s_mm: FloatArray, s_dot_mm_s: FloatArray
            ) -> tuple[npt.NDArray[np.bool_], Solution | None]:
        """A block of lengths (mm) and rates (mm/s): which are stations, and the model there."""
        finite = np.isfinite(s_mm) & (s_mm > 0.0)
        ok = finite & assembles(geometry, np.where(finite, s_mm, geometry.s0_mm))
        self.samples += int(s_mm.size)
        s_fin = s_mm[finite]
        if s_fin.size:
            self.s_min_mm = _low(self.s_min_mm, float(np.min(s_fin)))
            self.s_max_mm = _high(self.s_max_mm, float(np.max(s_fin)))
        with np.errstate(invalid='ignore'):
            d2 = d2_mm(geometry, s_fin)
        d2 = d2[np.isfinite(d2)]
        if d2.size:
            self.d2_min_mm = _low(self.d2_min_mm, float(np.min(d2)))
            self.d2_max_mm = _high(self.d2_max_mm, float(np.max(d2)))
            self.d2_closed += int(d2.size)
        n_ok = int(np.count_nonzero(ok))
        solution = None
        if n_ok and self._overflow[0] is None:  # acc overflowing decides: nothing to learn
            s_ok = s_mm[ok]
            s_dot = np.where(np.isfinite(s_dot_mm_s), s_dot_mm_s, 0.0)[ok]
            try:
                solution = solve(geometry, s_ok, s_dot)
            except AssemblyError:
                self._note_overflow(geometry, s_ok, s_dot)
        if solution is not None:
            mu = np.asarray(solution.mu_H_deg)
            gamma = geometry.gamma_min_deg
            self.mu_min_deg = _low(self.mu_min_deg, float(np.min(mu)))
            self.mu_max_deg = _high(self.mu_max_deg, float(np.max(mu)))
            self.mu_within = self.mu_within and bool(np.all((mu >= gamma)
                                                            & (mu <= 180.0 - gamma)))
        self.solved += n_ok
        return ok, solution

    def _note_overflow(self, geometry: Geometry, s_mm: FloatArray, s_dot: FloatArray) -> None:
        """Where each rate the model checks is first not finite.

        The model checks them in order, each over the whole series: the first kind to
        overflow anywhere is the one it names, at its first station.
        """
        with np.errstate(over='ignore', invalid='ignore', divide='ignore'):
            state = solve_arrays(geometry.solver_constants, s_mm, s_dot, np.zeros_like(s_mm))
        _, vel, acc, _, rate, _, d2_rate, _, _ = state
        for k, value in enumerate((acc, vel, rate, d2_rate)):
            finite = np.isfinite(value).reshape(-1, s_mm.size).all(axis=0)
            if self._overflow[k] is None and not finite.all():
                i = int(np.argmin(finite))
                self._overflow[k] = (self.solved + i, float(s_mm[i]))

    def dyad(self, geometry: Geometry
             ) -> tuple[float | None, float | None, float | None, float | None, bool]:
        """d2 max and min (mm), mu_H max and min (deg), and the criterion, over the stations."""
        if not self.solved:
            return self.d2_max_mm, self.d2_min_mm, None, None, False
        dead_centre = self.d2_closed > self.solved
        return (self.d2_max_mm, self.d2_min_mm, self.mu_max_deg, self.mu_min_deg,
                not dead_centre and self.mu_within)


class ForceRange:
    """The smallest and largest recorded actuator force, each where it first occurs.

    ``low`` and ``high`` are (F in N, s in mm, log time in ns), None before a finite F;
    ``samples`` counts the finite ones.
    """

    def __init__(self) -> None:
        self.samples = 0
        self.low: tuple[float, float, int] | None = None
        self.high: tuple[float, float, int] | None = None

    def add(self, force_N: FloatArray, s_mm: FloatArray, log_time_ns: IntArray) -> None:
        """Rows in order after every row added before."""
        ok = np.flatnonzero(np.isfinite(force_N))
        if not ok.size:
            return
        self.samples += int(ok.size)
        f = force_N[ok]
        i, j = ok[int(np.argmin(f))], ok[int(np.argmax(f))]
        if self.low is None or force_N[i] < self.low[0]:
            self.low = (float(force_N[i]), float(s_mm[i]), int(log_time_ns[i]))
        if self.high is None or force_N[j] > self.high[0]:
            self.high = (float(force_N[j]), float(s_mm[j]), int(log_time_ns[j]))


def _model_force(geometry: Geometry, loads: Loads, s_mm: FloatArray, s_dot_mm_s: FloatArray,
                 s_ddot_mm_s2: FloatArray) -> FloatArray:
    """F (N) at stations that assemble; NaN where the model overflows (a dead centre)."""
    out = np.full(s_mm.size, np.nan)
    keep = np.arange(s_mm.size)
    while keep.size:
        try:
            out[keep] = solve_loads(geometry, loads, s_mm[keep], s_dot_mm_s[keep],
                                    s_ddot_mm_s2[keep]).actuator_force_N
            break
        except AssemblyError as exc:        # that station only: the others are solved
            keep = np.delete(keep, exc.station)
    return out


def _s_ddot_m_s2(rows: Rows, a_m: FloatArray) -> FloatArray:
    """s_ddot (m/s^2) of each joints row from B's recorded position, velocity, acceleration.

    s = |B - A| with A fixed, so s_ddot = u . a_B + (|v_B|^2 - (u . v_B)^2) / s, with
    u = (B - A) / s: the node's s_ddot, exactly as far as the recorded doubles carry it.
    """
    b = _B_COLUMNS
    d = rows['xy'][:, b] - a_m
    v, acc = rows['vxy'][:, b], rows['axy'][:, b]
    s = np.hypot(d[:, 0], d[:, 1])
    with np.errstate(invalid='ignore', divide='ignore'):
        u = d / s[:, None]
        along = np.sum(u * v, axis=1)
        result: FloatArray = (np.sum(u * acc, axis=1)
                              + (np.sum(v * v, axis=1) - along * along) / s)
    return result


def _low(current: float | None, value: float) -> float:
    return value if current is None else min(current, value)


def _high(current: float | None, value: float) -> float:
    return value if current is None else max(current, value)


def _model_xy(ok: npt.NDArray[np.bool_], solution: Solution | None) -> FloatArray:
    """x, y of every MOBILE_JOINTS joint in m at each row (NaN off the stations), (n, 18)."""
    out = np.full((ok.size, 2 * len(MOBILE_JOINTS)), np.nan)
    if solution is not None:
        xy = np.stack([solution.position[name] for name in MOBILE_JOINTS], axis=1)
        out[ok] = xy.reshape(xy.shape[0], -1) * M_PER_MM
    return out


def _distance(xy: FloatArray, table: Rows | None, index: IntArray) -> FloatArray:
    """Per joint, the distance of each row's positions from the model at a table's row."""
    if table is None:
        return np.full((xy.shape[0], len(MOBILE_JOINTS)), np.nan)
    model = np.where((index >= 0)[:, None], table['xy'][np.maximum(index, 0)], np.nan)
    diff = (xy - model).reshape(xy.shape[0], len(MOBILE_JOINTS), 2)
    return np.asarray(np.hypot(diff[:, :, 0], diff[:, :, 1]))


class AnalysisGear(Paired):
    """One gear's analysis against the model, fed in log-time order (module docstring).

    - actuator/length: the length stations (s_dot 0), remembered with the model's joint
      positions for the joints messages that pair with them.
    - joint_states: the state stations (s and s_dot of actuator_ab), each compared with the
      model at its own s and its actuator_ab with the latest length at or before it.
    - mechanism/joints: compared with the model at the stations of every pairing.
    - With ``loads``: each joint_states' recorded F (effort of actuator_ab) against the
      model at its s and s_dot and the s_ddot of its mechanism/joints partner (same stamp,
      read with its motion), :attr:`force_deviation`; the range of the recorded F,
      :attr:`forces`, with loads or without.
    """

    _shared = ('geometry', 'loads')

    def __init__(self, geometry: Geometry, loads: Loads | None = None) -> None:
        super().__init__()
        self.geometry = geometry
        self.loads = loads
        self.forces = ForceRange()
        self.force_deviation = Maxima((1,))
        self.by_lengths = Series()
        self.by_states = Series()
        self.states_with_s = False   # some joint_states has a finite actuator_ab position
        self.state_deviation = Maxima((len(JOINT_NAMES),))
        self.joints_deviation = Maxima((len(PAIRINGS), len(MOBILE_JOINTS)))

    def lengths(self, rows: Rows) -> Rows:
        """The length stations of a block; remembered with the model's joint positions."""
        s_m = rows['data'][:, 0]
        ok, solution = self.by_lengths.add(self.geometry, s_m * MM_PER_M, np.zeros_like(s_m))
        return Rows(rows.log_time_ns, {'data': rows['data'], 'xy': _model_xy(ok, solution)})

    def states(self, rows: Rows, length: IntArray) -> Rows:
        """The state stations of a block, and each state against the model and its input."""
        recorded = rows['position']
        s_m = recorded[:, 0]
        self.states_with_s = self.states_with_s or bool(np.any(np.isfinite(s_m)))
        ok, solution = self.by_states.add(self.geometry, s_m * MM_PER_M,
                                          rows['s_dot'][:, 0] * MM_PER_M)
        model = np.full(recorded.shape, np.nan)
        if solution is not None:
            model[ok] = joint_states_si(solution)[0]
        error = np.abs(np.remainder(recorded - model + math.pi, 2.0 * math.pi) - math.pi)
        paired = np.full(s_m.shape, np.nan)
        if self.recent_lengths is not None:
            paired = np.where(length >= 0, self.recent_lengths['data'][np.maximum(length, 0), 0],
                              np.nan)
        error[:, 0] = np.abs(s_m - paired)
        self.state_deviation.add(error, rows.log_time_ns)
        kept = {'xy': _model_xy(ok, solution)}
        effort = rows.columns.get('effort')
        if effort is not None:
            self.forces.add(effort[:, 0], s_m * MM_PER_M, rows.log_time_ns)
            if self.loads is not None:  # for the joints partner, which gives s_ddot
                kept.update(s_m=s_m, s_dot_m_s=rows['s_dot'][:, 0], effort_N=effort[:, 0])
        return Rows(rows.log_time_ns, kept)

    def joints(self, rows: Rows, length: IntArray, state: IntArray, partner: IntArray
               ) -> None:
        """Each joints row against the model at the stations of every pairing."""
        for start in range(0, len(rows), _BLOCK):
            part = slice(start, start + _BLOCK)
            xy = rows['xy'][part]
            by = {'p': (partner[part], _distance(xy, self.recent_states, partner[part])),
                  'l': (length[part], _distance(xy, self.recent_lengths, length[part])),
                  's': (state[part], _distance(xy, self.recent_states, state[part]))}
            out = np.full((xy.shape[0], len(PAIRINGS), len(MOBILE_JOINTS)), np.nan)
            for c, pairing in enumerate(PAIRINGS):
                d = out[:, c]
                for use, key in zip(reversed(pairing), 'slp', strict=True):  # last wins
                    if use:
                        found, distance = by[key]
                        d[:] = np.where((found >= 0)[:, None], distance, d)
            self.joints_deviation.add(out, rows.log_time_ns[part])
            self._forces(rows.take(part), partner[part])

    def _forces(self, rows: Rows, partner: IntArray) -> None:
        """The recorded F of each joints row's partner state against the model there."""
        table, loads = self.recent_states, self.loads
        if loads is None or table is None or 'effort_N' not in table.columns \
                or 'axy' not in rows.columns:
            return
        g = self.geometry
        found = partner >= 0
        at = np.maximum(partner, 0)
        s_mm = np.where(found, table['s_m'][at], np.nan) * MM_PER_M
        s_dot = np.where(found, table['s_dot_m_s'][at], np.nan) * MM_PER_M
        effort = np.where(found, table['effort_N'][at], np.nan)
        s_ddot = _s_ddot_m_s2(rows, np.asarray(g.A_mm, dtype=float) * M_PER_MM) * MM_PER_M
        valid = (np.isfinite(s_mm) & (s_mm > 0.0) & np.isfinite(s_dot) & np.isfinite(s_ddot)
                 & np.isfinite(effort))
        valid &= assembles(g, np.where(valid, s_mm, g.s0_mm))
        error = np.full(len(rows), np.nan)
        if np.any(valid):
            model = _model_force(g, loads, s_mm[valid], s_dot[valid], s_ddot[valid])
            error[valid] = np.abs(effort[valid] - model)
        self.force_deviation.add(error[:, None], rows.log_time_ns)

    def pairing(self) -> int:
        """The index in :data:`PAIRINGS` of what the recording turned out to hold."""
        by_state = self.by_states.solved > 0
        by_stamp = self.has_states and self.unique_stamps is not False and by_state
        if self.whole and self.recent_states is not None:
            stamps = self.recent_states['stamp_ns']
            by_stamp = by_stamp and np.unique(stamps).size == stamps.size
        return PAIRINGS.index((by_stamp, self.by_lengths.solved > 0, by_state))
