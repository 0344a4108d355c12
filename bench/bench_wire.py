"""Why the per-sample messages have hand-made CDR: the templates against rosbags, per message.

The node encodes sensor_msgs/JointState and trajectory_msgs/MultiDOFJointTrajectory for every
input sample and decodes each input (a JointState from a driver, or a std_msgs/Float64).
This times, interleaved in one process over several rounds, for the same Table 2 state:

* encode: the templates of ``gear_kinematics.wire.encode`` against rosbags' ``serialize_cdr``
  of the same message built from its classes (what every other message of the node goes
  through, ``gear_kinematics.wire.serialize``), and both against the solve itself
  (``solve_scalar`` + ``state_si``);
* decode: ``gear_kinematics.wire.decode.read_input`` against rosbags' ``deserialize_cdr``.

A template stays only while the library costs a large part of the per-sample budget: the
verdict line says, for each message, how many solves the library's call costs.

    .venv/bin/python bench/bench_wire.py [--rounds N] [--calls N]
"""

from __future__ import annotations

import argparse
import statistics
import time
from typing import Any

from calibration import calibration_line
import numpy as np
from rosbags.typesys import get_typestore, Stores

from gear_kinematics.model.config import load_geometry
from gear_kinematics.model.kinematics import solve_scalar
from gear_kinematics.model.topology import MOBILE_JOINTS
from gear_kinematics.wire import msgdefs
from gear_kinematics.wire.cdr import dds_padded
from gear_kinematics.wire.decode import read_input
from gear_kinematics.wire.encode import float64_cdr, JointStateTemplate, JointTrajectoryTemplate
from gear_kinematics.wire.serialize import header, message_types, node_serializer
from gear_kinematics.wire.si import JOINT_NAMES, state_si

STAMP_NS = 1_765_000_000_123_456_789
FRAME = 'gear_base'


def _time_us(call: Any, calls: int) -> float:
    start = time.perf_counter_ns()
    for _ in range(calls):
        call()
    return (time.perf_counter_ns() - start) / calls / 1e3


def main() -> None:
    """Run the comparison and print one table and the verdicts."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--rounds', type=int, default=5)
    parser.add_argument('--calls', type=int, default=2000)
    args = parser.parse_args()
    print(calibration_line())

    geometry = load_geometry()
    s_mm = 0.5 * (geometry.s0_mm + geometry.s_end_mm)
    state = state_si(solve_scalar(geometry, s_mm, 10.0, 0.0))
    types = message_types()
    store = node_serializer()
    js_template = JointStateTemplate(JOINT_NAMES, FRAME)
    jt_template = JointTrajectoryTemplate(MOBILE_JOINTS, FRAME)
    vector3 = types['geometry_msgs/msg/Vector3']
    twist = types['geometry_msgs/msg/Twist']

    def rosbags_joint_state() -> bytes:
        return dds_padded(store.serialize(types[msgdefs.JOINT_STATE](
            header=header(FRAME, STAMP_NS), name=list(JOINT_NAMES),
            position=np.array(state.joint_position), velocity=np.array(state.joint_velocity),
            effort=np.array([], dtype=np.float64)), msgdefs.JOINT_STATE))

    def rosbags_joints() -> bytes:
        p, v, a = state.position_xy_m, state.velocity_xy_m_s, state.acceleration_xy_m_s2
        n = len(MOBILE_JOINTS)
        point = types['trajectory_msgs/msg/MultiDOFJointTrajectoryPoint'](
            transforms=[types['geometry_msgs/msg/Transform'](
                translation=vector3(x=p[2 * i], y=p[2 * i + 1], z=0.0),
                rotation=types['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0))
                for i in range(n)],
            velocities=[twist(linear=vector3(x=v[2 * i], y=v[2 * i + 1], z=0.0),
                              angular=vector3(x=0.0, y=0.0, z=0.0)) for i in range(n)],
            accelerations=[twist(linear=vector3(x=a[2 * i], y=a[2 * i + 1], z=0.0),
                                 angular=vector3(x=0.0, y=0.0, z=0.0)) for i in range(n)],
            time_from_start=types['builtin_interfaces/msg/Duration'](sec=0, nanosec=0))
        return dds_padded(store.serialize(types[msgdefs.MULTI_DOF_JOINT_TRAJECTORY](
            header=header(FRAME, STAMP_NS), joint_names=list(MOBILE_JOINTS), points=[point]),
            msgdefs.MULTI_DOF_JOINT_TRAJECTORY))

    # The same bytes both ways, or the comparison means nothing.
    assert rosbags_joint_state() == js_template.encode(STAMP_NS, state.joint_position,
                                                       state.joint_velocity)
    assert rosbags_joints() == jt_template.encode(STAMP_NS, state.position_xy_m,
                                                  state.velocity_xy_m_s,
                                                  state.acceleration_xy_m_s2)
    joint_state_cdr = rosbags_joint_state()
    length_cdr = float64_cdr(s_mm * 1e-3)
    jazzy = get_typestore(Stores.ROS2_JAZZY)

    targets = {
        'solve + SI (the per-sample work)': lambda: state_si(
            solve_scalar(geometry, s_mm, 10.0, 0.0)),
        'JointState: template': lambda: js_template.encode(
            STAMP_NS, state.joint_position, state.joint_velocity),
        'JointState: rosbags': rosbags_joint_state,
        'MultiDOFJointTrajectory: template': lambda: jt_template.encode(
            STAMP_NS, state.position_xy_m, state.velocity_xy_m_s, state.acceleration_xy_m_s2),
        'MultiDOFJointTrajectory: rosbags': rosbags_joints,
        'JointState input: read_input': lambda: read_input(joint_state_cdr, joint_state=True),
        'JointState input: rosbags': lambda: jazzy.deserialize_cdr(
            joint_state_cdr, msgdefs.JOINT_STATE),
        'Float64 input: read_input': lambda: read_input(length_cdr, joint_state=False),
        'Float64 input: rosbags': lambda: jazzy.deserialize_cdr(length_cdr,
                                                                    msgdefs.FLOAT64),
    }
    times: dict[str, list[float]] = {name: [] for name in targets}
    for r in range(args.rounds):
        order = list(targets) if r % 2 == 0 else list(reversed(targets))
        for name in order:
            times[name].append(_time_us(targets[name], args.calls))
    median = {name: statistics.median(values) for name, values in times.items()}
    solve_us = median['solve + SI (the per-sample work)']
    print(f'{args.rounds} rounds x {args.calls} calls (median of rounds)')
    print('| call | us per call | x the solve |')
    print('|---|---|---|')
    for name, us in median.items():
        print(f'| {name} | {us:.2f} | {us / solve_us:.2f} |')
    for message in ('JointState', 'MultiDOFJointTrajectory', 'JointState input',
                    'Float64 input'):
        mine = median[next(n for n in median if n.startswith(message + ':')
                           and 'rosbags' not in n)]
        library = median[f'{message}: rosbags']
        print(f'{message}: rosbags {library:.1f} us = {library / mine:.1f}x the template, '
              f'{library / solve_us:.2f}x the solve')


if __name__ == '__main__':
    main()
