"""The QoS of every topic the node publishes or takes, by topic name (one table).

The node creates its publishers and its input subscription from :data:`PUBLISHED` and
:func:`input_qos`, and tells the recorder the same profiles, so a bag's
``offered_qos_profiles`` are what was offered on the wire.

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

from collections.abc import Mapping

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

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
#: rclpy's default profile: reliable, volatile, keep last 10.
DEFAULT = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=DEFAULT_DEPTH,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)

#: The QoS of each topic the node publishes (the input in generate mode too).
PUBLISHED: Mapping[str, QoSProfile] = {
    topics.JOINT_STATES: RELIABLE_OUTPUT,
    topics.JOINTS: RELIABLE_OUTPUT,
    topics.MARKERS: DEFAULT,
    topics.DIAGNOSTICS: DEFAULT,
    topics.GEAR_POSITION: LATCHED,
    topics.INPUT: RELIABLE_OUTPUT,
}


def input_qos(best_effort: bool) -> QoSProfile:
    """The input subscription's QoS (subscribe mode): keep last INPUT_DEPTH, volatile."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=INPUT_DEPTH,
                      reliability=(ReliabilityPolicy.BEST_EFFORT if best_effort
                                   else ReliabilityPolicy.RELIABLE),
                      durability=DurabilityPolicy.VOLATILE)
