"""The node's messages off the per-sample path (wire/serialize.py) against independent readers.

Golden bytes: rosbags' ``serialize_cdr`` with its own shipped Jazzy type store (not the
installed definitions the node's serializer is built from) of the same message, zero-padded
to a multiple of 4 bytes as Fast DDS pads a payload, must equal the node's bytes exactly. The
bytes must also decode with rclpy's own ``deserialize_message`` (Fast CDR) to the values
given. No ROS graph is needed.
"""

from __future__ import annotations

import pytest
from rclpy.serialization import deserialize_message
from rosbags_messages import golden_cdr, header, T

from gear_kinematics.wire import serialize


@pytest.mark.parametrize('text', ['', 'D', 'UP', 'DOWN', 'IN_TRANSIT', 'FAULT'])
def test_string_golden(text):
    """std_msgs/String, every gear position and the empty string."""
    from std_msgs.msg import String
    data = serialize.string_cdr(text)
    assert data == golden_cdr(T['std_msgs/msg/String'](data=text), 'std_msgs/msg/String')
    assert deserialize_message(data, String).data == text


def test_diagnostic_array_golden():
    """diagnostic_msgs/DiagnosticArray: byte levels, odd strings, empty and full values."""
    from diagnostic_msgs.msg import DiagnosticArray
    statuses = [
        serialize.DiagnosticStatusData(0, 'gear_kinematics: Actuator input', 's = 500.000 mm',
                                    'landing_gear', (('s_m', '0.5'), ('gear_position', 'UP'))),
        serialize.DiagnosticStatusData(3, 'x', '', 'hw', ()),
        serialize.DiagnosticStatusData(1, 'gear_kinematics: Input overrun', 'skipped 3', 'abc',
                                    (('received_hz', '2000'),)),
    ]
    for frame_id in ('', 'ab'):
        data = serialize.diagnostic_array_cdr(1_765_000_000_123_456_789, statuses, frame_id)
        golden = golden_cdr(T['diagnostic_msgs/msg/DiagnosticArray'](
            header=header(1_765_000_000_123_456_789, frame_id),
            status=[T['diagnostic_msgs/msg/DiagnosticStatus'](
                level=s.level, name=s.name, message=s.message, hardware_id=s.hardware_id,
                values=[T['diagnostic_msgs/msg/KeyValue'](key=k, value=v) for k, v in s.values])
                for s in statuses]), 'diagnostic_msgs/msg/DiagnosticArray')
        assert data == golden
        msg = deserialize_message(data, DiagnosticArray)
        assert [(s.level, s.name, s.message, s.hardware_id) for s in msg.status] == [
            (bytes([s.level]), s.name, s.message, s.hardware_id) for s in statuses]
        assert [(kv.key, kv.value) for kv in msg.status[0].values] == list(statuses[0].values)




def test_dds_padded():
    """Fast DDS's payload rule: zero bytes up to a multiple of 4, nothing for a multiple."""
    from gear_kinematics.wire.cdr import dds_padded
    assert dds_padded(b'') == b''
    assert dds_padded(b'\x00\x01\x00\x00\x05') == b'\x00\x01\x00\x00\x05\x00\x00\x00'
    assert dds_padded(bytes(range(8))) == bytes(range(8))
