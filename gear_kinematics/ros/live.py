"""The live view: an embedded Foxglove WebSocket server (``foxglove_port``).

It serves, to any number of Foxglove clients:

- every topic the node publishes, as ``cdr`` channels with ``ros2msg`` schemas, carrying the
  very bytes the node publishes and records (:meth:`LiveView.publish`);
- ``/mechanism/scene`` (``foxglove.SceneUpdate``): one entity per link of
  :data:`~gear_kinematics.model.topology.LINKS` (a line coloured by its group, the guiding
  dyad by its diagnostic level) and one per joint (a sphere and its label), in ``frame_id``,
  drawn as :mod:`gear_kinematics.presentation` says (as are the RViz markers); with loads
  also an arrow per force: the reactions at A, C and G from their joints, the actuator's
  force on the block from B, each :data:`~gear_kinematics.presentation.FORCE_ARROW_LENGTH_M`
  long at :attr:`LiveView.reference_force_N`;
- ``/mechanism/transforms`` (``foxglove.FrameTransforms``): a frame ``<frame_id>/<P>`` at
  every mobile joint P, child of ``frame_id``, so the 3D panel has the frame tree;
- ``/mechanism/dyad`` (JSON): mu_H, the gamma_min band and the dead-centre margins as plain
  numbers, for a plot;
- the node's clock through the server's time capability (sim time under ``use_sim_time``).

Nothing here waits for a client. The SDK queues each client's messages (at most
:data:`BACKLOG_MESSAGES`) and drops the oldest when a client does not keep up; the scene is
only built when someone subscribes to it, at most every :data:`SCENE_PERIOD_S` of the node's
clock. No rclpy here: the node hands over bytes and SI states.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
import logging
import math
import threading
import time
from typing import NamedTuple, Protocol

import foxglove
from foxglove.channels import FrameTransformsChannel, SceneUpdateChannel
from foxglove.messages import (
    ArrowPrimitive,
    Color,
    FrameTransform,
    FrameTransforms,
    KeyValuePair,
    LinePrimitive,
    LinePrimitiveLineType,
    Point3,
    Pose,
    Quaternion,
    SceneEntity,
    SceneUpdate,
    SpherePrimitive,
    TextPrimitive,
    Timestamp,
    Vector3,
)
from foxglove.websocket import Capability, ChannelView, Client, ServerListener, WebSocketServer

from gear_kinematics.errors import LiveViewError
from gear_kinematics.model.geometry import Geometry
from gear_kinematics.model.loads import ScalarLoads
from gear_kinematics.model.topology import FIXED_JOINTS, LINKS, MOBILE_JOINTS
from gear_kinematics.presentation import (
    ACTUATOR_FORCE_COLOR,
    DYAD_LEVEL_COLORS,
    FIXED_JOINT_COLOR,
    fixed_joints_m,
    FORCE_ARROW_LENGTH_M,
    FORCE_HEAD_DIAMETER_M,
    FORCE_HEAD_LENGTH_M,
    FORCE_SHAFT_DIAMETER_M,
    GROUP_COLORS,
    JOINT_DIAMETER_M,
    LABEL_COLOR,
    LABEL_FONT_PX,
    LABEL_Z_M,
    level_name,
    LINK_WIDTH_M,
    MOBILE_JOINT_COLOR,
    REACTION_COLOR,
    RGBA,
)
from gear_kinematics.wire import msgdefs
from gear_kinematics.wire.si import M_PER_MM, split_stamp, StateSI

SCENE_TOPIC = '/mechanism/scene'
TRANSFORMS_TOPIC = '/mechanism/transforms'
DYAD_TOPIC = '/mechanism/dyad'
SERVER_NAME = 'gear_kinematics'
SDK_LOGGER = 'foxglove'
#: The SDK's log reaches the node's at most once per this period (see _ForwardSdkLog).
SDK_LOG_PERIOD_S = 1.0
#: The scene and the transforms are decimated to 10 Hz of the node's clock, as the markers.
SCENE_PERIOD_S = 0.1
#: The dyad numbers and the server's clock are sent at most at 100 Hz of the node's clock: a
#: plot needs no more, and each costs the node's thread tens of microseconds per client.
DYAD_PERIOD_S = 0.01
TIME_PERIOD_S = 0.01
#: Messages queued per client before the oldest are dropped (the SDK's default).
BACKLOG_MESSAGES = 1024
#: The subprotocol foxglove-sdk 0.30 accepts; clients must offer it.
SUBPROTOCOL = 'foxglove.sdk.v1'

_DYAD_SCHEMA = {
    'title': 'gear_kinematics.DyadState',
    'type': 'object',
    'properties': {
        'header': {'type': 'object', 'description': 'stamp {sec, nsec} of the sample'},
        'mu_H_deg': {'type': 'number', 'description': 'transmission angle at H'},
        'gamma_min_deg': {'type': 'number', 'description': 'lower edge of the band'},
        'gamma_max_deg': {'type': 'number', 'description': '180 - gamma_min, upper edge'},
        'd2_mm': {'type': 'number', 'description': 'span |GI| of the dyad'},
        'stretch_margin_mm': {'type': 'number', 'description': 'g + h - d2'},
        'fold_margin_mm': {'type': 'number', 'description': 'd2 - |g - h|'},
        'level': {'type': 'string', 'description': 'dyad diagnostic level'},
    },
}


class LiveTopic(NamedTuple):
    """A topic the node publishes, as the live view serves it.

    ``topic`` is the fully qualified name (``/joint_states``), ``type_name`` is
    ``pkg/msg/Type`` and ``schema_text`` the complete concatenated ``ros2msg`` definition (as
    the recorder writes it). A ``latched`` topic (published on change only) is sent again to
    each new subscriber.
    """

    topic: str
    type_name: str
    schema_text: str
    latched: bool = False

    @classmethod
    def of_type(cls, topic: str, type_name: str, *, latched: bool = False) -> LiveTopic:
        """The LiveTopic of an installed message type, its definition as the recorder's."""
        return cls(topic, type_name, msgdefs.message_definition(type_name), latched)


