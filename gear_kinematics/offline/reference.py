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

from gear_kinematics.errors import ReferenceDataError
from gear_kinematics.model.geometry import Geometry
from gear_kinematics.model.kinematics import FloatArray
from gear_kinematics.model.topology import MOBILE_JOINTS
from gear_kinematics.offline.recording import (
    MM_PER_M,
    read_recording,
    TOPIC_JOINT_STATES,
    TOPIC_JOINTS,
    TOPIC_LENGTH,
    TopicSeries,
)
from gear_kinematics.wire.si import NS_PER_S

BoolArray = npt.NDArray[np.bool_]

#: The compared quantities, in the order of Table 3, with their column suffix.
QUANTITIES = ('x', 'y', 'v', 'a')
_SUFFIX = {'x': 'x_mm', 'y': 'y_mm', 'v': 'v_mm_s', 'a': 'a_mm_s2'}
_COLUMN = {f'{p}_{_SUFFIX[q]}': (p, q) for p in MOBILE_JOINTS for q in QUANTITIES}
#: Text cells read as a missing value (GIM writes the null first velocity as an empty cell).
_MISSING_TEXT = frozenset({'', 'nan', 'null', 'none', 'na', 'n/a', '-'})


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


def read_reference_bag(path: str | os.PathLike[str], geometry: Geometry, *,
                       namespace: str | None = None) -> ReferenceTable:
    """Decode a recording of the node into a reference table.

    Reads ``mechanism/joints`` (trajectory_msgs/MultiDOFJointTrajectory: joint_names and
    points[0] translations in m, linear velocities in m/s, linear accelerations in m/s^2) and
    ``actuator/length`` (std_msgs/Float64, m) through
    :func:`gear_kinematics.offline.recording.read_recording` (the same reader as ``analyze``).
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
    samples are not on the paper's law, so they are left out, not compared.
    ``namespace`` chooses the gear of a recording that holds several.

    Raises
    ------
    ReferenceDataError
        When the recording holds no ``mechanism/joints`` message, or none on the law.
    BagError, AnalysisError
        When the recording cannot be read or decoded.
    """
    source = Path(path)
    recording = read_recording(source, topics=(TOPIC_LENGTH, TOPIC_JOINT_STATES, TOPIC_JOINTS),
                               motion=True, namespace=namespace)
    joints = recording.joints
    if joints is None:
        raise ReferenceDataError(f'{source}: no message on {TOPIC_JOINTS}')
    keep = np.ones(joints.size, dtype=bool)
    states = recording.joint_states
    if states is not None and np.any(np.isfinite(states.columns['s_dot'][:, 0])):
        # The s_dot each update was solved with, by its header stamp (the last one wins).
        s_dot_m_s = dict(zip(states.stamp_ns.tolist(), states.columns['s_dot'][:, 0].tolist(),
                             strict=True))
        rate_m_s = geometry.rate_mm_s / MM_PER_M
        keep = np.array([abs(s_dot_m_s.get(stamp, math.nan) - rate_m_s) <= 1e-9 * abs(rate_m_s)
                         for stamp in joints.stamp_ns.tolist()], dtype=bool)
        if not np.any(keep):
            raise ReferenceDataError(f'{source}: no {TOPIC_JOINTS} message solved at the '
                                     f'config rate {geometry.rate_mm_s:g} mm/s')
    return table_from_series(str(source), geometry, joints, keep, recording.lengths)


def table_from_series(source: str, geometry: Geometry, joints: TopicSeries,
                      keep: BoolArray, lengths: TopicSeries | None) -> ReferenceTable:
    """Build a reference table from decoded series (see :func:`read_reference_bag`).

    Parameters
    ----------
    joints : TopicSeries
        The ``mechanism/joints`` messages, in log-time order.
    keep : numpy.ndarray of bool, shape (N,)
        Which of them to use.
    lengths : TopicSeries or None
        The ``actuator/length`` messages, in log-time order.
    """
    rows = np.flatnonzero(keep)
    if lengths is not None:
        index = np.searchsorted(lengths.log_time_ns, joints.log_time_ns[rows], side='right') - 1
        solved = index >= 0                    # joints solved before any length are dropped
        s_mm = np.full(rows.size, np.nan)
        s_mm[solved] = lengths.columns['data'][index[solved], 0] * MM_PER_M
        # The first stroke only: each kept length beyond every earlier one (holds, returns
        # and later cycles would make the law's instants repeat).
        direction = math.copysign(1.0, geometry.rate_mm_s)
        reach = -math.inf
        for i in np.flatnonzero(solved):
            if direction * s_mm[i] > reach:
                reach = direction * s_mm[i]
            else:
                solved[i] = False
        if not np.any(solved):
            raise ReferenceDataError(f'{source}: every {TOPIC_JOINTS} message precedes the '
                                     f'first {TOPIC_LENGTH} message')
        t_s = (s_mm[solved] - geometry.s0_mm) / geometry.rate_mm_s
        rows = rows[solved]
    else:
        stamps = joints.stamp_ns[rows]
        t_s = (stamps - stamps[0]) / NS_PER_S
    columns = joints.columns
    series = {}
    for j, name in enumerate(MOBILE_JOINTS):
        values = {
            'x': columns['xy'][rows, 2 * j] * MM_PER_M,
            'y': columns['xy'][rows, 2 * j + 1] * MM_PER_M,
            'v': _magnitude(columns['vxy'][rows], j) * MM_PER_M,
            'a': _magnitude(columns['axy'][rows], j) * MM_PER_M,
        }
        for q in QUANTITIES:
            finite = np.isfinite(values[q])
            if np.any(finite):
                series[(name, q)] = ReferenceSeries(np.asarray(values[q], dtype=float), finite)
    return ReferenceTable(source, np.asarray(t_s, dtype=float), series)


def _magnitude(xy: FloatArray, joint: int) -> FloatArray:
    """|(x, y)| of one joint's columns, by math.hypot (correctly rounded) on each row."""
    return np.array([math.hypot(x, y) for x, y in xy[:, 2 * joint:2 * joint + 2].tolist()],
                    dtype=float)


def read_reference(path: str | os.PathLike[str], geometry: Geometry, *,
                   namespace: str | None = None) -> ReferenceTable:
    """Read a reference CSV, rosbag2 directory or .mcap file (of the gear ``namespace``)."""
    if is_recording(path):
        return read_reference_bag(path, geometry, namespace=namespace)
    return read_reference_csv(path)
