"""The QoS of every topic the node publishes or takes, by topic name (one table).

The node creates its publishers and its subscriptions (the input, the lever) from
:data:`PUBLISHED`, :func:`input_qos` and :data:`LEVER` through :class:`Endpoints`, which tells
the recorder the same profiles, so a bag's ``offered_qos_profiles`` are what was offered on
the wire.

Input queue depth (:data:`INPUT_DEPTH`): the node takes every sample waiting each time it
wakes, and when more waited than it solves at once it solves only the newest (the newest
sample wins), so the depth does not set the lag: that stays within a few solves. The depth
sets how many samples survive a stall of the node (a disk hiccup, a burst above its
capacity) to be recorded: at 1 kHz, 1000 samples ride out one second. A smaller depth loses
more of a stall's samples from the recording (DDS drops the oldest, unseen); a larger one
costs memory and, after a stall, the time to take and record what waited (about 2 us a
sample on a fast machine, ten times that on a slow one) before the newest is solved.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from rcl_interfaces.msg import SetParametersResult
from rclpy.event_handler import (
    PublisherEventCallbacks,
    QoSRequestedIncompatibleQoSInfo,
    SubscriptionEventCallbacks,
)
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    qos_policy_name_from_kind,
    QoSPolicyKind,
    QoSProfile,
    ReliabilityPolicy,
)
from rclpy.qos_overriding_options import InvalidQosOverridesError, QoSOverridingOptions
from rclpy.subscription import Subscription

from gear_kinematics.errors import GearKinematicsError, one_line
from gear_kinematics.ros import endpoints
from gear_kinematics.ros.diagnostics import Status
from gear_kinematics.ros.sinks import ServedTopic
from gear_kinematics.wire import topics

#: Depth of the reliable per-sample outputs: one second of a 1 kHz burst.
OUTPUT_DEPTH = 1000
#: Depth of the input subscription (see the module docstring for the trade-off).
INPUT_DEPTH = 1000
#: Depth of the 10 Hz markers and the diagnostics (rclpy's default profile).
DEFAULT_DEPTH = 10

#: Per-sample outputs: reliable, keep last OUTPUT_DEPTH.
RELIABLE_OUTPUT = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=OUTPUT_DEPTH,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.VOLATILE)
#: Latched: a late subscriber gets the last message (gear/position).
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: The lever subscription (gear/command): reliable and transient local, so a node that
#: starts late still gets the lever's state; deep enough to record a quick run of commands.
LEVER = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=DEFAULT_DEPTH,
                   reliability=ReliabilityPolicy.RELIABLE,
                   durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: rclpy's default profile: reliable, volatile, keep last 10.
DEFAULT = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=DEFAULT_DEPTH,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)

#: The QoS of each topic the node publishes (the input in generate and command modes too).
PUBLISHED: Mapping[str, QoSProfile] = {
    topics.JOINT_STATES: RELIABLE_OUTPUT,
    topics.JOINTS: RELIABLE_OUTPUT,
    topics.MARKERS: DEFAULT,
    topics.DIAGNOSTICS: DEFAULT,
    topics.GEAR_POSITION: LATCHED,
    topics.GEAR_DISAGREE: LATCHED,
    topics.INPUT: RELIABLE_OUTPUT,
    # With loads, the reactions go with each sample, as joint_states.
    topics.REACTION_A: RELIABLE_OUTPUT,
    topics.REACTION_C: RELIABLE_OUTPUT,
    topics.REACTION_G: RELIABLE_OUTPUT,
}


#: The policies every endpoint lets ``qos_overrides./<topic>.<publisher|subscription>.*`` set.
OVERRIDABLE = (QoSPolicyKind.RELIABILITY, QoSPolicyKind.DURABILITY, QoSPolicyKind.HISTORY,
               QoSPolicyKind.DEPTH)


def input_qos() -> QoSProfile:
    """The input subscription's QoS (subscribe mode): best effort, keep last INPUT_DEPTH.

    A best-effort request matches both reliable and best-effort offers, so the node takes a
    sensor driver's sensor-data profile as well as a reliable publisher. The trade-off: from a
    reliable publisher the link is then best effort too, and a sample lost on the wire is not
    sent again. ``qos_overrides./actuator/length.subscription.reliability: reliable`` asks for
    reliable delivery instead, and then matches reliable publishers only.
    """
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=INPUT_DEPTH,
                      reliability=ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.VOLATILE)


def fresh(profile: QoSProfile) -> QoSProfile:
    """A copy of ``profile`` for one endpoint.

    rclpy writes an endpoint's QoS overrides into the profile it is given, which therefore
    must not be one of the shared profiles above.
    """
    return QoSProfile(history=profile.history, depth=profile.depth,
                      reliability=profile.reliability, durability=profile.durability)


def _check_overrides(profile: QoSProfile) -> SetParametersResult:
    if profile.history == HistoryPolicy.KEEP_LAST and profile.depth < 1:
        return SetParametersResult(successful=False,
                                   reason=f'depth {profile.depth} with keep_last: must be >= 1')
    return SetParametersResult(successful=True)


def overriding_options() -> QoSOverridingOptions:
    """The options that declare an endpoint's ``qos_overrides.*`` parameters (read-only)."""
    return QoSOverridingOptions(OVERRIDABLE, callback=_check_overrides)


