"""The node's per-sample program: solve, SI conversion and CDR in one compiled function.

For one geometry and the node's two per-sample message templates,
:func:`sample_program` traces (:mod:`gear_kinematics.model.trace`) what the node would
otherwise run step by step for each input sample:

1. the checked scalar solve (:func:`gear_kinematics.model.kinematics.scalar_state`, the
   one kernel of the closed form);
2. the conversion to SI units (:func:`gear_kinematics.wire.si.convert`);
3. the writes of the numbers into the sensor_msgs/JointState and
   trajectory_msgs/MultiDOFJointTrajectory templates (:mod:`gear_kinematics.wire.encode`,
   the owner of their layouts).

The result is one function of straight-line code with no intermediate solution, lists or
argument unpacking: the same operations on the same values, so the same bits as the
templates' ``encode`` of ``state_si(solve_scalar(...))``. The tests hold it to that. What
needs the whole state only now and then (the markers at 10 Hz, the live view) takes it from
that slower path, which gives the same numbers.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

from gear_kinematics.model import trace
from gear_kinematics.model.geometry import Geometry
from gear_kinematics.model.kernel import TracedOps
from gear_kinematics.model.kinematics import scalar_state
from gear_kinematics.wire.encode import JointStateTemplate, JointTrajectoryTemplate
from gear_kinematics.wire.si import convert

__all__ = ['SampleProgram', 'SampleResult', 'sample_program']


class SampleResult(NamedTuple):
    """What the diagnostics judge of one solved sample, in the library's mm and degrees."""

    d2_mm: float
    mu_H_deg: float
    mu_B_deg: float


#: ``program(sec, nanosec, s_mm, s_dot_mm_s, s_ddot_mm_s2)``: see :func:`sample_program`.
SampleProgram = Callable[[int, int, float, float, float], SampleResult]


def sample_program(geometry: Geometry, joint_states: JointStateTemplate,
                   joints: JointTrajectoryTemplate) -> SampleProgram:
    """Compile the per-sample work of the node for ``geometry`` and these two templates.

    ``program(sec, nanosec, s_mm, s_dot_mm_s, s_ddot_mm_s2)`` solves the linkage at the
    actuator length ``s_mm`` and its rates (mm, mm/s, mm/s^2), writes the stamp (sec,
    nanosec) and the state into both templates' buffers, and returns the
    :class:`SampleResult`.
    Take the messages with ``joint_states.message()`` and ``joints.message()``. It raises
    :class:`~gear_kinematics.errors.AssemblyError` as
    :func:`~gear_kinematics.model.kinematics.solve_scalar` does, before any write.

    A template whose strings change is a new template: compile a new program for it.
    """
    k = geometry.solver_constants

    def sample(sec: Any, nanosec: Any, s: Any, sd: Any, sdd: Any) -> SampleResult:
        solution = scalar_state(k, s, sd, sdd, TracedOps)
        state = convert(solution, trace.MATH)
        writes = (*joint_states.writes(sec, nanosec, state.joint_position,
                                       state.joint_velocity),
                  *joints.writes(sec, nanosec, state.position_xy_m, state.velocity_xy_m_s,
                                 state.acceleration_xy_m_s2))
        for pack_into, buffer, offset, values in writes:
            trace.call(pack_into, buffer, offset, *values)
        return SampleResult(solution.d2_mm, solution.mu_H_deg, solution.mu_B_deg)

    return trace.compile_traced(sample, ('sec', 'nanosec', 's_mm', 's_dot_mm_s',
                                         's_ddot_mm_s2'), name='sample')
