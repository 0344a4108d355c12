"""The node's messages built as rosbags' Jazzy dataclasses: shared by the offline and wire tests.

rosbags is the independent serializer of these tests (it shares no code with
:mod:`gear_kinematics.wire`); values are SI, as the node publishes them.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from rosbags.typesys import get_typestore, Stores

from gear_kinematics.model.topology import JOINT_NAMES, MOBILE_JOINTS

STORE = get_typestore(Stores.ROS2_JAZZY)
T = STORE.types
JOINT_STATE = 'sensor_msgs/msg/JointState'
JOINTS = 'trajectory_msgs/msg/MultiDOFJointTrajectory'


def golden_cdr(msg: Any, type_name: str) -> bytes:
    """The CDR rosbags writes, zero-padded to a multiple of 4 bytes as a DDS payload is."""
    data = bytes(STORE.serialize_cdr(msg, type_name))
    return data + bytes(-len(data) % 4)


def stamp(log_ns: int) -> Any:
    """builtin_interfaces/Time of ``log_ns`` ns since the epoch."""
    return T['builtin_interfaces/msg/Time'](sec=log_ns // 10**9, nanosec=log_ns % 10**9)


def header(log_ns: int, frame_id: str = 'gear_base') -> Any:
    """std_msgs/Header stamped ``log_ns``."""
    return T['std_msgs/msg/Header'](stamp=stamp(log_ns), frame_id=frame_id)


def vector(x: float = 0.0, y: float = 0.0) -> Any:
    """geometry_msgs/Vector3 in the plane."""
    return T['geometry_msgs/msg/Vector3'](x=x, y=y, z=0.0)


def joint_state_msg(log_ns: int, positions: list[float], velocities: list[float],
                    names: tuple[str, ...] = JOINT_NAMES, frame_id: str = 'gear_base') -> Any:
    """The node's joint_states: positions and velocities by name, effort empty."""
    return T[JOINT_STATE](header=header(log_ns, frame_id), name=list(names),
                          position=np.array(positions, dtype=float),
                          velocity=np.array(velocities, dtype=float),
                          effort=np.array([], dtype=float))


def joints_msg(log_ns: int, positions_m: list[list[float]],
               velocities_m_s: list[list[float]] | None = None,
               accelerations_m_s2: list[list[float]] | None = None) -> Any:
    """The node's mechanism/joints: one point, a transform (m) per mobile joint.

    Each joint's linear velocity (m/s) and acceleration (m/s^2) are zero unless given.
    """
    def twists(vectors: list[list[float]] | None) -> list[Any]:
        rows = vectors if vectors is not None else [[0.0, 0.0]] * len(positions_m)
        return [T['geometry_msgs/msg/Twist'](linear=vector(*v), angular=vector())
                for v in rows]

    transforms = [T['geometry_msgs/msg/Transform'](
        translation=vector(*p), rotation=T['geometry_msgs/msg/Quaternion'](
            x=0.0, y=0.0, z=0.0, w=1.0)) for p in positions_m]
    point = T['trajectory_msgs/msg/MultiDOFJointTrajectoryPoint'](
        transforms=transforms, velocities=twists(velocities_m_s),
        accelerations=twists(accelerations_m_s2),
        time_from_start=T['builtin_interfaces/msg/Duration'](sec=0, nanosec=0))
    return T[JOINTS](header=header(log_ns), joint_names=list(MOBILE_JOINTS), points=[point])


def cdr(msg: Any, type_name: str) -> bytes:
    """The message's CDR, by rosbags."""
    return bytes(STORE.serialize_cdr(msg, type_name))
