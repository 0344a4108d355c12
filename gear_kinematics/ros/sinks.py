"""Where the node's bytes go besides DDS: the recording, the live view and the status line.

One table (:func:`served_topics`) says which topics the node records and serves, with their
message types and QoS in force; the recorder (bag/writer.py) and the live view
(ros/live.py) are both opened from it, and :meth:`Sinks.record` hands every published
message's bytes, unchanged, to both. Neither may stop the node: a recording that fails
raises the Recorder status and publishing goes on; a live view that cannot start is one
error line and the node goes on without it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
import sys
import time
from typing import Any, NamedTuple, TYPE_CHECKING

from gear_kinematics.errors import LiveViewError
from gear_kinematics.model.geometry import Geometry
from gear_kinematics.ros import diagnostics as health
from gear_kinematics.ros.console import StatusLine

if TYPE_CHECKING:
    from gear_kinematics.bag.writer import Recorder
    from gear_kinematics.ros.live import LiveView


class ServedTopic(NamedTuple):
    """A topic the node records and serves: resolved name, type name, QoS in force."""

    topic: str
    type_name: str
    qos: Any = None          # rclpy QoSProfile in force (overrides applied), for the bag
    latched: bool = False    # sent again to each new live-view subscriber


class Sinks:
    """The recording, the live view and the status line of one activation of the node.

    Parameters
    ----------
    logger
        The node's logger (``get_logger()``): errors are logged there once.
    """

    def __init__(self, logger: Any) -> None:
        self._logger = logger
        self.recorder: Recorder | None = None
        self.live: LiveView | None = None
        self.console: StatusLine | None = None
        self._recorder_error_logged = False
        self._record_path = ''
        self._recording_since_s = 0.0

    def open_recorder(self, record_path: str, topics: Sequence[ServedTopic], *,
                      geometry_bytes: bytes, parameters: Mapping[str, Any], now_ns: int
                      ) -> health.Status | None:
        """Record every topic of ``topics`` to a rosbag2 directory (MCAP), if a path is set.

        The bag describes itself: the geometry file's bytes are attached and hashed, and
        the node's parameters are in its custom_data (bag/provenance.py). Of those
        parameters, ``max_bag_duration_s`` and ``max_bag_size_bytes`` split the recording
        (0 or absent: one file). Returns the Recorder status (None when not recording).
        """
        if not record_path:
            return None
        from gear_kinematics.bag import provenance
        from gear_kinematics.bag.writer import Recorder, TopicSpec
        self.recorder = Recorder(
            record_path, topics=[TopicSpec(t.topic, t.type_name, t.qos) for t in topics],
            custom_data=provenance.custom_data(geometry_bytes, dict(parameters)),
            attachments=[provenance.geometry_attachment(geometry_bytes, now_ns)],
            max_bag_duration_s=float(parameters.get('max_bag_duration_s', 0.0)),
            max_bag_size_bytes=int(parameters.get('max_bag_size_bytes', 0)))
        self._record_path = record_path
        self._recording_since_s = time.monotonic()
        if self.recorder.error is None:
            self._logger.info(f'recording to {self.recorder.file_path}')
        return self.recorder_status()

    def open_views(self, *, console: bool, mode: str, limits: Any, recording: bool,
                   topics: Sequence[ServedTopic], frame_id: str, geometry: Geometry,
                   live_at: tuple[str, int] | None) -> None:
        """Open the status line and the live view, as asked.

        The terminal status line (ros/console.py) if ``console``; the live view (ros/live.py)
        serving ``topics`` to Foxglove clients at ``live_at`` (host, port) if set. A server
        that cannot start (its port in use, say) is one error line, and the node goes on
        without it: publishing and recording are its job, the live view a window.
        """
        if console:
            self.console = StatusLine(mode=mode, limits=limits, stream=sys.stdout,
                                      recorded=self.messages_recorded if recording else None)
        if live_at is None:
            return
        from gear_kinematics.ros.live import LiveTopic, LiveView, sdk_log_to
        served = [LiveTopic.of_type(t.topic, t.type_name, latched=t.latched) for t in topics]
        host, port = live_at
        try:
            self.live = LiveView(host=host, port=port, topics=served, frame_id=frame_id,
                                 geometry=geometry, log=sdk_log_to(self._logger))
        except LiveViewError as exc:
            self._logger.error(f'live view off: {exc}')
            return
        self._logger.info(f'live view at {self.live.url} (Foxglove app: Open connection, '
                          'Foxglove WebSocket)')

    def record(self, topic: str, data: bytes, log_time_ns: int) -> None:
        """Record a published message's bytes and serve them to the live view, if either is on."""
        if self.recorder is not None:
            self.recorder.write(topic, data, log_time_ns)
        if self.live is not None:
            self.live.publish(topic, data, log_time_ns)

    def recorder_status(self) -> health.Status | None:
        """The Recorder status (None when not recording); its first error is logged once."""
        recorder = self.recorder
        if recorder is None:
            return None
        stats = recorder.stats
        values = (('path', str(recorder.directory)),
                  ('messages_written', str(sum(stats.written.values()))),
                  ('messages_dropped', str(stats.dropped)),
                  ('writer_cpu_s', f'{stats.writer_cpu_s:.3f}'))
        error = recorder.error
        if error is None:
            return health.Status(health.RECORDER, health.OK,
                                 f'recording to {recorder.directory}', values)
        if not self._recorder_error_logged:
            self._recorder_error_logged = True
            self._logger.error(f'recording failed, publishing goes on: {error}')
        return health.Status(health.RECORDER, health.ERROR, error, values)

    def messages_recorded(self) -> int:
        """Messages recorded so far (read by the status line's thread)."""
        recorder = self.recorder
        return 0 if recorder is None else sum(recorder.stats.written.values())

    def close(self) -> None:
        """Stop the views and finish the recording (summary, indexes, metadata.yaml)."""
        console, self.console = self.console, None
        if console is not None:
            console.close()
        live, self.live = self.live, None
        if live is not None:
            live.close()
        recorder, self.recorder = self.recorder, None
        if recorder is not None:
            recorder.close()
            count = sum(recorder.stats.written.values())
            seconds = time.monotonic() - self._recording_since_s
            path = self._record_path
            self._logger.info(f'recording finished: {path} ({count} messages, {seconds:.1f} s); '
                              f'analyze it with: gear-kinematics analyze {path}')

