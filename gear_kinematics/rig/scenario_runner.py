"""One scenario played against the node: its own process, the rig's clock, the verdicts.

The rig starts the node (the scenario's mode, ``use_sim_time``) in its own process and drives
``/clock`` itself, ``speed`` times faster than real time, from the system clock: sim time is
``epoch + speed x (system time - start)``. So the rig knows the node time of every moment,
and every value the node publishes is put on the node time the rig had published when it
arrived (the middleware's ``received_timestamp``, on the same system clock): never earlier
than the node published it, late by the delivery only.

Once the node is up (every endpoint matched, its parameter services ready, a diagnostics
array received on the rig's clock, a gear position other than FAULT) the scenario's time
starts. Each step is played when the clock reaches its time: the rig first publishes
``/clock`` at exactly that time, then the step (a command on ``gear/command``, parameters
through the node's parameter services, a change of the mock LVDT), so the node takes it at
the step's node time even when the rig's thread woke late. After the last step the rig stops
the node with SIGINT (its pid) and judges what it saw
(:func:`~gear_kinematics.rig.scenario_verdicts.judge`).

In subscribe mode the rig's mock LVDT plays the actuator on ``actuator/length``: it moves
at the geometry's rate toward the stroke end on UP and toward s0 on DOWN (the same commands
the node's transit monitor gets), sampled at :data:`LVDT_RATE_HZ` of node time, and the
``sensor`` steps break it: ``stuck`` (it holds its reading), ``bias_mm``, ``noise_mm``
(Gaussian, from a fixed seed) and ``dropout_s`` (no samples for that long).
"""

from __future__ import annotations

import bisect
from collections.abc import Callable, Sequence
import random
import signal
import subprocess
import sys
import tempfile
import threading
import time
from typing import Any

from gear_kinematics.model.config import default_config_path, load_geometry
from gear_kinematics.model.geometry import Geometry
from gear_kinematics.rig.monitor import SpinThread
from gear_kinematics.rig.progress import Progress
from gear_kinematics.rig.scenario import LEVELS, Scalar, Scenario, Step, SUBSCRIBE
from gear_kinematics.rig.scenario_verdicts import judge, Observed, ScenarioResult, Verdict
from gear_kinematics.ros import diagnostics as health
from gear_kinematics.wire import topics
from gear_kinematics.wire.si import M_PER_MM, NS_PER_S

NODE_NAME = 'gear_kinematics'
NODE_PREFIX = f'{NODE_NAME}: '
COMMAND_TOPIC = topics.GEAR_COMMAND
DISAGREE_TOPIC = topics.GEAR_DISAGREE
CLOCK_TOPIC = '/clock'
SIM_EPOCH_NS = NS_PER_S           # sim time at the rig's start: not 0, the node's "no clock"
CLOCK_STEP_S = 0.01               # node time per /clock message, at most, at high speeds
TICK_S = (0.002, 0.005)           # real time between /clock messages: at least, at most
LVDT_RATE_HZ = 100.0              # the mock LVDT's sample rate, of node time
LVDT_SEED = 0                     # its noise: the same draw on every run
END_MARGIN_S = 0.2                # node time watched after the last step
START_TIMEOUT_S = 60.0            # node start-up and discovery, generous for a slow machine
ANSWER_TIMEOUT_S = 10.0           # a parameter set's answer, real time
STOP_TIMEOUT_S = 60.0             # SIGINT to exit (a recording finished)
LOG_TAIL = 400                    # characters of the node's log an error quotes
FAULT = health.FAULT


