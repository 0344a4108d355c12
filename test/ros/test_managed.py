"""The managed node over real rclpy and Fast DDS, in its own process.

`python -m gear_kinematics.ros.managed` (installed as `lib/gear_kinematics/managed_node`) is an
rclpy LifecycleNode. A client drives it with the standard lifecycle_msgs services
(``~/change_state``, ``~/get_state``) as a lifecycle manager does, and listens to
``~/transition_event``.
"""

from __future__ import annotations

import sys
from typing import Any

from lifecycle_msgs.msg import Transition, TransitionEvent
from lifecycle_msgs.srv import ChangeState, GetState
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from ros_harness import answered, node_process, probe
from rosbags.rosbag2 import Reader
from sensor_msgs.msg import JointState

from gear_kinematics.model.config import default_config_path

MANAGED = [sys.executable, '-m', 'gear_kinematics.ros.managed']
NODE = '/gear_kinematics'


class LifecycleClient:
    """change_state / get_state calls and the transition events, from a probe."""

    def __init__(self, p: Any, node: str = NODE) -> None:
        self.p = p
        self.change = p.node.create_client(ChangeState, f'{node}/change_state')
        self.get = p.node.create_client(GetState, f'{node}/get_state')
        self.events: list[tuple[str, str]] = []
        p.node.create_subscription(
            TransitionEvent, f'{node}/transition_event',
            lambda m: self.events.append((m.start_state.label, m.goal_state.label)), 10)
        assert self.change.wait_for_service(timeout_sec=60.0), 'no change_state service'
        assert self.get.wait_for_service(timeout_sec=60.0), 'no get_state service'
        # get_state may be asked again until answered (ros_harness.answered): it proves the
        # way back before any transition, which must not be sent twice, is requested.
        self.state(attempts=12)

    def _call(self, client: Any, request: Any, attempts: int = 1) -> Any:
        return answered(self.p, lambda: client.call_async(request), attempts)

    def state(self, attempts: int = 1) -> str:
        return self._call(self.get, GetState.Request(), attempts).current_state.label

    def transition(self, transition_id: int) -> bool:
        return self._call(self.change, ChangeState.Request(
            transition=Transition(id=transition_id))).success


def bag_counts(path) -> dict[str, int]:
    """Messages per topic, as rosbags reads the bag."""
    with Reader(path) as reader:
        counts = {c.topic: 0 for c in reader.connections}
        for connection, _, _ in reader.messages():
            counts[connection.topic] += 1
    return counts


def test_lifecycle_two_activations_make_two_complete_bags(tmp_path):
    """Configure, activate, deactivate, activate, deactivate, clean up: two bags.

    Inactive, nothing is published; each activation records its own bag,
    <record_path>/1 and /2, finished on deactivate (both read by rosbags); every transition
    is announced on ~/transition_event.
    """
    record = tmp_path / 'rec'
    params = {'rate_hz': 50.0, 'hold_s': 0.0, 'record_path': str(record)}
    with probe() as p, node_process(tmp_path, params, command=MANAGED) as node:
        js = p.subscribe(JointState, 'joint_states')
        lc = LifecycleClient(p)
        assert lc.state() == 'unconfigured'
        assert lc.transition(Transition.TRANSITION_CONFIGURE)
        assert lc.state() == 'inactive'
        p.spin_for(0.5)
        assert js == [], 'published while inactive'
        for n in (1, 2):
            assert lc.transition(Transition.TRANSITION_ACTIVATE)
            assert lc.state() == 'active'
            before = len(js)
            assert p.spin_until(lambda b=before: len(js) >= b + 10, 60.0), node.output()
            assert lc.transition(Transition.TRANSITION_DEACTIVATE)
            assert lc.state() == 'inactive'
            assert (record / str(n) / 'metadata.yaml').is_file(), node.output()
        assert lc.transition(Transition.TRANSITION_CLEANUP)
        assert lc.state() == 'unconfigured'
        assert p.spin_until(lambda: len(lc.events) >= 10, 30.0), lc.events
        assert node.alive()
        code, _ = node.stop()
    assert code == 0, node.output()
    assert lc.events == [
        ('unconfigured', 'configuring'), ('configuring', 'inactive'),
        ('inactive', 'activating'), ('activating', 'active'),
        ('active', 'deactivating'), ('deactivating', 'inactive'),
        ('inactive', 'activating'), ('activating', 'active'),
        ('active', 'deactivating'), ('deactivating', 'inactive'),
        ('inactive', 'cleaningup'), ('cleaningup', 'unconfigured')][:len(lc.events)]
    assert sorted(p.name for p in record.iterdir()) == ['1', '2']
    for n in ('1', '2'):
        counts = bag_counts(record / n)
        assert counts['/joint_states'] >= 10 and counts['/actuator/length'] >= 10, counts


