"""The node's per-sample path against the code issue 10 was filed against, side by side.

Issue 10 measured "about 820 us of CPU with no subscribers and recording off, timed over
1000 calls of ``_on_input``" on a machine about 3x slower than the README's, and asked for a
callback path of at most 150 us there with recording on, "about 5x less than today". No such
machine is at hand, so this measures the ratio instead, on one machine in one run: the
baseline revision (``--rev``, default 943b83d~1, the last commit before the issue's work) by
the issue's own method, and today's node by ``bench_node.py --hot``'s (``take_inputs``, one
sample a call), recording off and on. Each target runs in a process of its own, interleaved,
``--rounds`` times; the medians of the rounds give the ratios, and the issue's 820 us times
a ratio is what the path would take on the issue's machine.

    .venv/bin/python bench/bench_baseline.py [--rev REV] [--calls N] [--rounds N]

The baseline is checked out with ``git worktree`` into a temporary directory (removed at the
end), so this runs in a git clone only. The calibration line comes first.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
import random
import statistics
import subprocess
import sys
import tempfile

sys.path.insert(0, str(Path(__file__).resolve().parent))
from calibration import calibration_line  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
ISSUE_BASELINE_US = 820.0    # issue 10's cost per sample of the baseline, on its machine
ISSUE_TARGET_US = 150.0      # its target for the callback path with recording on

# Both runs: the node class of the tree on PYTHONPATH, in subscribe mode, no subscribers.
_NODE = """
import statistics, sys, tempfile, time
import rclpy
from rclpy.parameter import Parameter
from gear_kinematics.ros.node import GearKinematicsNode
calls, record = int(sys.argv[1]), sys.argv[2] == 'rec'
rclpy.init()
node = GearKinematicsNode(parameter_overrides=[
    Parameter('mode', value='subscribe'), Parameter('input_timeout_s', value=5.0),
    Parameter('record_path', value=tempfile.mkdtemp() if record else '')])
lengths_m = [0.45 + i * 0.15 / calls for i in range(calls)]
took = []
"""
_REPORT = """
print(statistics.median(took[calls // 10:]) * 1e-3)
node.close()
"""
# The issue's method on the baseline: its node's _on_input(Float64).
_BASELINE = _NODE + """
from std_msgs.msg import Float64
for s_m in lengths_m:
    msg = Float64(data=s_m)
    start = time.perf_counter_ns()
    node._on_input(msg)
    took.append(time.perf_counter_ns() - start)
""" + _REPORT
# Today's node, as bench_node.py --hot: take_inputs of one raw sample a call.
_TODAY = _NODE + """
from gear_kinematics.wire.encode import float64_cdr
for data in [float64_cdr(s_m) for s_m in lengths_m]:
    start = time.perf_counter_ns()
    node.take_inputs([data], start)
    took.append(time.perf_counter_ns() - start)
""" + _REPORT


def _median_us(code: str, tree: Path, calls: int, record: bool) -> float:
    env = dict(os.environ, PYTHONPATH=str(tree), ROS_DOMAIN_ID=str(random.randint(120, 200)),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    done = subprocess.run([sys.executable, '-c', code, str(calls), 'rec' if record else 'off'],
                          env=env, cwd=tree, capture_output=True, text=True, timeout=300,
                          check=False)
    if done.returncode != 0:
        raise SystemExit(f'bench_baseline: a run in {tree} failed: '
                         f'{done.stderr.strip().splitlines()[-1:]}')
    return float(done.stdout.split()[-1])


def main() -> int:
    """Run the baseline and today's node interleaved; print the medians and the ratios."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--rev', default='943b83d~1', help='the baseline revision')
    parser.add_argument('--calls', type=int, default=3000, help='calls per run (>= 100)')
    parser.add_argument('--rounds', type=int, default=3, help='runs of each target')
    args = parser.parse_args()
    if args.calls < 100 or args.rounds < 1:
        parser.error('--calls must be >= 100 and --rounds >= 1')
    print(calibration_line())
    with tempfile.TemporaryDirectory(prefix='gk_baseline_') as scratch:
        tree = Path(scratch) / 'baseline'
        added = subprocess.run(['git', '-C', str(REPO), 'worktree', 'add', '--detach',
                                str(tree), args.rev], capture_output=True, text=True,
                               check=False)
        if added.returncode != 0:
            parser.error(f'cannot check out {args.rev}: {added.stderr.strip()}')
        try:
            runs: dict[str, list[float]] = {'baseline': [], 'today': [], 'today +rec': []}
            for _ in range(args.rounds):
                runs['baseline'].append(_median_us(_BASELINE, tree, args.calls, False))
                runs['today'].append(_median_us(_TODAY, REPO, args.calls, False))
                runs['today +rec'].append(_median_us(_TODAY, REPO, args.calls, True))
        finally:
            subprocess.run(['git', '-C', str(REPO), 'worktree', 'remove', '--force',
                            str(tree)], capture_output=True, check=False)
    base = statistics.median(runs['baseline'])
    print(f'\nper-sample path, {args.calls} calls a run, median of {args.rounds} runs '
          f'(baseline {args.rev}: _on_input, recording off)')
    print("| target | median per call (us) | runs (us) | / baseline | on the issue's machine "
          '(us) |')
    print('|---|---|---|---|---|')
    for name, values in runs.items():
        median = statistics.median(values)
        ratio = median / base
        print(f'| {name} | {median:.1f} | {", ".join(f"{v:.1f}" for v in values)} | '
              f'{ratio:.3f} | {ISSUE_BASELINE_US * ratio:.0f} |')
    rec = statistics.median(runs['today +rec']) / base
    verdict = 'PASS' if ISSUE_BASELINE_US * rec <= ISSUE_TARGET_US else 'FAIL'
    print(f'\ntoday +rec: {1 / rec:.1f}x less than the baseline; '
          f'{ISSUE_BASELINE_US:.0f} us x {rec:.3f} = {ISSUE_BASELINE_US * rec:.0f} us '
          f'<= {ISSUE_TARGET_US:.0f} us: {verdict}')
    print(calibration_line())
    return 0


if __name__ == '__main__':
    sys.exit(main())