def ros_value(value: Scalar) -> str:
    """A parameter value as ``-p name:=value`` reads it (YAML), its type kept."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, (int, float)):
        return repr(value)
    return "'" + value.replace("'", "''") + "'"


class Lvdt:
    """The mock LVDT of subscribe mode: an actuator that moves on the lever, and its sensor.

    Parameters
    ----------
    geometry : Geometry
        Its s0, stroke end and rate.
    start_up : bool
        Start at the stroke end (``initial_position: UP``) instead of s0.
    """

    def __init__(self, geometry: Geometry, *, start_up: bool = False) -> None:
        self._s0_mm, self._end_mm = geometry.s0_mm, geometry.s_end_mm
        self._rate_mm_s = geometry.rate_mm_s
        self.s_mm = self._end_mm if start_up else self._s0_mm
        self._target_mm = self.s_mm
        self._t_ns: int | None = None
        self._stuck_mm: float | None = None
        self._bias_mm = 0.0
        self._noise_mm = 0.0
        self._dropout_until_ns = 0
        self._next_sample_ns = 0
        self._period_ns = int(round(NS_PER_S / LVDT_RATE_HZ))
        self._rng = random.Random(LVDT_SEED)

    def advance(self, t_ns: int) -> None:
        """Move toward the commanded end until node time ``t_ns``."""
        if self._t_ns is not None and t_ns > self._t_ns:
            travel_mm = self._rate_mm_s * (t_ns - self._t_ns) / NS_PER_S
            gap_mm = self._target_mm - self.s_mm
            self.s_mm = self._target_mm if abs(gap_mm) <= travel_mm else (
                self.s_mm + travel_mm * (1.0 if gap_mm > 0 else -1.0))
        self._t_ns = t_ns if self._t_ns is None else max(self._t_ns, t_ns)

    def command(self, value: str) -> None:
        """The lever: UP to the stroke end, DOWN to s0; anything else moves nothing."""
        if value == 'UP':
            self._target_mm = self._end_mm
        elif value == 'DOWN':
            self._target_mm = self._s0_mm

    def sensor(self, changes: Sequence[tuple[str, Any]], t_ns: int) -> None:
        """A ``sensor`` step at node time ``t_ns``."""
        for key, value in changes:
            if key == 'stuck' and not value:
                self._stuck_mm = None
            elif key == 'stuck' and self._stuck_mm is None:   # stuck again: it still holds
                self._stuck_mm = self.s_mm
            elif key == 'bias_mm':
                self._bias_mm = float(value)
            elif key == 'noise_mm':
                self._noise_mm = float(value)
            elif key == 'dropout_s':
                self._dropout_until_ns = t_ns + int(round(float(value) * NS_PER_S))

    def sample_m(self, t_ns: int) -> float | None:
        """The length to send at node time ``t_ns``, m; None between samples or in a dropout.

        A sampled sensor: one sample per period, the newest due (a late tick skips none it
        could still send, and bunches none).
        """
        self.advance(t_ns)
        if t_ns < self._next_sample_ns:
            return None
        self._next_sample_ns = (t_ns // self._period_ns + 1) * self._period_ns
        if t_ns < self._dropout_until_ns:
            return None
        s_mm = self.s_mm if self._stuck_mm is None else self._stuck_mm
        noise = self._rng.gauss(0.0, self._noise_mm) if self._noise_mm > 0.0 else 0.0
        return (s_mm + self._bias_mm + noise) * M_PER_MM


class Player:
    """The rig's clock and the scenario's steps, from one thread.

    Parameters
    ----------
    speed : float
        Node time per real time.
    publish_clock : callable
        Publishes ``/clock`` at a sim time in ns.
    play : callable
        Plays a step (not an expect step) at its sim time in ns.
    steps : sequence of Step
        The scenario's steps; only those that act are played.
    end_s : float
        Scenario time after which :attr:`finished` is set.
    lvdt : Lvdt or None
        Sampled after each /clock, its samples handed to ``send_length``.
    send_length : callable or None
        Publishes a length in m.
    """

    def __init__(self, speed: float, publish_clock: Callable[[int], None],
                 play: Callable[[Step, int], None], steps: Sequence[Step], end_s: float,
                 lvdt: Lvdt | None = None,
                 send_length: Callable[[float], None] | None = None) -> None:
        self.speed = speed
        self._publish_clock = publish_clock
        self._play = play
        self._steps = [step for step in steps if step.expect is None]
        self._end_ns = int(round(end_s * NS_PER_S))
        self._lvdt = lvdt
        self._send_length = send_length
        self.sys_ns: list[int] = []      # system clock just before each /clock
        self.sim_ns: list[int] = []      # the sim time it carried
        self.t0_ns: int | None = None    # sim time of the scenario's start
        self.played: list[Step] = []
        self.finished = threading.Event()
        self.failure: BaseException | None = None
        self._begin = threading.Event()
        self._stop = threading.Event()
        self._sys0_ns = 0
        self._thread = threading.Thread(target=self._run, name='rig_clock', daemon=True)

    def start(self) -> None:
        """Start the clock (the scenario's time starts at :meth:`begin`)."""
        self._sys0_ns = time.time_ns()
        self._thread.start()

    def begin(self) -> None:
        """Start the scenario's time at the next tick."""
        self._begin.set()

    def stop(self) -> None:
        """Stop the clock."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join()

    def scenario_s(self, received_ns: int) -> float:
        """The scenario time of a moment of the system clock: the /clock published by then."""
        i = bisect.bisect_right(self.sys_ns, received_ns) - 1
        sim_ns = self.sim_ns[i] if i >= 0 else SIM_EPOCH_NS
        return (sim_ns - (self.t0_ns if self.t0_ns is not None else sim_ns)) / NS_PER_S

    def _clock(self, sim_ns: int) -> None:
        if self.sim_ns and sim_ns <= self.sim_ns[-1]:
            return
        self.sys_ns.append(time.time_ns())
        self.sim_ns.append(sim_ns)
        self._publish_clock(sim_ns)
        if self._lvdt is not None and self._send_length is not None:
            s_m = self._lvdt.sample_m(sim_ns)
            if s_m is not None:
                self._send_length(s_m)

    def _run(self) -> None:
        try:
            self._loop()
        except BaseException as exc:   # noqa: B036 - reported by the caller, not lost
            self.failure = exc
            self.finished.set()

    def _loop(self) -> None:
        tick_s = max(TICK_S[0], min(TICK_S[1], CLOCK_STEP_S / self.speed))
        next_s = time.monotonic()
        while not self._stop.is_set():
            target_ns = SIM_EPOCH_NS + int((time.time_ns() - self._sys0_ns) * self.speed)
            if self.t0_ns is None and self._begin.is_set():
                last = self.sim_ns[-1] if self.sim_ns else SIM_EPOCH_NS
                self.t0_ns = max(target_ns, last + 1)
                target_ns = self.t0_ns
            t0 = self.t0_ns
            if t0 is not None:
                while self._steps and t0 + round(self._steps[0].at_s * NS_PER_S) <= target_ns:
                    step = self._steps.pop(0)
                    at_ns = t0 + round(step.at_s * NS_PER_S)
                    self._clock(at_ns)       # the step's own time first, then the step
                    if self._lvdt is not None:
                        self._lvdt.advance(at_ns)
                    self._play(step, at_ns)
                    self.played.append(step)
                if target_ns >= t0 + self._end_ns:
                    self.finished.set()
            self._clock(target_ns)
            next_s += tick_s
            wait_s = next_s - time.monotonic()
            if wait_s > 0.0:
                time.sleep(wait_s)
            else:
                next_s = time.monotonic()   # late: no burst of ticks to catch up


class Watch:
    """Raw subscriptions to what the node publishes, stamped by the middleware on receipt.

    The callbacks only append (received_timestamp, bytes); everything is decoded after the
    run. Spun in its own thread with the rig node's other work (the parameter client).
    """

    def __init__(self, node: Any, wanted: set[str]) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Bool, String

        reliable = QoSProfile(  # type: ignore[no-untyped-call]
            depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        latched = QoSProfile(  # type: ignore[no-untyped-call]
            depth=100, reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL)
        every: dict[str, tuple[Any, Any]] = {
            topics.DIAGNOSTICS: (DiagnosticArray, reliable),
            topics.GEAR_POSITION: (String, latched),
            DISAGREE_TOPIC: (Bool, latched),
            topics.JOINT_STATES: (JointState, reliable)}
        chosen = [topics.DIAGNOSTICS, topics.GEAR_POSITION] + (
            [DISAGREE_TOPIC] if 'disagree' in wanted else []) + (
            [topics.JOINT_STATES] if 's_mm' in wanted else [])
        self.types = {topic: every[topic][0] for topic in chosen}
        self.streams: dict[str, list[tuple[int, bytes]]] = {topic: [] for topic in chosen}
        self._subscriptions = {
            topic: node.create_subscription(every[topic][0], topic,
                                            self._appender(self.streams[topic]),
                                            every[topic][1], raw=True)
            for topic in chosen}
        self._spinner = SpinThread(node, 'rig_watch')

    @staticmethod
    def _appender(bucket: list[tuple[int, bytes]]) -> Any:
        def on_message(data: bytes, info: dict[str, Any]) -> None:
            bucket.append((info['received_timestamp'], data))
        return on_message

    def start(self) -> None:
        """Spin in the watch's thread."""
        self._spinner.start()

    def stop(self) -> None:
        """Stop spinning; what was received stays in :attr:`streams`."""
        self._spinner.stop()

    def unmatched(self) -> list[str]:
        """The topics no publisher of the node has matched yet."""
        return [topic for topic, sub in self._subscriptions.items()
                if int(sub.get_publisher_count()) == 0]

    def latest(self, topic: str) -> Any:
        """The last message received on ``topic``, deserialised (None: none yet)."""
        from rclpy.serialization import deserialize_message
        stream = self.streams.get(topic)
        return deserialize_message(stream[-1][1], self.types[topic]) if stream else None

    def decoded(self, topic: str) -> list[tuple[int, Any]]:
        """(received ns, message) of every sample on ``topic``, in order of receipt."""
        from rclpy.serialization import deserialize_message
        if topic not in self.streams:
            return []
        msg_type = self.types[topic]
        return [(ns, deserialize_message(data, msg_type)) for ns, data in self.streams[topic]]


def observed(watch: Watch, player: Player) -> Observed:
    """What the node published, on the scenario's node time."""
    seen = Observed()
    at = player.scenario_s
    seen.position = [(at(ns), msg.data) for ns, msg in watch.decoded(topics.GEAR_POSITION)]
    seen.disagree = [(at(ns), bool(msg.data)) for ns, msg in watch.decoded(DISAGREE_TOPIC)]
    for ns, msg in watch.decoded(topics.JOINT_STATES):
        if 'actuator_ab' in msg.name:
            s_m = msg.position[list(msg.name).index('actuator_ab')]
            seen.s_mm.append((at(ns), s_m / M_PER_MM))
    for ns, msg in watch.decoded(topics.DIAGNOSTICS):
        t_s = at(ns)
        for status in msg.status:
            if status.name.startswith(NODE_PREFIX):
                level = status.level[0] if isinstance(status.level, bytes) else int(status.level)
                shown = LEVELS[level] if 0 <= level < len(LEVELS) else str(level)
                seen.statuses.setdefault(status.name[len(NODE_PREFIX):], []).append(
                    (t_s, (shown, status.message)))
    # In time order, as judge() bisects them.
    seen.position.sort(key=_time)
    seen.disagree.sort(key=_time)
    seen.s_mm.sort(key=_time)
    for timeline in seen.statuses.values():
        timeline.sort(key=_time)
    return seen


def _time(item: tuple[float, Any]) -> float:
    return item[0]


def node_command(scenario: Scenario, record_dir: str | None) -> list[str]:
    """The node's command line for ``scenario``."""
    command = [sys.executable, '-m', 'gear_kinematics.ros.node', '--ros-args',
               '-p', f'mode:={scenario.mode}', '-p', 'use_sim_time:=true',
               '-p', f'config:={ros_value(str(scenario.config or default_config_path()))}']
    if scenario.mode == SUBSCRIBE:
        # A reliable input (the node's default is best effort, as for a sensor): every LVDT
        # sample the rig sends arrives, so a verdict is about the node, not the wire.
        command += ['-p', f'qos_overrides./{topics.INPUT}.subscription.reliability:=reliable']
    for name, value in scenario.parameters:
        command += ['-p', f'{name}:={ros_value(value)}']
    if record_dir:
        command += ['-p', f'record_path:={ros_value(record_dir)}']
    return command


def run_scenario(scenario: Scenario, *, speed: float, record_dir: str | None = None,
                 progress: Progress | None = None) -> ScenarioResult:
    """Play ``scenario`` against a node of its own and judge it (see the module docstring).

    The caller sets the DDS domain (the environment the node's process inherits).
    """
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.utilities import try_shutdown
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64, String

    progress = progress or Progress(None)
    started_s = time.monotonic()
    result = ScenarioResult(scenario, speed)
    geometry = load_geometry(scenario.config)
    reliable = QoSProfile(  # type: ignore[no-untyped-call]
        depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    latched = QoSProfile(  # type: ignore[no-untyped-call]
        depth=1, reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL)
    start_up = dict(scenario.parameters).get('initial_position') == health.UP
    lvdt = Lvdt(geometry, start_up=start_up) if scenario.mode == SUBSCRIBE else None
    answers: list[tuple[Step, Any]] = []
    log = tempfile.TemporaryFile()
    context = Context()
    rclpy.init(context=context)
    try:
        rig = Node('gear_rig', context=context, start_parameter_services=False,
                   enable_rosout=False)
        clock_pub = rig.create_publisher(Clock, CLOCK_TOPIC, 10)
        command_pub = rig.create_publisher(String, COMMAND_TOPIC, latched)
        length_pub = (rig.create_publisher(Float64, topics.INPUT, reliable)
                      if lvdt is not None else None)
        client = AsyncParameterClient(rig, NODE_NAME)
        watch = Watch(rig, scenario.subjects)

        def publish_clock(sim_ns: int) -> None:
            msg = Clock()
            msg.clock.sec, msg.clock.nanosec = divmod(sim_ns, NS_PER_S)
            clock_pub.publish(msg)

        def play(step: Step, at_ns: int) -> None:
            if step.command is not None:
                command_pub.publish(String(data=step.command))
                if lvdt is not None:
                    lvdt.command(step.command)
            elif step.set:
                answers.append((step, client.set_parameters(
                    [Parameter(name, value=value)  # type: ignore[no-untyped-call]
                     for name, value in step.set])))
            elif lvdt is not None:
                lvdt.sensor(step.sensor, at_ns)

        player = Player(speed, publish_clock, play, scenario.steps,
                        scenario.end_s + END_MARGIN_S, lvdt,
                        None if length_pub is None else
                        (lambda s_m: length_pub.publish(Float64(data=s_m))))
        player.start()
        watch.start()
        node = subprocess.Popen(node_command(scenario, record_dir), stdout=log,
                                stderr=subprocess.STDOUT)
        progress.line(f'{scenario.name}: node started (pid {node.pid}, {scenario.mode} '
                      f'mode, speed {speed:g})')
        try:
            waiting = _wait_until_ready(node, watch, player, client, clock_pub, command_pub,
                                        length_pub)
            if waiting:
                result.errors.append(Verdict('node start', False, waiting + _tail(log), True))
            else:
                progress.line(f'{scenario.name}: ready after '
                              f'{time.monotonic() - started_s:.2f} s; {len(scenario.steps)} '
                              f'steps over {scenario.end_s:g} s of node time '
                              f'({scenario.end_s / speed:.1f} s at speed {speed:g})')
                player.begin()
                _play_out(scenario, node, player, progress, log, result)
                _answers(answers, result)
        finally:
            # The clock runs until the node is gone: nothing of its stop waits on a dead clock.
            if node.poll() is None:
                node.send_signal(signal.SIGINT)
            try:
                result.node_exit = node.wait(timeout=STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                node.kill()
                result.node_exit = node.wait()
            player.stop()
            watch.stop()
            rig.destroy_node()  # type: ignore[no-untyped-call]
    finally:
        try_shutdown(context=context)
    text = _tail(log, whole=True)
    if not result.errors and (result.node_exit != 0 or 'Traceback' in text):
        result.errors.append(Verdict('node', False, f'node exit status {result.node_exit}'
                                     + _tail(log), True))
    result.verdicts = judge(scenario, observed(watch, player))
    result.duration_s = time.monotonic() - started_s
    held = sum(v.passed for v in result.verdicts)
    progress.line(f'{scenario.name}: {"PASS" if result.passed else "FAIL"}: {held} of '
                  f'{len(result.verdicts)} expectations held (node exit {result.node_exit}, '
                  f'{result.duration_s:.1f} s)')
    return result


def _wait_until_ready(node: subprocess.Popen[bytes], watch: Watch, player: Player,
                      client: Any, clock_pub: Any, command_pub: Any, length_pub: Any) -> str:
    """Until the node is up; '' then, else what it is still waiting for.

    Up: every endpoint matched both ways, the parameter services ready, a diagnostics
    array received after that (the node's timers run on the rig's clock), and a gear
    position other than FAULT (in subscribe mode: the node follows the mock LVDT).
    """
    deadline = time.monotonic() + START_TIMEOUT_S
    matched_at: int | None = None
    while time.monotonic() < deadline:
        if player.failure is not None:
            return f'the rig clock stopped: {player.failure!r}'
        if node.poll() is not None:
            return f'the node exited (status {node.returncode}) before it was up'
        missing = _missing(watch, client, clock_pub, command_pub, length_pub)
        if matched_at is None and not missing:
            matched_at = len(watch.streams[topics.DIAGNOSTICS])
        if matched_at is not None and len(watch.streams[topics.DIAGNOSTICS]) > matched_at:
            position = watch.latest(topics.GEAR_POSITION)
            if position is not None and position.data != FAULT:
                return ''
        time.sleep(0.02)
    missing = _missing(watch, client, clock_pub, command_pub, length_pub) or [
        f'{topics.DIAGNOSTICS} array on the rig clock' if matched_at is None
        or len(watch.streams[topics.DIAGNOSTICS]) <= matched_at
        else f'{topics.GEAR_POSITION} other than {FAULT}']
    return f'the node was not up after {START_TIMEOUT_S:g} s: no {", no ".join(missing)}'


def _missing(watch: Watch, client: Any, clock_pub: Any, command_pub: Any,
             length_pub: Any) -> list[str]:
    missing = [f'publisher of {topic}' for topic in watch.unmatched()]
    for publisher, topic in ((clock_pub, CLOCK_TOPIC), (command_pub, COMMAND_TOPIC),
                             (length_pub, topics.INPUT)):
        if publisher is not None and publisher.get_subscription_count() == 0:
            missing.append(f'subscription to {topic}')
    if not client.services_are_ready():
        missing.append('parameter services')
    return missing


def _play_out(scenario: Scenario, node: subprocess.Popen[bytes], player: Player,
              progress: Progress, log: Any, result: ScenarioResult) -> None:
    """Wait for the player to pass the last step, saying each step as it is played."""
    shown = 0
    while not player.finished.wait(0.05):
        for step in player.played[shown:]:
            progress.line(f'{scenario.name}: {step.describe()}')
        shown = len(player.played)
        if node.poll() is not None:
            result.errors.append(Verdict('node', False, f'the node exited (status '
                                         f'{node.returncode}) during the scenario'
                                         + _tail(log), True))
            return
    for step in player.played[shown:]:
        progress.line(f'{scenario.name}: {step.describe()}')
    if player.failure is not None:
        result.errors.append(Verdict('rig clock', False, f'the rig clock stopped: '
                                     f'{player.failure!r}', True))


def _answers(answers: Sequence[tuple[Step, Any]], result: ScenarioResult) -> None:
    """A ``set`` step the node refused, or did not answer, is an error of the scenario."""
    deadline = time.monotonic() + ANSWER_TIMEOUT_S
    for step, future in answers:
        while not future.done() and time.monotonic() < deadline:
            time.sleep(0.01)
        response = future.result() if future.done() else None
        if response is None:
            result.errors.append(Verdict(step.describe(), False, 'no answer from the '
                                         "node's parameter services", True))
            continue
        refused = [f'{name}: {answer.reason or "refused"}'
                   for (name, _), answer in zip(step.set, response.results, strict=False)
                   if not answer.successful]
        if refused:
            result.errors.append(Verdict(step.describe(), False,
                                         'refused: ' + '; '.join(refused), True))


def _tail(log: Any, *, whole: bool = False) -> str:
    log.seek(0)
    text: str = log.read().decode(errors='replace')
    if whole:
        return text
    text = ' '.join(text.strip().split())
    return f'; node log: ...{text[-LOG_TAIL:]}' if text else ''
