"""The managed node, an rclpy LifecycleNode: `ros2 run gear_kinematics managed_node`.

In the venv: `python -m gear_kinematics.ros.managed`. It is the plain node
(:class:`gear_kinematics.ros.node.GearKinematicsNode`) with its start split over the
lifecycle transitions, driven through the standard lifecycle_msgs services
(``~/change_state``, ``~/get_state``; ``~/transition_event`` announces each transition):

* ``on_configure`` loads and checks the geometry and makes the (lifecycle) publishers; a bad
  geometry file or QoS override answers FAILURE with its one-line reason in the log, and the
  node stays unconfigured, alive, ready for another try;
* ``on_activate`` starts the stroke law (generate) or the input (subscribe) and, with
  ``record_path`` set, opens a new bag ``<record_path>/<n>``, n = 1, 2, ... per activation;
* ``on_deactivate`` stops them and finishes that bag;
* ``on_cleanup`` and ``on_shutdown`` release everything.

The parameters that the plain node fixes at start (``mode``, ``config``, ``record_path``, ...)
can be set while the managed node is unconfigured, and are refused once it is configured.
"""

from __future__ import annotations

from pathlib import Path
import sys
from typing import Any

from rcl_interfaces.msg import SetParametersResult
from rclpy.lifecycle import LifecycleNodeMixin, LifecycleState, TransitionCallbackReturn
from rclpy.parameter import Parameter
from rclpy.publisher import Publisher

from gear_kinematics.errors import GearKinematicsError, one_line
from gear_kinematics.ros.input_loop import run_until_signal
from gear_kinematics.ros.node import GearKinematicsNode, NODE_NAME
from gear_kinematics.ros.parameters import FIXED_WHILE_CONFIGURED


def activation_directory(record_path: str) -> Path:
    """The bag directory of the next activation: ``<record_path>/<n>``, the first n free."""
    parent = Path(record_path)
    n = 1
    while (parent / str(n)).exists():
        n += 1
    return parent / str(n)


class ManagedGearKinematicsNode(LifecycleNodeMixin, GearKinematicsNode):
    """The gear_kinematics node as an rclpy lifecycle (managed) node."""

    def __init__(self, **kwargs: Any) -> None:
        GearKinematicsNode.__init__(self, managed=True, **kwargs)
        LifecycleNodeMixin.__init__(self)
        self.add_on_set_parameters_callback(self._fixed_while_configured)

    def _create_publisher_for_gear(self, *args: Any, **kwargs: Any) -> Publisher:
        publisher: Publisher = self.create_lifecycle_publisher(*args, **kwargs)
        return publisher

    def _fixed_while_configured(self, params: list[Parameter]) -> SetParametersResult:
        for param in params:
            if param.name in FIXED_WHILE_CONFIGURED and self.configured:
                return SetParametersResult(
                    successful=False,
                    reason=f'{param.name} can be set only while the node is unconfigured')
        return SetParametersResult(successful=True)

    def _fail(self, transition: str, exc: BaseException) -> TransitionCallbackReturn:
        self.get_logger().error(f'{transition} failed: {one_line(exc)}')
        return TransitionCallbackReturn.FAILURE

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Load the geometry and make the publishers; FAILURE (unconfigured) if it cannot."""
        try:
            self.configure_gear()
        except GearKinematicsError as exc:
            self.cleanup_gear()  # whatever was made before the failure
            return self._fail('configure', exc)
        return super().on_configure(state)

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Start the law or the input, and a new bag if recording."""
        enabled = super().on_activate(state)  # the lifecycle publishers first
        if enabled != TransitionCallbackReturn.SUCCESS:
            return enabled
        record_path = self.get_parameter('record_path').value
        try:
            self.activate_gear(str(activation_directory(record_path)) if record_path else '')
        except GearKinematicsError as exc:
            self.deactivate_gear()
            super().on_deactivate(state)
            return self._fail('activate', exc)
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop the law or the input; finish the bag."""
        self.deactivate_gear()
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Release the publishers and the geometry."""
        self.cleanup_gear()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Release everything, from whichever state."""
        self.cleanup_gear()
        return TransitionCallbackReturn.SUCCESS


def main(args: list[str] | None = None) -> int:
    """Run the managed node until SIGINT or SIGTERM; returns the process exit code."""
    return run_until_signal(ManagedGearKinematicsNode, NODE_NAME, args,
                            finish=lambda node: node.cleanup_gear())  # a bag still open


if __name__ == '__main__':
    sys.exit(main())
