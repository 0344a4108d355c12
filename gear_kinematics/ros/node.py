"""The live node: `ros2 run gear_kinematics node` (or `python -m gear_kinematics.ros.node`).

It takes the actuator length (subscribe mode), generates the stroke (generate mode) or
moves the actuator on the gear lever (command mode), and for each sample
(:meth:`GearKinematicsNode._update`):

1. solves the linkage once (:func:`~gear_kinematics.model.kinematics.solve_scalar`) and
   converts that state to SI (:func:`~gear_kinematics.wire.si.state_si`);
2. encodes joint_states and mechanism/joints from it (ros/samples.py, the templates of
   wire/encode.py), publishes those bytes raw and records the same bytes (ros/sinks.py); with
   a ``loads`` section in the geometry file also the forces (ros/loads.py): F in
   joint_states' effort and the reactions at A, C and G;
3. hands the same state to the markers (10 Hz), the live view and the status line, and the
   levels to the diagnostics (ros/updater.py's Updater).

In subscribe mode the input loop (ros/input_loop.py) takes every sample waiting; past
:data:`MAX_BATCH_SOLVED` only the newest is solved, so input faster than the node never builds
a lag (Input overrun says so). The lever, the transit monitor and the faults (command and
subscribe modes) are ros/command.py's.
"""

from __future__ import annotations

from collections.abc import Sequence
import math
import sys
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.publisher import Publisher
from rclpy.subscription import Subscription
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64, String
from visualization_msgs.msg import MarkerArray

from gear_kinematics.errors import (
    AssemblyError,
    GearKinematicsError,
    InputMessageError,
    Loop,
    one_line,
    ParameterError,
)
from gear_kinematics.model.actuator import ActuatorSample, RateEstimator, StrokeLaw
from gear_kinematics.model.config import default_config_path, load_config
from gear_kinematics.model.dyad import analyse_dyad
from gear_kinematics.model.kinematics import d2_mm, ScalarSolution, solve_scalar
from gear_kinematics.ros import command, parameters, qos
from gear_kinematics.ros import diagnostics as health
from gear_kinematics.ros.input_loop import run_until_signal, TakenByTheLoop
from gear_kinematics.ros.markers import MechanismMarkers
from gear_kinematics.ros.samples import SampleTopics
from gear_kinematics.ros.sinks import ServedTopic, Sinks
from gear_kinematics.ros.updater import TopicStatus, Updater
from gear_kinematics.wire import msgdefs, topics
from gear_kinematics.wire.decode import read_input
from gear_kinematics.wire.encode import float64_cdr
from gear_kinematics.wire.serialize import (
    diagnostic_array_cdr,
    DiagnosticStatusData,
    string_cdr,
)
from gear_kinematics.wire.si import M_PER_MM, state_si

NODE_NAME = 'gear_kinematics'
HARDWARE_ID = 'landing_gear_retraction_linkage'

MARKER_PERIOD_S = 0.1        # markers are decimated to 10 Hz
_MARKER_PERIOD_NS = int(MARKER_PERIOD_S * 1e9)
#: input_type -> (message type, topic, its name): a length in m, or a stamped JointState.
INPUT_LENGTH, INPUT_JOINT_STATE = parameters.INPUT_LENGTH, parameters.INPUT_JOINT_STATE
INPUT_TYPES = {INPUT_LENGTH: (Float64, topics.INPUT, msgdefs.FLOAT64),
               INPUT_JOINT_STATE: (JointState, topics.INPUT_JOINT_STATE, msgdefs.JOINT_STATE)}
STALE_CHECK_PERIOD_S = 0.05
#: Input samples found waiting at one wake-up that are all solved (a short stall of the
#: node, samples that waited for it to start); more: only the newest. The larger, the longer
#: a stall it rides out without skipping; the smaller, the smaller the lag under overload.
MAX_BATCH_SOLVED = 32

