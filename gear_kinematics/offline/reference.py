"""References for the cross-verification: tables of a solver's export or of a recording.

A reference is a table of instants ``t_s`` and, for some joints P, the columns ``P_x_mm``,
``P_y_mm``, ``P_v_mm_s`` (speed, or velocity signed along the path tangent as GIM exports it)
and ``P_a_mm_s2`` (acceleration magnitude). It comes from a CSV file
(:func:`read_reference_csv`) or from a recording of the node (:func:`read_reference_bag`);
:func:`gear_kinematics.offline.compare.compare_reference` takes the decoded
:class:`ReferenceTable` whatever its source.
"""

from __future__ import annotations

from collections.abc import Mapping
import csv
from dataclasses import dataclass
import math
import os
from pathlib import Path

import numpy as np
import numpy.typing as npt

from gear_kinematics.bag.reader import missing_files
from gear_kinematics.errors import ReferenceDataError
from gear_kinematics.model.geometry import Geometry
from gear_kinematics.model.kinematics import FloatArray
from gear_kinematics.model.topology import MOBILE_JOINTS
from gear_kinematics.offline.decode import (
    IntArray,
    MM_PER_M,
    TOPIC_JOINT_STATES,
    TOPIC_JOINTS,
    TOPIC_LENGTH,
)
from gear_kinematics.offline.ordering import Paired, Rows
from gear_kinematics.offline.recording import OnProgress, read_gear
from gear_kinematics.wire.si import NS_PER_S

BoolArray = npt.NDArray[np.bool_]

#: The compared quantities, in the order of Table 3, with their column suffix.
QUANTITIES = ('x', 'y', 'v', 'a')
_SUFFIX = {'x': 'x_mm', 'y': 'y_mm', 'v': 'v_mm_s', 'a': 'a_mm_s2'}
_COLUMN = {f'{p}_{_SUFFIX[q]}': (p, q) for p in MOBILE_JOINTS for q in QUANTITIES}
#: Text cells read as a missing value (GIM writes the null first velocity as an empty cell).
_MISSING_TEXT = frozenset({'', 'nan', 'null', 'none', 'na', 'n/a', '-'})
#: Reference instants may exceed the stroke [0, T] by this much (export rounding), in s.
TIME_TOLERANCE_S = 1e-6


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
    missing_files: tuple[str, ...] = ()  # of a recording read with partial

    @property
    def joints(self) -> tuple[str, ...]:
        """The joints with at least one column, in :data:`MOBILE_JOINTS` order."""
        present = {p for p, _ in self.series}
        return tuple(p for p in MOBILE_JOINTS if p in present)

    def quantities(self, joint: str) -> tuple[str, ...]:
        """Return the quantities of ``joint`` present, in :data:`QUANTITIES` order."""
        return tuple(q for q in QUANTITIES if (joint, q) in self.series)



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


class InstantsCheck:
    """Whether instants are finite, strictly increasing and inside the stroke [0, T].

    Fed block by block (:meth:`add`); :meth:`error` names the first fault of the first kind
    found (not finite, then not increasing, then outside), as over all the instants at once.
    """

    def __init__(self, stroke_time_s: float) -> None:
        self.end_s = stroke_time_s
        self.samples = 0
        self._last: float | None = None
        self._not_finite: int | None = None
        self._back: tuple[int, float, float] | None = None
        self._outside: tuple[int, float] | None = None

    @property
    def failed(self) -> bool:
        """Whether a fault was found."""
        return not (self._not_finite is None and self._back is None and self._outside is None)

    def add(self, t_s: FloatArray) -> None:
        """The next instants, in s."""
        if not t_s.size:
            return
        n = self.samples
        bad = np.flatnonzero(~np.isfinite(t_s))
        if self._not_finite is None and bad.size:
            self._not_finite = n + int(bad[0])
        run = t_s if self._last is None else np.concatenate([[self._last], t_s])
        base = n if self._last is None else n - 1
        back = np.flatnonzero(np.diff(run) <= 0.0)
        if self._back is None and back.size:
            i = int(back[0])
            self._back = (base + i, float(run[i]), float(run[i + 1]))
        out = np.flatnonzero((t_s < -TIME_TOLERANCE_S) | (t_s > self.end_s + TIME_TOLERANCE_S))
        if self._outside is None and out.size:
            self._outside = (n + int(out[0]), float(t_s[out[0]]))
        self.samples = n + int(t_s.size)
        self._last = float(t_s[-1])

    def error(self, source: str) -> str | None:
        """The one-line error of the instants, or None if they are fine."""
        if not self.samples:
            return f'{source}: no samples'
        if self._not_finite is not None:
            return f'{source}: t_s is missing or not finite at sample {self._not_finite}'
        if self._back is not None:
            i, before, after = self._back
            return (f'{source}: t_s is not strictly increasing: sample {i + 1} (t = {after:g} '
                    f's) follows t = {before:g} s')
        if self._outside is not None:
            i, t = self._outside
            return (f'{source}: t = {t:g} s at sample {i} is outside the stroke '
                    f'[0, {self.end_s:g}] s')
        return None


