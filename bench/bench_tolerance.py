"""Benchmark of `gear-kinematics tolerance` (``make bench``).

Geometry-stations per second of the Monte Carlo tolerance analysis (N = 10**5 geometries of
the shipped tolerances, M = 200 stations each, full state: positions, velocities,
accelerations, angles and rates, plus the exact d2 extremes, violation times, statistics,
worst case and contributions) against the naive positions-only numpy sweep of
``bench/bench_solve.py`` over one geometry at 10**6 stations, in the same run, interleaved.
Target: at most 3x the naive sweep's time per station. Also the peak memory the analysis
adds, against the full state of all N x M geometry-stations at once (which streaming over
blocks avoids). The exit status is 0 whatever the verdict.
"""

from __future__ import annotations

import gc
import resource
import statistics
import sys
import time

from bench_solve import N_SWEEP, naive_positions
from calibration import calibration_line
import numpy as np

from gear_kinematics.model.config import load_config, TOLERANCES_CONFIG_NAME
from gear_kinematics.model.tolerance import tolerance_analysis

N_GEOMETRIES = 10 ** 5
M_STATIONS = 200
ROUNDS = 3
NAIVE_PER_SIDE = 3
TARGET_RATIO = 3.0
# Floats of full state per station: 3 x (9 joints x 2) vectors, 2 x 9 angles, 4 scalars.
STATE_FLOATS = 3 * 18 + 2 * 9 + 4


def _peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def main() -> int:
    """Run the benchmark and print its table."""
    print(calibration_line())
    print('note: the machine is shared with other jobs; ratios are of interleaved medians')
    config = load_config(default=TOLERANCES_CONFIG_NAME)
    geometry, tolerances = config.geometry, config.tolerances
    assert tolerances is not None
    s = geometry.s_at(np.linspace(0.0, geometry.stroke_time_s, N_SWEEP))
    naive_positions(geometry, s)                       # warm up both
    tolerance_analysis(geometry, tolerances, samples=1000, seed=0, stations=M_STATIONS)
    naive_s: list[float] = []
    tol_s: list[float] = []
    rss_before = _peak_rss_mb()
    report = None
    # A tolerance round is ~40 naive sweeps long, so the naive sweep runs several times on
    # each side of every round: load that comes and goes then weighs on both alike.
    for i in range(ROUNDS):
        for name in ('naive',) * NAIVE_PER_SIDE + ('tol',) + ('naive',) * NAIVE_PER_SIDE:
            gc.collect()
            start = time.perf_counter()
            if name == 'naive':
                naive_positions(geometry, s)
                naive_s.append(time.perf_counter() - start)
            else:
                report = tolerance_analysis(geometry, tolerances, samples=N_GEOMETRIES,
                                            seed=i, stations=M_STATIONS)
                tol_s.append(time.perf_counter() - start)
    assert report is not None
    added_mb = _peak_rss_mb() - rss_before
    naive_per = statistics.median(naive_s) / N_SWEEP
    stations = N_GEOMETRIES * M_STATIONS
    tol_per = statistics.median(tol_s) / stations
    ratio = tol_per / naive_per
    full_gb = stations * STATE_FLOATS * 8 / 1e9
    verdict = 'PASS' if ratio <= TARGET_RATIO else 'FAIL'
    print(f'naive positions-only sweep, 1 geometry x {N_SWEEP:.0e} stations: '
          f'median {statistics.median(naive_s) * 1e3:.0f} ms, {naive_per * 1e9:.0f} ns/station')
    print(f'tolerance, {N_GEOMETRIES:.0e} geometries x {M_STATIONS} stations, full state: '
          f'median {statistics.median(tol_s):.2f} s, {tol_per * 1e9:.0f} ns/geometry-station, '
          f'{1 / tol_per / 1e6:.2f} M geometry-stations/s')
    print(f'ratio per station: {ratio:.2f}x (target <= {TARGET_RATIO:g}x): {verdict}')
    print(f'peak memory added by the analysis: {added_mb:.0f} MB (the full state of all '
          f'{stations:.0e} geometry-stations at once would be {full_gb:.1f} GB)')
    j = report.json_dict()
    print(f'last round: assembly failures {j["assembly_failure_fraction"]:.4f}, dead centre '
          f'{j["dead_centre_fraction"]:.4f}, criterion violated '
          f'{j["criterion_violation_fraction"]:.4f}, stretch margin p0.1 '
          f'{j["stretch_margin_mm"]["p0_1"]:.3f} mm')
    print(f'rounds (s): naive {", ".join(f"{t:.3f}" for t in naive_s)}; '
          f'tolerance {", ".join(f"{t:.2f}" for t in tol_s)}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