def test_failed_configure_stays_unconfigured_with_its_reason(tmp_path):
    """A bad geometry file: configure answers FAILURE and one log line says why.

    The node stays unconfigured and alive; with the file fixed (set while unconfigured) it
    configures.
    """
    missing = tmp_path / 'no_such_geometry.yaml'
    with probe() as p, node_process(tmp_path, {'config': str(missing)}, command=MANAGED) as node:
        lc = LifecycleClient(p)
        assert not lc.transition(Transition.TRANSITION_CONFIGURE)
        assert lc.state() == 'unconfigured'
        assert node.alive()
        assert p.spin_until(lambda: 'configure failed' in node.output(), 30.0)
        lines = [line for line in node.output().splitlines() if 'configure failed' in line]
        assert len(lines) == 1 and str(missing) in lines[0] and 'cannot read' in lines[0]
        client = p.node.create_client(SetParameters, f'{NODE}/set_parameters')
        assert client.wait_for_service(timeout_sec=30.0)
        future = client.call_async(SetParameters.Request(parameters=[ParameterMsg(
            name='config', value=ParameterValue(type=ParameterType.PARAMETER_STRING,
                                                string_value=str(default_config_path())))]))
        assert p.spin_until(future.done, 30.0)
        assert future.result().results[0].successful, future.result().results[0].reason
        assert lc.transition(Transition.TRANSITION_CONFIGURE)
        assert lc.state() == 'inactive'
        # read-only once configured: the geometry in use cannot change under the node
        future = client.call_async(SetParameters.Request(parameters=[ParameterMsg(
            name='config', value=ParameterValue(type=ParameterType.PARAMETER_STRING,
                                                string_value=str(missing)))]))
        assert p.spin_until(future.done, 30.0)
        result = future.result().results[0]
        assert not result.successful and 'unconfigured' in result.reason
        code, _ = node.stop()
    assert code == 0, node.output()


def test_shutdown_transition_from_active_finishes_the_bag(tmp_path):
    """on_shutdown releases everything: the bag of the activation in hand is complete."""
    record = tmp_path / 'rec'
    params = {'rate_hz': 50.0, 'hold_s': 0.0, 'record_path': str(record)}
    with probe() as p, node_process(tmp_path, params, command=MANAGED) as node:
        js = p.subscribe(JointState, 'joint_states')
        lc = LifecycleClient(p)
        assert lc.transition(Transition.TRANSITION_CONFIGURE)
        assert lc.transition(Transition.TRANSITION_ACTIVATE)
        assert p.spin_until(lambda: len(js) >= 5, 60.0), node.output()
        assert lc.transition(Transition.TRANSITION_ACTIVE_SHUTDOWN)
        assert lc.state() == 'finalized'
        assert (record / '1' / 'metadata.yaml').is_file()
        node.stop()
    assert bag_counts(record / '1')['/joint_states'] >= 5


def test_managed_subscribe_mode_takes_input_only_while_active(tmp_path):
    """Subscribe mode: the input exists from activate to deactivate; answers only then."""
    from std_msgs.msg import Float64
    params = {'mode': 'subscribe', 'qos_overrides./actuator/length.subscription.reliability':
              'reliable'}
    with probe() as p, node_process(tmp_path, params, command=MANAGED) as node:
        js = p.subscribe(JointState, 'joint_states')
        pub = p.node.create_publisher(Float64, 'actuator/length', 10)
        lc = LifecycleClient(p)
        assert lc.transition(Transition.TRANSITION_CONFIGURE)
        assert p.node.count_subscribers('/actuator/length') == 0  # no input while inactive
        assert lc.transition(Transition.TRANSITION_ACTIVATE)
        assert p.spin_until(lambda: pub.get_subscription_count() > 0, 60.0), node.output()
        for _ in range(3000):  # until answered (60 s at most)
            pub.publish(Float64(data=0.47))
            p.spin_for(0.02)
            if js:
                break
        assert js and abs(js[-1][1].position[0] - 0.47) < 1e-12, node.output()
        assert lc.transition(Transition.TRANSITION_DEACTIVATE)
        assert p.spin_until(lambda: pub.get_subscription_count() == 0, 60.0)
        code, _ = node.stop()
    assert code == 0, node.output()
