"""The live node's loads: the actuator force and the reactions of every sample (N).

With a ``loads`` section in its geometry file, the node solves the forces of each sample from
the kinematic state it already has (:func:`~gear_kinematics.model.loads.loads_scalar`, plain
floats: the sample's s, s_dot and s_ddot, so in subscribe mode the rate estimator's), and:

- puts F in joint_states' ``effort``: ``actuator_ab`` carries F (N, positive in
  compression), the revolute joints 0 (frictionless pins);
- publishes ``mechanism/reaction_A``, ``_C`` and ``_G``, each a geometry_msgs/WrenchStamped
  (the force of the ground on the mechanism there, N; torque 0) in the sample's frame and
  stamp, and records and serves the same bytes;
- decides the Actuator load level (WARN above the rated force) per sample, and builds the
  status only when the diagnostics are published.

Without the section none of this exists: no effort, no reaction topics, no status.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from geometry_msgs.msg import WrenchStamped
import numpy as np
from rclpy.publisher import Publisher

from gear_kinematics.model.geometry import Geometry
from gear_kinematics.model.kinematics import ScalarSolution
from gear_kinematics.model.loads import (
    load_constants,
    Loads,
    loads_scalar,
    ScalarLoads,
    stroke_loads,
)
from gear_kinematics.ros import diagnostics as health
from gear_kinematics.wire import msgdefs, topics
from gear_kinematics.wire.encode import WrenchStampedTemplate
from gear_kinematics.wire.si import JOINT_NAMES

#: Where F goes in joint_states' effort (the prismatic joint); the others stay 0.
_ACTUATOR = JOINT_NAMES.index('actuator_ab')


def reference_force_N(geometry: Geometry, loads: Loads) -> float:
    """The largest force of the configured stroke: |F| or a reaction's magnitude, N.

    The stroke law's stations (``gear-kinematics loads``' 500); the live view draws a force
    this large :data:`~gear_kinematics.presentation.FORCE_ARROW_LENGTH_M` long. 1 N when the
    stroke carries no force at all.
    """
    _, forces = stroke_loads(geometry, loads)
    peaks = [float(np.max(np.abs(forces.actuator_force_N)))]
    peaks += [float(np.max(np.hypot(r[:, 0], r[:, 1]))) for r in forces.reaction_N.values()]
    return max(peaks) or 1.0


class LiveLoads:
    """The forces of each sample, their reaction topics and the Actuator load status.

    Parameters
    ----------
    geometry : Geometry
        The mechanism the node solves.
    loads : Loads
        Its ``loads`` section.
    frame_id : str
        The frame of the reactions (the node's ``frame_id``; :meth:`set_frame` changes it).
    publisher : callable
        ``publisher(msg_type, topic, type_name)``: the node's publisher of a served topic.
    record : callable
        ``record(topic, data, log_time_ns)``: records and serves a published message.
    """

    def __init__(self, geometry: Geometry, loads: Loads, frame_id: str,
                 publisher: Callable[[Any, str, str], Publisher],
                 record: Callable[[str, bytes, int], None]) -> None:
        self.constants = load_constants(geometry, loads)
        self.rated_force_N = loads.actuator_rated_force_N
        self.reference_force_N = reference_force_N(geometry, loads)
        self._publishers = [publisher(WrenchStamped, topic, msgdefs.WRENCH_STAMPED)
                            for topic in topics.REACTIONS]
        self._topics = [pub.topic_name for pub in self._publishers]
        self._record = record
        self.set_frame(frame_id)
        #: joint_states' effort of the last sample: F at actuator_ab, 0 at every pin.
        self.effort = [0.0] * len(JOINT_NAMES)
        #: The Actuator load level of the last sample.
        self.level = health.OK
        self.forces: ScalarLoads | None = None

    def set_frame(self, frame_id: str) -> None:
        """The reactions' frame from now on."""
        self._template = WrenchStampedTemplate(frame_id)

    def solve(self, solution: ScalarSolution) -> ScalarLoads:
        """The forces at one solved sample; sets :attr:`effort` and :attr:`level`."""
        forces = loads_scalar(self.constants, solution)
        self.forces = forces
        force = forces.actuator_force_N
        self.effort[_ACTUATOR] = force
        self.level = health.actuator_load_level(force, self.rated_force_N)
        return forces

    def publish(self, stamp_ns: int, log_ns: int) -> None:
        """Publish, record and serve the last sample's reactions, stamped ``stamp_ns``."""
        forces = self.forces
        if forces is None:
            return
        encode, record = self._template.encode, self._record
        for pub, topic, (fx, fy) in zip(self._publishers, self._topics, forces.reaction_N,
                                        strict=True):
            data = encode(stamp_ns, fx, fy)
            pub.publish(data)
            record(topic, data, log_ns)

    def status(self) -> health.Status | None:
        """The Actuator load status of the last sample (None before the first)."""
        if self.forces is None:
            return None
        return health.actuator_load_status(self.forces.actuator_force_N, self.rated_force_N)