class _Table:
    """One way a recording's reference may turn out: its kept joints rows as they come.

    ``by_rate``: only the joints messages solved at the config rate (the recording has
    joint_states with velocities), else all; ``by_length``: instants from the latest length
    at or before each message, first stroke only (the recording has actuator/length), else
    from the header stamps.
    """

    def __init__(self, by_rate: bool, by_length: bool, geometry: Geometry) -> None:
        self.by_rate, self.by_length = by_rate, by_length
        self.kept = 0                         # messages through the rate test
        self.reach = -math.inf                # the first stroke's furthest length so far
        self.first_stamp: int | None = None
        self.check = InstantsCheck(geometry.stroke_time_s)
        self.t_s: list[FloatArray] = []
        self.values: list[FloatArray] = []    # (n, joints, quantities)

    def add(self, geometry: Geometry, joints: Rows, keep: BoolArray, s_mm: FloatArray) -> None:
        """Rows of ``joints`` through the rate test (``keep``), with their lengths' s."""
        rows = np.flatnonzero(keep)
        self.kept += int(rows.size)
        if self.by_length:
            s = s_mm[rows]                          # NaN: no length at or before
            v = math.copysign(1.0, geometry.rate_mm_s) * s
            before = np.fmax.accumulate(np.concatenate([[self.reach], v]))
            on = v > before[:-1]                    # beyond every earlier one
            self.reach = float(before[-1])
            rows = rows[on]
            t_s = (s[on] - geometry.s0_mm) / geometry.rate_mm_s
        else:
            stamps = joints.stamp_ns[rows]
            if self.first_stamp is None and stamps.size:
                self.first_stamp = int(stamps[0])
            t_s = (stamps - (self.first_stamp or 0)) / NS_PER_S
        self.check.add(np.asarray(t_s, dtype=float))
        if rows.size and not self.check.failed:  # else the comparison will be refused
            self.t_s.append(np.asarray(t_s, dtype=float))
            self.values.append(_values(joints.take(rows)))


def _values(joints: Rows) -> FloatArray:
    """x, y (mm), |v| (mm/s) and |a| (mm/s^2) of each mobile joint, shape (n, 9, 4)."""
    out = np.empty((len(joints), len(MOBILE_JOINTS), len(QUANTITIES)))
    xy, vxy, axy = joints['xy'], joints['vxy'], joints['axy']
    for j in range(len(MOBILE_JOINTS)):
        out[:, j, 0] = xy[:, 2 * j] * MM_PER_M
        out[:, j, 1] = xy[:, 2 * j + 1] * MM_PER_M
        out[:, j, 2] = _magnitude(vxy, j) * MM_PER_M
        out[:, j, 3] = _magnitude(axy, j) * MM_PER_M
    return out


class ReferenceGear(Paired):
    """A recording's reference, built from its rows in log-time order.

    See :func:`read_reference_bag`: the kept joints rows of each way the reference may turn
    out (:class:`_Table`), until the recording has said which.
    """

    strict_stamps = True
    _shared = ('geometry',)

    def __init__(self, geometry: Geometry) -> None:
        super().__init__()
        self.geometry = geometry
        self.rated = False   # some joint_states has a finite actuator_ab velocity
        self.tables = {(r, s): _Table(r, s, geometry) for r in (True, False)
                       for s in (True, False)}

    def lengths(self, rows: Rows) -> Rows:
        """Remember the lengths."""
        return Rows(rows.log_time_ns, {'data': rows['data']})

    def states(self, rows: Rows, length: IntArray) -> Rows:
        """Remember each state's s_dot."""
        s_dot = rows['s_dot']
        self.rated = self.rated or bool(np.any(np.isfinite(s_dot[:, 0])))
        return Rows(rows.log_time_ns, {'s_dot': s_dot})

    def joints(self, rows: Rows, length: IntArray, state: IntArray, partner: IntArray
               ) -> None:
        """Add the joints rows to each table the recording may still turn out to need."""
        self.tables = {k: t for k, t in self.tables.items()
                       if (not self.rated or t.by_rate)
                       and (not self.has_lengths or t.by_length)}
        rate_m_s = self.geometry.rate_mm_s / MM_PER_M
        s_dot = np.full(len(rows), np.nan)
        if self.recent_states is not None:
            s_dot = np.where(partner >= 0, self.recent_states['s_dot'][np.maximum(partner, 0), 0],
                             np.nan)
        at_rate = np.abs(s_dot - rate_m_s) <= 1e-9 * abs(rate_m_s)
        s_mm = np.full(len(rows), np.nan)
        if self.recent_lengths is not None:
            s_mm = np.where(length >= 0, self.recent_lengths['data'][np.maximum(length, 0), 0]
                            * MM_PER_M, np.nan)
        for table in self.tables.values():
            table.add(self.geometry, rows,
                      at_rate if table.by_rate else np.ones(len(rows), dtype=bool), s_mm)


