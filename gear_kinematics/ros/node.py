"""The live node: `ros2 run gear_kinematics node` (or `python -m gear_kinematics.ros.node`).

It takes the actuator length (subscribe mode) or generates the stroke (generate mode), solves
the linkage once per sample, and publishes the joint states, the Cartesian kinematics of
every mobile joint, RViz markers and diagnostics, all in SI units with one stamp per update.
This module is the only one that imports rclpy; the mechanics live in the layers below it.
"""

from __future__ import annotations

import math
import signal
import sys
import threading
from typing import Any

from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, Transform, Twist
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
import rclpy
from rclpy.exceptions import InvalidParameterValueException, ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState
from std_msgs.msg import ColorRGBA, Float64, String
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint
from visualization_msgs.msg import Marker, MarkerArray

from gear_kinematics.errors import AssemblyError, GearKinematicsError
from gear_kinematics.model.actuator import ActuatorSample, RateEstimator, StrokeLaw
from gear_kinematics.model.config import default_config_path, load_geometry
from gear_kinematics.model.kinematics import d2_mm, REASON_DYAD, solve
from gear_kinematics.model.topology import MOBILE_JOINTS
from gear_kinematics.ros import diagnostics as health
from gear_kinematics.wire import topics
from gear_kinematics.wire.si import JOINT_NAMES, M_PER_MM, state_si, StateSI

NODE_NAME = 'gear_kinematics'
HARDWARE_ID = 'landing_gear_retraction_linkage'

TOPIC_INPUT = topics.INPUT
TOPIC_JOINT_STATES = topics.JOINT_STATES
TOPIC_JOINTS = topics.JOINTS
TOPIC_MARKERS = topics.MARKERS
TOPIC_DIAGNOSTICS = topics.DIAGNOSTICS
TOPIC_GEAR_POSITION = topics.GEAR_POSITION

OUTPUT_DEPTH = 1000          # one second of a 1 kHz burst
MARKER_PERIOD_S = 0.1        # markers are decimated to 10 Hz
DIAGNOSTIC_PERIOD_S = 1.0
STALE_CHECK_PERIOD_S = 0.05
SPIN_PERIOD_S = 0.1          # longest wait before a signal is noticed
RECORDING_SWITCH_INTERVAL_S = 0.0005
FLOAT_PARAMETERS = ('rate_hz', 'hold_s', 'input_timeout_s', 'rate_window_s')

# The skeleton drawn in mechanism/markers: the actuator, the rigid block, the guiding dyad.
LINKS = (('A', 'B'), ('B', 'C'), ('C', 'I'), ('C', 'D'), ('J', 'E'), ('E', 'F'), ('K', 'L'),
         ('G', 'H'), ('H', 'I'))
FIXED = ('A', 'C', 'G')


def _type_name(msg_type: Any) -> str:
    """'pkg/msg/Type' of an rclpy message class."""
    return f'{msg_type.__module__.split(".")[0]}/msg/{msg_type.__name__}'


def _descriptor(description: str, *, read_only: bool = False,
                float_range: tuple[float, float] | None = None,
                int_range: tuple[int, int] | None = None) -> ParameterDescriptor:
    descriptor = ParameterDescriptor(description=description, read_only=read_only)
    if float_range is not None:
        descriptor.floating_point_range = [FloatingPointRange(
            from_value=float(float_range[0]), to_value=float(float_range[1]), step=0.0)]
    if int_range is not None:
        descriptor.integer_range = [IntegerRange(from_value=int_range[0],
                                                 to_value=int_range[1], step=1)]
    return descriptor