#: The last sample (s_mm, its solution, the position before it): a tuple, made every sample.
_Latest = tuple[float, ScalarSolution, 'str | None']


class GearKinematicsNode(Node):
    """Mechanism-state publisher for a landing-gear retraction linkage.

    Subscribe mode's input is taken by :class:`~gear_kinematics.ros.input_loop.InputLoop`
    (:func:`main` spins the node with it), which hands it to :meth:`take_inputs`.

    Parameters
    ----------
    managed : bool
        Leave configure and activate to the lifecycle (the managed node).
    **kwargs
        Passed to :class:`rclpy.node.Node`.

    Raises
    ------
    GearKinematicsError
        If the geometry file cannot be loaded (a one-line reason).
    ParameterException
        If a parameter given at start is of the wrong type or out of its declared range.
    """

    def __init__(self, *, managed: bool = False, **kwargs: Any) -> None:
        overrides = parameters.given_overrides(NODE_NAME, kwargs)
        parameters.check_start_values(overrides)
        super().__init__(NODE_NAME, **kwargs)
        self._managed = managed
        self.add_on_set_parameters_callback(parameters.validate)
        self.add_pre_set_parameters_callback(parameters.coerce)
        parameters.declare(self, fixed=not managed)
        self._unknown_parameters = parameters.unknown_parameters(self, overrides)
        for name, hint in self._unknown_parameters:
            self.get_logger().warning(f'unknown parameter {name!r} ignored{hint}')
        self.add_post_set_parameters_callback(self._apply_parameters)
        self.add_on_set_parameters_callback(lambda params: command.validate(
            params, self._lever, self.mode if self.configured else None))
        self._ros_clock = self.get_clock()
        self._sim_time = bool(self.get_parameter('use_sim_time').value)
        self.configured = False
        self.input_subscription: Subscription | None = None
        self._sinks = Sinks(self.get_logger())
        self._window = health.InputWindow(qos.INPUT_DEPTH)
        self._activation_timers: list[Any] = []
        self._endpoints = qos.Endpoints(self, self._set_status)
        self._lever: command.Lever | None = None
        self._topic_status: TopicStatus | None = None
        self._diagnostics = Updater(self.get_name(), HARDWARE_ID, self._publish_diagnostics,
                                    refresh=self._build_sample_statuses)
        if not managed:
            self.configure_gear()
            self.activate_gear(self.get_parameter('record_path').value)

    # Life cycle: the plain node runs configure and activate at start --------------------

    def configure_gear(self) -> None:
        """Load and check the geometry and make the publishers (on_configure).

        Raises
        ------
        GearKinematicsError
            If the geometry file (its ``loads`` section too) cannot be loaded, a QoS override
            is invalid, or a parameter is unknown and ``strict_parameters`` is set (one line).
        """
        if self._unknown_parameters and self.get_parameter('strict_parameters').value:
            name, hint = self._unknown_parameters[0]
            raise ParameterError(
                f'strict_parameters: unknown parameter {name!r}{hint}')
        self.mode: str = self.get_parameter('mode').value
        self.input_type: str = self.get_parameter('input_type').value
        self.geometry_path = self.get_parameter('config').value or str(default_config_path())
        config = load_config(self.geometry_path)
        self.geometry = config.geometry
        try:
            with open(self.geometry_path, 'rb') as stream:
                self.geometry_bytes = stream.read()  # recorded: sha256 and attachment
        except OSError as exc:
            raise GearKinematicsError(f'{self.geometry_path}: cannot read: '
                                      f'{one_line(exc)}') from None
        self._limits = health.limits(self.geometry)
        self._dyad_note = health.dyad_note(analyse_dyad(self.geometry))
        self.rate_hz = self._float('rate_hz')
        self.frame_id: str = self.get_parameter('frame_id').value
        self.input_timeout_s = self._float('input_timeout_s')
        self.law = StrokeLaw(self.geometry, self._float('hold_s'),
                             self.get_parameter('loop').value)
        self.estimator = RateEstimator(self._float('rate_window_s'),
                                       reset_after_s=self.input_timeout_s)
        self._frequency_bounds = parameters.input_rate_bounds(self)
        self._delay_bounds = parameters.input_delay_bounds(self)

        publisher = self._publisher
        self._samples = SampleTopics(publisher, self._sinks, self.frame_id, self.geometry,
                                     config.loads)
        self._pub_markers = publisher(MarkerArray, topics.MARKERS, msgdefs.MARKER_ARRAY)
        self._pub_diagnostics = publisher(DiagnosticArray, topics.DIAGNOSTICS,
                                          msgdefs.DIAGNOSTIC_ARRAY)
        self._pub_gear_position = publisher(String, topics.GEAR_POSITION, msgdefs.STRING)
        self._markers = MechanismMarkers(self.geometry, self.frame_id)
        if self.mode != 'subscribe':  # generate, command: the simulated actuator's length
            self._pub_input = publisher(Float64, topics.INPUT, msgdefs.FLOAT64)
            self._input_topic = self._pub_input.topic_name
        else:
            self._input_topic = self.resolve_topic_name(INPUT_TYPES[self.input_type][1])
        diagnostics = self._diagnostics
        self._lever = None if self.mode == 'generate' else command.Lever(
            self.geometry, lambda name: self.get_parameter(name).value,
            commanded=self.mode == command.COMMAND_MODE,
            disagree=publisher(Bool, topics.GEAR_DISAGREE, msgdefs.BOOL), hooks=command.Hooks(
                self.now_ns, self._sinks.record, self._set_status, diagnostics.put,
                diagnostics.published_level, diagnostics.publish, self._endpoints,
                self.get_logger().error))
        self._reset_state()
        self.configured = True
        self.get_logger().info(
            f'{self.mode} mode, geometry {self.geometry_path}, '
            f'stroke {self.geometry.s0_mm:.3f} -> {self.geometry.s_end_mm:.3f} mm, '
            f'frame {self.frame_id}')

    def _reset_state(self) -> None:
        self._last_marker_ns: int | None = None
        self._gear_position: str | None = None
        self._diagnostics.clear()
        self._latest: _Latest | None = None
        self._last_input_ns: int | None = None
        self._last_s_mm = self.geometry.s0_mm
        self._window = health.InputWindow(qos.INPUT_DEPTH)
        self._diagnostics.put(self._endpoints.events.status())

    def activate_gear(self, record_path: str) -> None:
        """Start the law or the input, and record to ``record_path`` if set (on_activate).

        Raises
        ------
        GearKinematicsError
            If a QoS override of the input is invalid (one line).
        """
        self._reset_state()
        if self._lever is not None:
            self._lever.activate(self)
        timers = self._activation_timers
        if self.mode != 'subscribe':
            self._law_start_ns: int | None = None
            timers.append(self.create_timer(1.0 / self.rate_hz, self._on_generate_tick))
        else:
            msg_type, topic, type_name = INPUT_TYPES[self.input_type]
            self.input_subscription = self._endpoints.subscription(
                lambda qos_profile, options, events: self.create_subscription(
                    msg_type, topic, _taken_by_the_loop, qos_profile, raw=True,
                    callback_group=TakenByTheLoop(), qos_overriding_options=options,
                    event_callbacks=events),
                topic, qos.input_qos(), type_name)
            self._input_topic = self.input_subscription.topic_name
            self._topic_status = TopicStatus(
                self._input_topic, self._frequency_bounds,
                self._delay_bounds if self.input_type == INPUT_JOINT_STATE else None,
                self.now_ns())
            # diagnostic_updater announces a task added as OK 'Node starting up'
            self._diagnostics.put(health.Status(
                self._topic_status.name, health.OK, 'Node starting up', ()))
            self._set_status(health.stale_input_status(self.geometry, None,
                                                       self.input_timeout_s))
            self._set_status(self._window.status(reset=False))
            timers.append(self.create_timer(STALE_CHECK_PERIOD_S, self._on_stale_check))
        port = parameters.foxglove_port(self)
        self._sinks.open_views(
            console=parameters.console_status(self), mode=self.mode, limits=self._limits,
            recording=bool(record_path), topics=self.served_topics(), frame_id=self.frame_id,
            geometry=self.geometry,
            live_at=None if port is None else (self.get_parameter('foxglove_host').value, port))
        loads = self._samples.loads
        if self._sinks.live is not None and loads is not None:  # the length of its arrows
            self._sinks.live.reference_force_N = loads.reference_force_N
        console = self._sinks.console
        if console is not None:  # the statuses raised before it opened
            for status in self._diagnostics.statuses.values():
                console.set_status(status)
        recorder_status = self._sinks.open_recorder(
            record_path, self.served_topics(), geometry_bytes=self.geometry_bytes,
            parameters=self.parameter_values(), now_ns=self.now_ns())
        if recorder_status is not None:
            self._set_status(recorder_status)
        timers.append(self.create_timer(self._float('diagnostic_updater.period'),
                                        self._on_diagnostic_tick))

    def deactivate_gear(self) -> None:
        """Stop the law or the input and finish the recording (on_deactivate)."""
        for timer in self._activation_timers:
            self.destroy_timer(timer)
        self._activation_timers.clear()
        if self.input_subscription is not None:
            self._endpoints.destroy_subscription(self.input_subscription)
            self.input_subscription = None
        if self._lever is not None:
            self._lever.deactivate()
        self._topic_status = None
        self.close()

    def cleanup_gear(self) -> None:
        """Release everything configure made (on_cleanup, on_shutdown)."""
        self.deactivate_gear()
        self._endpoints.destroy_publishers()
        self._lever = None
        self.configured = False

    def _publisher(self, msg_type: Any, topic: str, type_name: str) -> Publisher:
        return self._endpoints.publisher(self._create_publisher_for_gear, msg_type, topic,
                                         type_name)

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
                self._samples.set_frame(self.frame_id)
                self._markers.frame_id = self.frame_id
                if self._sinks.live is not None:
                    self._sinks.live.frame_id = self.frame_id
            elif param.name in ('hold_s', 'loop'):
                self.law = StrokeLaw(self.geometry, self._float('hold_s'),
                                     self.get_parameter('loop').value)
            elif param.name == 'use_sim_time':
                self._sim_time = bool(param.value)
            elif param.name == 'input_timeout_s':
                self.input_timeout_s = float(param.value)
                self.estimator.reset_after_s = self.input_timeout_s
            elif self._lever is not None:  # the transit time, the faults
                self._lever.apply(param.name, param.value, self.now_ns())

    # Inputs -----------------------------------------------------------------------------

    def _on_generate_tick(self) -> None:
        now_ns = self.now_ns()
        if now_ns == 0:  # sim time before the first /clock message
            return
        lever = self._lever
        if lever is not None:  # command mode: the actuator the lever moves
            sample = lever.sample(now_ns)
        else:
            if self._law_start_ns is None:
                self._law_start_ns = now_ns
            sample = self.law.sample((now_ns - self._law_start_ns) * 1e-9)
        data = float64_cdr(sample.s_mm * M_PER_MM)
        self._pub_input.publish(data)
        self._update(now_ns, sample)
        self._sinks.record(self._input_topic, data, now_ns)
        if lever is not None:
            lever.check(now_ns)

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
        status turns WARN. So no lag builds up: it stays within about one batch of solves.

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
            topic_status.tick(len(batch))
        behind = len(batch) > MAX_BATCH_SOLVED
        if behind:  # skipped samples are recorded all the same: bad or late input is data too
            for data in batch[:-1]:
                self._sinks.record(self._input_topic, data, now_ns)
            batch = batch[-1:]
        log_ns = now_ns if behind else now_ns - 1   # after any skipped ones
        for i, data in enumerate(batch):
            solve_ns = now_ns if i == 0 else self.now_ns()
            # Each solved input is recorded at a time of its own, just before its outputs,
            # so that a reader pairs every output with its input by log time.
            log_ns = max(solve_ns, log_ns + 1)
            self._sinks.record(self._input_topic, data, log_ns)
            self._take_one(data, solve_ns, log_ns)
            done_ns = time.perf_counter_ns()
            window.took(done_ns - entry_ns)
            entry_ns = done_ns
        if behind and self._diagnostics.published_level(health.OVERRUN) != health.WARN:
            self._set_status(window.status(reset=False))  # now, not at the next tick

    def _take_one(self, data: bytes, now_ns: int, log_ns: int) -> None:
        try:
            got = read_input(data, joint_state=self.input_type == INPUT_JOINT_STATE)
        except InputMessageError as exc:
            self._reject(str(exc))
            return
        s_m, s_dot_m_s = got.s_m, got.s_dot_m_s
        topic_status = self._topic_status
        if topic_status is not None:
            topic_status.stamp(got.stamp_ns, now_ns)
        stamp_ns = got.stamp_ns or now_ns  # no stamp (0): the outputs get the receipt time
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
        if self._lever is not None:
            self._lever.check(now_ns)
        last = self._last_input_ns
        age_s = None if last is None else (now_ns - last) * 1e-9
        if age_s is None or age_s > self.input_timeout_s:
            if self._current_input_level() not in (health.STALE, health.ERROR):
                self._build_sample_statuses()
                self._set_status(health.stale_input_status(self.geometry, age_s,
                                                           self.input_timeout_s))

    def _current_input_level(self) -> int | None:
        if self._latest is not None:
            return health.input_level(self._limits, self._latest[0])
        current = self._diagnostics.statuses.get(health.INPUT)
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
        s_mm = sample.s_mm
        try:
            solution = solve_scalar(self.geometry, s_mm, sample.s_dot_mm_s,
                                    sample.s_ddot_mm_s2)
        except AssemblyError as exc:
            self.estimator.reset()  # an impossible length must not steer the rate estimate
            self._build_sample_statuses()
            if exc.loop is Loop.DYAD:  # ABC closes, the dyad is at or past a dead centre
                d2 = float(d2_mm(self.geometry, s_mm))
                self._set_status(health.dyad_status(self.geometry, d2, None))
            self._reject(f'actuator length {s_mm * M_PER_MM!r} m rejected: {exc.reason}')
            return False
        state = state_si(solution)
        forces = self._samples.publish(stamp, state, solution, log_ns)
        sinks = self._sinks
        last_marker = self._last_marker_ns
        if last_marker is None or now_ns - last_marker >= _MARKER_PERIOD_NS \
                or now_ns < last_marker:
            self._last_marker_ns = now_ns
            markers = self._markers.encode(stamp, state)
            self._pub_markers.publish(markers)
            sinks.record(self._pub_markers.topic_name, markers, now_ns)
        self._last_s_mm = s_mm
        # Levels only, per sample; the statuses' text is built when they are published.
        lim = self._limits
        previous = self._gear_position
        d2, mu_h = solution.d2_mm, solution.mu_H_deg
        self._latest = (s_mm, solution, previous)
        position = health.gear_position(self.geometry, s_mm, previous)
        if position != previous:
            self._publish_gear_position(position)
        published = self._diagnostics.published_level
        dyad_level = health.dyad_level(lim, d2, mu_h)
        loads = self._samples.loads
        if (published(health.INPUT) != health.input_level(lim, s_mm)
                or published(health.DYAD) != dyad_level
                or published(health.TRANSMISSION_B) != health.transmission_b_level(
                    lim, solution.mu_B_deg)
                or (loads is not None and published(health.ACTUATOR_LOAD) != loads.level)):
            if dyad_level == health.WARN and self._dyad_note is not None:
                self.get_logger().info(self._dyad_note)   # once: why the first WARN
                self._dyad_note = None
            self._diagnostics.publish()
        live = sinks.live
        if live is not None:
            live.update(state, dyad_level, now_ns, stamp, forces)
        if sinks.console is not None:
            sinks.console.sample(s_mm, d2, mu_h, self._gear_position)
        return True

    def _publish_gear_position(self, position: str) -> None:
        """Publish gear/position on change (latched, so late joiners get the last one)."""
        self._gear_position = position
        data = string_cdr(position)
        self._pub_gear_position.publish(data)
        now_ns = self.now_ns()
        self._sinks.record(self._pub_gear_position.topic_name, data, now_ns)
        if self._lever is not None:
            self._lever.position(position, now_ns)

    # Diagnostics ------------------------------------------------------------------------

    def _build_sample_statuses(self) -> None:
        """Turn the last solved sample into its statuses (at publish time only)."""
        latest = self._latest
        if latest is None:
            return
        self._latest = None
        g = self.geometry
        s_mm, solution, previous_position = latest
        put = self._diagnostics.put
        put(health.input_status(g, s_mm, previous_position=previous_position))
        put(health.dyad_status(g, solution.d2_mm, solution.mu_H_deg))
        put(health.transmission_b_status(g, solution.mu_B_deg))
        load_status = None if self._samples.loads is None else self._samples.loads.status()
        if load_status is not None:
            put(load_status)

    def _set_status(self, status: health.Status) -> None:
        console = self._sinks.console
        if console is not None:
            console.set_status(status)
        if status.name == health.INPUT:
            position = dict(status.values)[health.GEAR_POSITION_KEY]
            if position != self._gear_position:
                self._publish_gear_position(position)
        self._diagnostics.set(status)

    def _publish_diagnostics(self, statuses: list[DiagnosticStatusData]) -> None:
        now_ns = self.now_ns()
        data = diagnostic_array_cdr(now_ns, statuses)
        self._pub_diagnostics.publish(data)
        self._sinks.record(self._pub_diagnostics.topic_name, data, now_ns)

    def _on_diagnostic_tick(self) -> None:
        put = self._diagnostics.put
        recorder_status = self._sinks.recorder_status()
        if recorder_status is not None:
            put(recorder_status)
        if self.input_subscription is not None:
            put(self._window.status(reset=True))
        if self._topic_status is not None:  # once per period: each run shifts its window
            put(self._topic_status.run(self.now_ns()))
        if self._lever is not None:
            self._lever.tick(self.now_ns())
        self._diagnostics.publish()

    def callback_path_median_us(self) -> float | None:
        """Median over the diagnostic windows so far of each one's callback-path median, us."""
        return self._window.callback_path_median_us()

    # Recording, live view, status line ---------------------------------------------------

    def served_topics(self) -> list[ServedTopic]:
        """Every topic the node records and serves, with its type and the QoS in force."""
        return self._endpoints.served()  # rclpy wrote the QoS overrides into the profiles

    def parameter_values(self) -> dict[str, Any]:
        """Every parameter's value, by name (recorded as the bag's custom_data)."""
        names = self.list_parameters([], 0).names   # depth 0: every declared parameter
        return {name: self.get_parameter(name).value for name in sorted(names)}

    def close(self) -> None:
        """Finish the recording, if any (summary, indexes, metadata.yaml); stop the views."""
        median = self.callback_path_median_us()
        if median is not None:
            self.get_logger().info(f'callback path median {median:.1f} us (median of the '
                                   'diagnostic windows)')
        self._sinks.close()


def _taken_by_the_loop(data: bytes) -> None:
    """The input subscription's callback, never run: its group keeps executors away."""


def main(args: list[str] | None = None) -> int:
    """Run the node until SIGINT or SIGTERM; returns the process exit code (2: cannot start)."""
    return run_until_signal(GearKinematicsNode, NODE_NAME, args)


if __name__ == '__main__':
    sys.exit(main())
