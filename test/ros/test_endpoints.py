"""The incompatible-QoS status (gear_kinematics.ros.endpoints)."""

from gear_kinematics.ros import diagnostics, endpoints


def test_qos_events_status_names_every_endpoint():
    """An incompatible input is ERROR, an output a subscriber cannot receive WARN.

    The input gets nothing from that publisher; both stay raised with their counts.
    """
    events = endpoints.QosEvents()
    assert events.status().level == diagnostics.OK
    line = events.incompatible('/joint_states', endpoints.PUBLISHER, 1, 'RELIABILITY')
    assert line == ('/joint_states: a subscriber requests an incompatible QoS (RELIABILITY); '
                    'it receives nothing')
    assert events.status().level == diagnostics.WARN
    events.incompatible('/actuator/length', endpoints.SUBSCRIPTION, 2, 'DURABILITY')
    status = events.status()
    assert status.name == 'QoS compatibility' and status.level == diagnostics.ERROR
    assert 'input /actuator/length' in status.message and '/joint_states' in status.message
    assert dict(status.values)['/actuator/length subscription'] == (
        '2 incompatible, last policy DURABILITY')
