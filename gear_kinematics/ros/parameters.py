"""The node's parameters: declarations with descriptors, ranges, validation, coercion.

The float parameters (:data:`FLOAT_RANGES`) are declared with ``dynamic_typing``, so that
`-p rate_hz:=200` (an integer) is accepted through rclpy's public API; :func:`validate` (an
on-set callback) holds every one to a number in its range, and :func:`coerce` (a pre-set
callback) turns an integer set at run time into a double.

What the node was given at start (``-p``, a params file, ``/**`` sections included) is read
by :func:`given_overrides`, through rclpy's public API: a short-lived node of the same name
that declares every override it is given. :func:`check_start_values` then says, in one line
that starts with the parameter's name, what is wrong with a value before anything is
declared, and :func:`unknown_parameters` names every override the node does not declare.
"""

from __future__ import annotations

import difflib
import math
import sys
from typing import Any

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.node import Node
from rclpy.parameter import Parameter

from gear_kinematics.errors import GearKinematicsError, ParameterError
from gear_kinematics.model.actuator import MAX_RATE_SCALE
from gear_kinematics.ros.updater import DelayBounds, FrequencyBounds
from gear_kinematics.wire import topics

#: The float parameters and their ranges; an integer given for one is taken as that float.
FLOAT_RANGES: dict[str, tuple[float, float]] = {
    'rate_hz': (0.1, 10000.0),
    'hold_s': (0.0, 3600.0),
    'input_timeout_s': (0.001, 3600.0),
    'rate_window_s': (0.001, 10.0),
    'diagnostic_updater.period': (0.001, 3600.0),
    'input_rate.min_hz': (0.0, 1e6),
    'input_rate.max_hz': (0.0, 1e6),
    'input_rate.tolerance': (0.0, 0.99),
    'input_delay.min_s': (-3600.0, 3600.0),
    'input_delay.max_s': (-3600.0, 3600.0),
    'transit_timeout_s': (0.0, 3600.0),
    'fault.jam_at_mm': (0.0, 1e6),
    'fault.rate_scale': (0.0, MAX_RATE_SCALE),
    'max_bag_duration_s': (0.0, math.inf),
}
#: The integer parameters checked here, and their ranges.
INTEGER_RANGES: dict[str, tuple[int, int]] = {
    'max_bag_size_bytes': (0, 2**63 - 1),
}
#: Float parameters whose lower bound is excluded (their descriptor's range includes it).
OPEN_BELOW = frozenset({'fault.rate_scale'})
#: Set at start (plain node) or while unconfigured (managed node) only.
FIXED_WHILE_CONFIGURED = ('mode', 'config', 'rate_hz', 'record_path', 'rate_window_s',
                          'input_type', 'diagnostic_updater.period', 'input_rate.min_hz',
                          'input_rate.max_hz', 'input_rate.tolerance', 'input_rate.window_size',
                          'input_delay.min_s', 'input_delay.max_s', 'foxglove_port',
                          'foxglove_host', 'console_status', 'initial_position',
                          'max_bag_duration_s', 'max_bag_size_bytes')
#: The values of input_type: a length (std_msgs/Float64, m) or a stamped JointState.
INPUT_LENGTH, INPUT_JOINT_STATE = 'length', 'joint_state'
#: Default of diagnostic_updater.period, s (diagnostic_updater's own default).
DIAGNOSTIC_PERIOD_S = 1.0
#: The parameters whose values are one of a few strings.
CHOICES: dict[str, tuple[str, ...]] = {
    'mode': ('generate', 'subscribe', 'command'),
    'input_type': (INPUT_LENGTH, INPUT_JOINT_STATE),
    'initial_position': ('DOWN', 'UP'),
}
#: Declared by every rclpy node, not by this package.
_RCLPY_PARAMETERS = frozenset({'use_sim_time', 'start_type_description_service'})


def given_overrides(node_name: str, node_kwargs: dict[str, Any]) -> dict[str, Any]:
    """Every parameter override a node named ``node_name`` is given, name -> value.

    A short-lived node of that name, made with the same context, namespace and arguments,
    declares every override it is given (``automatically_declare_parameters_from_overrides``)
    and is destroyed at once; it offers no parameter services and logs nothing to /rosout.
    """
    passed = {key: node_kwargs[key] for key in ('context', 'cli_args', 'namespace',
                                                 'use_global_arguments', 'parameter_overrides')
              if key in node_kwargs}
    probe = Node(node_name, automatically_declare_parameters_from_overrides=True,
                 start_parameter_services=False, enable_rosout=False, **passed)
    try:
        names = probe.list_parameters([], 0).names
        return {name: probe.get_parameter(name).value for name in names
                if name not in _RCLPY_PARAMETERS}
    finally:
        probe.destroy_node()


