"""`gear-kinematics analyze BAG`: check a recording of the node against the model, offline.

The recording is read and decoded by :mod:`gear_kinematics.offline.recording`; the model is
then evaluated once, vectorised, at every recorded actuator length, and the recorded outputs
are compared with it (see :func:`analyze_recording`). The report and the command are
:mod:`gear_kinematics.cli.analyze`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
import dataclasses
from dataclasses import dataclass
import math
import os
from typing import Any

import numpy as np
import numpy.typing as npt

from gear_kinematics.bag.reader import FileRead, READ_INDEXED, READ_STREAMING
from gear_kinematics.errors import AnalysisError, AssemblyError
from gear_kinematics.model.geometry import Geometry
from gear_kinematics.model.kinematics import assembles, d2_mm, FloatArray, Solution, solve
from gear_kinematics.model.topology import JOINT_NAMES, MOBILE_JOINTS
from gear_kinematics.offline.recording import (
    DecodeStats,
    DEG_PER_RAD,
    DiagnosticSample,
    IntArray,
    MM_PER_M,
    read_recording,
    Recording,
    TOPIC_JOINT_STATES,
    TOPIC_JOINTS,
    TOPIC_LENGTH,
)
from gear_kinematics.ros import diagnostics as health
from gear_kinematics.wire.si import joint_states_si, M_PER_MM, NS_PER_S


@dataclass(frozen=True)
class Deviation:
    """The largest deviation of one recorded output from the model.

    ``max_abs_error`` is in ``unit``: m for lengths and positions (the Euclidean distance in
    the plane for a joint position), rad for angles (wrapped to [0, pi]). ``t_s`` is the time
    of the message where it occurs, from the start of the recording; ``samples`` the number of
    compared messages. With no compared message, the error and its time are None.
    """

    unit: str
    max_abs_error: float | None
    log_time_ns: int | None
    t_s: float | None
    samples: int

    def json_dict(self) -> dict[str, Any]:
        """``max_abs_error_m`` and ``_mm`` (or ``_rad`` and ``_deg``), ``t_s``, ...."""
        scale, second = (MM_PER_M, 'mm') if self.unit == 'm' else (DEG_PER_RAD, 'deg')
        error = self.max_abs_error
        return {f'max_abs_error_{self.unit}': error,
                f'max_abs_error_{second}': None if error is None else error * scale,
                't_s': self.t_s, 'log_time_ns': self.log_time_ns, 'samples': self.samples}


@dataclass(frozen=True)
class LevelTimes:
    """Time a diagnostic status spent at each level, in s (see :func:`level_times_s`)."""

    ok_s: float
    warn_s: float
    error_s: float
    stale_s: float
    samples: int


@dataclass(frozen=True)
class Analysis:
    """The offline check of one recording (:func:`analyze_recording`).

    The model stations are the recorded actuator lengths: ``actuator/length`` when the
    recording has it, else the actuator_ab position of ``joint_states``.
    """

    source: str
    files: tuple[FileRead, ...]
    messages_per_topic: Mapping[str, int]
    start_time_ns: int
    end_time_ns: int
    length_topic: str
    samples: int                 # recorded actuator lengths
    samples_not_assembled: int   # lengths at which the linkage cannot assemble (not solved)
    s_min_mm: float | None
    s_max_mm: float | None
    stroke_min_mm: float
    stroke_max_mm: float
    stroke_fraction: float       # of [stroke_min, stroke_max] covered by [s_min, s_max]
    joint_states_deviation: Mapping[str, Deviation]
    joints_deviation: Mapping[str, Deviation]
    d2_max_mm: float | None
    d2_min_mm: float | None
    mu_H_max_deg: float | None
    mu_H_min_deg: float | None
    gamma_min_deg: float
    criterion_met: bool
    dyad_levels: LevelTimes | None
    input_levels: LevelTimes | None
    decoding: DecodeStats
    namespace: str = ''          # the gear's namespace ('' for the root)
    geometry_source: str = ''    # which geometry the model was evaluated with (for the report)
    fault_levels: LevelTimes | None = None   # 'Fault injection' (command mode): WARN = a fault

    @property
    def fault_active_s(self) -> float | None:
        """Time with a fault injected (the Fault injection status WARN), s; None: no status."""
        faults = self.fault_levels
        return None if faults is None else faults.warn_s + faults.error_s

    @property
    def start_time_s(self) -> float:
        """Log time of the first message, s since the epoch."""
        return self.start_time_ns / NS_PER_S

    @property
    def end_time_s(self) -> float:
        """Log time of the last message, s since the epoch."""
        return self.end_time_ns / NS_PER_S

    @property
    def duration_s(self) -> float:
        """From the first message to the last, s."""
        return (self.end_time_ns - self.start_time_ns) / NS_PER_S

    @property
    def complete(self) -> bool:
        """Whether every file was read to its end."""
        return all(f.complete for f in self.files)

    def json_dict(self) -> dict[str, Any]:
        """The object ``analyze --json`` prints."""
        dyad, inputs = self.dyad_levels, self.input_levels
        return {
            'source': self.source,
            'read_mode': read_mode(self.files),
            'complete': self.complete,
            'unreadable_bytes': sum(f.unreadable_bytes for f in self.files),
            'messages_per_topic': dict(self.messages_per_topic),
            'message_count': sum(self.messages_per_topic.values()),
            'start_time_ns': self.start_time_ns,
            'end_time_ns': self.end_time_ns,
            'start_time_s': self.start_time_s,
            'end_time_s': self.end_time_s,
            'duration_s': self.duration_s,
            'length_topic': self.length_topic,
            'samples': self.samples,
            'samples_not_assembled': self.samples_not_assembled,
            's_min_mm': self.s_min_mm,
            's_max_mm': self.s_max_mm,
            'stroke_min_mm': self.stroke_min_mm,
            'stroke_max_mm': self.stroke_max_mm,
            'stroke_fraction': self.stroke_fraction,
            'max_deviation': {
                TOPIC_JOINT_STATES: {k: v.json_dict()
                                     for k, v in self.joint_states_deviation.items()},
                TOPIC_JOINTS: {k: v.json_dict() for k, v in self.joints_deviation.items()},
            },
            'd2_max_mm': self.d2_max_mm,
            'd2_min_mm': self.d2_min_mm,
            'mu_H_max_deg': self.mu_H_max_deg,
            'mu_H_min_deg': self.mu_H_min_deg,
            'gamma_min_deg': self.gamma_min_deg,
            'criterion_met': self.criterion_met,
            'dyad_warn_s': None if dyad is None else dyad.warn_s,
            'dyad_error_s': None if dyad is None else dyad.error_s,
            'input_stale_s': None if inputs is None else inputs.stale_s,
            'fault_active_s': self.fault_active_s,
            'decoding': {'bulk': self.decoding.bulk, 'generic': self.decoding.generic,
                         'verified': self.decoding.verified},
            'namespace': self.namespace or '/',
            'geometry': self.geometry_source,
        }


def read_mode(files: Sequence[FileRead]) -> str:
    """:data:`READ_STREAMING` if any file had to be streamed, else :data:`READ_INDEXED`."""
    return READ_STREAMING if any(f.mode == READ_STREAMING for f in files) else READ_INDEXED


def level_times_s(samples: Sequence[DiagnosticSample], end_time_ns: int) -> LevelTimes:
    """Integrate a status's level over log time (zero-order hold).

    Each level holds from the log time of the ``/diagnostics`` message that carries it to
    the log time of the next message carrying the same status, and the last one to
    ``end_time_ns`` (the end of the recording). Before the first such message the level is
    unknown and counts nowhere. The node publishes a status at once when its level changes
    and every second otherwise, so this is exact to within the recording's timing.
    """
    times = np.array([s.log_time_ns for s in samples] + [end_time_ns], dtype=np.int64)
    durations = np.maximum(np.diff(times), 0) / NS_PER_S
    levels = np.array([s.level for s in samples], dtype=np.int64)
    total = {level: float(np.sum(durations[levels == level]))
             for level in (health.OK, health.WARN, health.ERROR, health.STALE)}
    return LevelTimes(total[health.OK], total[health.WARN], total[health.ERROR],
                      total[health.STALE], len(samples))


def _status_times(recording: Recording, name: str) -> LevelTimes | None:
    suffix = f': {name}'
    samples = [d for d in recording.diagnostics if d.name == name or d.name.endswith(suffix)]
    return level_times_s(samples, recording.end_time_ns) if samples else None


def _latest_at_or_before(times: IntArray, at: IntArray) -> IntArray:
    """Index of the latest of sorted ``times`` at or before each of ``at`` (-1: none)."""
    return np.searchsorted(times, at, side='right') - 1


def _deviation(unit: str, error: FloatArray, log_time: IntArray, start_ns: int) -> Deviation:
    ok = np.isfinite(error)
    if not np.any(ok):
        return Deviation(unit, None, None, None, 0)
    masked = np.where(ok, error, -1.0)
    i = int(np.argmax(masked))
    return Deviation(unit, float(error[i]), int(log_time[i]), (int(log_time[i]) - start_ns)
                     / NS_PER_S, int(np.count_nonzero(ok)))


class _Stations:
    """The model solved at the assembled stations of one series of actuator lengths.

    ``ok`` marks the lengths that are positive, finite and assemble the linkage; ``index``
    maps each length to its row of ``solution`` (-1 where not ``ok``).
    """

    def __init__(self, geometry: Geometry, s_mm: FloatArray, s_dot_mm_s: FloatArray) -> None:
        self.s_mm = s_mm
        self.finite = np.isfinite(s_mm) & (s_mm > 0.0)
        self.ok = self.finite & assembles(geometry, np.where(self.finite, s_mm,
                                                             geometry.s0_mm))
        self.index = np.full(s_mm.shape, -1, dtype=np.intp)
        self.index[self.ok] = np.arange(int(np.count_nonzero(self.ok)))
        s_dot = np.where(np.isfinite(s_dot_mm_s), s_dot_mm_s, 0.0)[self.ok]
        self.solution: Solution | None = None
        if np.any(self.ok):
            try:
                self.solution = solve(geometry, s_mm[self.ok], s_dot)
            except AssemblyError as exc:
                raise AnalysisError(f'the model cannot be evaluated at a recorded length: '
                                    f'{exc}') from None


def analyze_recording(recording: Recording, geometry: Geometry) -> Analysis:
    """Re-evaluate the model at the recorded actuator lengths and compare the outputs.

    - The stations are the ``actuator/length`` samples (s_dot = 0: positions, d2 and mu_H do
      not depend on it) or, without that topic, the ``joint_states`` messages (s from
      actuator_ab, s_dot from its velocity where recorded).
    - ``joint_states`` is compared at its own s, solved with its own s_dot; its actuator_ab
      is compared with the latest ``actuator/length`` at or before it in log time (the input
      the node solved), and not at all without that topic.
    - ``mechanism/joints`` is compared at the s of the ``joint_states`` message with the same
      header stamp (the node stamps both outputs of an update alike), else at the latest
      ``actuator/length`` at or before it in log time, else at the latest ``joint_states``.
    - The dyad summary is over every station: d2 where triangle ABC closes, mu_H where the
      linkage assembles. The criterion is met when gamma_min <= mu_H <= 180 - gamma_min at
      every assembled station and no station has ABC closed but the dyad open (a dead centre
      reached or passed).
    - Time in each level of the 'Guiding dyad' and 'Actuator input' statuses, and the time
      with a fault injected (the 'Fault injection' status WARN, command mode): see
      :func:`level_times_s`.

    Raises
    ------
    AnalysisError
        If the recording has neither ``actuator/length`` nor ``joint_states`` with an
        actuator_ab position.
    """
    lengths, states = recording.lengths, recording.joint_states
    state_stations = length_stations = None
    if states is not None and np.any(np.isfinite(states.columns['position'][:, 0])):
        state_stations = _Stations(geometry, states.columns['position'][:, 0] * MM_PER_M,
                                   states.columns['s_dot'][:, 0] * MM_PER_M)
    if lengths is not None:
        s_m = lengths.columns['data'][:, 0]
        length_stations = _Stations(geometry, s_m * MM_PER_M, np.zeros_like(s_m))
    if length_stations is not None:
        stations, length_topic = length_stations, TOPIC_LENGTH
    elif state_stations is not None:
        stations, length_topic = state_stations, TOPIC_JOINT_STATES
    else:
        what = ('joint_states has no actuator_ab position' if states is not None else
                f'no message on {TOPIC_LENGTH} nor {TOPIC_JOINT_STATES}')
        raise AnalysisError(f'{recording.source}: nothing to analyse: {what}')

    s_mm = stations.s_mm[stations.finite]
    lo, hi = sorted((geometry.s0_mm, geometry.s_end_mm))
    s_min = float(np.min(s_mm)) if s_mm.size else None
    s_max = float(np.max(s_mm)) if s_mm.size else None
    fraction = 0.0
    if s_min is not None and s_max is not None and hi > lo:
        fraction = max(0.0, min(s_max, hi) - max(s_min, lo)) / (hi - lo)
    dyad = _dyad_summary(geometry, stations)
    return Analysis(
        source=recording.source, files=recording.files,
        messages_per_topic=recording.messages_per_topic,
        start_time_ns=recording.start_time_ns, end_time_ns=recording.end_time_ns,
        length_topic=length_topic, samples=int(stations.s_mm.size),
        samples_not_assembled=int(stations.s_mm.size - np.count_nonzero(stations.ok)),
        s_min_mm=s_min, s_max_mm=s_max, stroke_min_mm=lo, stroke_max_mm=hi,
        stroke_fraction=fraction,
        joint_states_deviation=_joint_states_deviation(recording, state_stations),
        joints_deviation=_joints_deviation(recording, state_stations, length_stations),
        d2_max_mm=dyad[0], d2_min_mm=dyad[1], mu_H_max_deg=dyad[2], mu_H_min_deg=dyad[3],
        gamma_min_deg=geometry.gamma_min_deg, criterion_met=dyad[4],
        dyad_levels=_status_times(recording, health.DYAD),
        input_levels=_status_times(recording, health.INPUT), decoding=recording.decoding,
        fault_levels=_status_times(recording, health.FAULT_INJECTION))


def _dyad_summary(geometry: Geometry, stations: _Stations
                  ) -> tuple[float | None, float | None, float | None, float | None, bool]:
    """d2 max and min (mm), mu_H max and min (deg), and the criterion, over the stations."""
    with np.errstate(invalid='ignore'):
        d2 = d2_mm(geometry, stations.s_mm[stations.finite])
    d2 = d2[np.isfinite(d2)]          # triangle ABC closes: d2 exists, whether or not I does
    d2_max = float(np.max(d2)) if d2.size else None
    d2_min = float(np.min(d2)) if d2.size else None
    if stations.solution is None:
        return d2_max, d2_min, None, None, False
    mu = np.asarray(stations.solution.mu_H_deg)
    gamma = geometry.gamma_min_deg
    dead_centre = d2.size > mu.size
    met = not dead_centre and bool(np.all((mu >= gamma) & (mu <= 180.0 - gamma)))
    return d2_max, d2_min, float(np.max(mu)), float(np.min(mu)), met


def _joint_states_deviation(recording: Recording, stations: _Stations | None
                            ) -> dict[str, Deviation]:
    """joint_states against the model at its own s (actuator_ab: against the input)."""
    states, lengths = recording.joint_states, recording.lengths
    if states is None:
        return {}
    recorded = states.columns['position']
    model = np.full(recorded.shape, np.nan)
    if stations is not None and stations.solution is not None:
        model[stations.ok] = joint_states_si(stations.solution)[0]
    error = np.abs(np.remainder(recorded - model + math.pi, 2.0 * math.pi) - math.pi)
    if lengths is not None:
        k = _latest_at_or_before(lengths.log_time_ns, states.log_time_ns)
        paired = np.where(k >= 0, lengths.columns['data'][np.maximum(k, 0), 0], np.nan)
        error[:, 0] = np.abs(recorded[:, 0] - paired)
    else:
        error[:, 0] = np.nan  # s itself is the station: nothing independent to compare
    return {name: _deviation('m' if j == 0 else 'rad', error[:, j], states.log_time_ns,
                             recording.start_time_ns)
            for j, name in enumerate(JOINT_NAMES)}


def _joints_deviation(recording: Recording, state_stations: _Stations | None,
                      length_stations: _Stations | None) -> dict[str, Deviation]:
    """mechanism/joints against the model at the s each message was solved for."""
    joints, states, lengths = recording.joints, recording.joint_states, recording.lengths
    if joints is None:
        return {}
    model_xy = np.full(joints.columns['xy'].shape, np.nan)
    todo = np.ones(joints.size, dtype=bool)

    def fill(stations: _Stations | None, index: IntArray, found: npt.NDArray[np.bool_]
             ) -> None:
        nonlocal todo
        if stations is None or stations.solution is None:
            return
        found = found & todo
        row = stations.index[np.where(found, index, 0)]
        use = found & (row >= 0)
        model_xy[use] = _positions_m(stations.solution, row[use])
        todo = todo & ~found

    if states is not None:
        stamps = states.stamp_ns
        if np.unique(stamps).size == stamps.size:  # stamps identify the updates
            order = np.argsort(stamps)
            at = np.minimum(np.searchsorted(stamps[order], joints.stamp_ns), stamps.size - 1)
            fill(state_stations, order[at], stamps[order][at] == joints.stamp_ns)
    for series, stations in ((lengths, length_stations), (states, state_stations)):
        if series is not None and np.any(todo):
            k = _latest_at_or_before(series.log_time_ns, joints.log_time_ns)
            fill(stations, k, k >= 0)
    diff = (joints.columns['xy'] - model_xy).reshape(joints.size, len(MOBILE_JOINTS), 2)
    distance = np.hypot(diff[:, :, 0], diff[:, :, 1])
    return {name: _deviation('m', distance[:, j], joints.log_time_ns, recording.start_time_ns)
            for j, name in enumerate(MOBILE_JOINTS)}


def _positions_m(solution: Solution, rows: npt.NDArray[np.intp]) -> FloatArray:
    """x, y of every MOBILE_JOINTS joint at the given stations, in m, shape (n, 18)."""
    xy = np.stack([solution.position[name][rows] for name in MOBILE_JOINTS], axis=1)
    return np.asarray(xy.reshape(rows.size, -1) * M_PER_MM)


def analyze(path: str | os.PathLike[str], geometry: Geometry, *,
            namespace: str | None = None, geometry_source: str = '') -> Analysis:
    """Read the recording at ``path`` and analyse it (:func:`analyze_recording`).

    ``namespace`` chooses the gear of a recording that holds several
    (:func:`gear_kinematics.offline.recording.read_recording`); ``geometry_source`` is the
    report's line saying which geometry ``geometry`` is.
    """
    recording = read_recording(path, namespace=namespace)
    return dataclasses.replace(analyze_recording(recording, geometry),
                               namespace=recording.namespace, geometry_source=geometry_source)


__all__ = [
    'Analysis', 'AnalysisError', 'DecodeStats', 'Deviation', 'DiagnosticSample', 'LevelTimes',
    'Recording', 'analyze', 'analyze_recording', 'level_times_s', 'read_mode', 'read_recording',
]