class Logger(Protocol):
    """What :func:`sdk_log_to` needs of a logger (an rclpy logger has it)."""

    def warning(self, message: str) -> object:
        """Log at WARN."""

    def info(self, message: str) -> object:
        """Log at INFO."""

    def debug(self, message: str) -> object:
        """Log at DEBUG."""


def sdk_log_to(logger: Logger) -> Callable[[int, str], None]:
    """A ``log`` for :class:`LiveView` writing to ``logger``, one step down in level.

    The SDK's ERROR is about a client (one that went away without closing, say), not about
    the node: it becomes a warning, its WARNING an info, the rest debug.
    """
    def log(level: int, text: str) -> None:
        if level >= logging.ERROR:
            logger.warning(text)
        elif level >= logging.WARNING:
            logger.info(text)
        else:
            logger.debug(text)
    return log


def port_from_parameter(value: object) -> int | None:
    """The port of a ``foxglove_port`` parameter value; None for 0 or empty (off).

    Raises
    ------
    ValueError
        For anything but an integer 0-65535 or an empty string.
    """
    if value is None or value == '' or value == 0:
        return None
    if isinstance(value, bool) or not isinstance(value, int) or not 0 < value <= 65535:
        raise ValueError(f'expected a TCP port 1-65535, or 0 or empty for off, got {value!r}')
    return value


class _ForwardSdkLog(logging.Handler):
    """Hands the SDK's log records (Python logging, logger 'foxglove') to the node's log.

    At most one record per :data:`SDK_LOG_PERIOD_S`: a client that dies with a full queue
    makes the SDK log one failed send per queued message, which must not flood the node's
    log. The next record forwarded says how many were left out.
    """

    def __init__(self, sink: Callable[[int, str], None]) -> None:
        super().__init__()
        self._sink = sink
        self._last_s: float | None = None
        self._suppressed = 0

    def emit(self, record: logging.LogRecord) -> None:
        now = time.monotonic()
        if self._last_s is not None and now - self._last_s < SDK_LOG_PERIOD_S:
            self._suppressed += 1
            return
        self._last_s = now
        text = f'live view: {record.getMessage()}'
        if self._suppressed:
            text += f' ({self._suppressed} more messages of the SDK left out)'
            self._suppressed = 0
        self._sink(record.levelno, text)


