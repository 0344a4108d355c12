"""The node's parameters over a real graph: what it is given at start, and what is set later.

Float parameters take integers through rclpy's public API: the node declares them with
``dynamic_typing`` and holds them to a number in range in its on-set callback; a pre-set
callback turns an integer set at run time into a double. Checked through the parameter
services, as `ros2 param set` would use them. At start, an override the node does not
declare is named (a WARN, or with strict_parameters a start error), and a bad value is one
line that starts with the parameter's name.
"""

from __future__ import annotations

import sys
import time

import pytest
from rcl_interfaces.msg import ParameterType
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from ros_harness import answered, node_process, probe, START_S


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


def _wait_for_line(node, text: str, timeout_s: float = START_S) -> str:
    """The node's output once it holds ``text`` (or, past the deadline, as it is)."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end and text not in node.output() and node.alive():
        time.sleep(0.05)
    return node.output()


def test_misspelled_parameter_is_named_with_the_likely_one(tmp_path):
    """-p rate_Hz:=200: one WARN naming both names; the node runs on at its defaults."""
    with node_process(tmp_path, {'rate_Hz': 200, 'console_status': False}) as node:
        out = _wait_for_line(node, 'generate mode')
        assert node.alive(), out
        warnings = [line for line in out.splitlines() if 'unknown parameter' in line]
        assert len(warnings) == 1, out
        assert "unknown parameter 'rate_Hz' ignored (did you mean 'rate_hz'?)" in warnings[0]
        assert '[WARN]' in warnings[0]


def test_misspelled_key_in_a_params_file_and_a_wildcard_section(tmp_path):
    """A params file with `mdoe: subscribe` warns as -p does; `/**:` entries likewise.

    The node still starts in generate mode (the default), and says which key it ignored.
    """
    params = tmp_path / 'params.yaml'
    params.write_text('gear_kinematics:\n  ros__parameters:\n    mdoe: subscribe\n'
                      '/**:\n  ros__parameters:\n    other_nodes_gain: 2.0\n')
    with node_process(tmp_path, {'console_status': False},
                      command=[sys.executable, '-m', 'gear_kinematics.ros.node',
                               '--ros-args', '--params-file', str(params)]) as node:
        out = _wait_for_line(node, 'generate mode')
        assert node.alive() and 'generate mode' in out, out
        assert "unknown parameter 'mdoe' ignored (did you mean 'mode'?)" in out
        assert "unknown parameter 'other_nodes_gain' ignored" in out


def test_strict_parameters_makes_an_unknown_name_a_start_error(tmp_path):
    """strict_parameters:=true: an unknown name is one FATAL line and exit code 2."""
    with node_process(tmp_path, {'rate_Hz': 200, 'strict_parameters': True}) as node:
        code = node.process.wait(timeout=START_S)
        out = node.output()
    assert code == 2, out
    fatal = [line for line in out.splitlines() if 'cannot start' in line]
    assert len(fatal) == 1, out
    assert fatal[0].endswith(
        "cannot start: strict_parameters: unknown parameter 'rate_Hz' (did you mean "
        "'rate_hz'?)"), out


@pytest.mark.parametrize('params, line', [
    ({'mode': 'subscrib'}, "mode: expected 'generate', 'subscribe' or 'command', got "
                           "'subscrib'"),
    ({'rate_hz': 0.0}, 'rate_hz: expected a number in [0.1, 10000], got 0.0'),
    ({'loop': 'often'}, "loop: expected true or false, got 'often'"),
    ({'foxglove_port': 70000}, 'foxglove_port: '),
])
def test_bad_value_line_starts_with_the_parameter(tmp_path, params, line):
    """A bad value at start: `cannot start: <name>: ...`, no exception class, exit 2."""
    with node_process(tmp_path, params) as node:
        code = node.process.wait(timeout=START_S)
        out = node.output()
    assert code == 2, out
    fatal = [text for text in out.splitlines() if 'cannot start' in text]
    assert len(fatal) == 1, out
    message = fatal[0].split('cannot start: ', 1)[1]
    assert message.startswith(line), out
    assert 'Exception' not in message and 'Reason' not in message


def test_qos_overrides_of_the_nodes_topics_are_known(tmp_path):
    """A QoS override of one of the node's topics is rclpy's to declare: no warning for it.

    One for a topic the node has no endpoint on, or with no such policy, is named.
    """
    with node_process(tmp_path, {'console_status': False,
                                 'qos_overrides./actuator/length.subscription.reliability':
                                     'reliable',
                                 'qos_overrides./joint_states.publisher.depth': 20,
                                 'qos_overrides./nowhere.publisher.depth': 5}) as node:
        out = _wait_for_line(node, 'generate mode')
        assert node.alive(), out
        warnings = [line for line in out.splitlines() if 'unknown parameter' in line]
        assert len(warnings) == 1, out
        assert "unknown parameter 'qos_overrides./nowhere.publisher.depth' ignored" in out