def _problem(name: str, value: Any) -> str | None:
    """What is wrong with ``value`` for ``name`` (None: nothing this module checks)."""
    if name in FLOAT_RANGES:
        low, high = FLOAT_RANGES[name]
        open_below = name in OPEN_BELOW
        if isinstance(value, bool) or not isinstance(value, (int, float)) \
                or not (low < value if open_below else low <= value) or not value <= high:
            if high == math.inf:
                return f'expected a number >= {low:g}, got {value!r}'
            return (f'expected a number in {"(" if open_below else "["}{low:g}, {high:g}], '
                    f'got {value!r}')
    if name in INTEGER_RANGES:
        low_int, high_int = INTEGER_RANGES[name]
        if isinstance(value, bool) or not isinstance(value, int) \
                or not low_int <= value <= high_int:
            return f'expected an integer >= {low_int}, got {value!r}'
    if name in CHOICES and value not in CHOICES[name]:
        *others, last = (repr(choice) for choice in CHOICES[name])
        return f'expected {", ".join(others)} or {last}, got {value!r}'
    if name == 'frame_id' and not value:
        return 'must not be empty'
    return None


def check_start_values(overrides: dict[str, Any]) -> None:
    """Refuse a bad value given at start, before it is declared.

    Raises
    ------
    ParameterError
        ``<name>: <what is wrong>, got <value>`` for the first bad value: out of range, not one
        of the choices, or of another type than the parameter's.
    """
    for name, value in overrides.items():
        problem = _problem(name, value)
        if problem is None and name in _TYPES and name not in FLOAT_RANGES:
            expected = _TYPES[name]
            if expected is not None and Parameter.Type.from_parameter_value(value) != expected:
                problem = f'expected {_TYPE_WORDS[expected]}, got {value!r}'
        if problem is not None:
            raise ParameterError(f'{name}: {problem}')


def unknown_parameters(node: Node, overrides: dict[str, Any]) -> list[tuple[str, str]]:
    """Each override the node does not declare, and a hint: `` (did you mean 'known'?)``.

    A QoS override (``qos_overrides.<topic>.publisher|subscription.<policy>``) of one of the
    node's topics is known: rclpy declares it when the endpoint is made, at configure or
    activate, and a bad value is then a start error of its own.
    """
    declared = set(node.list_parameters([], 0).names)
    own_topics = {node.resolve_topic_name(name) for name in _NODE_TOPICS}
    lowered = {known.lower(): known for known in declared}
    unknown = []
    for name in sorted(set(overrides) - declared):
        if _qos_override_topic(name) in own_topics:
            continue
        close = difflib.get_close_matches(name.lower(), list(lowered), n=1, cutoff=0.6)
        hint = f' (did you mean {lowered[close[0]]!r}?)' if close else ''
        unknown.append((name, hint))
    return unknown


#: Every topic the node may publish or subscribe, for its QoS overrides.
_NODE_TOPICS = (topics.INPUT, topics.INPUT_JOINT_STATE, topics.JOINT_STATES, topics.JOINTS,
                topics.MARKERS, topics.DIAGNOSTICS, topics.GEAR_POSITION, topics.GEAR_COMMAND,
                topics.GEAR_DISAGREE, *topics.REACTIONS)
_QOS_POLICIES = frozenset({'reliability', 'durability', 'history', 'depth', 'deadline',
                           'lifespan', 'liveliness', 'liveliness_lease_duration'})


def _qos_override_topic(name: str) -> str | None:
    """The topic of ``qos_overrides.<topic>.<publisher|subscription>.<policy>``, else None."""
    prefix = 'qos_overrides.'
    if not name.startswith(prefix):
        return None
    parts = name[len(prefix):].rsplit('.', 2)
    if len(parts) != 3 or parts[1] not in ('publisher', 'subscription') \
            or parts[2] not in _QOS_POLICIES:
        return None
    return parts[0]


def _descriptor(description: str, *, read_only: bool = False,
                float_range: str | None = None) -> ParameterDescriptor:
    descriptor = ParameterDescriptor(description=description, read_only=read_only)
    if float_range is not None:
        # dynamic_typing lets `-p rate_hz:=200` (an integer) through; validate() then holds
        # the value to a number in range, and coerce() makes later sets doubles.
        low, high = FLOAT_RANGES[float_range]
        descriptor.dynamic_typing = True
        descriptor.floating_point_range = [FloatingPointRange(from_value=low, to_value=high,
                                                              step=0.0)]
    return descriptor


