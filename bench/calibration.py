"""The machine's calibration line, printed first by every benchmark.

Benchmarks report ratios measured side by side in one run; this line lets a reader scale the
few absolute figures to their own machine. The reference is a fixed pure-Python loop of 3 M
additions, best of three so that a burst of load does not set it: 0.08 s on the machine the
figures in docs/benchmarks.md came from, 0.93 s on the slowest seen. The loop's time depends on
the interpreter as much as on the CPU, so the line names the Python version; it also gives
the core count and the load average (other work on the machine), and, where the benchmark
measures it, the p50 of the bare rclpy relay (bench/relay.py), the baseline of the ROS
figures.

    .venv/bin/python bench/calibration.py
"""

from __future__ import annotations

import os
import platform
import time

LOOP_ADDITIONS = 3_000_000


def python_loop_s(repeat: int = 3) -> float:
    """Best time of :data:`LOOP_ADDITIONS` additions in a bare Python loop, s."""
    best = float('inf')
    for _ in range(repeat):
        start = time.perf_counter()
        total = 0
        for i in range(LOOP_ADDITIONS):
            total += i
        best = min(best, time.perf_counter() - start)
    return best


def calibration_line(relay_p50_ms: float | None = None) -> str:
    """The one-line calibration: loop time, load average, and the bare relay's p50 if known."""
    load1, _, _ = os.getloadavg()
    line = (f'calibration: Python {platform.python_version()} loop of '
            f'{LOOP_ADDITIONS // 1_000_000} M additions {python_loop_s():.3f} s (best of 3), '
            f'{os.cpu_count()} cores, load average {load1:.2f}')
    if relay_p50_ms is not None:
        line += f', bare rclpy relay p50 {relay_p50_ms:.3f} ms'
    return line


if __name__ == '__main__':
    print(calibration_line())