class _Subscriptions(ServerListener):
    """Server listener: notes the topics a client just subscribed to (called off-thread)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._fresh: set[str] = set()

    def on_subscribe(self, client: Client, channel: ChannelView) -> None:
        with self._lock:
            self._fresh.add(channel.topic)

    def take(self) -> set[str]:
        with self._lock:
            fresh, self._fresh = self._fresh, set()
        return fresh


def _color(rgba: RGBA) -> Color:
    return Color(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3])


def _timestamp(time_ns: int) -> Timestamp:
    sec, nsec = split_stamp(time_ns)
    return Timestamp(sec, nsec)


def _due(last_ns: int | None, now_ns: int, period_s: float) -> bool:
    """Whether ``period_s`` has passed since ``last_ns`` (or the clock went back, or never)."""
    return last_ns is None or now_ns < last_ns or now_ns - last_ns >= period_s * 1e9


class _SceneStyles:
    """The scene's constant parts, made once: colours, sizes, metadata."""

    def __init__(self) -> None:
        self.group_colors = {group: _color(rgba) for group, rgba in GROUP_COLORS.items()}
        self.dyad_colors = [_color(rgba) for rgba in DYAD_LEVEL_COLORS]
        self.group_metadata = {group: [KeyValuePair(key='group', value=group)]
                               for group in GROUP_COLORS}
        self.dyad_metadata = [[KeyValuePair(key='group', value='dyad'),
                               KeyValuePair(key='level', value=level_name(level))]
                              for level in range(len(DYAD_LEVEL_COLORS))]
        self.fixed_metadata = [KeyValuePair(key='kind', value='fixed')]
        self.mobile_metadata = [KeyValuePair(key='kind', value='mobile')]
        self.fixed_color = _color(FIXED_JOINT_COLOR)
        self.mobile_color = _color(MOBILE_JOINT_COLOR)
        self.label_color = _color(LABEL_COLOR)
        self.joint_size = Vector3(x=JOINT_DIAMETER_M, y=JOINT_DIAMETER_M, z=JOINT_DIAMETER_M)
        self.identity = Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)
        self.reaction_color = _color(REACTION_COLOR)
        self.actuator_force_color = _color(ACTUATOR_FORCE_COLOR)