def declare(node: Node, *, fixed: bool = True) -> None:
    """Declare every parameter of the node; raises ParameterException for a bad one.

    ``fixed``: the parameters of :data:`FIXED_WHILE_CONFIGURED` are read-only (the plain
    node); the managed node passes False and refuses them once configured instead.
    """
    node.declare_parameter('mode', 'generate', _descriptor(
        'generate: the node runs the stroke law itself; subscribe: it follows its input '
        '(input_type); command: it moves the actuator on the lever (gear/command)',
        read_only=fixed))
    node.declare_parameter('config', '', _descriptor(
        'geometry YAML file (mm, deg); empty: the installed landing_gear.yaml',
        read_only=fixed))
    node.declare_parameter('rate_hz', 100.0, _descriptor(
        'publish rate in generate and command modes, Hz', read_only=fixed,
        float_range='rate_hz'))
    node.declare_parameter('hold_s', 1.0, _descriptor(
        'time held at each end of the stroke before moving, s', float_range='hold_s'))
    node.declare_parameter('loop', False, _descriptor(
        'generate mode: repeat retract/extend cycles instead of one stroke and hold'))
    node.declare_parameter('frame_id', 'gear_base', _descriptor(
        'frame of the Cartesian outputs and markers (the plane XOY of the paper)'))
    node.declare_parameter('record_path', '', _descriptor(
        'directory to record to (rosbag2 MCAP); empty: no recording; managed: one bag per '
        'activation, <record_path>/<n>', read_only=fixed))
    node.declare_parameter('input_timeout_s', 0.5, _descriptor(
        'subscribe mode: input older than this is stale, s', float_range='input_timeout_s'))
    node.declare_parameter('rate_window_s', 0.05, _descriptor(
        'subscribe mode: window of the least-squares rate estimator, s', read_only=fixed,
        float_range='rate_window_s'))
    node.declare_parameter('input_type', INPUT_LENGTH, _descriptor(
        f'subscribe mode: {INPUT_LENGTH} (std_msgs/Float64 on {topics.INPUT}, m) or '
        f'{INPUT_JOINT_STATE} (sensor_msgs/JointState on {topics.INPUT_JOINT_STATE}, joint '
        'actuator_ab, stamped)', read_only=fixed))
    node.declare_parameter('input_rate.min_hz', 1.0, _descriptor(
        'subscribe mode: minimum acceptable input rate, Hz (topic status)',
        read_only=fixed, float_range='input_rate.min_hz'))
    node.declare_parameter('input_rate.max_hz', 0.0, _descriptor(
        'subscribe mode: maximum acceptable input rate, Hz; 0: no upper bound',
        read_only=fixed, float_range='input_rate.max_hz'))
    node.declare_parameter('input_rate.tolerance', 0.1, _descriptor(
        'relative tolerance of both rate bounds', read_only=fixed,
        float_range='input_rate.tolerance'))
    node.declare_parameter('input_rate.window_size', 5, ParameterDescriptor(
        description='the input rate is measured over this many diagnostic periods',
        read_only=fixed, integer_range=[IntegerRange(from_value=1, to_value=1000, step=1)]))
    node.declare_parameter('input_delay.min_s', -1.0, _descriptor(
        'joint_state input: earliest acceptable delay (receipt minus stamp), s',
        read_only=fixed, float_range='input_delay.min_s'))
    node.declare_parameter('input_delay.max_s', 5.0, _descriptor(
        'joint_state input: latest acceptable delay (receipt minus stamp), s',
        read_only=fixed, float_range='input_delay.max_s'))
    node.declare_parameter('diagnostic_updater.period', DIAGNOSTIC_PERIOD_S, _descriptor(
        'period of /diagnostics and of the input rate windows, s', read_only=fixed,
        float_range='diagnostic_updater.period'))
    node.declare_parameter('foxglove_port', 0, ParameterDescriptor(
        description='live view: port of the embedded Foxglove WebSocket server; 0 or empty: '
                    'off', read_only=fixed, dynamic_typing=True))
    node.declare_parameter('foxglove_host', '127.0.0.1', _descriptor(
        'live view: address the server binds (loopback: it has no authentication)',
        read_only=fixed))
    node.declare_parameter('console_status', 'auto', ParameterDescriptor(
        description='print a status line about once a second: true, false or auto (when '
                    'stdout is a terminal)', read_only=fixed, dynamic_typing=True))
    node.declare_parameter('initial_position', 'DOWN', _descriptor(
        'command mode: where the actuator rests at start, DOWN (s0) or UP (the stroke end)',
        read_only=fixed))
    node.declare_parameter('transit_timeout_s', 0.0, _descriptor(
        'command and subscribe modes: time from a lever command to the commanded position '
        'before a disagree, s; 0: 1.2 x stroke_time_s of the geometry',
        float_range='transit_timeout_s'))
    node.declare_parameter('fault.jam_at_mm', 0.0, _descriptor(
        'command mode: the actuator stops on reaching this length, mm, in either direction, '
        'until cleared; 0: no jam', float_range='fault.jam_at_mm'))
    node.declare_parameter('fault.rate_scale', 1.0, _descriptor(
        'command mode: the actuator moves at this fraction of its rate, (0, 2]',
        float_range='fault.rate_scale'))
    node.declare_parameter('max_bag_duration_s', 0.0, _descriptor(
        'split the recording: a new file once the open one would span more than this, s; '
        '0: never', read_only=fixed, float_range='max_bag_duration_s'))
    node.declare_parameter('max_bag_size_bytes', 0, ParameterDescriptor(
        description='split the recording: a new file when the open one reaches this size, '
                    'bytes; 0: never', read_only=fixed,
        integer_range=[IntegerRange(from_value=0, to_value=INTEGER_RANGES[
            'max_bag_size_bytes'][1], step=1)]))
    node.declare_parameter('strict_parameters', False, _descriptor(
        'an unknown parameter given at start is a start error, not a warning',
        read_only=fixed))
    foxglove_port(node)
    console_status(node)


