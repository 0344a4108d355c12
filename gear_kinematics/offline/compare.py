"""Cross-verification of the model against an external solver's export (Sections 2.3, 3.3).

A reference is a table of instants ``t_s`` and, for some joints P, the columns ``P_x_mm``,
``P_y_mm``, ``P_v_mm_s`` (speed, or velocity signed along the path tangent as GIM exports it)
and ``P_a_mm_s2`` (acceleration magnitude). It comes from a CSV file
(:func:`read_reference_csv`) or from a recording of the node (:func:`read_reference_bag`);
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

import argparse
from collections.abc import Mapping, Sequence
import csv
from dataclasses import dataclass
import json
import math
import os
from pathlib import Path
import sys
from typing import Any

import numpy as np
import numpy.typing as npt

from gear_kinematics.errors import GearKinematicsError
from gear_kinematics.model.config import load_geometry
from gear_kinematics.model.geometry import Geometry
from gear_kinematics.model.kinematics import Solution, solve
from gear_kinematics.model.topology import MOBILE_JOINTS
from gear_kinematics.wire import topics

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

#: The compared quantities, in the order of Table 3, with their column suffix and unit.
QUANTITIES = ('x', 'y', 'v', 'a')
UNITS = {'x': 'mm', 'y': 'mm', 'v': 'mm/s', 'a': 'mm/s2'}
LABELS = {'x': 'position, X', 'y': 'position, Y', 'v': 'velocity', 'a': 'acceleration'}
_SUFFIX = {'x': 'x_mm', 'y': 'y_mm', 'v': 'v_mm_s', 'a': 'a_mm_s2'}
_COLUMN = {f'{p}_{_SUFFIX[q]}': (p, q) for p in MOBILE_JOINTS for q in QUANTITIES}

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
#: Reference instants may exceed the stroke [0, T] by this much (export rounding), in s.
TIME_TOLERANCE_S = 1e-6
#: JSON keys of one quantity, in order.
METRIC_KEYS = ('rmse', 'emax', 'max_local_pct', 'mean_norm_pct', 'max_norm_pct')
#: Text cells read as a missing value (GIM writes the null first velocity as an empty cell).
_MISSING_TEXT = frozenset({'', 'nan', 'null', 'none', 'na', 'n/a', '-'})
# Fixed joint about which each mobile joint turns: its path is a circle about it.
_PIVOT = {p: ('G' if p == 'H' else 'C') for p in MOBILE_JOINTS}
_MM_PER_M = 1000.0
_JOINTS_TOPIC = topics.JOINTS
_LENGTH_TOPIC = topics.INPUT


class ReferenceDataError(GearKinematicsError):
    """A reference table, file or comparison option that cannot be used."""


@dataclass(frozen=True)
class ReferenceSeries:
    """One reference column: values (unit of the quantity) and where they exist.

    ``values[~valid]`` is NaN and never reaches a metric: every metric selects ``valid``.
    """

    values: FloatArray  # shape (N,)
    valid: BoolArray    # shape (N,)

    @property
    def missing(self) -> int:
        """Number of missing (empty, null or NaN) cells."""
        return int(np.count_nonzero(~self.valid))


@dataclass(frozen=True)
class ReferenceTable:
    """A decoded reference: instants (s) and, per (joint, quantity), one column."""

    source: str
    t_s: FloatArray  # shape (N,), strictly increasing
    series: Mapping[tuple[str, str], ReferenceSeries]

    @property
    def joints(self) -> tuple[str, ...]:
        """The joints with at least one column, in :data:`MOBILE_JOINTS` order."""
        present = {p for p, _ in self.series}
        return tuple(p for p in MOBILE_JOINTS if p in present)

    def quantities(self, joint: str) -> tuple[str, ...]:
        """Return the quantities of ``joint`` present, in :data:`QUANTITIES` order."""
        return tuple(q for q in QUANTITIES if (joint, q) in self.series)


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
    centre = np.asarray(geometry.G_mm if _PIVOT[joint] == 'G' else geometry.C_mm)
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
    if t_s.ndim != 1 or t_s.size == 0:
        raise ReferenceDataError(f'{source}: no samples')
    bad = np.flatnonzero(~np.isfinite(t_s))
    if bad.size:
        raise ReferenceDataError(f'{source}: t_s is missing or not finite at sample {bad[0]}')
    back = np.flatnonzero(np.diff(t_s) <= 0.0)
    if back.size:
        i = int(back[0])
        raise ReferenceDataError(
            f'{source}: t_s is not strictly increasing: sample {i + 1} (t = {t_s[i + 1]:g} s) '
            f'follows t = {t_s[i]:g} s')
    end = geometry.stroke_time_s
    out = np.flatnonzero((t_s < -TIME_TOLERANCE_S) | (t_s > end + TIME_TOLERANCE_S))
    if out.size:
        i = int(out[0])
        raise ReferenceDataError(
            f'{source}: t = {t_s[i]:g} s at sample {i} is outside the stroke [0, {end:g}] s')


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

def _cell_value(text: str, where: str) -> float:
    cell = text.strip()
    if cell.lower() in _MISSING_TEXT:
        return math.nan
    try:
        return float(cell)
    except ValueError:
        raise ReferenceDataError(f'{where}: expected a number, got {cell!r}') from None


def read_reference_csv(path: str | os.PathLike[str]) -> ReferenceTable:
    """Read a reference CSV: a header with ``t_s`` and any of the ``P_x_mm``-style columns.

    Empty, ``nan`` or ``null`` cells are missing values (GIM's null first velocity); other
    columns (e.g. GIM's extra exports) are ignored. Rows may not be ragged.

    Raises
    ------
    ReferenceDataError
        When the file cannot be read, has no ``t_s`` column or no joint column, or a cell
        holds text that is not a number.
    """
    file = Path(path)
    try:
        with file.open(encoding='utf-8-sig', newline='') as stream:
            rows = list(csv.reader(stream))
    except (OSError, UnicodeDecodeError) as exc:
        raise ReferenceDataError(f'{file}: cannot read: {getattr(exc, "strerror", None) or exc}'
                                 ) from None
    except csv.Error as exc:
        raise ReferenceDataError(f'{file}: malformed CSV: {exc}') from None
    rows = [row for row in rows if any(cell.strip() for cell in row)]
    if not rows:
        raise ReferenceDataError(f'{file}: empty file')
    header = [name.strip() for name in rows[0]]
    if 't_s' not in header:
        raise ReferenceDataError(f'{file}: no t_s column (header: {",".join(header)[:80]})')
    for name in set(header):
        if header.count(name) > 1:
            raise ReferenceDataError(f'{file}: column {name!r} appears twice')
    wanted = {i: name for i, name in enumerate(header) if name == 't_s' or name in _COLUMN}
    if len(wanted) == 1:
        raise ReferenceDataError(f'{file}: no joint column (expected e.g. B_x_mm, B_v_mm_s)')
    data = np.empty((len(rows) - 1, len(header)))
    for r, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            raise ReferenceDataError(f'{file}: line {r}: {len(row)} cells, the header has '
                                     f'{len(header)}')
        for i, name in wanted.items():
            data[r - 2, i] = _cell_value(row[i], f'{file}: line {r}, column {name}')
    if data.shape[0] == 0:
        raise ReferenceDataError(f'{file}: no data rows')
    t_i = header.index('t_s')
    t_s = data[:, t_i]
    missing_t = np.flatnonzero(np.isnan(t_s))
    if missing_t.size:
        raise ReferenceDataError(f'{file}: line {missing_t[0] + 2}: t_s is missing')
    series = {}
    for i, name in wanted.items():
        if name != 't_s':
            values = data[:, i].copy()
            series[_COLUMN[name]] = ReferenceSeries(values, np.isfinite(values))
    return ReferenceTable(str(file), t_s, series)


def is_recording(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` names a recording (a rosbag2 directory or an .mcap file)."""
    file = Path(path)
    return file.is_dir() or file.suffix.lower() == '.mcap'


def _bag_files(path: Path) -> list[Path]:
    if path.is_file():
        return [path]
    if not path.is_dir():
        raise ReferenceDataError(f'{path}: cannot read: No such file or directory')
    files = sorted(path.glob('*.mcap'))
    if not files:
        storage = ' (sqlite3 bags are not supported: record with --storage mcap)' \
            if any(path.glob('*.db3')) else ''
        raise ReferenceDataError(f'{path}: no .mcap file in the recording{storage}')
    return files


def read_reference_bag(path: str | os.PathLike[str], geometry: Geometry) -> ReferenceTable:
    """Decode a recording of the node into a reference table.

    Reads ``mechanism/joints`` (trajectory_msgs/MultiDOFJointTrajectory: joint_names and
    points[0] translations in m, linear velocities in m/s, linear accelerations in m/s^2) and
    ``actuator/length`` (std_msgs/Float64, m). Each joints message is paired with the latest
    actuator length logged at or before it, and its instant is the one of the constant-rate
    law at that length, t = (s - s0) / rate, so the model is evaluated at the length the node
    solved. Without an ``actuator/length`` topic the instants are the header stamps from the
    first message. Velocities and accelerations become the magnitudes |v| and |a| in mm/s and
    mm/s^2; joints absent from a message, or empty velocity / acceleration arrays, are missing.

    Only the first stroke at the law's rate is compared: where the recording has
    ``joint_states``, a joints message is kept only if the s_dot solved with it (velocity of
    ``actuator_ab``, same header stamp) is the config's rate, and only while s keeps growing.
    The node's own recordings hold at the stroke ends and may loop back; those samples are
    not on the paper's law, so they are left out, not compared.

    Raises
    ------
    ReferenceDataError
        When the recording cannot be read or holds no ``mechanism/joints`` message.
    """
    from mcap.exceptions import McapError
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    source = Path(path)
    lengths: list[tuple[int, float]] = []
    joints: list[tuple[int, float, Any]] = []
    s_dot_m_s: dict[float, float] = {}
    try:
        for file in _bag_files(source):
            with file.open('rb') as stream:
                reader = make_reader(stream, decoder_factories=[DecoderFactory()])
                for _, channel, message, msg in reader.iter_decoded_messages(
                        topics=topics.both_spellings(_JOINTS_TOPIC, _LENGTH_TOPIC,
                                                     topics.JOINT_STATES),
                        log_time_order=True):
                    if topics.same_topic(channel.topic, _LENGTH_TOPIC):
                        lengths.append((message.log_time, float(msg.data)))
                    elif topics.same_topic(channel.topic, topics.JOINT_STATES):
                        if len(msg.velocity):
                            stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
                            s_dot_m_s[stamp] = float(msg.velocity[0])
                    else:
                        stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
                        joints.append((message.log_time, stamp, msg))
    except ReferenceDataError:
        raise
    except (OSError, McapError, ValueError, KeyError, AttributeError) as exc:
        raise ReferenceDataError(f'{source}: cannot decode the recording: {exc}') from None
    if not joints:
        raise ReferenceDataError(f'{source}: no message on {_JOINTS_TOPIC}')
    if s_dot_m_s:
        rate_m_s = geometry.rate_mm_s / _MM_PER_M
        on_law = [j for j in joints
                  if abs(s_dot_m_s.get(j[1], math.nan) - rate_m_s) <= 1e-9 * abs(rate_m_s)]
        if not on_law:
            raise ReferenceDataError(f'{source}: no {_JOINTS_TOPIC} message solved at the '
                                     f'config rate {geometry.rate_mm_s:g} mm/s')
        joints = on_law
    return table_from_messages(str(source), geometry, joints, lengths)


def table_from_messages(source: str, geometry: Geometry, joints: Sequence[tuple[int, float, Any]],
                        lengths: Sequence[tuple[int, float]]) -> ReferenceTable:
    """Build a reference table from decoded messages (see :func:`read_reference_bag`).

    Parameters
    ----------
    joints : sequence of (log_time_ns, stamp_s, MultiDOFJointTrajectory)
        The ``mechanism/joints`` messages, in log-time order.
    lengths : sequence of (log_time_ns, length_m)
        The ``actuator/length`` messages, in log-time order.
    """
    if lengths:
        times = np.array([t for t, _ in lengths])
        index = np.searchsorted(times, [t for t, _, _ in joints], side='right') - 1
        keep = index >= 0                       # joints solved before any length are dropped
        s_mm = np.full(len(joints), np.nan)
        s_mm[keep] = np.array([lengths[i][1] for i in index[keep]]) * _MM_PER_M
        # The first stroke only: each kept length beyond every earlier one (holds, returns
        # and later cycles would make the law's instants repeat).
        direction = math.copysign(1.0, geometry.rate_mm_s)
        reach = -math.inf
        for i in np.flatnonzero(keep):
            if direction * s_mm[i] > reach:
                reach = direction * s_mm[i]
            else:
                keep[i] = False
        t_s = (s_mm[keep] - geometry.s0_mm) / geometry.rate_mm_s
        msgs = [m for (_, _, m), k in zip(joints, keep, strict=True) if k]
        if not msgs:
            raise ReferenceDataError(f'{source}: every {_JOINTS_TOPIC} message precedes the '
                                     f'first {_LENGTH_TOPIC} message')
    else:
        stamps = np.array([stamp for _, stamp, _ in joints])
        t_s = stamps - stamps[0]
        msgs = [m for _, _, m in joints]
    n = len(msgs)
    cols = {(p, q): np.full(n, np.nan) for p in MOBILE_JOINTS for q in QUANTITIES}
    seen: set[str] = set()
    for i, msg in enumerate(msgs):
        if not msg.points:
            continue
        point = msg.points[0]
        for j, name in enumerate(msg.joint_names):
            if name not in MOBILE_JOINTS:
                continue
            seen.add(name)
            if j < len(point.transforms):
                tr = point.transforms[j].translation
                cols[(name, 'x')][i] = tr.x * _MM_PER_M
                cols[(name, 'y')][i] = tr.y * _MM_PER_M
            if j < len(point.velocities):
                lin = point.velocities[j].linear
                cols[(name, 'v')][i] = math.hypot(lin.x, lin.y) * _MM_PER_M
            if j < len(point.accelerations):
                lin = point.accelerations[j].linear
                cols[(name, 'a')][i] = math.hypot(lin.x, lin.y) * _MM_PER_M
    series = {key: ReferenceSeries(values, np.isfinite(values))
              for key, values in cols.items() if key[0] in seen and np.any(np.isfinite(values))}
    return ReferenceTable(source, t_s, series)


def read_reference(path: str | os.PathLike[str], geometry: Geometry) -> ReferenceTable:
    """Read a reference CSV, rosbag2 directory or .mcap file."""
    if is_recording(path):
        return read_reference_bag(path, geometry)
    return read_reference_csv(path)


# -- Report ----------------------------------------------------------------------------------

def _fmt(value: float | None, digits: int) -> str:
    return '-' if value is None else f'{value:.{digits}f}'


def _excluded_note(name: str, item: QuantityComparison, offset: int) -> str:
    gone = item.missing_t_s
    where = ', '.join(f'{t:.3f}' for t in gone[:3]) + (', ...' if gone.size > 3 else '')
    text = f'{name}: {item.excluded} of {item.t_s.size} instants not compared'
    parts = []
    if gone.size:
        parts.append(f'{gone.size} empty/null/NaN reference cell(s) at t = {where} s')
    if item.quantity == 'v' and offset:
        parts.append(f'velocity offset {offset}')
    return text + (f' ({"; ".join(parts)})' if parts else '')


def format_comparison(comparison: Comparison) -> str:
    """Return the readable report: a table in the style of Table 3, then notes."""
    c = comparison
    lines = [f'Cross-verification against {c.source} (Section 2.3, Table 3): {c.samples} '
             f'reference instants, t = {c.t_s[0]:.3f}-{c.t_s[-1]:.3f} s']
    search = c.velocity_offset
    if search.joint is not None:
        how = f'auto, by the velocity RMSE of joint {search.joint}' if search.auto else 'given'
        line = f'Velocity column offset: {search.offset} sample(s) ({how})'
        before, after = search.rmse_before_mm_s, search.rmse_after_mm_s
        if search.offset != 0 and before is not None and after is not None:
            factor = f', factor {before / after:.1f}' if after > 0.0 else ''
            line += (f'; RMSE of {search.joint} velocity {before:.3f} -> {after:.3f} mm/s'
                     f'{factor}')
        lines.append(line)
    header = (f'{"Joint":<6}{"Quantity":<15}{"Unit":<7}{"N":>5}{"RMSE":>10}{"e_max":>10}'
              f'{"max eps_i %":>13}{"mean eps_i %":>14}{"mean eps~ %":>13}{"max eps~ %":>12}')
    lines += ['', header, '-' * len(header)]
    notes = []
    for item in c.quantities:
        m = item.metrics
        lines.append(
            f'{item.joint:<6}{LABELS[item.quantity]:<15}{item.unit:<7}{m.samples:>5}'
            f'{m.rmse:>10.3f}{m.emax:>10.3f}{_fmt(m.max_local_pct, 2):>13}'
            f'{_fmt(m.mean_local_pct, 3):>14}{_fmt(m.mean_norm_pct, 3):>13}'
            f'{_fmt(m.max_norm_pct, 2):>12}')
        name = f'{item.joint} {LABELS[item.quantity]}'
        if item.excluded:
            notes.append(_excluded_note(name, item, c.velocity_offset.offset))
        if m.max_local_pct is not None and m.max_norm_pct is not None \
                and m.q_an_max_local is not None and m.max_local_pct > 10.0 * m.max_norm_pct:
            notes.append(f'{name}: max eps_i {m.max_local_pct:.2f} % at t = '
                         f'{m.t_max_local_s:.3f} s, where |q_an| = {abs(m.q_an_max_local):.3g} '
                         f'{item.unit} is {100 * abs(m.q_an_max_local) / m.amplitude:.2g} % of '
                         'the amplitude: Eq. 32 is ill-conditioned near zero (Section 3.3)')
        if m.local_excluded:
            notes.append(f'{name}: {m.local_excluded} sample(s) with |q_an| <= {LOCAL_FLOOR:g} '
                         'x amplitude have no local error eps_i')
    for joint, mode in c.velocity_mode.items():
        if mode == 'tangent':
            notes.append(f'{joint} velocity: the reference is signed; compared with the model '
                         f'velocity along the tangent of its path about {_PIVOT[joint]} '
                         f'(sign {c.velocity_sign.get(joint, 1.0):+.0f})')
        elif mode == 'abs':
            notes.append(f'{joint} velocity: |v| compared on both sides (--abs-velocity)')
    lines += ['', 'eps_i: local error, Eq. 32 (max and mean); eps~: normalised by the amplitude '
              'max |q_an|, Eq. 33']
    lines += [f'note: {note}' for note in notes]
    return '\n'.join(lines)


# -- Command line ----------------------------------------------------------------------------

def parse_joints(text: str) -> tuple[str, ...]:
    """Parse ``--joints B,H,F``."""
    names = tuple(name.strip() for name in text.split(',') if name.strip())
    if not names:
        raise ReferenceDataError(f'--joints: expected joint names such as B,H,F, got {text!r}')
    for name in names:
        if name not in MOBILE_JOINTS:
            raise ReferenceDataError(f'--joints: unknown joint {name!r} '
                                     f'(expected some of {",".join(MOBILE_JOINTS)})')
    return names


def parse_velocity_offset(text: str) -> int | str:
    """Parse ``--velocity-offset auto|N``."""
    if text.strip().lower() == 'auto':
        return 'auto'
    try:
        return int(text)
    except ValueError:
        raise ReferenceDataError(f'--velocity-offset: expected auto or a whole number of '
                                 f'samples, got {text!r}') from None


def cmd_compare(args: argparse.Namespace) -> int:
    """Run ``gear-kinematics compare``."""
    joints = parse_joints(args.joints) if args.joints is not None else None
    offset = parse_velocity_offset(args.velocity_offset)
    geometry = load_geometry(args.config)
    table = read_reference(args.reference, geometry)
    comparison = compare_reference(geometry, table, joints=joints,
                                   abs_velocity=args.abs_velocity, velocity_offset=offset)
    if args.json:
        print(json.dumps(comparison.json_dict()))
        for item in comparison.quantities:
            if item.excluded:
                name = f'{item.joint} {LABELS[item.quantity]}'
                print(f'note: {_excluded_note(name, item, comparison.velocity_offset.offset)}',
                      file=sys.stderr)
    else:
        print(format_comparison(comparison))
    return 0


def add_compare_parser(sub: Any, config_help: str) -> None:
    """Register ``compare`` on the subparsers of :func:`gear_kinematics.cli.main.build_parser`."""
    parser = sub.add_parser(
        'compare', help='cross-verify against an external solver (Section 3.3, Table 3)',
        description='Compare the model, evaluated at the reference instants, with a reference '
        'CSV (t_s and P_x_mm, P_y_mm, P_v_mm_s, P_a_mm_s2 columns) or a recording: RMSE, e_max '
        'and the local and amplitude-normalised errors of Eqs. 30-33.')
    parser.add_argument('--reference', metavar='F.csv', required=True,
                        help='reference CSV, rosbag2 directory or .mcap file')
    parser.add_argument('--config', metavar='F', help=config_help)
    parser.add_argument('--joints', metavar='B,H,F',
                        help='joints to compare (default: B, H and F, those the reference has)')
    parser.add_argument('--abs-velocity', action='store_true',
                        help='compare speeds |v| on both sides, as the paper does with GIM')
    parser.add_argument('--velocity-offset', metavar='auto|N', default='auto',
                        help='row offset of the reference velocity columns; auto (default) '
                        f'finds it in -{OFFSET_SEARCH}..{OFFSET_SEARCH} by the RMSE of joint B')
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    parser.set_defaults(func=cmd_compare)
