"""The lever of the node: command mode's actuator, the transit monitor and fault injection.

In command and subscribe modes the node takes the cockpit lever on ``gear/command``
(std_msgs/String ``UP`` or ``DOWN``, reliable and transient local: a node that starts late
still gets the lever's state) and, from the first command on, watches ``gear/position``
against it (ros/transit.py), publishing ``gear/disagree`` (std_msgs/Bool, latched) on change
and the **Gear transit** status. Any other string is an ERROR in the **Gear command** status
naming it, and is ignored. Every lever message is recorded as it came.

In command mode the lever also moves the simulated actuator
(:class:`~gear_kinematics.model.actuator.CommandedActuator`), which the node samples at
``rate_hz`` as it samples the stroke law in generate mode; the faults ``fault.jam_at_mm`` and
``fault.rate_scale`` are applied to it the moment they are set, and the **Fault injection**
status (in the recording at every change) names the ones in force.

:class:`Lever` is the node's glue for all of it: the node hands it the lever's messages, its
clock, every change of the gear position and its timer ticks, and the lever publishes and
raises statuses through the hooks it is given (:class:`Hooks`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
import struct
from typing import Any, NamedTuple

from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.publisher import Publisher
from rclpy.subscription import Subscription
from std_msgs.msg import String

from gear_kinematics.errors import ParameterError
from gear_kinematics.model.actuator import ActuatorSample, CommandedActuator
from gear_kinematics.model.geometry import Geometry
from gear_kinematics.ros import diagnostics as health
from gear_kinematics.ros import qos
from gear_kinematics.ros.transit import TransitMonitor
from gear_kinematics.wire import msgdefs, topics
from gear_kinematics.wire.cdr import CDR_LE, CDR_LE_ID, dds_padded, HEADER_BYTES
from gear_kinematics.wire.si import NS_PER_S

COMMAND_MODE = 'command'
#: The default transit time, as a multiple of the geometry's stroke_time_s.
TRANSIT_TIMEOUT_FACTOR = 1.2
FAULTS = ('fault.jam_at_mm', 'fault.rate_scale')
_DISAGREE_CDR = {value: dds_padded(CDR_LE + bytes([value])) for value in (False, True)}
_U32 = {True: struct.Struct('<I'), False: struct.Struct('>I')}


class Hooks(NamedTuple):
    """What the lever needs of its node.

    ``now_ns()`` is the node clock; ``record(topic, data, log_ns)`` records and serves a
    message; ``set_status`` raises a status (published at once on a change of level),
    ``put_status`` holds one for the next publication, ``published_level(name)`` is the
    level last published and ``publish_diagnostics`` publishes every status now;
    ``endpoints`` makes the node's endpoints (QoS overrides, incompatible-QoS events, the
    topics it records and serves); ``log_error`` logs one line.
    """

    now_ns: Callable[[], int]
    record: Callable[[str, bytes, int], None]
    set_status: Callable[[health.Status], None]
    put_status: Callable[[health.Status], None]
    published_level: Callable[[str], int | None]
    publish_diagnostics: Callable[[], None]
    endpoints: qos.Endpoints
    log_error: Callable[[str], None]


def lever_text(data: bytes) -> str:
    """The text of a std_msgs/String payload (undecodable bytes replaced)."""
    if len(data) < HEADER_BYTES + 4:
        return ''
    (length,) = _U32[data[:2] == CDR_LE_ID].unpack_from(data, HEADER_BYTES)
    start = HEADER_BYTES + 4
    return bytes(data[start:start + max(length - 1, 0)]).decode('utf-8', 'replace')


def transit_timeout_s(geometry: Geometry, value: float) -> float:
    """The transit time in force: ``transit_timeout_s``, or for 0 1.2 x stroke_time_s."""
    return value if value > 0.0 else TRANSIT_TIMEOUT_FACTOR * geometry.stroke_time_s


def jam_problem(geometry: Geometry, value: Any) -> str | None:
    """What is wrong with a ``fault.jam_at_mm`` for this geometry (None: nothing)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or value == 0.0:
        return None   # no jam, or not a number (parameters.validate says so)
    lo, hi = sorted((geometry.s0_mm, geometry.s_end_mm))
    if lo <= value <= hi:
        return None
    return f'expected 0 (no jam) or a length within the stroke [{lo:.3f}, {hi:.3f}] mm, ' \
           f'got {value!r}'