def foxglove_port(node: Node) -> int | None:
    """The live view's port from ``foxglove_port``; None for 0 or empty (off).

    Raises
    ------
    ParameterError
        For anything but an integer 0-65535 or an empty string.
    """
    from gear_kinematics.ros.live import port_from_parameter
    value = node.get_parameter('foxglove_port').value
    try:
        return port_from_parameter(value)
    except ValueError as exc:
        raise ParameterError(f'foxglove_port: {exc}, got {value!r}') from None


def console_status(node: Node) -> bool:
    """Whether ``console_status`` asks for the status line (auto: stdout is a terminal).

    Raises
    ------
    ParameterError
        For anything but true, false or 'auto'.
    """
    from gear_kinematics.ros.console import wanted
    value = node.get_parameter('console_status').value
    try:
        return wanted(value, sys.stdout)
    except ValueError as exc:
        raise ParameterError(f'console_status: {exc}, got {value!r}') from None


def input_rate_bounds(node: Node) -> FrequencyBounds:
    """The input's acceptable frequency band, from the ``input_rate.*`` parameters.

    Raises
    ------
    GearKinematicsError
        If the bounds are inconsistent (one line naming them).
    """
    max_hz = float(node.get_parameter('input_rate.max_hz').value)
    try:
        return FrequencyBounds(float(node.get_parameter('input_rate.min_hz').value),
                               max_hz if max_hz > 0.0 else math.inf,
                               float(node.get_parameter('input_rate.tolerance').value),
                               int(node.get_parameter('input_rate.window_size').value))
    except ValueError as exc:
        raise GearKinematicsError(f'input_rate: {exc}') from None


def input_delay_bounds(node: Node) -> DelayBounds:
    """The stamped input's acceptable data age, from the ``input_delay.*`` parameters.

    Raises
    ------
    GearKinematicsError
        If the bounds are inconsistent (one line naming them).
    """
    try:
        return DelayBounds(float(node.get_parameter('input_delay.min_s').value),
                           float(node.get_parameter('input_delay.max_s').value))
    except ValueError as exc:
        raise GearKinematicsError(f'input_delay: {exc}') from None


def coerce(params: list[Parameter]) -> list[Parameter]:
    """An integer set for a float parameter becomes that float (a double)."""
    return [Parameter(p.name, Parameter.Type.DOUBLE, float(p.value))
            if p.name in FLOAT_RANGES and p.type_ == Parameter.Type.INTEGER else p
            for p in params]


def validate(params: list[Parameter]) -> SetParametersResult:
    """Refuse, with a reason, what the descriptors alone let through."""
    for param in params:
        problem = _problem(param.name, param.value)
        if problem is not None:
            return SetParametersResult(successful=False, reason=f'{param.name}: {problem}')
    return SetParametersResult(successful=True)


#: The type of every parameter's value at start (None: any, ``dynamic_typing``).
_TYPES: dict[str, Parameter.Type | None] = {
    'mode': Parameter.Type.STRING, 'config': Parameter.Type.STRING,
    'loop': Parameter.Type.BOOL, 'frame_id': Parameter.Type.STRING,
    'record_path': Parameter.Type.STRING, 'input_type': Parameter.Type.STRING,
    'input_rate.window_size': Parameter.Type.INTEGER, 'foxglove_port': None,
    'foxglove_host': Parameter.Type.STRING, 'console_status': None,
    'initial_position': Parameter.Type.STRING,
    'strict_parameters': Parameter.Type.BOOL, 'max_bag_size_bytes': Parameter.Type.INTEGER,
}
_TYPE_WORDS = {Parameter.Type.STRING: 'a string', Parameter.Type.BOOL: 'true or false',
               Parameter.Type.INTEGER: 'an integer'}