def read_reference_bag(path: str | os.PathLike[str], geometry: Geometry, *,
                       namespace: str | None = None, partial: bool = False,
                       on_progress: OnProgress | None = None) -> ReferenceTable:
    """Decode a recording of the node into a reference table, in one pass.

    Reads ``mechanism/joints`` (trajectory_msgs/MultiDOFJointTrajectory: joint_names and
    points[0] translations in m, linear velocities in m/s, linear accelerations in m/s^2) and
    ``actuator/length`` (std_msgs/Float64, m) through
    :func:`gear_kinematics.offline.recording.read_gear` (the same reader as ``analyze``).
    Each joints message is paired with the latest actuator length logged at or before it (log
    times in integer ns), and its instant is the one of the constant-rate law at that length,
    t = (s - s0) / rate, so the model is evaluated at the length the node solved. Without an
    ``actuator/length`` topic the instants are the header stamps from the first message.
    Velocities and accelerations become the magnitudes |v| and |a| in mm/s and mm/s^2; joints
    absent from a message, or empty velocity / acceleration arrays, are missing.

    Only the first stroke at the law's rate is compared: where the recording has
    ``joint_states``, a joints message is kept only if the s_dot solved with it (velocity of
    ``actuator_ab``, same header stamp in ns) is the config's rate, and only while s keeps
    growing. The node's own recordings hold at the stroke ends and may loop back; those
    samples are not on the paper's law, so they are left out, not compared: what is kept
    is one stroke, whatever the recording's length.
    ``namespace`` chooses the gear of a recording that holds several; ``partial`` and
    ``on_progress`` are :func:`~gear_kinematics.offline.recording.read_gear`'s.

    Raises
    ------
    ReferenceDataError
        When the recording holds no ``mechanism/joints`` message, or none on the law, or its
        instants are not increasing or leave the stroke (compare's check, made here as the
        instants come, so that a long recording off the law is not held to be refused).
    BagError, AnalysisError
        When the recording cannot be read or decoded.
    """
    source = Path(path)
    _, gear = read_gear(source, lambda: ReferenceGear(geometry),
                        topics=(TOPIC_LENGTH, TOPIC_JOINT_STATES, TOPIC_JOINTS), motion=True,
                        namespace=namespace, partial=partial, on_progress=on_progress)
    missing = tuple(missing_files(source)) if partial else ()
    if not gear.has_joints:
        raise ReferenceDataError(f'{source}: no message on {TOPIC_JOINTS}')
    table = gear.tables[(gear.rated, gear.has_lengths)]
    if table.by_rate and not table.kept:
        raise ReferenceDataError(f'{source}: no {TOPIC_JOINTS} message solved at the '
                                 f'config rate {geometry.rate_mm_s:g} mm/s')
    if table.by_length and not table.check.samples:
        raise ReferenceDataError(f'{source}: every {TOPIC_JOINTS} message precedes the '
                                 f'first {TOPIC_LENGTH} message')
    error = table.check.error(str(source))
    if error is not None:
        raise ReferenceDataError(error)
    t_s = np.concatenate(table.t_s)
    values = np.concatenate(table.values)
    series = {}
    for j, name in enumerate(MOBILE_JOINTS):
        for k, q in enumerate(QUANTITIES):
            column = np.asarray(values[:, j, k], dtype=float)
            finite = np.isfinite(column)
            if np.any(finite):
                series[(name, q)] = ReferenceSeries(column, finite)
    return ReferenceTable(str(source), t_s, series, missing)


def _magnitude(xy: FloatArray, joint: int) -> FloatArray:
    """|(x, y)| of one joint's columns, by math.hypot (correctly rounded) on each row."""
    return np.array([math.hypot(x, y) for x, y in xy[:, 2 * joint:2 * joint + 2].tolist()],
                    dtype=float)


def read_reference(path: str | os.PathLike[str], geometry: Geometry, *,
                   namespace: str | None = None, partial: bool = False,
                   on_progress: OnProgress | None = None) -> ReferenceTable:
    """Read a reference CSV, rosbag2 directory or .mcap file (of the gear ``namespace``).

    ``partial`` and ``on_progress`` apply to a recording (:func:`read_reference_bag`).
    """
    if is_recording(path):
        return read_reference_bag(path, geometry, namespace=namespace, partial=partial,
                                  on_progress=on_progress)
    return read_reference_csv(path)
