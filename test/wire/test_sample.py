"""The node's per-sample program (wire/sample.py): solve, SI and CDR compiled in one function.

It must write exactly the bytes the templates' ``encode`` makes of
``state_si(solve_scalar(...))`` (Section 2.1's state in REP 103 units), stamp included, and
return that solution's d2, mu_H and mu_B, for Table 2 and a perturbed geometry, at random
stations, rates, accelerations and stamps, and for frames of odd and even lengths (which
shift the alignment of every number). An impossible length raises the solver's error before
anything is written.
"""

from __future__ import annotations

import dataclasses
import random

import pytest

import gear_kinematics as gk
from gear_kinematics.errors import AssemblyError, Loop
from gear_kinematics.model.kinematics import solve_scalar
from gear_kinematics.model.topology import MOBILE_JOINTS
from gear_kinematics.wire.encode import JointStateTemplate, JointTrajectoryTemplate
from gear_kinematics.wire.sample import sample_program, SampleResult
from gear_kinematics.wire.si import JOINT_NAMES, state_si

TABLE2 = gk.load_geometry()
PERTURBED = dataclasses.replace(TABLE2, BC_mm=TABLE2.BC_mm * 1.01, theta_deg=40.0,
                                G_mm=(TABLE2.G_mm[0] + 5.0, TABLE2.G_mm[1] - 3.0))


def _programs(geometry, frame_id):
    joint_states = JointStateTemplate(JOINT_NAMES, frame_id)
    joints = JointTrajectoryTemplate(MOBILE_JOINTS, frame_id)
    return sample_program(geometry, joint_states, joints), joint_states, joints


@pytest.mark.parametrize('frame_id', ['', 'a', 'gear_base', 'gear_base_2'])
@pytest.mark.parametrize('geometry', [TABLE2, PERTURBED], ids=['table2', 'perturbed'])
def test_program_writes_the_templates_bytes_of_the_solved_state(geometry, frame_id):
    program, joint_states, joints = _programs(geometry, frame_id)
    reference_js = JointStateTemplate(JOINT_NAMES, frame_id)
    reference_jt = JointTrajectoryTemplate(MOBILE_JOINTS, frame_id)
    rng = random.Random(5)
    checked = 0
    for _ in range(300):
        s = rng.uniform(geometry.s0_mm - 50.0, geometry.s_end_mm + 50.0)
        if not gk.assembles(geometry, [s])[0]:
            continue
        checked += 1
        sd, sdd = rng.uniform(-400.0, 400.0), rng.uniform(-5e3, 5e3)
        stamp_ns = rng.randrange(0, 2 ** 31 * 1_000_000_000)   # int32 seconds
        solution = solve_scalar(geometry, s, sd, sdd)
        state = state_si(solution)
        result = program(*divmod(stamp_ns, 1_000_000_000), s, sd, sdd)
        assert result == SampleResult(solution.d2_mm, solution.mu_H_deg, solution.mu_B_deg)
        assert joint_states.message() == reference_js.encode(
            stamp_ns, state.joint_position, state.joint_velocity)
        assert joints.message() == reference_jt.encode(
            stamp_ns, state.position_xy_m, state.velocity_xy_m_s, state.acceleration_xy_m_s2)
    assert checked > 100


def test_impossible_length_raises_before_anything_is_written():
    program, joint_states, joints = _programs(TABLE2, 'gear_base')
    program(1, 2, TABLE2.s0_mm, 10.0, 0.0)
    before = joint_states.message(), joints.message()
    for s_mm, loop in ((100.0, Loop.ABC), (float('nan'), None)):
        with pytest.raises(AssemblyError) as info:
            program(3, 4, s_mm, 0.0, 0.0)
        assert info.value.loop is loop
    assert (joint_states.message(), joints.message()) == before
