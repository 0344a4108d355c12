"""Float parameters take integers through rclpy's public API (issue 9), over a real graph.

The node declares its float parameters with ``dynamic_typing`` and holds them to a number in
range in its on-set callback; a pre-set callback turns an integer set at run time into a
double. Checked through the parameter services, as `ros2 param set` would use them.
"""

from __future__ import annotations

from rcl_interfaces.msg import ParameterType
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from ros_harness import answered, node_process, probe


def test_integer_for_a_float_parameter_through_the_service(tmp_path):
    """hold_s := 2 (an integer) is stored as 2.0; a string or -1 is refused with a reason."""
    with probe() as p, node_process(tmp_path, {'rate_hz': 200, 'hold_s': 1}) as node:
        client = AsyncParameterClient(p.node, 'gear_kinematics')
        assert client.wait_for_services(timeout_sec=30.0), node.output()
        answered(p, lambda: client.get_parameters(['hold_s']))  # the way back, first

        def call(future):
            assert p.spin_until(future.done, 30.0)
            return future.result()

        result = call(client.set_parameters([Parameter('hold_s', value=2)])).results[0]
        assert result.successful, result.reason
        value = call(client.get_parameters(['hold_s', 'rate_hz'])).values
        assert value[0].type == ParameterType.PARAMETER_DOUBLE and value[0].double_value == 2.0
        # Given at start as the integer 200: taken as 200 Hz (read-only, so kept as given).
        assert value[1].integer_value == 200 or value[1].double_value == 200.0
        for bad in ('fast', -1, 1e9):
            result = call(client.set_parameters([Parameter('hold_s', value=bad)])).results[0]
            assert not result.successful and 'hold_s' in result.reason, bad
        assert node.alive()