class GearKinematicsNode(Node):
    """Mechanism-state publisher for a landing-gear retraction linkage.

    Raises
    ------
    GearKinematicsError
        If the geometry file cannot be loaded (a one-line reason).
    ParameterException
        If a parameter given at start is out of its declared range.
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self._declare_parameters()
        self.mode: str = self.get_parameter('mode').value
        self.geometry = load_geometry(self.get_parameter('config').value)
        self.rate_hz: float = self.get_parameter('rate_hz').value
        self.frame_id: str = self.get_parameter('frame_id').value
        self.input_timeout_s: float = self.get_parameter('input_timeout_s').value
        self.law = StrokeLaw(self.geometry, self.get_parameter('hold_s').value,
                             self.get_parameter('loop').value)
        self.estimator = RateEstimator(self.get_parameter('rate_window_s').value,
                                       reset_after_s=self.input_timeout_s)
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)

        reliable = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=OUTPUT_DEPTH,
                              reliability=ReliabilityPolicy.RELIABLE,
                              durability=DurabilityPolicy.VOLATILE)
        self.qos_output = reliable
        self._pub_joint_states = self.create_publisher(JointState, TOPIC_JOINT_STATES, reliable)
        self._pub_joints = self.create_publisher(MultiDOFJointTrajectory, TOPIC_JOINTS, reliable)
        self._pub_markers = self.create_publisher(MarkerArray, TOPIC_MARKERS, 10)
        self._pub_diagnostics = self.create_publisher(DiagnosticArray, TOPIC_DIAGNOSTICS, 10)
        latched = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.qos_latched = latched
        self._pub_gear_position = self.create_publisher(String, TOPIC_GEAR_POSITION, latched)
        self._gear_position: str | None = None

        self._joint_states = JointState(name=list(JOINT_NAMES))
        self._joints = self._make_joints_message()
        self._markers = self._make_markers()
        self._last_marker_ns: int | None = None

        self._recorder: Any = None
        self._recorder_error_logged = False
        self._statuses: dict[str, health.Status] = {}
        self._published_levels: dict[str, int] = {}
        self._last_input_ns: int | None = None
        self._last_s_mm = self.geometry.s0_mm

        if self.mode == 'generate':
            self._pub_input = self.create_publisher(Float64, TOPIC_INPUT, reliable)
            self._input = Float64()
            self._law_start_ns: int | None = None
            self.create_timer(1.0 / self.rate_hz, self._on_generate_tick)
        else:
            best_effort = self.get_parameter('input_best_effort').value
            input_qos = QoSProfile(
                history=HistoryPolicy.KEEP_LAST, depth=OUTPUT_DEPTH,
                reliability=(ReliabilityPolicy.BEST_EFFORT if best_effort
                             else ReliabilityPolicy.RELIABLE))
            self.qos_input = input_qos
            subscription = self.create_subscription(Float64, TOPIC_INPUT, self._on_input,
                                                    input_qos)
            self._input_topic = subscription.topic_name
            self._set_status(health.stale_input_status(self.geometry, None,
                                                       self.input_timeout_s))
            self.create_timer(STALE_CHECK_PERIOD_S, self._on_stale_check)
        self._open_recorder(self.get_parameter('record_path').value)
        self.create_timer(DIAGNOSTIC_PERIOD_S, self._on_diagnostic_tick)
        self.get_logger().info(
            f'{self.mode} mode, geometry {self.get_parameter("config").value}, '
            f'stroke {self.geometry.s0_mm:.3f} -> {self.geometry.s_end_mm:.3f} mm, '
            f'frame {self.frame_id}')

    # Parameters -------------------------------------------------------------------------

    def _accept_integers_for_floats(self, names: tuple[str, ...]) -> None:
        """Let `-p rate_hz:=200` mean 200.0: ROS would refuse an integer for a double."""
        overrides = getattr(self, '_parameter_overrides', None)  # rclpy keeps them here
        if not isinstance(overrides, dict):
            return
        for name in names:
            given = overrides.get(name)
            if given is not None and given.type_ == Parameter.Type.INTEGER:
                overrides[name] = Parameter(name, Parameter.Type.DOUBLE, float(given.value))

    def _declare_parameters(self) -> None:
        self._accept_integers_for_floats(FLOAT_PARAMETERS)
        self.declare_parameter('mode', 'generate', _descriptor(
            'generate: the node runs the stroke law itself; subscribe: it follows '
            f'{TOPIC_INPUT} (std_msgs/Float64, m)', read_only=True))
        self.declare_parameter('config', str(default_config_path()), _descriptor(
            'geometry YAML file (mm, deg)', read_only=True))
        self.declare_parameter('rate_hz', 100.0, _descriptor(
            'publish rate in generate mode, Hz', read_only=True, float_range=(0.1, 10000.0)))
        self.declare_parameter('hold_s', 1.0, _descriptor(
            'time held at each end of the stroke before moving, s',
            float_range=(0.0, 3600.0)))
        self.declare_parameter('loop', False, _descriptor(
            'generate mode: repeat retract/extend cycles instead of one stroke and hold'))
        self.declare_parameter('frame_id', 'gear_base', _descriptor(
            'frame of the Cartesian outputs and markers (the plane XOY of the paper)'))
        self.declare_parameter('record_path', '', _descriptor(
            'directory to record to (rosbag2 MCAP); empty: no recording', read_only=True))
        self.declare_parameter('input_timeout_s', 0.5, _descriptor(
            'subscribe mode: input older than this is stale, s', float_range=(0.001, 3600.0)))
        self.declare_parameter('input_best_effort', False, _descriptor(
            'subscribe mode: best-effort input QoS instead of reliable', read_only=True))
        self.declare_parameter('rate_window_s', 0.05, _descriptor(
            'subscribe mode: window of the least-squares rate estimator, s', read_only=True,
            float_range=(0.001, 10.0)))
        mode = self.get_parameter('mode').value
        if mode not in ('generate', 'subscribe'):
            raise InvalidParameterValueException('mode', mode,
                                                 "expected 'generate' or 'subscribe'")
        if not self.get_parameter('frame_id').value:
            raise InvalidParameterValueException('frame_id', '', 'must not be empty')

    def _validate_parameters(self, params: list[Parameter]) -> SetParametersResult:
        for param in params:
            if param.name == 'frame_id' and not param.value:
                return SetParametersResult(successful=False, reason='frame_id must not be empty')
        return SetParametersResult(successful=True)

    def _apply_parameters(self, params: list[Parameter]) -> None:
        for param in params:
            if param.name == 'frame_id':
                self.frame_id = param.value
                for marker in self._markers.markers:
                    marker.header.frame_id = param.value
            elif param.name in ('hold_s', 'loop'):
                self.law = StrokeLaw(self.geometry, self.get_parameter('hold_s').value,
                                     self.get_parameter('loop').value)
            elif param.name == 'input_timeout_s':
                self.input_timeout_s = param.value
                self.estimator.reset_after_s = param.value

    # Inputs -----------------------------------------------------------------------------

    def _on_generate_tick(self) -> None:
        now = self.get_clock().now()
        now_ns = now.nanoseconds
        if now_ns == 0:  # sim time before the first /clock message
            return
        if self._law_start_ns is None:
            self._law_start_ns = now_ns
        sample = self.law.sample((now_ns - self._law_start_ns) * 1e-9)
        stamp = now.to_msg()
        self._input.data = sample.s_mm * M_PER_MM
        self._pub_input.publish(self._input)
        self._update(stamp, now_ns, sample)
        self._record(self._pub_input, self._input, now_ns)

    def _on_input(self, msg: Float64) -> None:
        now = self.get_clock().now()
        now_ns = now.nanoseconds
        if self._recorder is not None:
            self._recorder.write(self._input_topic, msg, now_ns)  # bad input is data too
        s_m = msg.data
        if not math.isfinite(s_m) or s_m <= 0.0:
            self._reject(f'actuator length {s_m!r} m is not a positive finite number')
            return
        s_mm = s_m / M_PER_MM
        sample = self.estimator.update(now_ns * 1e-9, s_mm)
        if self._update(now.to_msg(), now_ns, sample):
            self._last_input_ns = now_ns

    def _reject(self, reason: str) -> None:
        self._set_status(health.input_status(self.geometry, self._last_s_mm, rejected=reason))
        self.get_logger().warning(reason, throttle_duration_sec=1.0)

    def _on_stale_check(self) -> None:
        now_ns = self.get_clock().now().nanoseconds
        last = self._last_input_ns
        age_s = None if last is None else (now_ns - last) * 1e-9
        current = self._statuses.get(health.INPUT)
        if age_s is None or age_s > self.input_timeout_s:
            if current is None or current.level not in (health.STALE, health.ERROR):
                self._set_status(health.stale_input_status(self.geometry, age_s,
                                                           self.input_timeout_s))

    # The update -------------------------------------------------------------------------

    def _update(self, stamp: TimeMsg, now_ns: int, sample: ActuatorSample) -> bool:
        """Solve one sample and publish it; False if the mechanism cannot assemble there."""
        try:
            solution = solve(self.geometry, sample.s_mm, sample.s_dot_mm_s,
                             sample.s_ddot_mm_s2)
        except AssemblyError as exc:
            self.estimator.reset()  # an impossible length must not steer the rate estimate
            if exc.reason == REASON_DYAD:  # ABC closes, the dyad is at or past a dead centre
                d2 = float(d2_mm(self.geometry, sample.s_mm))
                self._set_status(health.dyad_status(self.geometry, d2, None))
            self._reject(f'actuator length {sample.s_mm * M_PER_MM!r} m rejected: '
                         f'{exc.reason}')
            return False
        state = state_si(solution)
        js = self._joint_states
        js.header.stamp = stamp
        js.header.frame_id = self.frame_id
        js.position = state.joint_position
        js.velocity = state.joint_velocity
        self._pub_joint_states.publish(js)
        self._publish_joints(stamp, state)
        self._record(self._pub_joint_states, js, now_ns)
        self._record(self._pub_joints, self._joints, now_ns)
        if self._last_marker_ns is None or now_ns - self._last_marker_ns >= MARKER_PERIOD_S * 1e9:
            self._last_marker_ns = now_ns
            self._publish_markers(stamp, state)
            self._record(self._pub_markers, self._markers, now_ns)
        self._last_s_mm = sample.s_mm
        geometry = self.geometry
        self._set_status(health.input_status(geometry, sample.s_mm,
                                             previous_position=self._gear_position))
        self._set_status(health.dyad_status(geometry, float(solution.d2_mm),
                                            float(solution.mu_H_deg)))
        self._set_status(health.transmission_b_status(geometry, float(solution.mu_B_deg)))
        return True

    def _make_joints_message(self) -> MultiDOFJointTrajectory:
        n = len(MOBILE_JOINTS)
        point = MultiDOFJointTrajectoryPoint(
            transforms=[Transform() for _ in range(n)],
            velocities=[Twist() for _ in range(n)],
            accelerations=[Twist() for _ in range(n)])
        for transform in point.transforms:
            transform.rotation.w = 1.0
        return MultiDOFJointTrajectory(joint_names=list(MOBILE_JOINTS), points=[point])

    def _publish_joints(self, stamp: TimeMsg, state: StateSI) -> None:
        msg = self._joints
        msg.header.stamp = stamp
        msg.header.frame_id = self.frame_id
        point = msg.points[0]
        for transform, velocity, acceleration, p, v, a in zip(
                point.transforms, point.velocities, point.accelerations,
                state.position_m, state.velocity_m_s, state.acceleration_m_s2, strict=True):
            translation = transform.translation
            translation.x, translation.y = p
            linear = velocity.linear
            linear.x, linear.y = v
            linear = acceleration.linear
            linear.x, linear.y = a
        self._pub_joints.publish(msg)

    def _make_markers(self) -> MarkerArray:
        def marker(marker_id: int, kind: int, ns: str) -> Marker:
            m = Marker(ns=ns, id=marker_id, type=kind, action=Marker.ADD)
            m.header.frame_id = self.frame_id
            m.pose.orientation.w = 1.0
            return m

        lines = marker(0, Marker.LINE_LIST, 'links')
        lines.scale.x = 0.01
        lines.color = ColorRGBA(r=0.2, g=0.4, b=0.9, a=1.0)
        lines.points = [Point() for _ in range(2 * len(LINKS))]
        joints = marker(1, Marker.SPHERE_LIST, 'joints')
        joints.scale.x = joints.scale.y = joints.scale.z = 0.03
        joints.color = ColorRGBA(r=0.9, g=0.5, b=0.1, a=1.0)
        names = FIXED + MOBILE_JOINTS
        joints.points = [Point() for _ in names]
        texts = []
        for i, name in enumerate(names):
            text = marker(2 + i, Marker.TEXT_VIEW_FACING, 'labels')
            text.text = name
            text.scale.z = 0.05
            text.color = ColorRGBA(r=1.0, g=1.0, b=1.0, a=1.0)
            texts.append(text)
        self._marker_names = names
        return MarkerArray(markers=[lines, joints] + texts)

    def _publish_markers(self, stamp: TimeMsg, state: StateSI) -> None:
        g = self.geometry
        where = {name: (xy[0] * M_PER_MM, xy[1] * M_PER_MM)
                 for name, xy in (('A', g.A_mm), ('C', g.C_mm), ('G', g.G_mm))}
        where.update(zip(MOBILE_JOINTS, (tuple(p) for p in state.position_m), strict=True))
        lines, joints, *texts = self._markers.markers
        for k, (a, b) in enumerate(LINKS):
            for point, name in ((lines.points[2 * k], a), (lines.points[2 * k + 1], b)):
                point.x, point.y = where[name]
        for point, text, name in zip(joints.points, texts, self._marker_names, strict=True):
            point.x, point.y = where[name]
            text.pose.position.x, text.pose.position.y = where[name]
            text.pose.position.z = 0.03
        for m in self._markers.markers:
            m.header.stamp = stamp
        self._pub_markers.publish(self._markers)

    # Diagnostics ------------------------------------------------------------------------

    def _set_status(self, status: health.Status) -> None:
        self._statuses[status.name] = status
        if status.name == health.INPUT:
            self._set_gear_position(dict(status.values)[health.GEAR_POSITION_KEY])
        if self._published_levels.get(status.name) != status.level:
            self._publish_diagnostics()

    def _set_gear_position(self, position: str) -> None:
        """Publish gear/position on change (latched, so late joiners get the last one)."""
        if position != self._gear_position:
            self._gear_position = position
            msg = String(data=position)
            self._pub_gear_position.publish(msg)
            self._record(self._pub_gear_position, msg, self.get_clock().now().nanoseconds)

    def _publish_diagnostics(self) -> None:
        array = DiagnosticArray()
        array.header.stamp = self.get_clock().now().to_msg()
        prefix = self.get_name()
        for status in self._statuses.values():
            array.status.append(DiagnosticStatus(
                level=bytes([status.level]), name=f'{prefix}: {status.name}',
                message=status.message, hardware_id=HARDWARE_ID,
                values=[KeyValue(key=k, value=v) for k, v in status.values]))
            self._published_levels[status.name] = status.level
        if array.status:
            self._pub_diagnostics.publish(array)
            self._record(self._pub_diagnostics, array, self.get_clock().now().nanoseconds)

    # Recording --------------------------------------------------------------------------

    def _open_recorder(self, record_path: str) -> None:
        """Record every output and the input to a rosbag2 directory (MCAP), if asked to."""
        if not record_path:
            return
        from gear_kinematics.bag.writer import Recorder, TopicSpec
        publishers = [self._pub_joint_states, self._pub_joints, self._pub_markers,
                      self._pub_diagnostics, self._pub_gear_position]
        specs = [TopicSpec(pub.topic_name, _type_name(pub.msg_type),
                           self.qos_latched if pub is self._pub_gear_position else (
                               self.qos_output if pub in publishers[:2] else None))
                 for pub in publishers]
        if self.mode == 'generate':
            specs.append(TopicSpec(self._pub_input.topic_name, 'std_msgs/msg/Float64',
                                   self.qos_output))
        else:
            specs.append(TopicSpec(self._input_topic, 'std_msgs/msg/Float64', self.qos_input))
        self._recorder = Recorder(record_path, topics=specs)
        # The writer thread runs Python between its I/O; a short GIL switch interval keeps
        # the publishing thread from waiting the default 5 ms behind it.
        sys.setswitchinterval(RECORDING_SWITCH_INTERVAL_S)
        self._check_recorder()
        if self._recorder.error is None:
            self.get_logger().info(f'recording to {self._recorder.file_path}')

    def _record(self, publisher: Any, msg: Any, now_ns: int) -> None:
        if self._recorder is not None:
            self._recorder.write(publisher.topic_name, msg, now_ns)

    def _check_recorder(self) -> None:
        """Raise the recorder's status; log its first error once. Publishing goes on."""
        recorder = self._recorder
        if recorder is None:
            return
        stats = recorder.stats
        values = (('path', str(recorder.directory)),
                  ('messages_written', str(sum(stats.written.values()))),
                  ('messages_dropped', str(stats.dropped)))
        error = recorder.error
        if error is None:
            self._set_status(health.Status(health.RECORDER, health.OK,
                                           f'recording to {recorder.directory}', values))
            return
        if not self._recorder_error_logged:
            self._recorder_error_logged = True
            self.get_logger().error(f'recording failed, publishing goes on: {error}')
        self._set_status(health.Status(health.RECORDER, health.ERROR, error, values))

    def _on_diagnostic_tick(self) -> None:
        self._check_recorder()
        self._publish_diagnostics()

    def close(self) -> None:
        """Finish the recording, if any: summary, indexes and metadata.yaml."""
        if self._recorder is not None:
            self._recorder.close()


def main(args: list[str] | None = None) -> int:
    """Run the node until SIGINT or SIGTERM; returns the process exit code.

    The signals only set a flag: the executor finishes the callback in hand, so no publish
    ever meets a context that a signal has already shut down.
    """
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stop.set())
    logger = rclpy.logging.get_logger(NODE_NAME)
    try:
        node = GearKinematicsNode()
    except (GearKinematicsError, ParameterException) as exc:
        logger.fatal(f'cannot start: {exc}')
        rclpy.try_shutdown()
        return 2
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        while not stop.is_set():
            executor.spin_once(timeout_sec=SPIN_PERIOD_S)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.close()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
