"""The node's per-sample messages: encoded once from the state, published, recorded, served.

Every solved sample gives joint_states and mechanism/joints (the templates of
:mod:`gear_kinematics.wire.encode`) and, with a ``loads`` section, the forces
(:mod:`gear_kinematics.ros.loads`: F in joint_states' effort and the three reactions). The
bytes are published raw and the very same bytes recorded and served to the live view
(ros/sinks.py), at the log time of the sample's input.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from rclpy.publisher import Publisher
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory

from gear_kinematics.model.geometry import Geometry
from gear_kinematics.model.kinematics import ScalarSolution
from gear_kinematics.model.loads import Loads, ScalarLoads
from gear_kinematics.model.topology import MOBILE_JOINTS
from gear_kinematics.ros.loads import LiveLoads
from gear_kinematics.ros.sinks import Sinks
from gear_kinematics.wire import msgdefs, topics
from gear_kinematics.wire.encode import JointStateTemplate, JointTrajectoryTemplate
from gear_kinematics.wire.si import JOINT_NAMES, StateSI


class SampleTopics:
    """The publishers and templates of the per-sample messages, in one frame.

    Parameters
    ----------
    publisher : callable
        ``publisher(msg_type, topic, type_name)``: the node's publisher of a served topic.
    sinks : Sinks
        Where the node's bytes are recorded and served.
    frame_id : str
        The messages' frame (:meth:`set_frame` changes it).
    geometry : Geometry
        The mechanism.
    loads : Loads or None
        Its ``loads`` section: None publishes no forces (effort empty, no reaction topics).
    """

    def __init__(self, publisher: Callable[[Any, str, str], Publisher], sinks: Sinks,
                 frame_id: str, geometry: Geometry, loads: Loads | None) -> None:
        self._pub_joint_states = publisher(JointState, topics.JOINT_STATES, msgdefs.JOINT_STATE)
        self._pub_joints = publisher(MultiDOFJointTrajectory, topics.JOINTS,
                                     msgdefs.MULTI_DOF_JOINT_TRAJECTORY)
        self.joint_states_topic = self._pub_joint_states.topic_name
        self.joints_topic = self._pub_joints.topic_name
        self._sinks = sinks
        #: The forces of each sample (None without a loads section).
        self.loads = None if loads is None else LiveLoads(geometry, loads, frame_id, publisher,
                                                          sinks.record)
        self.set_frame(frame_id)

    def set_frame(self, frame_id: str) -> None:
        """The messages' frame from now on (the templates hold it)."""
        self._joint_states = JointStateTemplate(JOINT_NAMES, frame_id,
                                                effort=self.loads is not None)
        self._joints = JointTrajectoryTemplate(MOBILE_JOINTS, frame_id)
        if self.loads is not None:
            self.loads.set_frame(frame_id)

    def publish(self, stamp_ns: int, state: StateSI, solution: ScalarSolution, log_ns: int
                ) -> ScalarLoads | None:
        """Publish, record and serve one sample's messages; its forces (None without loads).

        ``state`` is ``solution`` in SI; the messages are stamped ``stamp_ns`` and recorded
        at ``log_ns``.
        """
        loads = self.loads
        forces = None if loads is None else loads.solve(solution)
        joint_states = self._joint_states.encode(stamp_ns, state.joint_position,
                                                 state.joint_velocity,
                                                 () if loads is None else loads.effort)
        joints = self._joints.encode(stamp_ns, state.position_xy_m, state.velocity_xy_m_s,
                                     state.acceleration_xy_m_s2)
        self._pub_joint_states.publish(joint_states)
        self._pub_joints.publish(joints)
        sinks = self._sinks
        recorder = sinks.recorder
        if recorder is not None:
            recorder.write(self.joint_states_topic, joint_states, log_ns)
            recorder.write(self.joints_topic, joints, log_ns)
        live = sinks.live
        if live is not None:
            live.publish(self.joint_states_topic, joint_states, log_ns)
            live.publish(self.joints_topic, joints, log_ns)
        if loads is not None:
            loads.publish(stamp_ns, log_ns)
        return forces
