"""ros/sinks.py: the node's bytes to the recording and the live view, never stopping the node.

The recorder and the live view are the real ones (a rosbag2 directory read back by rosbags,
a foxglove-sdk server on a port); the logger is a real :mod:`logging` logger whose records
the test reads.
"""

from __future__ import annotations

import logging
from pathlib import Path
import socket

from rosbags.highlevel import AnyReader

from gear_kinematics.bag.provenance import GEOMETRY_SHA256_KEY, read_provenance, sha256_hex
from gear_kinematics.model.config import default_config_path, load_geometry
from gear_kinematics.ros import diagnostics
from gear_kinematics.ros.sinks import ServedTopic, Sinks
from gear_kinematics.wire import msgdefs
from gear_kinematics.wire.encode import float64_cdr

T0_NS = 1_700_000_000_000_000_000
TOPICS = [ServedTopic('/actuator/length', msgdefs.FLOAT64)]


class _Lines(logging.Handler):
    def __init__(self) -> None:
        super().__init__()
        self.lines: list[tuple[int, str]] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.lines.append((record.levelno, record.getMessage()))


def _logger(name: str) -> tuple[logging.Logger, _Lines]:
    logger = logging.getLogger(f'test_sinks.{name}')
    lines = _Lines()
    logger.addHandler(lines)
    logger.setLevel(logging.INFO)
    return logger, lines


def test_nothing_open_records_nothing_and_has_no_recorder_status():
    """No path, no port: record() is a no-op and there is no Recorder status."""
    logger, lines = _logger('idle')
    sinks = Sinks(logger)
    assert sinks.open_recorder('', TOPICS, geometry_bytes=b'', parameters={},
                               now_ns=T0_NS) is None
    sinks.record('/actuator/length', float64_cdr(0.5), T0_NS)
    assert sinks.recorder_status() is None and sinks.messages_recorded() == 0
    sinks.close()
    assert lines.lines == []


def test_recorded_bytes_read_back_with_the_geometry_attached(tmp_path):
    """Bytes handed to record() are in the bag as given, with custom_data and the geometry."""
    logger, lines = _logger('bag')
    geometry_bytes = Path(default_config_path()).read_bytes()
    sinks = Sinks(logger)
    status = sinks.open_recorder(str(tmp_path / 'bag'), TOPICS, geometry_bytes=geometry_bytes,
                                 parameters={'mode': 'subscribe'}, now_ns=T0_NS)
    assert status is not None and status.level == diagnostics.OK
    sent = [0.45 + 1e-3 * k for k in range(5)]
    for k, s_m in enumerate(sent):
        sinks.record('/actuator/length', float64_cdr(s_m), T0_NS + k)
    assert sinks.messages_recorded() <= len(sent)
    sinks.close()
    assert sinks.recorder is None
    assert any('recording to' in text for _, text in lines.lines)
    with AnyReader([tmp_path / 'bag']) as reader:
        got = [reader.deserialize(raw, conn.msgtype).data
               for conn, _, raw in reader.messages()]
    assert got == sent
    provenance = read_provenance(tmp_path / 'bag')
    assert provenance.custom_data[GEOMETRY_SHA256_KEY] == sha256_hex(geometry_bytes)
    assert provenance.geometry_yaml == geometry_bytes


def test_an_unwritable_path_is_an_error_status_logged_once(tmp_path):
    """The Recorder status goes ERROR with the reason; the error is logged once, not per call."""
    logger, lines = _logger('unwritable')
    blocker = tmp_path / 'file'
    blocker.write_text('not a directory')
    sinks = Sinks(logger)
    status = sinks.open_recorder(str(blocker / 'bag'), TOPICS, geometry_bytes=b'x: 1\n',
                                 parameters={}, now_ns=T0_NS)
    assert status is not None and status.level == diagnostics.ERROR
    assert str(blocker) in status.message
    again = sinks.recorder_status()
    assert again is not None and again.level == diagnostics.ERROR
    sinks.record('/actuator/length', float64_cdr(0.5), T0_NS)   # publishing goes on
    errors = [text for level, text in lines.lines if level >= logging.ERROR]
    assert len(errors) == 1 and 'publishing goes on' in errors[0]
    sinks.close()


def test_a_live_view_port_in_use_is_one_error_line_and_no_view(tmp_path):
    """A port someone holds: one error line, and the sinks go on without the view."""
    logger, lines = _logger('port')
    with socket.socket() as taken:
        taken.bind(('127.0.0.1', 0))
        taken.listen()
        port = taken.getsockname()[1]
        sinks = Sinks(logger)
        sinks.open_views(console=False, mode='subscribe', limits=None, recording=False,
                         topics=TOPICS, frame_id='gear_base',
                         geometry=load_geometry(None), live_at=('127.0.0.1', port))
    assert sinks.live is None
    errors = [text for level, text in lines.lines if level >= logging.ERROR]
    assert len(errors) == 1 and errors[0].startswith('live view off: ') and str(port) in errors[0]
    sinks.record('/actuator/length', float64_cdr(0.5), T0_NS)
    sinks.close()
