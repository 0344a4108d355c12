"""The machine's calibration line, printed first by every benchmark.

Benchmarks report ratios measured side by side in one run; this line lets a reader scale the
few absolute figures to their own machine. The reference is a fixed pure-Python loop (3 M
additions, the figure quoted in the README: about 0.2 s on a fast machine of this project,
0.93 s on the slowest seen), best of three so that a burst of load does not set it.
"""

from __future__ import annotations

import os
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
    line = (f'calibration: python loop of {LOOP_ADDITIONS // 1_000_000} M additions '
            f'{python_loop_s():.3f} s (best of 3), {os.cpu_count()} cores, '
            f'load average {load1:.2f}')
    if relay_p50_ms is not None:
        line += f', bare rclpy relay p50 {relay_p50_ms:.3f} ms'
    return line


if __name__ == '__main__':
    print(calibration_line())