class LiveView:
    """The embedded Foxglove WebSocket server of the node.

    Parameters
    ----------
    host : str
        Address to bind (``127.0.0.1``: loopback only; the server has no authentication).
    port : int
        TCP port; 0 picks a free one (see :attr:`port`).
    topics : sequence of LiveTopic
        The node's topics, served as ``cdr`` channels with ``ros2msg`` schemas.
    frame_id : str
        Frame of the scene (the node's ``frame_id``).
    geometry : Geometry
        The mechanism: its fixed joints (mm) and the dyad's g, h and gamma_min.
    log : callable, optional
        ``log(level, text)`` receives the SDK's own messages (a client that went away without
        closing, ...) with their :mod:`logging` level, instead of Python's last-resort
        printing to stderr, while the server runs.

    Raises
    ------
    LiveViewError
        If the server cannot bind ``host:port`` (one line naming both and the reason).

    Attributes
    ----------
    reference_force_N : float
        The force the scene draws :data:`~gear_kinematics.presentation.FORCE_ARROW_LENGTH_M`
        long (with loads; the node sets the largest of its stroke), N.
    """

    def __init__(self, *, host: str, port: int, topics: Sequence[LiveTopic], frame_id: str,
                 geometry: Geometry, log: Callable[[int, str], None] | None = None) -> None:
        self.frame_id = frame_id
        self.reference_force_N = 1e4
        self._geometry = geometry
        self._fixed_m = fixed_joints_m(geometry)
        self._context = foxglove.Context()
        self._channels: dict[str, foxglove.Channel] = {}
        self._latched: dict[str, tuple[bytes, int] | None] = {}
        for spec in topics:
            schema = foxglove.Schema(name=spec.type_name, encoding='ros2msg',
                                     data=spec.schema_text.encode('utf-8'))
            self._channels[spec.topic] = foxglove.Channel(
                spec.topic, schema=schema, message_encoding='cdr', context=self._context)
            if spec.latched:
                self._latched[spec.topic] = None
        self._scene = SceneUpdateChannel(SCENE_TOPIC, context=self._context)
        self._transforms = FrameTransformsChannel(TRANSFORMS_TOPIC, context=self._context)
        self._dyad = foxglove.Channel(DYAD_TOPIC, schema=_DYAD_SCHEMA, context=self._context)
        self._subscriptions = _Subscriptions()
        self._forward = None if log is None else _ForwardSdkLog(log)
        if self._forward is not None:
            sdk_logger = logging.getLogger(SDK_LOGGER)
            sdk_logger.addHandler(self._forward)
            sdk_logger.propagate = False
        try:
            self._server: WebSocketServer | None = foxglove.start_server(
                name=SERVER_NAME, host=host, port=port, capabilities=[Capability.Time],
                server_listener=self._subscriptions, context=self._context,
                message_backlog_size=BACKLOG_MESSAGES)
        except RuntimeError as exc:
            self._stop_forwarding()
            reason = str(exc).removeprefix('FoxgloveError: ')
            raise LiveViewError(f'cannot serve the live view on {host}:{port}: {reason}') from exc
        self.host = host
        self.port = self._server.port
        self._last_time_ns: int | None = None
        self._last_dyad_ns: int | None = None
        self._last_scene_ns: int | None = None
        self._last_dyad_level: int | None = None
        self._styles = _SceneStyles()

    @property
    def url(self) -> str:
        """The address to open in the Foxglove app (Open connection, Foxglove WebSocket)."""
        host = f'[{self.host}]' if ':' in self.host else self.host  # an IPv6 address
        return f'ws://{host}:{self.port}'

    def publish(self, topic: str, data: bytes | bytearray | memoryview, log_time_ns: int) -> None:
        """Serve one CDR message of a node topic; a no-op for a topic not in ``topics``.

        Parameters
        ----------
        topic : str
            The fully qualified topic name, as given in ``topics``.
        data : bytes-like
            The serialized message (CDR with its 4-byte encapsulation header).
        log_time_ns : int
            The node's clock when it published, ns.
        """
        channel = self._channels.get(topic)
        if channel is None or self._server is None:
            return
        payload = data if isinstance(data, bytes) else bytes(data)
        if topic in self._latched:
            self._latched[topic] = (payload, log_time_ns)
        self._tick(log_time_ns)
        if channel.has_sinks():
            channel.log(payload, log_time=log_time_ns)

    def update(self, state: StateSI, dyad_level: int, log_time_ns: int,
               stamp_ns: int | None = None, loads: ScalarLoads | None = None) -> None:
        """Serve the mechanism at one sample: the dyad numbers, and the scene at 10 Hz.

        Parameters
        ----------
        state : StateSI
            The solved sample in SI units.
        dyad_level : int
            The guiding dyad's diagnostic level (0 OK, 1 WARN, 2 ERROR, 3 STALE).
        log_time_ns : int
            The node's clock at the sample, ns: the server's time and the log time.
        stamp_ns : int, optional
            The stamp of the sample's messages (a stamped input's own), ns; the scene's
            entities and the dyad numbers carry it. Default: ``log_time_ns``.
        loads : ScalarLoads, optional
            The sample's forces (with a loads section): the scene draws them as arrows.
        """
        if self._server is None:
            return
        stamp = log_time_ns if stamp_ns is None else stamp_ns
        self._tick(log_time_ns)
        if _due(self._last_dyad_ns, log_time_ns, DYAD_PERIOD_S):
            self._last_dyad_ns = log_time_ns
            if self._dyad.has_sinks():
                self._dyad.log(self._dyad_numbers(state, dyad_level, stamp),
                               log_time=log_time_ns)
        if not (_due(self._last_scene_ns, log_time_ns, SCENE_PERIOD_S)
                or dyad_level != self._last_dyad_level):
            return
        self._last_scene_ns = log_time_ns
        self._last_dyad_level = dyad_level
        if not (self._scene.has_sinks() or self._transforms.has_sinks()):
            return
        positions = self._positions_m(state)
        if self._scene.has_sinks():
            self._scene.log(self.scene(positions, dyad_level, stamp, loads),
                            log_time=log_time_ns)
        if self._transforms.has_sinks():
            self._transforms.log(self.transforms(positions, stamp), log_time=log_time_ns)

    def _tick(self, log_time_ns: int) -> None:
        """Broadcast the node's clock (at most at 100 Hz); resend latched topics to new clients.

        The clock is sent before the messages of its sample, so that a Foxglove app, which
        stamps what it receives with the server's latest time, never sees a message from
        ahead of the clock.
        """
        if _due(self._last_time_ns, log_time_ns, TIME_PERIOD_S) and self._server is not None:
            self._last_time_ns = log_time_ns
            self._server.broadcast_time(log_time_ns)
        fresh = self._subscriptions.take()
        for topic in fresh:
            last = self._latched.get(topic)
            if last is not None:
                self._channels[topic].log(last[0], log_time=last[1])

    def _positions_m(self, state: StateSI) -> dict[str, tuple[float, float]]:
        where = dict(self._fixed_m)
        flat = state.position_xy_m
        for k, name in enumerate(MOBILE_JOINTS):
            where[name] = (flat[2 * k], flat[2 * k + 1])
        return where

    def _dyad_numbers(self, state: StateSI, dyad_level: int,
                      stamp_ns: int) -> dict[str, object]:
        g = self._geometry
        d2_mm = state.d2_m / M_PER_MM
        sec, nsec = split_stamp(stamp_ns)
        return {
            'header': {'stamp': {'sec': sec, 'nsec': nsec}, 'frame_id': self.frame_id},
            'mu_H_deg': math.degrees(state.mu_H_rad),
            'gamma_min_deg': g.gamma_min_deg,
            'gamma_max_deg': 180.0 - g.gamma_min_deg,
            'd2_mm': d2_mm,
            'stretch_margin_mm': g.GH_mm + g.HI_mm - d2_mm,
            'fold_margin_mm': d2_mm - abs(g.GH_mm - g.HI_mm),
            'level': level_name(dyad_level),
        }

    def scene(self, positions_m: dict[str, tuple[float, float]], dyad_level: int,
              stamp_ns: int, loads: ScalarLoads | None = None) -> SceneUpdate:
        """The SceneUpdate of the mechanism at one sample.

        Parameters
        ----------
        positions_m : dict
            (x, y) in m of every joint of ``ALL_JOINTS``, in ``frame_id``.
        dyad_level : int
            The dyad's diagnostic level, which colours its links.
        stamp_ns : int
            The stamp of the entities, ns.
        loads : ScalarLoads, optional
            The forces at the sample (N), drawn as arrows.

        Returns
        -------
        SceneUpdate
            Entities ``link/<a><b>`` (one per link) and ``joint/<P>`` (one per joint); with
            ``loads`` also ``reaction/<A|C|G>`` and ``force/actuator`` (one arrow each, its
            metadata the force's ``fx_N`` and ``fy_N``).
        """
        stamp = _timestamp(stamp_ns)
        frame = self.frame_id
        style = self._styles
        level = min(max(dyad_level, 0), len(DYAD_LEVEL_COLORS) - 1)
        entities = []
        for link in LINKS:
            (xa, ya), (xb, yb) = positions_m[link.a], positions_m[link.b]
            dyad = link.group == 'dyad'
            entities.append(SceneEntity(
                timestamp=stamp, frame_id=frame, id=f'link/{link.a}{link.b}', frame_locked=True,
                metadata=style.dyad_metadata[level] if dyad else style.group_metadata[link.group],
                lines=[LinePrimitive(
                    type=LinePrimitiveLineType.LineList, thickness=LINK_WIDTH_M,
                    points=[Point3(x=xa, y=ya, z=0.0), Point3(x=xb, y=yb, z=0.0)],
                    color=style.dyad_colors[level] if dyad else style.group_colors[link.group])]))
        for name, (x, y) in positions_m.items():
            fixed = name in self._fixed_m
            entities.append(SceneEntity(
                timestamp=stamp, frame_id=frame, id=f'joint/{name}', frame_locked=True,
                metadata=style.fixed_metadata if fixed else style.mobile_metadata,
                spheres=[SpherePrimitive(
                    pose=Pose(position=Vector3(x=x, y=y, z=0.0), orientation=style.identity),
                    size=style.joint_size,
                    color=style.fixed_color if fixed else style.mobile_color)],
                texts=[TextPrimitive(
                    pose=Pose(position=Vector3(x=x, y=y, z=LABEL_Z_M),
                              orientation=style.identity),
                    billboard=True, font_size=LABEL_FONT_PX, scale_invariant=True,
                    color=style.label_color, text=name)]))
        if loads is not None:
            entities += self._force_arrows(positions_m, loads, stamp)
        return SceneUpdate(entities=entities)

    def _force_arrows(self, positions_m: dict[str, tuple[float, float]], loads: ScalarLoads,
                      stamp: Timestamp) -> list[SceneEntity]:
        """An arrow per reaction (from its fixed joint) and the actuator force (from B)."""
        style = self._styles
        (ax, ay), (bx, by) = positions_m['A'], positions_m['B']
        span = math.hypot(bx - ax, by - ay)
        force = loads.actuator_force_N
        arrows = [(f'reaction/{joint}', joint, xy, style.reaction_color)
                  for joint, xy in zip(FIXED_JOINTS, loads.reaction_N, strict=True)]
        arrows.append(('force/actuator', 'B', (force * (bx - ax) / span,
                                               force * (by - ay) / span),
                       style.actuator_force_color))
        m_per_n = FORCE_ARROW_LENGTH_M / self.reference_force_N
        entities = []
        for entity_id, at, (fx, fy), color in arrows:
            length = math.hypot(fx, fy) * m_per_n
            head = min(FORCE_HEAD_LENGTH_M, length)
            half = 0.5 * math.atan2(fy, fx)              # about z: +x turned onto the force
            x, y = positions_m[at]
            entities.append(SceneEntity(
                timestamp=stamp, frame_id=self.frame_id, id=entity_id, frame_locked=True,
                metadata=[KeyValuePair(key='fx_N', value=f'{fx:.6g}'),
                          KeyValuePair(key='fy_N', value=f'{fy:.6g}')],
                arrows=[ArrowPrimitive(
                    pose=Pose(position=Vector3(x=x, y=y, z=0.0), orientation=Quaternion(
                        x=0.0, y=0.0, z=math.sin(half), w=math.cos(half))),
                    shaft_length=length - head, shaft_diameter=FORCE_SHAFT_DIAMETER_M,
                    head_length=head, head_diameter=FORCE_HEAD_DIAMETER_M, color=color)]))
        return entities

    def transforms(self, positions_m: dict[str, tuple[float, float]],
                   stamp_ns: int) -> FrameTransforms:
        """A frame ``<frame_id>/<P>`` at every mobile joint P, child of ``frame_id``."""
        stamp = _timestamp(stamp_ns)
        return FrameTransforms(transforms=[
            FrameTransform(timestamp=stamp, parent_frame_id=self.frame_id,
                           child_frame_id=f'{self.frame_id}/{name}',
                           translation=Vector3(x=positions_m[name][0], y=positions_m[name][1],
                                               z=0.0),
                           rotation=self._styles.identity)
            for name in MOBILE_JOINTS])

    def close(self) -> None:
        """Stop the server; later calls are no-ops."""
        server, self._server = self._server, None
        if server is not None:
            server.stop()
            self._stop_forwarding()

    def _stop_forwarding(self) -> None:
        if self._forward is not None:
            sdk_logger = logging.getLogger(SDK_LOGGER)
            sdk_logger.removeHandler(self._forward)
            sdk_logger.propagate = True
            self._forward = None
