"""The node's spin loop: its input taken in batches, everything else to an executor.

rclpy's executors pay, per message, for rebuilding their wait set and a task around each
callback; at kHz input rates that is most of a process's CPU. While the node has an input
subscription, :class:`InputLoop` waits on one wait set holding the input and the node's other
entities, takes every input sample waiting itself, and runs the executor only when something
else (a timer, a parameter service) is ready; while it has none (generate mode, a managed node
not active), the executor spins alone. One loop for the plain and the managed node.

rclpy has no public wait set: the loop uses the one :func:`rclpy.wait_for_message` uses
(``rclpy_implementation.WaitSet``, with ``take_message`` on the subscription's handle). This
module is the only place that does.
"""

from __future__ import annotations

from collections.abc import Callable
import signal
import threading
import time
from typing import Any

import rclpy
from rclpy.callback_groups import CallbackGroup
from rclpy.event_handler import EventHandler
from rclpy.exceptions import ParameterException
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy  # see above
from rclpy.signals import SignalHandlerOptions
from rclpy.subscription import Subscription
from rclpy.utilities import try_shutdown

from gear_kinematics.errors import GearKinematicsError, one_line
from gear_kinematics.ros.qos import INPUT_DEPTH

#: Longest wait, s: how soon a stop request (a signal's flag) is noticed.
SPIN_PERIOD_S = 0.1


class TakenByTheLoop(CallbackGroup):
    """The input's callback group: :class:`InputLoop` takes its samples, no executor does.

    The subscription's QoS event handlers (incompatible QoS) are in its group too: those, and
    only those, an executor runs.
    """

    def can_execute(self, entity: Any) -> bool:
        """Only the subscription's event handlers: the input itself is the loop's."""
        return isinstance(entity, EventHandler)

    def beginning_execution(self, entity: Any) -> bool:
        """Only for the subscription's event handlers."""
        return isinstance(entity, EventHandler)

    def ending_execution(self, entity: Any) -> None:
        """Nothing to end."""
        return None



def take_waiting(subscription: Subscription, limit: int) -> list[bytes]:
    """Take the raw samples waiting on ``subscription`` (at most ``limit``), oldest first.

    rclpy's ``take_message`` on the subscription's handle, as :func:`rclpy.wait_for_message`
    uses it.
    """
    take = subscription.handle.take_message
    msg_type = subscription.msg_type
    batch: list[bytes] = []
    while len(batch) < limit:  # bounded, should input outrun taking
        taken = take(msg_type, True)
        if taken is None:
            break
        batch.append(taken[0])
    return batch


class InputLoop:
    """The node's spin loop: input samples taken in batches, the rest to an executor.

    While ``node.input_subscription`` is set, one wait set holds it and every other
    subscription, timer, service and client of the node. When it wakes, the loop takes every
    input sample waiting and hands them to the node's ``take_inputs``, which solves them (or
    the newest); anything else that is ready is run by ``executor.spin_once(timeout_sec=0)``,
    once per ready entity. This skips the executor's per-message cost (it rebuilds its wait
    set and a task for every callback) on the per-sample path, and keeps timers and parameter
    services on the executor. While it is None, the executor spins alone.

    Parameters
    ----------
    node : rclpy Node
        With ``input_subscription`` (None, or in a :class:`TakenByTheLoop` group, so that no
        executor takes it) and ``take_inputs(batch, entry_ns)``:
        :class:`~gear_kinematics.ros.node.GearKinematicsNode`.
    executor : rclpy executor
        The node's executor, for everything but the input.
    limit : int
        Most input samples taken at one wake-up (the input queue's depth).
    """

    def __init__(self, node: Any, executor: Executor, *, limit: int = 1000) -> None:
        self._node = node
        self._limit = limit
        self._executor = executor
        self._context = node.context
        self._wait_set: Any = None
        self._capacity: tuple[int, ...] = ()

    def _wait(self, input_subscription: Subscription, timeout_ns: int) -> tuple[bool, int]:
        """Wait; return whether input is ready and how many other entities are."""
        node = self._node
        subscriptions = [s for s in node.subscriptions if s is not input_subscription]
        timers = list(node.timers)
        services = list(node.services)
        clients = list(node.clients)
        guards = list(node.guards)
        capacity = (len(subscriptions) + 1, len(guards), len(timers), len(clients),
                    len(services))
        if capacity != self._capacity:  # e.g. use_sim_time set later adds /clock
            self._wait_set = _rclpy.WaitSet(*capacity, 0, self._context.handle)
            self._capacity = capacity
        wait_set = self._wait_set
        wait_set.clear_entities()
        input_handle = input_subscription.handle
        wait_set.add_subscription(input_handle)
        for subscription in subscriptions:
            wait_set.add_subscription(subscription.handle)
        for timer in timers:
            wait_set.add_timer(timer.handle)
        for service in services:
            wait_set.add_service(service.handle)
        for client in clients:
            wait_set.add_client(client.handle)
        for guard in guards:
            wait_set.add_guard_condition(guard.handle)
        wait_set.wait(timeout_ns)
        ready = wait_set.get_ready_entities('subscription')
        input_ready = input_handle.pointer in ready
        others = (len(ready) - input_ready + len(wait_set.get_ready_entities('timer'))
                  + len(wait_set.get_ready_entities('service'))
                  + len(wait_set.get_ready_entities('client'))
                  + len(wait_set.get_ready_entities('guard_condition')))
        return input_ready, others

    def spin(self, stop: Callable[[], bool], timeout_s: float = SPIN_PERIOD_S) -> None:
        """Run until ``stop()`` is true or the context is shut down."""
        timeout_ns = int(timeout_s * 1e9)
        while not stop() and self._context.ok():
            subscription = self._node.input_subscription
            if subscription is None:
                self._executor.spin_once(timeout_sec=timeout_s)
                continue
            input_ready, others = self._wait(subscription, timeout_ns)
            if input_ready:
                entry_ns = time.perf_counter_ns()
                batch = take_waiting(subscription, self._limit)
                if batch:
                    self._node.take_inputs(batch, entry_ns)
            for _ in range(others):
                self._executor.spin_once(timeout_sec=0.0)


def run_until_signal(make_node: Callable[[], Any], logger_name: str,
                     args: list[str] | None = None, *,
                     finish: Callable[[Any], None] | None = None) -> int:
    """Init rclpy, make the node, spin it until SIGINT or SIGTERM; the process exit code.

    The signals only set a flag: the loop finishes the sample in hand, so no publish ever
    meets a context that a signal has already shut down. The node is spun by
    :class:`InputLoop`. A node that cannot start (:class:`GearKinematicsError`, a bad
    parameter) is one fatal log line and exit code 2. ``finish(node)`` (default
    ``node.close()``) runs before the node is destroyed: it finishes a recording still open.
    """
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stop.set())
    try:
        node = make_node()
    except (GearKinematicsError, ParameterException) as exc:
        rclpy.logging.get_logger(logger_name).fatal(f'cannot start: {one_line(exc)}')
        try_shutdown()
        return 2
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        InputLoop(node, executor, limit=INPUT_DEPTH).spin(stop.is_set)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if finish is None:
            node.close()
        else:
            finish(node)
        executor.shutdown()
        node.destroy_node()
        try_shutdown()
    return 0