def validate(params: Sequence[Parameter], lever: Lever | None,
             mode: str | None) -> SetParametersResult:
    """Refuse, with a reason, a fault outside command mode or a jam outside the stroke.

    ``lever`` and ``mode`` are the configured node's (``mode`` None while it is unconfigured:
    the faults are then checked when it configures).
    """
    for param in params:
        if param.name not in FAULTS or mode is None:
            continue
        if mode != COMMAND_MODE or lever is None:
            return SetParametersResult(successful=False, reason=(
                f'{param.name}: faults are injected in command mode only (mode is {mode})'))
        problem = jam_problem(lever.geometry, param.value) if param.name == FAULTS[0] else None
        if problem is not None:
            return SetParametersResult(successful=False, reason=f'{param.name}: {problem}')
    return SetParametersResult(successful=True)


class Lever:
    """The lever of one configured node: its subscription, monitor, actuator and faults.

    Parameters
    ----------
    geometry : Geometry
        The configured geometry.
    parameter : callable
        ``parameter(name)``: a parameter's value, read at construction and activation.
    commanded : bool
        Command mode: the lever moves the simulated actuator (else subscribe mode: the
        monitor watches the real one).
    disagree : Publisher
        The ``gear/disagree`` publisher (latched), made by the node.
    hooks : Hooks
        The node's clock, recorder and statuses.

    Raises
    ------
    ParameterError
        In command mode, for a jam outside the stroke (one line naming the parameter).
    """

    def __init__(self, geometry: Geometry, parameter: Callable[[str], Any], *,
                 commanded: bool, disagree: Publisher, hooks: Hooks) -> None:
        self.geometry = geometry
        self._parameter = parameter
        self._hooks = hooks
        self._disagree = disagree
        self.commanded = commanded
        if commanded:
            problem = jam_problem(geometry, parameter(FAULTS[0]))
            if problem is not None:
                raise ParameterError(f'{FAULTS[0]}: {problem}')
        self.monitor = TransitMonitor(self._timeout_s())
        self.actuator: CommandedActuator | None = None
        self.subscription: Subscription | None = None
        self._pending: list[bytes] = []
        self._published_disagree: bool | None = None

    def _timeout_s(self) -> float:
        return transit_timeout_s(self.geometry, float(self._parameter('transit_timeout_s')))

    def _jam(self) -> float | None:
        jam = float(self._parameter(FAULTS[0]))
        return jam if jam != 0.0 else None

    def activate(self, node: Node) -> None:
        """Subscribe to the lever; a fresh monitor, and the actuator at its start position."""
        self.monitor = TransitMonitor(self._timeout_s())
        self._pending.clear()
        self._published_disagree = None
        if self.commanded:
            self.actuator = CommandedActuator(
                self.geometry, up=self._parameter('initial_position') == health.UP,
                rate_scale=float(self._parameter(FAULTS[1])), jam_at_mm=self._jam())
            self._hooks.put_status(self._fault_status())
        self.subscription = self._hooks.endpoints.subscription(
            lambda qos_profile, options, events: node.create_subscription(
                String, topics.GEAR_COMMAND, self.take, qos_profile, raw=True,
                qos_overriding_options=options, event_callbacks=events),
            topics.GEAR_COMMAND, qos.LEVER, msgdefs.STRING)

    def deactivate(self) -> None:
        """Unsubscribe from the lever."""
        if self.subscription is not None:
            self._hooks.endpoints.destroy_subscription(self.subscription)
            self.subscription = None

    # From the node -----------------------------------------------------------------------

    def take(self, data: bytes) -> None:
        """The lever subscription's callback: one raw std_msgs/String."""
        self._pending.append(data)
        self._take_pending(self._hooks.now_ns())

    def _take_pending(self, now_ns: int) -> None:
        # Sim time before the first /clock reads 0: a command then waits for the clock.
        if not self._pending or now_ns == 0:
            return
        pending, self._pending = self._pending, []
        for data in pending:
            self._command(data, now_ns)

    def _command(self, data: bytes, now_ns: int) -> None:
        hooks = self._hooks
        if self.subscription is not None:
            hooks.record(self.subscription.topic_name, data, now_ns)
        text = lever_text(data)
        monitor = self.monitor
        if text not in health.LEVER_COMMANDS:
            rejected = health.command_status(monitor.command, rejected=text)
            hooks.log_error(rejected.message)
            self._publish_now(rejected)   # each one, even after another bad one
            return
        hooks.set_status(health.command_status(text))
        if self.actuator is not None:
            self.actuator.command(now_ns / NS_PER_S, text == health.UP)
        if monitor.command_received(text, now_ns):
            self._evaluate(now_ns)
            transit = monitor.status(now_ns)
            if transit is not None:
                self._publish_now(transit)  # a command is on /diagnostics when it is taken

    def _publish_now(self, status: health.Status) -> None:
        """Raise ``status`` and publish the diagnostics now, once."""
        hooks = self._hooks
        same_level = hooks.published_level(status.name) == status.level
        hooks.set_status(status)          # publishes, if its level changed
        if same_level:
            hooks.publish_diagnostics()

    def sample(self, now_ns: int) -> ActuatorSample:
        """The commanded actuator at ``now_ns`` (command mode's tick)."""
        self._take_pending(now_ns)
        assert self.actuator is not None, 'sampled outside command mode'
        return self.actuator.sample(now_ns / NS_PER_S)

    def position(self, position: str, now_ns: int) -> None:
        """gear/position changed."""
        monitor = self.monitor
        monitor.position_changed(position, now_ns)
        if monitor.active:
            self._evaluate(now_ns)
            status = monitor.status(now_ns)
            if status is not None:
                self._hooks.put_status(status)

    def check(self, now_ns: int) -> None:
        """The transit time at ``now_ns``: a disagree raised or cleared (the node's timer)."""
        self._take_pending(now_ns)
        if self.monitor.active:
            self._evaluate(now_ns)

    def tick(self, now_ns: int) -> None:
        """Before each periodic publication: the Gear transit status as of now."""
        self.check(now_ns)
        status = self.monitor.status(now_ns)
        if status is not None:
            self._hooks.put_status(status)

    def _evaluate(self, now_ns: int) -> None:
        disagree = self.monitor.check(now_ns)
        if disagree == self._published_disagree:
            return
        self._published_disagree = disagree
        data = _DISAGREE_CDR[disagree]
        self._disagree.publish(data)
        self._hooks.record(self._disagree.topic_name, data, now_ns)
        status = self.monitor.status(now_ns)
        if status is not None:
            self._hooks.set_status(status)   # its level changed: published at once

    def apply(self, name: str, value: Any, now_ns: int) -> None:
        """A parameter set at run time (already validated) takes effect at ``now_ns``."""
        if name == 'transit_timeout_s':
            self.monitor.timeout_s = transit_timeout_s(self.geometry, float(value))
            self.check(now_ns)
        elif name in FAULTS and self.actuator is not None:
            t_s = now_ns / NS_PER_S
            if name == FAULTS[0]:
                self.actuator.set_jam(t_s, float(value) if value else None)
            else:
                self.actuator.set_rate_scale(t_s, float(value))
            self._publish_now(self._fault_status())   # every change of a fault is recorded

    def _fault_status(self) -> health.Status:
        actuator = self.actuator
        assert actuator is not None
        return health.fault_status(actuator.jam_at_mm, actuator.rate_scale)
