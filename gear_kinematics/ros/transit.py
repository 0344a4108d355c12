"""The transit monitor: whether the gear position follows the lever within the transit time.

What a gear control and indication unit does with the cockpit lever: from each command it
expects ``gear/position`` to reach the commanded position (UP or DOWN) within
``transit_timeout_s``, and flags a disagree when it does not, or when the gear leaves the
commanded position with no new command. The disagree ends once the position agrees again.

Pure Python, like ros/diagnostics.py: the node tells it each command and each change of
position, and asks :meth:`TransitMonitor.check` on its timer; times are nanoseconds of the
node clock (sim time included). A check is a few comparisons, the status text is built only
when it is published (:meth:`TransitMonitor.status`).
"""

from __future__ import annotations

from gear_kinematics.ros import diagnostics as health
from gear_kinematics.wire.si import NS_PER_S


class TransitMonitor:
    """The lever against the gear position, from the first command on.

    Parameters
    ----------
    timeout_s : float
        The transit time allowed from a command to the commanded position, s (it may be
        changed at any time: :attr:`timeout_s`; it applies to the transit under way too).
    """

    def __init__(self, timeout_s: float) -> None:
        self.timeout_s = timeout_s
        self.command: str | None = None    # the last command (None: none yet)
        self.position: str | None = None   # the last gear/position
        self.disagree = False
        self._since_ns = 0                 # the command, or the gear leaving its position
        self._transit_s = 0.0              # how long the last transit took
        self._left = False                 # it reached the commanded position, then left

    @property
    def active(self) -> bool:
        """Whether a command has been received: before one there is nothing to monitor."""
        return self.command is not None

    def command_received(self, command: str, now_ns: int) -> bool:
        """A lever command at ``now_ns``; False if it is the one in force (nothing restarts).

        The same command again is no new command: the transit time keeps running from the
        first, as a lever left where it is does not restart a unit's timer.
        """
        if command == self.command:
            return False
        self.command = command
        self._since_ns = now_ns
        self._left = False
        if self.position == command:
            self._transit_s = 0.0
        return True

    def position_changed(self, position: str, now_ns: int) -> None:
        """gear/position changed to ``position`` at ``now_ns``."""
        was_agreeing = self.command is not None and self.position == self.command
        self.position = position
        if self.command is None:
            return
        if position == self.command:
            if not was_agreeing:
                self._transit_s = max(now_ns - self._since_ns, 0) / NS_PER_S
            self._left = False
        elif was_agreeing:
            self._left = True
            self._since_ns = now_ns

    def check(self, now_ns: int) -> bool:
        """Whether the gear disagrees with the lever at ``now_ns`` (kept in :attr:`disagree`)."""
        command = self.command
        if command is None or self.position == command:
            self.disagree = False
        elif self._left:
            self.disagree = True
        else:
            self.disagree = now_ns - self._since_ns > self.timeout_s * NS_PER_S
        return self.disagree

    def elapsed_s(self, now_ns: int) -> float:
        """Time away from the commanded position, s; once it agrees, how long that took."""
        if self.position == self.command:
            return self._transit_s
        return max(now_ns - self._since_ns, 0) / NS_PER_S

    def status(self, now_ns: int) -> health.Status | None:
        """The Gear transit status at ``now_ns`` (None before the first command)."""
        if self.command is None:
            return None
        return health.transit_status(self.command, self.position, self.elapsed_s(now_ns),
                                     self.timeout_s, disagree=self.disagree, left=self._left)
