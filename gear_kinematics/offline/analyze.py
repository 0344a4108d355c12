"""`gear-kinematics analyze BAG`: check a recording of the node against the model, offline.

The recording is read once, file by file and chunk by chunk
(:func:`gear_kinematics.offline.recording.read_gear`); the model is evaluated, vectorised,
at every recorded actuator length as each block of the recording goes by, and the recorded
outputs are compared with it (:class:`gear_kinematics.offline.accumulate.AnalysisGear`):
counts, extremes, the time at each level of the statuses and the largest deviations are
kept, not the messages, so memory does not grow with the recording's length. What the
figures are is :func:`analyze_recording`'s docstring. The report and the command are
:mod:`gear_kinematics.cli.analyze`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
import dataclasses
from dataclasses import dataclass
import os
from typing import Any

import numpy as np

from gear_kinematics.bag.reader import FileRead, READ_INDEXED, READ_STREAMING
from gear_kinematics.errors import AnalysisError
from gear_kinematics.model.geometry import Geometry
from gear_kinematics.model.loads import Loads
from gear_kinematics.model.topology import JOINT_NAMES, MOBILE_JOINTS
from gear_kinematics.offline.accumulate import AnalysisGear, Maxima, PAIRINGS
from gear_kinematics.offline.recording import (
    DecodeStats,
    DEG_PER_RAD,
    DiagnosticSample,
    IntArray,
    MM_PER_M,
    OnProgress,
    read_gear,
    read_recording,
    Recording,
    RecordingInfo,
    TOPIC_JOINT_STATES,
    TOPIC_JOINTS,
    TOPIC_LENGTH,
)
from gear_kinematics.ros import diagnostics as health
from gear_kinematics.wire.si import NS_PER_S

#: The statuses whose time at each level the analysis reports.
STATUSES = (health.DYAD, health.INPUT, health.FAULT_INJECTION, health.ACTUATOR_LOAD)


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
class ActuatorForce:
    """The recorded actuator force F (joint_states' effort at actuator_ab, N) and its check.

    ``samples`` counts the messages with a finite F; ``min_N`` and ``max_N`` are where each
    first occurs (its s and its time from the start of the recording), None without any.
    ``deviation`` is the largest |recorded F - model F| at the recorded s and s_dot and the
    s_ddot of the mechanism/joints message of the same stamp (None when not compared, and
    ``not_compared`` says why); ``rated_force_N`` is the geometry's, and ``load_levels`` the
    time of the Actuator load status at each level (WARN: above the rated force).
    """

    samples: int
    min_N: float | None
    s_mm_at_min: float | None
    t_s_at_min: float | None
    max_N: float | None
    s_mm_at_max: float | None
    t_s_at_max: float | None
    deviation: Deviation | None
    not_compared: str
    rated_force_N: float | None
    load_levels: LevelTimes | None

    def json_dict(self) -> dict[str, Any]:
        """``analyze --json``'s ``actuator_force_N``."""
        d, levels = self.deviation, self.load_levels
        return {
            'samples': self.samples, 'min': self.min_N, 's_mm_at_min': self.s_mm_at_min,
            't_s_at_min': self.t_s_at_min, 'max': self.max_N, 's_mm_at_max': self.s_mm_at_max,
            't_s_at_max': self.t_s_at_max,
            'max_abs_error_N': None if d is None else d.max_abs_error,
            't_s': None if d is None else d.t_s,
            'log_time_ns': None if d is None else d.log_time_ns,
            'samples_compared': 0 if d is None else d.samples,
            'not_compared': self.not_compared or None,
            'rated_force_N': self.rated_force_N,
            'load_warn_s': None if levels is None else levels.warn_s,
        }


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
    missing_files: tuple[str, ...] = ()      # listed in metadata.yaml, not there (--partial)
    actuator_force: ActuatorForce | None = None  # recorded efforts or a loads section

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
            **({'missing_files': list(self.missing_files)} if self.missing_files else {}),
            **({'actuator_force_N': self.actuator_force.json_dict()}
               if self.actuator_force is not None else {}),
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
    return _level_times(np.array([s.log_time_ns for s in samples], dtype=np.int64),
                        np.array([s.level for s in samples], dtype=np.int64), end_time_ns)


def _level_times(log_time_ns: IntArray, levels: IntArray, end_time_ns: int) -> LevelTimes:
    # The sums are over every interval at once: the statuses, about one a second, are kept.
    times = np.concatenate([log_time_ns, np.array([end_time_ns], dtype=np.int64)])
    durations = np.maximum(np.diff(times), 0) / NS_PER_S
    total = {level: float(np.sum(durations[levels == level]))
             for level in (health.OK, health.WARN, health.ERROR, health.STALE)}
    return LevelTimes(total[health.OK], total[health.WARN], total[health.ERROR],
                      total[health.STALE], int(levels.size))


def _deviations(maxima: Maxima, row: int | None, names: Sequence[str], units: Sequence[str],
                start_ns: int) -> dict[str, Deviation]:
    """The :class:`Deviation` of each column of ``maxima`` (of its row ``row``, if given)."""
    error, at, samples = maxima.error, maxima.log_time_ns, maxima.samples
    if row is not None:
        error, at, samples = error[row], at[row], samples[row]
    out = {}
    for j, (name, unit) in enumerate(zip(names, units, strict=True)):
        if not samples[j]:
            out[name] = Deviation(unit, None, None, None, 0)
        else:
            log_time = int(at[j])
            out[name] = Deviation(unit, float(error[j]), log_time,
                                  (log_time - start_ns) / NS_PER_S, int(samples[j]))
    return out


def _actuator_force(gear: AnalysisGear, loads: Loads | None, start_ns: int,
                    levels: Callable[[str], LevelTimes | None]) -> ActuatorForce | None:
    """The recorded F and its check; None with neither an effort recorded nor loads."""
    forces = gear.forces
    if loads is None and not forces.samples:
        return None
    deviation = None
    if loads is None:
        why = 'the geometry has no loads section'
    elif not forces.samples:
        why = 'no effort recorded at actuator_ab'
    elif not gear.has_joints:
        why = 'no mechanism/joints to take s_ddot from'
    elif not PAIRINGS[gear.pairing()][0]:
        why = 'joint_states and mechanism/joints do not pair by stamp'
    else:
        deviation = _deviations(gear.force_deviation, None, ['F'], ['N'], start_ns)['F']
        why = '' if deviation.samples else 'no joint_states with a mechanism/joints partner'
        deviation = deviation if deviation.samples else None

    def at(found: tuple[float, float, int] | None) -> tuple[float | None, ...]:
        if found is None:
            return None, None, None
        return found[0], found[1], (found[2] - start_ns) / NS_PER_S

    low, high = at(forces.low), at(forces.high)
    return ActuatorForce(forces.samples, low[0], low[1], low[2], high[0], high[1], high[2],
                         deviation, why,
                         None if loads is None else loads.actuator_rated_force_N,
                         levels(health.ACTUATOR_LOAD))


def _analysis(info: RecordingInfo | Recording, gear: AnalysisGear, geometry: Geometry,
              levels: Callable[[str], LevelTimes | None],
              loads: Loads | None = None) -> Analysis:
    """The figures of an analysed gear (see :func:`analyze_recording`)."""
    for series, present in ((gear.by_states, gear.states_with_s),
                            (gear.by_lengths, gear.has_lengths)):
        if present and series.error is not None:
            raise series.error
    if gear.has_lengths:
        stations, length_topic = gear.by_lengths, TOPIC_LENGTH
    elif gear.states_with_s:
        stations, length_topic = gear.by_states, TOPIC_JOINT_STATES
    else:
        what = ('joint_states has no actuator_ab position' if gear.has_states else
                f'no message on {TOPIC_LENGTH} nor {TOPIC_JOINT_STATES}')
        raise AnalysisError(f'{info.source}: nothing to analyse: {what}')
    lo, hi = sorted((geometry.s0_mm, geometry.s_end_mm))
    s_min, s_max = stations.s_min_mm, stations.s_max_mm
    fraction = 0.0
    if s_min is not None and s_max is not None and hi > lo:
        fraction = max(0.0, min(s_max, hi) - max(s_min, lo)) / (hi - lo)
    dyad = stations.dyad(geometry)
    start = info.start_time_ns
    states = (_deviations(gear.state_deviation, None, JOINT_NAMES,
                          ['m'] + ['rad'] * (len(JOINT_NAMES) - 1), start)
              if gear.has_states else {})
    joints = (_deviations(gear.joints_deviation, gear.pairing(), MOBILE_JOINTS,
                          ['m'] * len(MOBILE_JOINTS), start)
              if gear.has_joints else {})
    return Analysis(
        source=info.source, files=info.files, messages_per_topic=info.messages_per_topic,
        start_time_ns=info.start_time_ns, end_time_ns=info.end_time_ns,
        length_topic=length_topic, samples=stations.samples,
        samples_not_assembled=stations.samples - stations.solved,
        s_min_mm=s_min, s_max_mm=s_max, stroke_min_mm=lo, stroke_max_mm=hi,
        stroke_fraction=fraction, joint_states_deviation=states, joints_deviation=joints,
        d2_max_mm=dyad[0], d2_min_mm=dyad[1], mu_H_max_deg=dyad[2], mu_H_min_deg=dyad[3],
        gamma_min_deg=geometry.gamma_min_deg, criterion_met=dyad[4],
        dyad_levels=levels(health.DYAD), input_levels=levels(health.INPUT),
        decoding=info.decoding, fault_levels=levels(health.FAULT_INJECTION),
        actuator_force=_actuator_force(gear, loads, start, levels))


def analyze_recording(recording: Recording, geometry: Geometry, loads: Loads | None = None
                      ) -> Analysis:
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
    - The actuator force F, when joint_states carry it (effort of actuator_ab: a node
      with loads) or ``loads`` is given: its range over the recording and, with ``loads``,
      its largest deviation from the model at each message's s and s_dot and the s_ddot
      of its mechanism/joints (same stamp; read with ``motion``: s = |B - A| gives
      s_ddot from B's recorded position, velocity and acceleration), and the time of the
      'Actuator load' status in WARN.

    This takes a recording read whole into columns; :func:`analyze` reads and analyses a
    recording in one pass, in bounded memory, to the same figures.

    Raises
    ------
    AnalysisError
        If the recording has neither ``actuator/length`` nor ``joint_states`` with an
        actuator_ab position.
    """
    gear = AnalysisGear(geometry, loads)
    gear.whole = True
    lengths, states, joints = (None if s is None else s.rows() for s in (
        recording.lengths, recording.joint_states, recording.joints))
    gear.release(lengths, states, joints, None, True)

    def levels(kind: str) -> LevelTimes | None:
        suffix = f': {kind}'
        samples = [d for d in recording.diagnostics if d.name == kind or d.name.endswith(suffix)]
        return level_times_s(samples, recording.end_time_ns) if samples else None

    return _analysis(recording, gear, geometry, levels, loads)


def analyze(path: str | os.PathLike[str], geometry: Geometry, *,
            namespace: str | None = None, geometry_source: str = '', partial: bool = False,
            on_progress: OnProgress | None = None, loads: Loads | None = None) -> Analysis:
    """Read the recording at ``path`` once and analyse it (see :func:`analyze_recording`).

    With ``loads`` (the geometry's loads section) the motion of mechanism/joints is read
    too, for the check of the recorded actuator force.

    ``namespace`` chooses the gear of a recording that holds several, ``partial`` reads the
    files present of a bag whose metadata.yaml lists missing ones, and ``on_progress``
    is given the bytes read as reading goes
    (:func:`gear_kinematics.offline.recording.read_gear`); ``geometry_source`` is the
    report's line saying which geometry ``geometry`` is.
    """
    info, gear = read_gear(path, lambda: AnalysisGear(geometry, loads), namespace=namespace,
                           motion=loads is not None, statuses=STATUSES, partial=partial,
                           on_progress=on_progress)

    def levels(kind: str) -> LevelTimes | None:
        found = info.statuses.of(kind)
        return None if found is None else _level_times(*found, info.end_time_ns)

    analysis = _analysis(info, gear, geometry, levels, loads)
    return dataclasses.replace(analysis, namespace=info.namespace,
                               geometry_source=geometry_source, missing_files=info.missing_files)


__all__ = [
    'ActuatorForce', 'Analysis', 'AnalysisError', 'DecodeStats', 'Deviation',
    'DiagnosticSample', 'LevelTimes', 'Recording', 'STATUSES', 'analyze', 'analyze_recording',
    'level_times_s', 'read_mode', 'read_recording',
]
