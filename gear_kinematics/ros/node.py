"""The live node: `ros2 run gear_kinematics node` (or `python -m gear_kinematics.ros.node`).

It takes the actuator length (subscribe mode) or generates the stroke (generate mode), solves
the linkage once per sample, and publishes the joint states, the Cartesian kinematics of
every mobile joint, RViz markers and diagnostics, all in SI units with one stamp per update.

Each message is serialized once, by :mod:`gear_kinematics.wire.encode`; the node publishes
those bytes raw and records the same bytes. In subscribe mode :func:`main` runs
:class:`InputLoop`: it waits on the input and the node's other entities, takes every input
sample waiting and solves them, or only the newest when more than :data:`MAX_BATCH_SOLVED`
waited: input that comes faster than the node can solve never builds a lag (the newest
sample wins, and the ``Input overrun`` status says so). Timers and the parameter services
are left to an ordinary executor.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
import math
import signal
import statistics
import sys
import threading
import time
from typing import Any, NamedTuple, TYPE_CHECKING

from diagnostic_msgs.msg import DiagnosticArray
import rclpy
from rclpy.event_handler import (
    PublisherEventCallbacks,
    QoSRequestedIncompatibleQoSInfo,
    SubscriptionEventCallbacks,
)
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.publisher import Publisher
from rclpy.qos import qos_policy_name_from_kind
from rclpy.qos_overriding_options import InvalidQosOverridesError
from rclpy.signals import SignalHandlerOptions
from rclpy.subscription import Subscription
from rclpy.utilities import try_shutdown
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, String
from trajectory_msgs.msg import MultiDOFJointTrajectory
from visualization_msgs.msg import MarkerArray

from gear_kinematics.errors import (
    AssemblyError,
    GearKinematicsError,
    InputMessageError,
    Loop,
    one_line,
)
from gear_kinematics.model.actuator import ActuatorSample, RateEstimator, StrokeLaw
from gear_kinematics.model.config import default_config_path, load_geometry
from gear_kinematics.model.kinematics import d2_mm, solve_scalar
from gear_kinematics.model.topology import MOBILE_JOINTS
from gear_kinematics.ros import diagnostics as health
from gear_kinematics.ros import endpoints, parameters, qos
from gear_kinematics.ros.console import StatusLine
from gear_kinematics.ros.input_loop import (
    InputLoop,
    SPIN_PERIOD_S,
    take_waiting,
    TakenByTheLoop,
)
from gear_kinematics.ros.markers import MechanismMarkers
from gear_kinematics.ros.updater import DelayBounds, FrequencyBounds, TopicStatus
from gear_kinematics.wire import msgdefs, topics
from gear_kinematics.wire.encode import (
    diagnostic_array_cdr,
    DiagnosticStatusData,
    float64_cdr,
    float64_value,
    JointStateTemplate,
    JointTrajectoryTemplate,
    string_cdr,
)
from gear_kinematics.wire.joint_state_input import read_actuator
from gear_kinematics.wire.si import JOINT_NAMES, M_PER_MM, state_si

if TYPE_CHECKING:
    from gear_kinematics.ros.live import LiveView

NODE_NAME = 'gear_kinematics'
HARDWARE_ID = 'landing_gear_retraction_linkage'

MARKER_PERIOD_S = 0.1        # markers are decimated to 10 Hz
_MARKER_PERIOD_NS = int(MARKER_PERIOD_S * 1e9)
DIAGNOSTIC_PERIOD_S = 1.0    # default of diagnostic_updater.period
#: input_type -> (message type, topic): a length in m, or a stamped JointState (actuator_ab).
INPUT_LENGTH, INPUT_JOINT_STATE = parameters.INPUT_LENGTH, parameters.INPUT_JOINT_STATE
INPUT_TYPES = {INPUT_LENGTH: (Float64, topics.INPUT),
               INPUT_JOINT_STATE: (JointState, topics.INPUT_JOINT_STATE)}
STALE_CHECK_PERIOD_S = 0.05
MAX_PATH_SAMPLES = 100_000   # callback-path durations kept per diagnostic window
#: Input samples found waiting at one wake-up that are all solved (a short stall of the
#: node, samples that waited for it to start); more: only the newest. The larger, the longer
#: a stall it rides out without skipping; the smaller, the smaller the lag under overload.
MAX_BATCH_SOLVED = 16

class _Window:
    """Input counts over one diagnostic window (wall time), for the Input overrun status."""

    __slots__ = ('start_s', 'received', 'processed', 'busy_ns', 'paths_ns')

    def __init__(self) -> None:
        self.start_s = time.monotonic()
        self.received = 0
        self.processed = 0
        self.busy_ns = 0
        self.paths_ns: list[int] = []


class _Latest(NamedTuple):
    """The last solved sample, from which its statuses are built when they are published."""

    s_mm: float
    d2_mm: float
    mu_H_deg: float
    mu_B_deg: float
    previous_position: str | None


class GearKinematicsNode(Node):
    """Mechanism-state publisher for a landing-gear retraction linkage.

    Parameters
    ----------
    take_input_in_loop : bool
        Subscribe mode: leave the input subscription to :class:`InputLoop` (what
        :func:`main` does) instead of to an executor's callbacks.
    **kwargs
        Passed to :class:`rclpy.node.Node`.

    Raises
    ------
    GearKinematicsError
        If the geometry file cannot be loaded (a one-line reason).
    ParameterException
        If a parameter given at start is of the wrong type or out of its declared range.
    """

    def __init__(self, *, take_input_in_loop: bool = False, managed: bool = False,
                 **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self._managed = managed
        self._take_input_in_loop = take_input_in_loop
        self.add_on_set_parameters_callback(parameters.validate)
        self.add_pre_set_parameters_callback(parameters.coerce)
        parameters.declare(self, fixed=not managed)
        self.add_post_set_parameters_callback(self._apply_parameters)
        self._ros_clock = self.get_clock()
        self._sim_time = bool(self.get_parameter('use_sim_time').value)
        self.configured = False
        self.input_subscription: Subscription | None = None
        self._recorder: Any = None
        self._live: LiveView | None = None
        self._console: StatusLine | None = None
        self._activation_timers: list[Any] = []
        self._publishers_made: list[Publisher] = []
        self._qos_events = endpoints.QosEvents()
        self._topic_status: TopicStatus | None = None
        if not managed:
            self.configure_gear()
            self.activate_gear(self.get_parameter('record_path').value)

    # Life cycle: the plain node runs configure and activate at start --------------------

    def configure_gear(self) -> None:
        """Load and check the geometry and make the publishers (on_configure).

        Raises
        ------
        GearKinematicsError
            If the geometry file cannot be loaded or a QoS override is invalid (one line).
        """
        self.mode: str = self.get_parameter('mode').value
        self.input_type: str = self.get_parameter('input_type').value
        self.geometry_path = self.get_parameter('config').value or str(default_config_path())
        self.geometry = load_geometry(self.geometry_path)
        try:
            with open(self.geometry_path, 'rb') as stream:
                self.geometry_bytes = stream.read()  # recorded: sha256 and attachment
        except OSError as exc:
            raise GearKinematicsError(f'{self.geometry_path}: cannot read: '
                                      f'{one_line(exc)}') from None
        self._limits = health.limits(self.geometry)
        self.rate_hz = self._float('rate_hz')
        self.frame_id: str = self.get_parameter('frame_id').value
        self.input_timeout_s = self._float('input_timeout_s')
        self.law = StrokeLaw(self.geometry, self._float('hold_s'),
                             self.get_parameter('loop').value)
        self.estimator = RateEstimator(self._float('rate_window_s'),
                                       reset_after_s=self.input_timeout_s)
        self._frequency_bounds = self._rate_bounds()
        try:
            self._delay_bounds = DelayBounds(self._float('input_delay.min_s'),
                                             self._float('input_delay.max_s'))
        except ValueError as exc:
            raise GearKinematicsError(f'input_delay: {exc}') from None

        self._pub_joint_states = self._publisher(JointState, topics.JOINT_STATES)
        self._pub_joints = self._publisher(MultiDOFJointTrajectory, topics.JOINTS)
        self._pub_markers = self._publisher(MarkerArray, topics.MARKERS)
        self._pub_diagnostics = self._publisher(DiagnosticArray, topics.DIAGNOSTICS)
        self._pub_gear_position = self._publisher(String, topics.GEAR_POSITION)
        self._joint_states_topic = self._pub_joint_states.topic_name
        self._joints_topic = self._pub_joints.topic_name
        self._joint_states = JointStateTemplate(JOINT_NAMES, self.frame_id)
        self._joints = JointTrajectoryTemplate(MOBILE_JOINTS, self.frame_id)
        self._markers = MechanismMarkers(self.geometry, self.frame_id)
        if self.mode == 'generate':
            self._pub_input = self._publisher(Float64, topics.INPUT)
            self._input_topic = self._pub_input.topic_name
        else:
            msg_type, topic = INPUT_TYPES[self.input_type]
            self._input_topic = self.resolve_topic_name(topic)
        self._reset_state()
        self.configured = True
        self.get_logger().info(
            f'{self.mode} mode, geometry {self.geometry_path}, '
            f'stroke {self.geometry.s0_mm:.3f} -> {self.geometry.s_end_mm:.3f} mm, '
            f'frame {self.frame_id}')

    def _reset_state(self) -> None:
        self._last_marker_ns: int | None = None
        self._gear_position: str | None = None
        self._recorder_error_logged = False
        self._statuses: dict[str, health.Status] = {}
        self._published_levels: dict[str, int] = {}
        self._latest: _Latest | None = None
        self._last_input_ns: int | None = None
        self._last_s_mm = self.geometry.s0_mm
        self._window = _Window()
        self._window_p50s_us: list[float] = []
        self._statuses[endpoints.QOS] = self._qos_events.status()

    def activate_gear(self, record_path: str) -> None:
        """Start the law or the input, and record to ``record_path`` if set (on_activate).

        Raises
        ------
        GearKinematicsError
            If a QoS override of the input is invalid (one line).
        """
        self._reset_state()
        self._open_views()
        timers = self._activation_timers
        if self.mode == 'generate':
            self._law_start_ns: int | None = None
            timers.append(self.create_timer(1.0 / self.rate_hz, self._on_generate_tick))
        else:
            msg_type, topic = INPUT_TYPES[self.input_type]
            self._input_qos = qos.fresh(qos.input_qos())
            self.input_subscription = self._endpoint(
                lambda qos_profile, options, events: self.create_subscription(
                    msg_type, topic, self._on_input_message, qos_profile, raw=True,
                    callback_group=TakenByTheLoop() if self._take_input_in_loop else None,
                    qos_overriding_options=options, event_callbacks=events),
                topic, self._input_qos, endpoints.SUBSCRIPTION)
            self._input_topic = self.input_subscription.topic_name
            self._topic_status = TopicStatus(
                self._input_topic, self._frequency_bounds,
                self._delay_bounds if self.input_type == INPUT_JOINT_STATE else None,
                self.now_ns())
            # diagnostic_updater announces a task added as OK 'Node starting up'
            self._statuses[self._topic_status.name] = health.Status(
                self._topic_status.name, health.OK, 'Node starting up', ())
            self._set_status(health.stale_input_status(self.geometry, None,
                                                       self.input_timeout_s))
            self._set_status(self._overrun_status(reset=False))
            timers.append(self.create_timer(STALE_CHECK_PERIOD_S, self._on_stale_check))
        self._open_recorder(record_path)
        timers.append(self.create_timer(self._float('diagnostic_updater.period'),
                                        self._on_diagnostic_tick))

    def deactivate_gear(self) -> None:
        """Stop the law or the input and finish the recording (on_deactivate)."""
        for timer in self._activation_timers:
            self.destroy_timer(timer)
        self._activation_timers.clear()
        if self.input_subscription is not None:
            self.destroy_subscription(self.input_subscription)
            self.input_subscription = None
        self._topic_status = None
        self.close()

    def cleanup_gear(self) -> None:
        """Release everything configure made (on_cleanup, on_shutdown)."""
        self.deactivate_gear()
        for publisher in self._publishers_made:
            self.destroy_publisher(publisher)
        self._publishers_made.clear()
        self.configured = False

    def _rate_bounds(self) -> FrequencyBounds:
        max_hz = self._float('input_rate.max_hz')
        try:
            return FrequencyBounds(self._float('input_rate.min_hz'),
                                   max_hz if max_hz > 0.0 else math.inf,
                                   self._float('input_rate.tolerance'),
                                   int(self.get_parameter('input_rate.window_size').value))
        except ValueError as exc:
            raise GearKinematicsError(f'input_rate: {exc}') from None

    def _endpoint(self, make: Callable[[Any, Any, Any], Any], topic: str, profile: Any,
                  kind: str) -> Any:
        """Make a publisher or subscription with QoS overrides and incompatible-QoS events."""
        resolved = self.resolve_topic_name(topic)

        def incompatible(info: QoSRequestedIncompatibleQoSInfo) -> None:
            line = self._qos_events.incompatible(resolved, kind, info.total_count,
                                                 qos_policy_name_from_kind(
                                                     info.last_policy_kind))
            self.get_logger().warning(f'incompatible QoS: {line}')
            self._set_status(self._qos_events.status())

        events: Any = (PublisherEventCallbacks(incompatible_qos=incompatible)
                       if kind == endpoints.PUBLISHER
                       else SubscriptionEventCallbacks(incompatible_qos=incompatible))
        try:
            return make(profile, qos.overriding_options(), events)
        except (InvalidQosOverridesError, RuntimeError) as exc:  # rclpy's, for a bad value
            raise GearKinematicsError(f'QoS override for {kind} {resolved}: '
                                      f'{one_line(exc)}') from None

    def _publisher(self, msg_type: Any, topic: str) -> Publisher:
        create = self._create_publisher_for_gear
        publisher: Publisher = self._endpoint(
            lambda qos_profile, options, events: create(
                msg_type, topic, qos_profile, qos_overriding_options=options,
                event_callbacks=events),
            topic, qos.fresh(qos.PUBLISHED[topic]), endpoints.PUBLISHER)
        self._publishers_made.append(publisher)
        return publisher

    def _create_publisher_for_gear(self, *args: Any, **kwargs: Any) -> Publisher:
        """A plain publisher; the managed node makes lifecycle publishers instead."""
        return self.create_publisher(*args, **kwargs)

    # Parameters -------------------------------------------------------------------------

    def _float(self, name: str) -> float:
        return float(self.get_parameter(name).value)

    def _apply_parameters(self, params: list[Parameter]) -> None:
        for param in params:
            if param.name == 'frame_id':
                self.frame_id = param.value
                # The layouts hold the frame: rebuilt here, off the per-sample path.
                self._joint_states = JointStateTemplate(JOINT_NAMES, self.frame_id)
                self._joints = JointTrajectoryTemplate(MOBILE_JOINTS, self.frame_id)
                self._markers.frame_id = self.frame_id
                if self._live is not None:
                    self._live.frame_id = self.frame_id
            elif param.name in ('hold_s', 'loop'):
                self.law = StrokeLaw(self.geometry, self._float('hold_s'),
                                     self.get_parameter('loop').value)
            elif param.name == 'use_sim_time':
                self._sim_time = bool(param.value)
            elif param.name == 'input_timeout_s':
                self.input_timeout_s = float(param.value)
                self.estimator.reset_after_s = self.input_timeout_s

    # Inputs -----------------------------------------------------------------------------

    def _on_generate_tick(self) -> None:
        now_ns = self.now_ns()
        if now_ns == 0:  # sim time before the first /clock message
            return
        if self._law_start_ns is None:
            self._law_start_ns = now_ns
        sample = self.law.sample((now_ns - self._law_start_ns) * 1e-9)
        data = float64_cdr(sample.s_mm * M_PER_MM)
        self._pub_input.publish(data)
        self._update(now_ns, sample)
        self._record(self._input_topic, data, now_ns)

    def _on_input_message(self, data: bytes) -> None:
        """Subscribe mode under an executor: this sample and every other one waiting."""
        entry_ns = time.perf_counter_ns()
        batch = [data]
        subscription = self.input_subscription
        if subscription is not None:
            batch += take_waiting(subscription, qos.INPUT_DEPTH - 1)
        if self.configured and self.input_subscription is not None:
            self.take_inputs(batch, entry_ns)

    def now_ns(self) -> int:
        """The node's clock, ns: the system clock unless use_sim_time (then /clock)."""
        # rcl's system time is CLOCK_REALTIME, which time.time_ns() reads in 1/40 the time.
        return self._ros_clock.now().nanoseconds if self._sim_time else time.time_ns()

    def take_inputs(self, batch: Sequence[bytes], entry_ns: int) -> None:
        """Handle the input samples taken at once, oldest first: record all, solve some.

        A batch of at most :data:`MAX_BATCH_SOLVED` samples is solved whole (a short stall,
        or samples that waited for the node to start). A longer one means the node fell
        behind (input faster than it can solve): only its newest sample is solved. The
        newest sample wins, the others are recorded but not solved, and the Input overrun
        status turns WARN. So no lag builds up: it stays below about MAX_BATCH_SOLVED solves.

        Parameters
        ----------
        batch : sequence of bytes
            Raw std_msgs/Float64 CDR, as taken from the subscription.
        entry_ns : int
            ``time.perf_counter_ns()`` when taking began: the callback path's start.
        """
        now_ns = self.now_ns()
        window = self._window
        window.received += len(batch)
        topic_status = self._topic_status
        if topic_status is not None:
            topic_status.frequency.count += len(batch)
        behind = len(batch) > MAX_BATCH_SOLVED
        if behind:  # skipped samples are recorded all the same: bad or late input is data too
            for data in batch[:-1]:
                self._record(self._input_topic, data, now_ns)
            batch = batch[-1:]
        paths = window.paths_ns
        log_ns = now_ns
        for i, data in enumerate(batch):
            window.processed += 1
            solve_ns = now_ns if i == 0 else self.now_ns()
            # Each solved input is recorded at a time of its own, just before its outputs,
            # so that a reader pairs every output with its input by log time.
            log_ns = max(solve_ns, log_ns + 1) if i else solve_ns
            self._record(self._input_topic, data, log_ns)
            self._take_one(data, solve_ns, log_ns)
            done_ns = time.perf_counter_ns()
            took_ns = done_ns - entry_ns
            entry_ns = done_ns
            window.busy_ns += took_ns
            if len(paths) < MAX_PATH_SAMPLES:
                paths.append(took_ns)
        if behind and self._published_levels.get(health.OVERRUN) != health.WARN:
            self._set_status(self._overrun_status(reset=False))  # now, not at the next tick

    def _take_one(self, data: bytes, now_ns: int, log_ns: int) -> None:
        stamp_ns = now_ns
        s_dot_m_s: float | None = None
        if self.input_type == INPUT_JOINT_STATE:
            try:
                stamped = read_actuator(data)
            except InputMessageError as exc:
                self._reject(str(exc))
                return
            s_m, s_dot_m_s = stamped.s_m, stamped.s_dot_m_s
            topic_status = self._topic_status
            if topic_status is not None and topic_status.stamps is not None:
                topic_status.stamps.tick(stamped.stamp_ns, now_ns)
            if stamped.stamp_ns:  # an unset stamp (0): the outputs get the receipt time
                stamp_ns = stamped.stamp_ns
        else:
            try:
                s_m = float64_value(data)
            except ValueError as exc:
                self._reject(f'input rejected: {exc}')
                return
        if not math.isfinite(s_m) or s_m <= 0.0:
            self._reject(f'actuator length {s_m!r} m is not a positive finite number')
            return
        # The rate estimator runs on receipt times (a driver's stamps may jump or repeat);
        # a velocity in the message is taken as it is.
        sample = self.estimator.update(now_ns * 1e-9, s_m / M_PER_MM)
        if s_dot_m_s is not None:
            sample = sample._replace(s_dot_mm_s=s_dot_m_s / M_PER_MM)
        if self._update(now_ns, sample, stamp_ns, log_ns):
            self._last_input_ns = now_ns

    def _reject(self, reason: str) -> None:
        self._build_sample_statuses()
        self._set_status(health.input_status(self.geometry, self._last_s_mm, rejected=reason))
        self.get_logger().warning(reason, throttle_duration_sec=1.0)

    def _on_stale_check(self) -> None:
        now_ns = self.now_ns()
        last = self._last_input_ns
        age_s = None if last is None else (now_ns - last) * 1e-9
        if age_s is None or age_s > self.input_timeout_s:
            if self._current_input_level() not in (health.STALE, health.ERROR):
                self._build_sample_statuses()
                self._set_status(health.stale_input_status(self.geometry, age_s,
                                                           self.input_timeout_s))

    def _current_input_level(self) -> int | None:
        if self._latest is not None:
            return health.input_level(self._limits, self._latest.s_mm)
        current = self._statuses.get(health.INPUT)
        return None if current is None else current.level

    # The update -------------------------------------------------------------------------

    def _update(self, now_ns: int, sample: ActuatorSample, stamp_ns: int | None = None,
                log_ns: int | None = None) -> bool:
        """Solve one sample and publish it; False if the mechanism cannot assemble there.

        The outputs are stamped ``stamp_ns`` (the input's own stamp, for stamped input) or
        ``now_ns``; they are recorded at ``log_ns`` (default ``now_ns``): the log time of
        their input.
        """
        stamp = now_ns if stamp_ns is None else stamp_ns
        log_ns = now_ns if log_ns is None else log_ns
        try:
            solution = solve_scalar(self.geometry, sample.s_mm, sample.s_dot_mm_s,
                                    sample.s_ddot_mm_s2)
        except AssemblyError as exc:
            self.estimator.reset()  # an impossible length must not steer the rate estimate
            self._build_sample_statuses()
            if exc.loop is Loop.DYAD:  # ABC closes, the dyad is at or past a dead centre
                d2 = float(d2_mm(self.geometry, sample.s_mm))
                self._set_status(health.dyad_status(self.geometry, d2, None))
            self._reject(f'actuator length {sample.s_mm * M_PER_MM!r} m rejected: '
                         f'{exc.reason}')
            return False
        state = state_si(solution)
        joint_states = self._joint_states.encode(stamp, state.joint_position,
                                                 state.joint_velocity)
        self._pub_joint_states.publish(joint_states)
        joints = self._joints.encode(stamp, state.position_xy_m, state.velocity_xy_m_s,
                                     state.acceleration_xy_m_s2)
        self._pub_joints.publish(joints)
        recorder = self._recorder
        if recorder is not None:
            recorder.write(self._joint_states_topic, joint_states, log_ns)
            recorder.write(self._joints_topic, joints, log_ns)
        live = self._live
        if live is not None:
            live.publish(self._joint_states_topic, joint_states, log_ns)
            live.publish(self._joints_topic, joints, log_ns)
        last_marker = self._last_marker_ns
        if last_marker is None or now_ns - last_marker >= _MARKER_PERIOD_NS \
                or now_ns < last_marker:
            self._last_marker_ns = now_ns
            markers = self._markers.encode(stamp, state)
            self._pub_markers.publish(markers)
            self._record(self._pub_markers.topic_name, markers, now_ns)
        s_mm = sample.s_mm
        self._last_s_mm = s_mm
        # Levels only, per sample; the statuses' text is built when they are published.
        lim = self._limits
        previous = self._gear_position
        self._latest = _Latest(s_mm, solution.d2_mm, solution.mu_H_deg, solution.mu_B_deg,
                               previous)
        position = health.gear_position(self.geometry, s_mm, previous)
        if position != previous:
            self._publish_gear_position(position)
        levels = self._published_levels
        if (levels.get(health.INPUT) != health.input_level(lim, s_mm)
                or levels.get(health.DYAD) != health.dyad_level(lim, solution.d2_mm,
                                                                 solution.mu_H_deg)
                or levels.get(health.TRANSMISSION_B) != health.transmission_b_level(
                    lim, solution.mu_B_deg)):
            self._publish_diagnostics()
        if live is not None:
            live.update(state, health.dyad_level(lim, solution.d2_mm, solution.mu_H_deg),
                        now_ns, stamp)
        if self._console is not None:
            self._console.sample(s_mm, solution.d2_mm, solution.mu_H_deg, self._gear_position)
        return True

    def _publish_gear_position(self, position: str) -> None:
        """Publish gear/position on change (latched, so late joiners get the last one)."""
        self._gear_position = position
        data = string_cdr(position)
        self._pub_gear_position.publish(data)
        self._record(self._pub_gear_position.topic_name, data, self.now_ns())

    # Diagnostics ------------------------------------------------------------------------

    def _build_sample_statuses(self) -> None:
        """Turn the last solved sample into its three statuses (at publish time only)."""
        latest = self._latest
        if latest is None:
            return
        self._latest = None
        g = self.geometry
        self._statuses[health.INPUT] = health.input_status(
            g, latest.s_mm, previous_position=latest.previous_position)
        self._statuses[health.DYAD] = health.dyad_status(g, latest.d2_mm, latest.mu_H_deg)
        self._statuses[health.TRANSMISSION_B] = health.transmission_b_status(
            g, latest.mu_B_deg)

    def _set_status(self, status: health.Status) -> None:
        self._statuses[status.name] = status
        if self._console is not None:
            self._console.set_status(status)
        if status.name == health.INPUT:
            position = dict(status.values)[health.GEAR_POSITION_KEY]
            if position != self._gear_position:
                self._publish_gear_position(position)
        if self._published_levels.get(status.name) != status.level:
            self._publish_diagnostics()

    def _overrun_status(self, *, reset: bool) -> health.Status:
        window = self._window
        paths = window.paths_ns
        p50_us = statistics.median(paths) * 1e-3 if paths else None
        status = health.overrun_status(
            window_s=time.monotonic() - window.start_s, received=window.received,
            processed=window.processed, busy_s=window.busy_ns * 1e-9,
            callback_p50_us=p50_us, input_depth=qos.INPUT_DEPTH)
        if reset:
            if p50_us is not None:
                self._window_p50s_us.append(p50_us)
            self._window = _Window()
        return status

    def _publish_diagnostics(self) -> None:
        self._build_sample_statuses()
        now_ns = self.now_ns()
        prefix = self.get_name()
        array = []
        for status in self._statuses.values():
            array.append(DiagnosticStatusData(status.level, f'{prefix}: {status.name}',
                                              status.message, HARDWARE_ID, status.values))
            self._published_levels[status.name] = status.level
        if array:
            data = diagnostic_array_cdr(now_ns, array)
            self._pub_diagnostics.publish(data)
            self._record(self._pub_diagnostics.topic_name, data, now_ns)

    def _on_diagnostic_tick(self) -> None:
        self._check_recorder(publish=False)
        if self.input_subscription is not None:
            self._statuses[health.OVERRUN] = self._overrun_status(reset=True)
        if self._topic_status is not None:  # once per period: each run shifts its window
            self._statuses[self._topic_status.name] = self._topic_status.run(self.now_ns())
        self._publish_diagnostics()

    def callback_path_median_us(self) -> float | None:
        """Median over the diagnostic windows so far of each one's callback-path median, us."""
        return statistics.median(self._window_p50s_us) if self._window_p50s_us else None

    # Recording --------------------------------------------------------------------------

    def _open_recorder(self, record_path: str) -> None:
        """Record every output and the input to a rosbag2 directory (MCAP), if asked to."""
        if not record_path:
            return
        from gear_kinematics.bag.writer import Recorder, TopicSpec
        outputs: list[tuple[Publisher, str, str]] = [
            (self._pub_joint_states, msgdefs.JOINT_STATE, topics.JOINT_STATES),
            (self._pub_joints, msgdefs.MULTI_DOF_JOINT_TRAJECTORY, topics.JOINTS),
            (self._pub_markers, msgdefs.MARKER_ARRAY, topics.MARKERS),
            (self._pub_diagnostics, msgdefs.DIAGNOSTIC_ARRAY, topics.DIAGNOSTICS),
            (self._pub_gear_position, msgdefs.STRING, topics.GEAR_POSITION)]
        from gear_kinematics.bag import provenance
        # The profiles in force: rclpy wrote the QoS overrides into them.
        specs = [TopicSpec(pub.topic_name, type_name, pub.qos_profile)
                 for pub, type_name, topic in outputs]
        if self.mode == 'generate':
            specs.append(TopicSpec(self._input_topic, msgdefs.FLOAT64,
                                   self._pub_input.qos_profile))
        else:
            input_type = (msgdefs.JOINT_STATE if self.input_type == INPUT_JOINT_STATE
                          else msgdefs.FLOAT64)
            specs.append(TopicSpec(self._input_topic, input_type, self._input_qos))
        self._recorder = Recorder(
            record_path, topics=specs,
            custom_data=provenance.custom_data(self.geometry_bytes, self.parameter_values()),
            attachments=[provenance.geometry_attachment(self.geometry_bytes, self.now_ns())])
        self._check_recorder(publish=True)
        if self._recorder.error is None:
            self.get_logger().info(f'recording to {self._recorder.file_path}')

    def parameter_values(self) -> dict[str, Any]:
        """Every parameter's value, by name (recorded as the bag's custom_data)."""
        return {name: self.get_parameter(name).value
                for name in sorted(self._parameters)}  # rclpy's declared parameters

    def _record(self, topic: str, data: bytes, now_ns: int) -> None:
        """Record a published message and serve it to the live view, if either is on."""
        if self._recorder is not None:
            self._recorder.write(topic, data, now_ns)
        if self._live is not None:
            self._live.publish(topic, data, now_ns)

    def _check_recorder(self, *, publish: bool) -> None:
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
            status = health.Status(health.RECORDER, health.OK,
                                   f'recording to {recorder.directory}', values)
        else:
            if not self._recorder_error_logged:
                self._recorder_error_logged = True
                self.get_logger().error(f'recording failed, publishing goes on: {error}')
            status = health.Status(health.RECORDER, health.ERROR, error, values)
        if publish:
            self._set_status(status)
        else:
            self._statuses[health.RECORDER] = status

    # Live view and status line ------------------------------------------------------------

    def _open_views(self) -> None:
        """Open the status line and the live view, as their parameters say.

        The terminal status line (ros/console.py) if console_status; the live view
        (ros/live.py: every topic to Foxglove clients) if foxglove_port is set. A server
        that cannot start (its port in use, say) is one error line, and the node goes on
        without it: publishing and recording are its job, the live view a window.
        """
        if parameters.console_status(self):
            recording = bool(self.get_parameter('record_path').value)
            self._console = StatusLine(
                mode=self.mode, limits=self._limits, stream=sys.stdout,
                recorded=self._messages_recorded if recording else None)
        port = parameters.foxglove_port(self)
        if port is None:
            return
        from gear_kinematics.ros.live import LiveTopic, LiveView, LiveViewError, sdk_log_to
        served = [LiveTopic.of_type(pub.topic_name, type_name,
                                    latched=pub is self._pub_gear_position)
                  for pub, type_name in ((self._pub_joint_states, msgdefs.JOINT_STATE),
                                         (self._pub_joints, msgdefs.MULTI_DOF_JOINT_TRAJECTORY),
                                         (self._pub_markers, msgdefs.MARKER_ARRAY),
                                         (self._pub_diagnostics, msgdefs.DIAGNOSTIC_ARRAY),
                                         (self._pub_gear_position, msgdefs.STRING))]
        input_type = (msgdefs.JOINT_STATE if self.mode == 'subscribe'
                      and self.input_type == INPUT_JOINT_STATE else msgdefs.FLOAT64)
        served.append(LiveTopic.of_type(self._input_topic, input_type))
        try:
            self._live = LiveView(host=self.get_parameter('foxglove_host').value, port=port,
                                  topics=served, frame_id=self.frame_id,
                                  geometry=self.geometry, log=sdk_log_to(self.get_logger()))
        except LiveViewError as exc:
            self.get_logger().error(f'live view off: {exc}')
            return
        self.get_logger().info(f'live view at {self._live.url} (Foxglove app: Open connection, '
                               'Foxglove WebSocket)')

    def _messages_recorded(self) -> int:
        """Messages recorded so far (read by the status line's thread)."""
        recorder = self._recorder
        return 0 if recorder is None else sum(recorder.stats.written.values())

    def close(self) -> None:
        """Finish the recording, if any (summary, indexes, metadata.yaml); stop the views."""
        console, self._console = self._console, None
        if console is not None:
            console.close()
        live, self._live = self._live, None
        if live is not None:
            live.close()
        if self._recorder is not None:
            self._recorder.close()
            self._recorder = None


def main(args: list[str] | None = None) -> int:
    """Run the node until SIGINT or SIGTERM; returns the process exit code.

    The signals only set a flag: the loop finishes the sample in hand, so no publish ever
    meets a context that a signal has already shut down.
    """
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stop.set())
    logger = rclpy.logging.get_logger(NODE_NAME)
    try:
        node = GearKinematicsNode(take_input_in_loop=True)
    except (GearKinematicsError, ParameterException) as exc:
        logger.fatal(f'cannot start: {exc}')
        try_shutdown()
        return 2
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        if node.input_subscription is not None:
            InputLoop(node, executor, limit=qos.INPUT_DEPTH).spin(stop.is_set)
        else:
            while not stop.is_set():
                executor.spin_once(timeout_sec=SPIN_PERIOD_S)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        median = node.callback_path_median_us()
        if median is not None:
            node.get_logger().info(f'callback path median {median:.1f} us (median of the '
                                   f'{DIAGNOSTIC_PERIOD_S:g} s windows)')
        node.close()
        executor.shutdown()
        node.destroy_node()
        try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
