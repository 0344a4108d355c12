"""Cross-verification of the model against an external solver's export (Sections 2.3, 3.3).

A reference (:mod:`gear_kinematics.offline.reference`: a CSV export or a recording) is a table
of instants ``t_s`` and, for some joints P, positions, velocities and accelerations;
:func:`compare_reference` takes the decoded :class:`ReferenceTable` whatever its source.

The model is evaluated exactly at the reference instants under the constant-rate law of
Section 2.2 (s = s0 + rate t, s_dot = rate, s_ddot = 0), never interpolated, and each
quantity gets the four metrics of Eqs. (30)-(33) (see :func:`error_metrics`).

Two GIM export conventions are handled as Section 2.3 describes. A velocity column with any
negative value is a signed scalar along the path tangent: it is compared with the model
velocity projected on the tangent of the joint's circular path (every mobile joint turns
about C, H about G), with the one sign per joint that agrees with the reference, so the
comparison keeps the reversal of H instead of folding it; ``abs_velocity`` compares speeds on
both sides, as the paper does. And the velocity column may lag the others by a constant
number of samples, with a null first value: :func:`compare_reference` searches the offset
that minimises the velocity RMSE of joint B, as the paper does, and removes it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from gear_kinematics.errors import ReferenceDataError
from gear_kinematics.model.geometry import Geometry
from gear_kinematics.model.kinematics import FloatArray, Solution, solve
from gear_kinematics.model.topology import MOBILE_JOINTS
from gear_kinematics.offline.reference import (
    BoolArray,
    InstantsCheck,
    QUANTITIES,
    ReferenceSeries,
    ReferenceTable,
    TIME_TOLERANCE_S,
)

#: The unit and label of each compared quantity (:data:`QUANTITIES`, Table 3's order).
UNITS = {'x': 'mm', 'y': 'mm', 'v': 'mm/s', 'a': 'mm/s2'}
LABELS = {'x': 'position, X', 'y': 'position, Y', 'v': 'velocity', 'a': 'acceleration'}

#: The joints of Table 3, compared by default.
DEFAULT_JOINTS = ('B', 'H', 'F')
#: The joint whose velocity RMSE identifies the offset (Section 2.3: it varies monotonically).
OFFSET_JOINT = 'B'
#: Offsets searched by ``velocity_offset='auto'``: -OFFSET_SEARCH..OFFSET_SEARCH samples.
OFFSET_SEARCH = 3
#: Samples with |q_an| at or below this fraction of max |q_an| have no local error ε_i
#: (Eq. 32 is undefined at q_an = 0 and meaningless next to it); they still count in every
#: other metric. 1e-6 keeps the paper's ill-conditioned 15.96 % sample of H (|q_an| = 0.1 %
#: of the amplitude, Section 3.3) in the table.
LOCAL_FLOOR = 1e-6
#: JSON keys of one quantity, in order.
METRIC_KEYS = ('rmse', 'emax', 'max_local_pct', 'mean_norm_pct', 'max_norm_pct')
#: Fixed joint about which each mobile joint turns: its path is a circle about it.
PIVOT = {p: ('G' if p == 'H' else 'C') for p in MOBILE_JOINTS}


@dataclass(frozen=True)
class Metrics:
    """Eqs. (30)-(33) for one quantity of one joint, in the quantity's unit.

    ``max_local_pct`` and ``mean_local_pct`` are over the samples where the analytical value
    is above :data:`LOCAL_FLOOR` times the amplitude (``local_excluded`` counts the others);
    they and the normalised errors are None when no sample qualifies (an all-zero quantity).
    """

    samples: int                   # compared samples N
    rmse: float                    # Eq. (30)
    emax: float                    # Eq. (31)
    t_emax_s: float
    max_local_pct: float | None    # max of Eq. (32)
    mean_local_pct: float | None   # mean of Eq. (32): the mean column of Table 3
    t_max_local_s: float | None
    q_an_max_local: float | None   # the analytical value there
    local_excluded: int
    mean_norm_pct: float | None    # mean of Eq. (33)
    max_norm_pct: float | None     # max of Eq. (33)
    amplitude: float               # max |q_an| over the compared samples

    def json_dict(self) -> dict[str, float | None]:
        """Return the object of one quantity in ``compare --json``: :data:`METRIC_KEYS`."""
        return {key: getattr(self, key) for key in METRIC_KEYS}


@dataclass(frozen=True)
class QuantityComparison:
    """One compared quantity: the aligned series and their metrics.

    ``analytical`` and ``reference`` have shape (N,) over all reference instants ``t_s``, the
    reference already shifted by the velocity offset; only ``valid`` samples are compared.
    ``missing_t_s`` holds the instants of the reference's own empty, null or NaN cells (before
    any shift); the instants lost to the offset are the other invalid ones.
    """

    joint: str
    quantity: str
    t_s: FloatArray
    analytical: FloatArray
    reference: FloatArray
    valid: BoolArray
    missing_t_s: FloatArray
    metrics: Metrics

    @property
    def excluded(self) -> int:
        """Number of reference instants not compared (missing cells and offset losses)."""
        return int(np.count_nonzero(~self.valid))

    @property
    def unit(self) -> str:
        """Unit of the quantity."""
        return UNITS[self.quantity]


@dataclass(frozen=True)
class OffsetSearch:
    """The velocity-column offset and the RMSE it was chosen by (Section 2.3).

    Reference velocity row ``i + offset`` is compared with the model at instant ``i``: GIM's
    column, with its null first row, has offset 1.
    """

    offset: int
    auto: bool
    joint: str | None              # joint whose velocity RMSE decided (None: no velocity)
    rmse_before_mm_s: float | None  # at offset 0
    rmse_after_mm_s: float | None   # at the chosen offset
    rmse_by_offset_mm_s: Mapping[int, float]


@dataclass(frozen=True)
class Comparison:
    """The cross-verification of one reference (Table 3)."""

    source: str
    samples: int                   # reference instants
    t_s: FloatArray
    velocity_offset: OffsetSearch
    velocity_mode: Mapping[str, str]   # joint -> 'speed', 'abs' or 'tangent'
    velocity_sign: Mapping[str, float]  # joint -> sign of the tangent ('tangent' mode)
    quantities: tuple[QuantityComparison, ...]

    def get(self, joint: str, quantity: str) -> QuantityComparison | None:
        """Return the comparison of one quantity, or None if the reference lacks it."""
        for item in self.quantities:
            if item.joint == joint and item.quantity == quantity:
                return item
        return None

    @property
    def joints(self) -> tuple[str, ...]:
        """The compared joints, in order."""
        return tuple(dict.fromkeys(item.joint for item in self.quantities))

    def json_dict(self) -> dict[str, Any]:
        """Return the object ``compare --json`` prints."""
        out: dict[str, Any] = {'samples': self.samples,
                               'velocity_offset': self.velocity_offset.offset}
        for item in self.quantities:
            out.setdefault(item.joint, {})[item.quantity] = item.metrics.json_dict()
        return out


def error_metrics(analytical: npt.ArrayLike, reference: npt.ArrayLike,
                  t_s: npt.ArrayLike) -> Metrics:
    """Eqs. (30)-(33) of Section 2.3 over compared samples.

    Parameters
    ----------
    analytical, reference : array-like, shape (N,)
        q_an and q_num at the N compared samples, in one unit; all finite, N >= 1.
    t_s : array-like, shape (N,)
        The instants of the samples, in s (to report where the maxima are).

    Returns
    -------
    Metrics
        RMSE (Eq. 30), e_max (Eq. 31), the maximum and mean local error ε_i = 100 |e| / |q_an|
        (Eq. 32) over the samples with |q_an| > LOCAL_FLOOR max |q_an|, and the mean and
        maximum amplitude-normalised error 100 |e| / max |q_an| (Eq. 33).
    """
    q_an = np.asarray(analytical, dtype=float)
    q_num = np.asarray(reference, dtype=float)
    t = np.asarray(t_s, dtype=float)
    if q_an.shape != q_num.shape or q_an.shape != t.shape or q_an.ndim != 1 or not q_an.size:
        raise ValueError(f'expected three equal non-empty (N,) arrays, got {q_an.shape}, '
                         f'{q_num.shape}, {t.shape}')
    if not (np.all(np.isfinite(q_an)) and np.all(np.isfinite(q_num))):
        raise ValueError('error_metrics: every compared sample must be finite')
    err = np.abs(q_an - q_num)
    i_max = int(np.argmax(err))
    amplitude = float(np.max(np.abs(q_an)))
    local = np.abs(q_an) > LOCAL_FLOOR * amplitude
    max_local = mean_local = t_local = q_local = mean_norm = max_norm = None
    if np.any(local):
        eps = 100.0 * err[local] / np.abs(q_an[local])
        j = int(np.argmax(eps))
        max_local, mean_local = float(eps[j]), float(np.mean(eps))
        t_local, q_local = float(t[local][j]), float(q_an[local][j])
    if amplitude > 0.0:
        norm = 100.0 * err / amplitude
        mean_norm, max_norm = float(np.mean(norm)), float(np.max(norm))
    return Metrics(
        samples=int(q_an.size), rmse=float(np.sqrt(np.mean(err ** 2))), emax=float(err[i_max]),
        t_emax_s=float(t[i_max]), max_local_pct=max_local, mean_local_pct=mean_local,
        t_max_local_s=t_local, q_an_max_local=q_local,
        local_excluded=int(np.count_nonzero(~local)), mean_norm_pct=mean_norm,
        max_norm_pct=max_norm, amplitude=amplitude)


def tangential_velocity_mm_s(geometry: Geometry, solution: Solution, joint: str) -> FloatArray:
    """Velocity of ``joint`` along the counter-clockwise tangent of its circular path, mm/s.

    Every mobile joint turns about a fixed joint (H about G, the block joints about C), so
    its path tangent is defined everywhere, also where the velocity vanishes and reverses.
    Returns shape (N,).
    """
    centre = np.asarray(geometry.G_mm if PIVOT[joint] == 'G' else geometry.C_mm)
    arm = solution.position[joint] - centre
    vel = solution.velocity[joint]
    return np.asarray((arm[:, 0] * vel[:, 1] - arm[:, 1] * vel[:, 0])
                      / np.hypot(arm[:, 0], arm[:, 1]))


def shift_samples(series: ReferenceSeries, offset: int) -> ReferenceSeries:
    """Read the series ``offset`` rows later: row i of the result is row i + offset.

    Rows shifted in from beyond either end are missing.
    """
    n = series.values.shape[0]
    values = np.full(n, np.nan)
    valid = np.zeros(n, dtype=bool)
    if abs(offset) < n:
        dst = slice(0, n - offset) if offset >= 0 else slice(-offset, n)
        src = slice(offset, n) if offset >= 0 else slice(0, n + offset)
        values[dst] = series.values[src]
        valid[dst] = series.valid[src]
    return ReferenceSeries(values, valid)


def _velocity_mode(series: ReferenceSeries, abs_velocity: bool) -> str:
    if abs_velocity:
        return 'abs'
    return 'tangent' if np.any(series.values[series.valid] < 0.0) else 'speed'


def _analytical(geometry: Geometry, solution: Solution, joint: str, quantity: str,
                mode: str) -> FloatArray:
    if quantity in ('x', 'y'):
        return np.asarray(solution.position[joint][:, 'xy'.index(quantity)])
    if quantity == 'a':
        return np.asarray(np.hypot(*solution.acceleration[joint].T))
    if mode == 'tangent':
        return tangential_velocity_mm_s(geometry, solution, joint)
    return np.asarray(np.hypot(*solution.velocity[joint].T))


def _reference_values(series: ReferenceSeries, mode: str) -> ReferenceSeries:
    if mode == 'abs':
        return ReferenceSeries(np.abs(series.values), series.valid)
    return series


def _fit_sign(analytical: FloatArray, reference: ReferenceSeries) -> float:
    """Return the sign of the tangent that agrees with the reference (one per joint)."""
    ok = reference.valid
    return -1.0 if float(np.dot(analytical[ok], reference.values[ok])) < 0.0 else 1.0


def _velocity_rmse(analytical: FloatArray, reference: ReferenceSeries, mode: str,
                   offset: int) -> float | None:
    shifted = shift_samples(reference, offset)
    ok = shifted.valid
    if np.count_nonzero(ok) < 3:
        return None
    sign = _fit_sign(analytical, shifted) if mode == 'tangent' else 1.0
    return float(np.sqrt(np.mean((sign * analytical[ok] - shifted.values[ok]) ** 2)))


def check_instants(geometry: Geometry, t_s: FloatArray, source: str) -> None:
    """Raise unless ``t_s`` is finite, strictly increasing and inside the stroke [0, T]."""
    check = InstantsCheck(geometry.stroke_time_s)
    if t_s.ndim == 1:
        check.add(t_s)
    error = check.error(source)
    if error is not None:
        raise ReferenceDataError(error)


def compare_reference(geometry: Geometry, table: ReferenceTable, *,
                      joints: Sequence[str] | None = None, abs_velocity: bool = False,
                      velocity_offset: int | str = 'auto') -> Comparison:
    """Compare the model with a decoded reference (Section 2.3, Table 3).

    Parameters
    ----------
    geometry : Geometry
        The mechanism and its actuator law.
    table : ReferenceTable
        The reference, from a CSV file, a recording or built in memory.
    joints : sequence of str, optional
        Joints to compare; default those of Table 3 (B, H, F) that the reference has.
    abs_velocity : bool
        Compare |v| on both sides (the paper's choice) instead of keeping the sign of a signed
        tangential reference velocity.
    velocity_offset : int or 'auto'
        Row offset of the reference velocity columns; 'auto' picks the one in
        -OFFSET_SEARCH..OFFSET_SEARCH that minimises the velocity RMSE of joint B (or of the
        first compared joint with a velocity column, if B has none).

    Raises
    ------
    ReferenceDataError
        For instants outside the stroke or not increasing, an unknown joint, a joint the
        reference lacks, or an offset that leaves no velocity sample.
    """
    t_s = np.asarray(table.t_s, dtype=float)
    check_instants(geometry, t_s, table.source)
    t_s = np.clip(t_s, 0.0, geometry.stroke_time_s)
    chosen = _choose_joints(table, joints)
    solution = solve(geometry, geometry.s_at(t_s), geometry.rate_mm_s, 0.0)

    modes = {p: _velocity_mode(table.series[(p, 'v')], abs_velocity)
             for p in chosen if (p, 'v') in table.series}
    v_an = {p: _analytical(geometry, solution, p, 'v', mode) for p, mode in modes.items()}
    v_ref = {p: _reference_values(table.series[(p, 'v')], mode) for p, mode in modes.items()}
    search = _search_offset(v_an, v_ref, modes, velocity_offset)

    signs: dict[str, float] = {}
    items = []
    for p in chosen:
        for q in table.quantities(p):
            if q == 'v':
                ref = shift_samples(v_ref[p], search.offset)
                q_an = v_an[p]
                if modes[p] == 'tangent':
                    signs[p] = _fit_sign(q_an, ref)
                    q_an = signs[p] * q_an
            else:
                ref = table.series[(p, q)]
                q_an = _analytical(geometry, solution, p, q, '')
            raw = table.series[(p, q)]
            ok = ref.valid
            if not np.any(ok):
                raise ReferenceDataError(
                    f'{table.source}: {p} {LABELS[q]} has no sample to compare'
                    + (f' at velocity offset {search.offset}' if q == 'v' else ''))
            items.append(QuantityComparison(
                joint=p, quantity=q, t_s=t_s, analytical=q_an, reference=ref.values, valid=ok,
                missing_t_s=t_s[~raw.valid],
                metrics=error_metrics(q_an[ok], ref.values[ok], t_s[ok])))
    return Comparison(source=table.source, samples=int(t_s.size), t_s=t_s,
                      velocity_offset=search, velocity_mode=modes, velocity_sign=signs,
                      quantities=tuple(items))


def _choose_joints(table: ReferenceTable, joints: Sequence[str] | None) -> tuple[str, ...]:
    if joints is None:
        chosen = tuple(p for p in DEFAULT_JOINTS if p in table.joints)
        if not chosen:
            raise ReferenceDataError(
                f'{table.source}: no column for any of the joints {", ".join(DEFAULT_JOINTS)} '
                f'(expected e.g. B_x_mm, B_y_mm, B_v_mm_s, B_a_mm_s2)')
        return chosen
    if not joints:
        raise ReferenceDataError('no joint to compare')
    for p in joints:
        if p not in MOBILE_JOINTS:
            raise ReferenceDataError(
                f'unknown joint {p!r} (expected some of {", ".join(MOBILE_JOINTS)})')
        if p not in table.joints:
            raise ReferenceDataError(f'{table.source}: no column for joint {p} '
                                     f'(expected {p}_x_mm, {p}_y_mm, {p}_v_mm_s or {p}_a_mm_s2)')
    return tuple(dict.fromkeys(joints))


def _search_offset(v_an: Mapping[str, FloatArray], v_ref: Mapping[str, ReferenceSeries],
                   modes: Mapping[str, str], velocity_offset: int | str) -> OffsetSearch:
    auto = velocity_offset == 'auto'
    if not auto and (isinstance(velocity_offset, bool) or not isinstance(velocity_offset, int)):
        raise ReferenceDataError(f'velocity offset: expected auto or a whole number of samples, '
                                 f'got {velocity_offset!r}')
    if not v_an:
        return OffsetSearch(0 if auto else int(velocity_offset), auto, None, None, None, {})
    joint = OFFSET_JOINT if OFFSET_JOINT in v_an else next(iter(v_an))
    trials = range(-OFFSET_SEARCH, OFFSET_SEARCH + 1) if auto else sorted({0, velocity_offset})
    rmse = {}
    for k in trials:
        value = _velocity_rmse(v_an[joint], v_ref[joint], modes[joint], int(k))
        if value is not None:
            rmse[int(k)] = value
    if auto:
        if not rmse:
            raise ReferenceDataError(f'joint {joint}: too few velocity samples to find the '
                                     'velocity offset')
        # The smallest RMSE; on a tie the smallest shift, then the positive one (GIM's lag).
        offset = min(rmse, key=lambda k: (rmse[k], abs(k), -k))
    else:
        offset = int(velocity_offset)
    return OffsetSearch(offset, auto, joint, rmse.get(0), rmse.get(offset), rmse)


# -- Reading references ----------------------------------------------------------------------


__all__ = [
    'Comparison', 'DEFAULT_JOINTS', 'LABELS', 'LOCAL_FLOOR', 'METRIC_KEYS', 'Metrics',
    'OFFSET_SEARCH', 'OffsetSearch', 'PIVOT', 'QUANTITIES', 'QuantityComparison',
    'ReferenceSeries', 'ReferenceTable', 'TIME_TOLERANCE_S', 'UNITS', 'check_instants',
    'compare_reference', 'error_metrics', 'shift_samples', 'tangential_velocity_mm_s',
]