def make_endpoint(make: Callable[[Any, Any, Any], Any], topic: str, profile: Any, kind: str,
                  on_incompatible: Callable[[int, str], None]) -> Any:
    """Make a publisher or subscription with the QoS overrides and incompatible-QoS events.

    ``make(profile, overriding_options, event_callbacks)`` creates the endpoint;
    ``on_incompatible(total_count, policy_name)`` is called on an incompatible-QoS event.

    Raises
    ------
    GearKinematicsError
        If a QoS override parameter has a bad value (one line naming the endpoint).
    """
    def incompatible(info: QoSRequestedIncompatibleQoSInfo) -> None:
        on_incompatible(info.total_count, qos_policy_name_from_kind(info.last_policy_kind))

    events: Any = (PublisherEventCallbacks(incompatible_qos=incompatible)
                   if kind == endpoints.PUBLISHER
                   else SubscriptionEventCallbacks(incompatible_qos=incompatible))
    try:
        return make(profile, overriding_options(), events)
    except (InvalidQosOverridesError, RuntimeError) as exc:  # rclpy's, for a bad value
        raise GearKinematicsError(f'QoS override for {kind} {topic}: {one_line(exc)}') from None


class Endpoints:
    """A node's publishers and subscriptions, each with its QoS overrides and QoS events.

    Every endpoint is made by :func:`make_endpoint`. An incompatible-QoS event is logged,
    counted in :attr:`events` and raised as the QoS compatibility status (``on_status``).
    The endpoints made are kept with their type names and QoS in force: the topics the node
    records and serves (:meth:`served`), and the publishers it destroys together.

    Parameters
    ----------
    node : rclpy Node
        The node the endpoints belong to (it resolves their topics, its logger logs).
    on_status : callable
        ``on_status(status)``: the QoS compatibility status after every event.
    """

    def __init__(self, node: Node, on_status: Callable[[Status], None]) -> None:
        self._node = node
        self._on_status = on_status
        self.events = endpoints.QosEvents()
        self.publishers: list[tuple[Publisher, str]] = []
        self.subscriptions: list[tuple[Subscription, str, QoSProfile]] = []

    def make(self, make: Callable[[Any, Any, Any], Any], topic: str, profile: Any,
             kind: str) -> Any:
        """``make(profile, overriding_options, event_callbacks)``: a publisher or subscription."""
        resolved = self._node.resolve_topic_name(topic)

        def incompatible(total_count: int, policy: str) -> None:
            line = self.events.incompatible(resolved, kind, total_count, policy)
            self._node.get_logger().warning(f'incompatible QoS: {line}')
            self._on_status(self.events.status())

        return make_endpoint(make, resolved, profile, kind, incompatible)

    def publisher(self, create: Callable[..., Publisher], msg_type: Any, topic: str,
                  type_name: str) -> Publisher:
        """A publisher of ``type_name`` on ``topic``, QoS of :data:`PUBLISHED`, by ``create``."""
        publisher: Publisher = self.make(
            lambda qos_profile, options, events: create(
                msg_type, topic, qos_profile, qos_overriding_options=options,
                event_callbacks=events),
            topic, fresh(PUBLISHED[topic]), endpoints.PUBLISHER)
        self.publishers.append((publisher, type_name))
        return publisher

    def subscription(self, make: Callable[[Any, Any, Any], Any], topic: str,
                     profile: QoSProfile, type_name: str) -> Subscription:
        """A subscription of ``type_name`` on ``topic`` with ``profile`` (see :meth:`make`)."""
        profile = fresh(profile)
        subscription: Subscription = self.make(make, topic, profile, endpoints.SUBSCRIPTION)
        self.subscriptions.append((subscription, type_name, profile))
        return subscription

    def served(self) -> list[ServedTopic]:
        """Every endpoint made, publishers first, with the QoS in force (overrides applied).

        A transient-local publisher (gear/position, gear/disagree) is latched: the live view
        sends its last message again to each new client, as DDS does to a late subscriber.
        """
        served = [ServedTopic(pub.topic_name, type_name, pub.qos_profile, latched=(
            pub.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL))
            for pub, type_name in self.publishers]
        return served + [ServedTopic(sub.topic_name, type_name, profile)
                         for sub, type_name, profile in self.subscriptions]

    def destroy_subscription(self, subscription: Subscription) -> None:
        """Destroy a subscription made here."""
        self.subscriptions = [s for s in self.subscriptions if s[0] is not subscription]
        self._node.destroy_subscription(subscription)

    def destroy_publishers(self) -> None:
        """Destroy every publisher made."""
        for publisher, _ in self.publishers:
            self._node.destroy_publisher(publisher)
        self.publishers.clear()
