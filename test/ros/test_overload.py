"""Overload: input faster than the node can solve.

A child process publishes actuator/length as fast as it can (far past what the node can
solve on any machine, since publishing costs a fraction of a solve), the node in its own
process. Judged by content, not by time:

- /diagnostics says so: ``Input overrun`` turns WARN, with the received rate above the
  processed one and skipped samples counted; it returns to OK once the input slows down;
- the lag stays bounded, counted in the node's own solves: between the sending of a sample
  (from the sender's checkpoints on the same system clock) and its answer, the node answers
  about one batch of others, where a node that solved every sample would work through its
  whole backlog (up to the input queue's depth);
- the newest sample wins: the last sample sent is answered.
"""

from __future__ import annotations

import bisect
from collections.abc import Callable
import json
from pathlib import Path
import subprocess
import sys

from diagnostic_msgs.msg import DiagnosticArray
from ros_harness import node_process, probe, RELIABLE_INPUT, statuses
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from gear_kinematics.ros.node import MAX_BATCH_SOLVED
from gear_kinematics.ros.qos import INPUT_DEPTH

OVERRUN = 'gear_kinematics: Input overrun'
WARN, OK = 1, 0
S0_M, STEP_M = 0.45, 1e-7          # as flood_child.py sends them
FLOOD = Path(__file__).with_name('flood_child.py')


def _send_times(checkpoints: list[list[int]]) -> Callable[[int], float]:
    """When the sender sent sample i, on the system clock, ns (interpolated checkpoints)."""
    idx = [i for i, _ in checkpoints]

    def at(i: int) -> float:
        k = min(max(bisect.bisect_right(idx, i), 1), len(idx) - 1)
        (i0, t0), (i1, t1) = checkpoints[k - 1], checkpoints[k]
        return t0 + (t1 - t0) * (i - i0) / max(i1 - i0, 1)
    return at


def test_overload_bounded_lag_and_overrun_diagnostic(tmp_path):
    """Past capacity: WARN Input overrun with rates, a lag of a few samples, newest answered."""
    with probe() as p, node_process(tmp_path, {'mode': 'subscribe', **RELIABLE_INPUT,
                                               'input_timeout_s': 5.0}) as node:
        answers: list[tuple[int, int]] = []       # (sample index, node stamp ns)

        def on_state(msg: JointState) -> None:
            stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            answers.append((round((msg.position[0] - S0_M) / STEP_M), stamp))

        p.node.create_subscription(JointState, 'joint_states', on_state, 100_000)
        diags = p.subscribe(DiagnosticArray, '/diagnostics', depth=1000)
        assert p.spin_until(lambda: p.node.count_publishers('joint_states') > 0, 30.0), \
            node.output()
        report_path = tmp_path / 'flood.json'
        flood = subprocess.Popen([sys.executable, str(FLOOD), '3.0', str(report_path)])
        try:
            assert p.spin_until(lambda: flood.poll() is not None, 120.0)
        finally:
            if flood.poll() is None:
                flood.kill()
                flood.wait()
        assert flood.returncode == 0
        report = json.loads(report_path.read_text())
        last = report['sent'] - 1
        assert p.spin_until(lambda: any(i == last for i, _ in answers), 30.0), \
            (last, answers[-3:])
        assert p.spin_until(lambda: any(statuses(a).get(OVERRUN, (None,))[0] == WARN
                                        for _, a in diags), 30.0), node.output()
        warned_at = len(diags)
        # A slow input again: the overrun clears (a tick with nothing skipped).
        pub = p.node.create_publisher(Float64, 'actuator/length', 100)
        k = 0

        def cleared() -> bool:
            nonlocal k
            k += 1
            pub.publish(Float64(data=S0_M - 0.001 - k * 1e-7))  # indices < 0: not the flood
            return any(statuses(a).get(OVERRUN, (None,))[0] == OK for _, a in diags[warned_at:])

        assert p.spin_until(cleared, 60.0), node.output()
        assert node.alive()
    warn = next(statuses(a)[OVERRUN] for _, a in diags
                if statuses(a).get(OVERRUN, (None,))[0] == WARN)
    level, message, values = warn
    assert 'overrun' in message and 'skipped' in message
    assert int(values['skipped']) > 0
    assert float(values['received_hz']) > float(values['processed_hz']) > 0.0
    assert 0.0 < float(values['duty_cycle']) <= 1.0 + 1e-9
    # The lag, counted in the node's own solves: between the sending of sample i and its
    # answer, how many other answers did the node publish? A node that solved every sample
    # would work through its whole backlog first (up to the input queue's depth, hundreds of
    # solves); one where the newest wins answers within about one batch. Counting solves,
    # not samples or seconds, makes the bound independent of the flood's rate and of the
    # machine's speed.
    answered = [(i, t) for i, t in answers if 0 <= i <= last]
    assert len(answered) < 0.9 * report['sent']           # it was past capacity: some skipped
    stamps = [t for _, t in answered]
    sent_at = _send_times(report['checkpoints'])
    lags = sorted(bisect.bisect_left(stamps, t) - bisect.bisect_right(stamps, sent_at(i))
                  for i, t in answered[len(answered) // 2:])
    p50, p90 = lags[len(lags) // 2], lags[int(0.9 * len(lags))]
    print(f'answered {len(answered)} of {report["sent"]}; lag in solves p50 {p50} p90 {p90} '
          f'max {lags[-1]}')
    # Seen here: p50 0-9, p90 8-24; the same node solving every sample: p50 403, p90 863.
    assert p50 <= 2 * MAX_BATCH_SOLVED, lags[-20:]
    assert p90 <= INPUT_DEPTH / 10, lags[-20:]
