"""Incompatible-QoS events of the node's endpoints, as one diagnostic status (pure Python).

rclpy reports an incompatible endpoint once, on discovery, through the publisher's
``incompatible_qos`` (an offered QoS a subscriber cannot accept) or the subscription's (a
requested QoS no publisher offers), and by default only logs it. The node routes both here
so that /diagnostics carries them too: WARN for an output that some subscriber cannot
receive, ERROR for the input, which then gets no data from that publisher. DDS tells no
departure, so a raised endpoint stays raised, with its running count.
"""

from __future__ import annotations

from typing import NamedTuple

from gear_kinematics.ros.diagnostics import ERROR, OK, Status, WARN

QOS = 'QoS compatibility'
PUBLISHER = 'publisher'
SUBSCRIPTION = 'subscription'


class Incompatibility(NamedTuple):
    """The last incompatible-QoS event of one endpoint."""

    total_count: int
    policy: str


class QosEvents:
    """The incompatible-QoS events seen so far, per (topic, publisher|subscription)."""

    def __init__(self) -> None:
        self._events: dict[tuple[str, str], Incompatibility] = {}

    def incompatible(self, topic: str, kind: str, total_count: int, policy: str) -> str:
        """Record an event; returns the line to log.

        Parameters
        ----------
        topic : str
            The endpoint's resolved topic.
        kind : str
            :data:`PUBLISHER` or :data:`SUBSCRIPTION`.
        total_count : int
            The event's running count of incompatible peers.
        policy : str
            The last incompatible policy (``RELIABILITY``, ``DURABILITY``, ...).
        """
        if kind not in (PUBLISHER, SUBSCRIPTION):
            raise ValueError(f'endpoint kind {kind!r} is neither {PUBLISHER!r} nor '
                             f'{SUBSCRIPTION!r}')
        self._events[(topic, kind)] = Incompatibility(total_count, policy)
        return _describe(topic, kind, policy)

    def status(self) -> Status:
        """OK while no event came; otherwise the worst level and every endpoint named."""
        if not self._events:
            return Status(QOS, OK, 'no incompatible QoS seen', ())
        level = max(ERROR if kind == SUBSCRIPTION else WARN for _, kind in self._events)
        message = '; '.join(_describe(topic, kind, event.policy)
                            for (topic, kind), event in sorted(self._events.items()))
        values = tuple((f'{topic} {kind}', f'{event.total_count} incompatible, last policy '
                        f'{event.policy}')
                       for (topic, kind), event in sorted(self._events.items()))
        return Status(QOS, level, message, values)


def _describe(topic: str, kind: str, policy: str) -> str:
    if kind == SUBSCRIPTION:
        return (f'input {topic}: a publisher offers an incompatible QoS ({policy}); '
                'no messages from it')
    return (f'{topic}: a subscriber requests an incompatible QoS ({policy}); it receives '
            'nothing')
