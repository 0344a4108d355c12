"""Benchmark of :func:`gear_kinematics.solve` (``make bench``).

Three measurements, each printed with PASS/FAIL against its target:

1. ``gk.solve`` over 10**6 stations, full state (positions, velocities, accelerations,
   angles and rates), against a naive positions-only numpy sweep written here straight
   from the paper's Eqs. (1)-(29), each equation with its own trigonometric calls.
   Target: ratio at most 3x (aim 2x).
2. Time per station of ``gk.solve`` over 10**5 stations, full state, against pylinkage
   1.3.0 solving positions only over the 500 stations of the stroke (Table 2).
   Target: gear_kinematics at least 50x faster per station.
3. The scalar call ``gk.solve(g, float, float, float)``, one station. Target: median
   under 50 us.

The machine this runs on is shared and noisy, so the candidates of a comparison run
interleaved in the same process, in alternating order, over several rounds; the verdicts
are ratios of medians (and the scalar median), never a single bare time. The first line
printed is the machine's calibration (bench/calibration.py), so that the absolute times can
be scaled to another machine. The exit status is 0 whatever the verdicts.
"""

from __future__ import annotations

from collections.abc import Callable
import gc
import math
import os
import platform
import sys
import time
import timeit
from typing import Any

from calibration import calibration_line
import numpy as np
import numpy.typing as npt
import pylinkage as pl

import gear_kinematics as gk

FloatArray = npt.NDArray[np.float64]
Positions = dict[str, tuple[FloatArray, FloatArray]]

ROUNDS = 9                  # interleaved rounds per comparison; medians over them
N_SWEEP = 10 ** 6           # stations of measurement 1
N_PER_STATION = 10 ** 5     # gear_kinematics stations of measurement 2
N_STROKE = 500              # the paper's stations over the stroke (Table 2)
SCALAR_NUMBER = 2000        # calls per timeit repeat of measurement 3
SCALAR_REPEAT = 25

TARGET_SWEEP_RATIO = 3.0
AIM_SWEEP_RATIO = 2.0
TARGET_SPEEDUP = 50.0
TARGET_SCALAR_US = 50.0
TOL_NAIVE_MM = 1e-9
TOL_PYLINKAGE_MM = 1e-6


def naive_positions(g: gk.Geometry, s_mm: FloatArray) -> Positions:
    """Positions of the nine mobile joints, written term by term from Eqs. (1)-(29).

    The sweep a user would write from Section 2.1: each equation evaluated as printed, with
    its own trigonometric calls and no shared subexpressions. The signs lost in the printed
    equations are restored for the Table 2 assembly (B right of A->C, H left of G->I).

    Parameters
    ----------
    g : Geometry
        The mechanism.
    s_mm : array-like, shape (N,)
        Actuator length a = |AB| in mm.

    Returns
    -------
    dict
        Joint name -> (x, y), each an array of shape (N,), in mm.
    """
    xA, yA = g.A_mm
    xC, yC = g.C_mm
    xG, yG = g.G_mm
    a = s_mm
    b, c, d, e, f = g.BC_mm, g.CD_mm, g.CI_mm, g.JE_mm, g.EF_mm
    gg, h, k = g.GH_mm, g.HI_mm, g.KL_mm
    theta = math.radians(g.theta_deg)
    phi = math.radians(g.phi_deg)
    psi = math.radians(g.psi_deg)
    # Group 1: triangle ABC, Eqs. (1)-(6).
    d0 = np.sqrt((xA - xC) ** 2 + (yA - yC) ** 2)
    d1 = np.sqrt((a + b - d0) * (a - b + d0) * (-a + b + d0) * (a + b + d0))
    xB = (xA + (-xA + xC) * (a ** 2 - b ** 2 + d0 ** 2) / (2 * d0 ** 2)
          - d1 * (yA - yC) / (2 * d0 ** 2))
    yB = (yA - (-xA + xC) * d1 / (2 * d0 ** 2)
          + (a ** 2 - b ** 2 + d0 ** 2) * (-yA + yC) / (2 * d0 ** 2))
    beta = np.arctan2(yB - yC, xB - xC)
    # Group 2: D and I, Eqs. (7)-(11).
    xD = xC + c * np.cos(beta - phi)
    yD = yC + c * np.sin(beta - phi)
    xI = xC + d * np.cos(beta + theta - phi)
    yI = yC + d * np.sin(beta + theta - phi)
    delta = beta + theta - phi
    # Group 3: J, E and H, Eqs. (13)-(18), (22)-(23).
    xJ = xC + c * math.cos(theta) * np.cos(delta)
    yJ = yC + c * math.cos(theta) * np.sin(delta)
    xE = xJ + e * np.sin(delta)
    yE = yJ - e * np.cos(delta)
    d2 = np.sqrt((d * np.cos(delta) + xC - xG) ** 2 + (d * np.sin(delta) + yC - yG) ** 2)
    d3 = np.sqrt((gg + h - d2) * (gg - h + d2) * (-gg + h + d2) * (gg + h + d2))
    xH = ((gg ** 2 - h ** 2 + d2 ** 2) * (d * np.cos(delta) + xC - xG) / (2 * d2 ** 2) + xG
          - d3 * (d * np.sin(delta) + yC - yG) / (2 * d2 ** 2))
    yH = (d3 * (d * np.cos(delta) + xC - xG) / (2 * d2 ** 2)
          + (gg ** 2 - h ** 2 + d2 ** 2) * (d * np.sin(delta) + yC - yG) / (2 * d2 ** 2) + yG)
    # Group 4: F, K (and L, the other end of KL about its mid-point F), Eqs. (24)-(27).
    ej = np.sqrt(xE ** 2 - 2 * xE * xJ + xJ ** 2 + yE ** 2 - 2 * yE * yJ + yJ ** 2)
    xF = xE - f * (math.cos(psi) * (xE - xJ) - math.sin(psi) * (-yE + yJ)) / ej
    yF = yE - f * (math.sin(psi) * (-xE + xJ) + math.cos(psi) * (yE - yJ)) / ej
    xK = xF + k * (math.sin(psi) * (-xE + xJ) - math.cos(psi) * (-yE + yJ)) / (2 * ej)
    yK = yF + k * (math.cos(psi) * (-xE + xJ) + math.sin(psi) * (-yE + yJ)) / (2 * ej)
    xL = 2 * xF - xK
    yL = 2 * yF - yK
    return {'B': (xB, yB), 'D': (xD, yD), 'E': (xE, yE), 'F': (xF, yF), 'H': (xH, yH),
            'I': (xI, yI), 'J': (xJ, yJ), 'K': (xK, yK), 'L': (xL, yL)}


class PylinkageModel:
    """The Table 2 mechanism in pylinkage 1.3.0, positions only.

    pylinkage has no link of variable length between two pivots (its ``LinearActuator``
    slides along a fixed direction), so the actuator is an RRR dyad: B at distance s from A
    and BC from C, its ``distance1`` set to s at each station. The rigid block is a chain of
    ``FixedDyad`` joints (distance and angle from a first parent, relative to the direction
    to a second one), as the paper builds it: D and I from C->B, J on C->I, E normal to CI
    at J, F at psi from E->J, K and L at -+90 degrees from F->E. H is the RRR dyad GH-HI.
    The two RRR dyads pick the intersection nearest their previous position, so they are
    seeded with the gear_kinematics positions at the first station.
    """

    def __init__(self, g: gk.Geometry, s0_mm: float) -> None:
        start = gk.solve(g, s0_mm, 0.0, 0.0).position
        theta = math.radians(g.theta_deg)
        phi = math.radians(g.phi_deg)
        psi = math.radians(g.psi_deg)
        A = pl.Ground(*g.A_mm, name='A')
        C = pl.Ground(*g.C_mm, name='C')
        G = pl.Ground(*g.G_mm, name='G')
        bx, by = (float(v) for v in start['B'])
        hx, hy = (float(v) for v in start['H'])
        self.B = pl.RRRDyad(A, C, s0_mm, g.BC_mm, x=bx, y=by, name='B')
        D = pl.FixedDyad(C, self.B, g.CD_mm, -phi, name='D')
        I_ = pl.FixedDyad(C, self.B, g.CI_mm, theta - phi, name='I')
        J = pl.FixedDyad(C, I_, g.CJ_mm, 0.0, name='J')
        E = pl.FixedDyad(J, C, g.JE_mm, math.pi / 2, name='E')
        F = pl.FixedDyad(E, J, g.EF_mm, -psi, name='F')
        K = pl.FixedDyad(F, E, g.KL_mm / 2, -math.pi / 2, name='K')
        L = pl.FixedDyad(F, E, g.KL_mm / 2, math.pi / 2, name='L')
        H = pl.RRRDyad(G, I_, g.GH_mm, g.HI_mm, x=hx, y=hy, name='H')
        self.linkage = pl.Linkage([A, C, G, self.B, D, I_, J, E, F, K, L, H], name='gear')
        self.moving = (self.B, D, I_, J, E, F, K, L, H)     # dependency order
        by_name = {joint.name: joint for joint in self.moving}
        self.joints = tuple(by_name[name] for name in gk.MOBILE_JOINTS)
        self.start = [(float(x), float(y)) for x, y in self.linkage.get_coords()
                      if x is not None and y is not None]
        assert len(self.start) == len(self.linkage.components), 'a joint did not assemble'

    def reset(self) -> None:
        """Put every joint back where it was built, so the RRR dyads keep their branch."""
        self.linkage.set_coords(self.start)

    def sweep_step(self, s_mm: FloatArray) -> FloatArray:
        """Solve station by station with ``Linkage.step``; positions shape (N, 9, 2), mm."""
        out = np.empty((len(s_mm), 9, 2))
        rows = [self.linkage.components.index(joint) for joint in self.joints]
        for i, s in enumerate(s_mm.tolist()):
            self.B.set_constraints(distance1=s)
            coords = next(self.linkage.step(iterations=1))
            out[i] = [coords[r] for r in rows]
        return out

    def sweep_reload(self, s_mm: FloatArray) -> FloatArray:
        """Solve station by station by reloading the joints in order; shape (N, 9, 2), mm.

        The leanest public pylinkage path: no generator, no solve-order planning per call.
        """
        out = np.empty((len(s_mm), 9, 2))
        moving, joints, B = self.moving, self.joints, self.B
        for i, s in enumerate(s_mm.tolist()):
            B.distance1 = s
            for joint in moving:
                joint.reload()
            out[i] = [joint.position for joint in joints]
        return out


def gk_positions(result: gk.Solution) -> FloatArray:
    """Positions of a vector solution as one array of shape (N, 9, 2) in MOBILE_JOINTS order."""
    return np.stack([result.position[name] for name in gk.MOBILE_JOINTS], axis=1)


def interleaved(candidates: dict[str, Callable[[], Any]], rounds: int) -> dict[str, list[float]]:
    """Time each candidate once per round, alternating the order; seconds per call."""
    times: dict[str, list[float]] = {name: [] for name in candidates}
    names = list(candidates)
    for name in names:                              # warm caches, allocator and imports
        candidates[name]()
    for r in range(rounds):
        for name in names if r % 2 == 0 else names[::-1]:
            gc.collect()
            t0 = time.perf_counter()
            candidates[name]()
            times[name].append(time.perf_counter() - t0)
    return times


def median(values: list[float]) -> float:
    """Median of a list of floats."""
    return float(np.median(values))


def fmt_time(seconds: float) -> str:
    """Format a time in s, ms, us or ns, to three significant figures."""
    for unit, scale in (('s', 1.0), ('ms', 1e-3), ('us', 1e-6)):
        if seconds >= scale:
            return f'{seconds / scale:.3g} {unit}'
    return f'{seconds / 1e-9:.3g} ns'


def verdict(ok: bool) -> str:
    """PASS or FAIL."""
    return 'PASS' if ok else 'FAIL'


def bench_sweep(g: gk.Geometry) -> tuple[list[str], list[str]]:
    """Measurement 1: gk.solve full state vs the naive positions-only sweep, 10**6 stations."""
    s = np.linspace(g.s0_mm, g.s_end_mm, N_SWEEP)
    rate = g.rate_mm_s
    dev = float(np.max(np.abs(gk_positions(gk.solve(g, s, rate, 0.0)) - np.stack(
        [np.stack(xy, axis=1) for xy in naive_positions(g, s).values()], axis=1))))
    times = interleaved({'gk': lambda: gk.solve(g, s, rate, 0.0),
                         'naive': lambda: naive_positions(g, s)}, ROUNDS)
    t_gk, t_naive = median(times['gk']), median(times['naive'])
    ratio = t_gk / t_naive
    per_round = [a / b for a, b in zip(times['gk'], times['naive'], strict=True)]
    ok = ratio <= TARGET_SWEEP_RATIO and dev <= TOL_NAIVE_MM
    aim = 'within' if ratio <= AIM_SWEEP_RATIO else 'above'
    row = (f'| 10^6 stations: gk.solve full state / naive numpy positions only '
           f'| {fmt_time(t_gk)} | {fmt_time(t_naive)} | {ratio:.2f}x '
           f'| <= {TARGET_SWEEP_RATIO:g}x (aim {AIM_SWEEP_RATIO:g}x) | {verdict(ok)} |')
    lines = [
        f'[1] naive sweep agrees with gk.solve: max |dP| = {dev:.2e} mm '
        f'(tolerance {TOL_NAIVE_MM:g} mm)',
        f'[1] medians of {ROUNDS} interleaved rounds: gk.solve {fmt_time(t_gk)}, '
        f'naive {fmt_time(t_naive)}; per-round ratios {min(per_round):.2f}-'
        f'{max(per_round):.2f}x',
        f'[1] {verdict(ok)}: gk.solve (full state) / naive (positions only) = {ratio:.2f}x, '
        f'target <= {TARGET_SWEEP_RATIO:g}x, {aim} the {AIM_SWEEP_RATIO:g}x aim',
    ]
    return lines, [row]


def bench_pylinkage(g: gk.Geometry) -> tuple[list[str], list[str]]:
    """Measurement 2: per-station time of gk.solve (10**5 stations) vs pylinkage (500)."""
    s_stroke = np.linspace(g.s0_mm, g.s_end_mm, N_STROKE)
    s_many = np.linspace(g.s0_mm, g.s_end_mm, N_PER_STATION)
    rate = g.rate_mm_s
    reference = gk_positions(gk.solve(g, s_stroke, rate, 0.0))
    model = PylinkageModel(g, g.s0_mm)
    dev_step = float(np.max(np.abs(model.sweep_step(s_stroke) - reference)))
    model.reset()
    dev_reload = float(np.max(np.abs(model.sweep_reload(s_stroke) - reference)))
    dev = max(dev_step, dev_reload)

    def pyl_step() -> None:
        model.reset()
        model.sweep_step(s_stroke)

    def pyl_reload() -> None:
        model.reset()
        model.sweep_reload(s_stroke)

    times = interleaved({'gk': lambda: gk.solve(g, s_many, rate, 0.0),
                         'step': pyl_step, 'reload': pyl_reload}, ROUNDS)
    per_gk = median(times['gk']) / N_PER_STATION
    per_step = median(times['step']) / N_STROKE
    per_reload = median(times['reload']) / N_STROKE
    per_pyl = min(per_step, per_reload)             # judge against pylinkage's best path
    speedup = per_pyl / per_gk
    ok = speedup >= TARGET_SPEEDUP and dev <= TOL_PYLINKAGE_MM
    row = (f'| per station: gk.solve full state (10^5 st.) / pylinkage {pl.__version__} '
           f'positions only (500 st.) | {fmt_time(per_gk)} | {fmt_time(per_pyl)} '
           f'| {speedup:.0f}x faster | >= {TARGET_SPEEDUP:g}x faster | {verdict(ok)} |')
    lines = [
        f'[2] pylinkage agrees with gk.solve over the {N_STROKE}-station stroke: '
        f'max |dP| = {dev:.2e} mm (tolerance {TOL_PYLINKAGE_MM:g} mm)',
        f'[2] per station, medians of {ROUNDS} interleaved rounds: gk.solve '
        f'{fmt_time(per_gk)}, pylinkage Linkage.step {fmt_time(per_step)}, '
        f'pylinkage reload loop {fmt_time(per_reload)}',
        f'[2] {verdict(ok)}: gk.solve is {speedup:.0f}x faster per station than '
        f"pylinkage's faster path, target >= {TARGET_SPEEDUP:g}x",
    ]
    return lines, [row]


def bench_scalar(g: gk.Geometry) -> tuple[list[str], list[str]]:
    """Measurement 3: one station through the scalar path, with array references."""
    s, sd, sdd = 500.0, g.rate_mm_s, 0.0
    one = np.array([s])

    def per_call(fn: Callable[[], Any]) -> float:
        runs = timeit.repeat(fn, number=SCALAR_NUMBER, repeat=SCALAR_REPEAT)
        return median(runs) / SCALAR_NUMBER

    t_scalar = per_call(lambda: gk.solve(g, s, sd, sdd))
    t_array = per_call(lambda: gk.solve(g, one, sd, sdd))
    t_naive = per_call(lambda: naive_positions(g, one))
    ok = t_scalar < TARGET_SCALAR_US * 1e-6
    rows = [f'| scalar call: gk.solve(g, float, float, float), one station '
            f'| {fmt_time(t_scalar)} | {fmt_time(t_naive)} | - '
            f'| median < {TARGET_SCALAR_US:g} us | {verdict(ok)} |']
    lines = [
        f'[3] one station, median of {SCALAR_REPEAT} x {SCALAR_NUMBER} calls: scalar '
        f'gk.solve {fmt_time(t_scalar)}; references: gk.solve on a 1-element array '
        f'{fmt_time(t_array)}, naive numpy positions on a 1-element array '
        f'{fmt_time(t_naive)}',
        f'[3] {verdict(ok)}: scalar gk.solve median {fmt_time(t_scalar)}, '
        f'target < {TARGET_SCALAR_US:g} us',
    ]
    return lines, rows


def main() -> int:
    """Run the three measurements and print their lines and a README table."""
    print(calibration_line(), flush=True)
    g = gk.load_geometry()
    print(f'gear_kinematics bench: Python {platform.python_version()}, numpy {np.__version__}, '
          f'pylinkage {pl.__version__}, {os.cpu_count()} CPUs, {platform.machine()}')
    started = time.perf_counter()
    lines: list[str] = []
    rows: list[str] = []
    for bench in (bench_sweep, bench_pylinkage, bench_scalar):
        more_lines, more_rows = bench(g)
        for line in more_lines:
            print(line, flush=True)
        lines += more_lines
        rows += more_rows
    print()
    print('| measurement | gear_kinematics | reference | ratio | target | verdict |')
    print('|---|---|---|---|---|---|')
    for row in rows:
        print(row)
    print(f'\n(reference column: naive numpy sweep, pylinkage, naive numpy on one station; '
          f'total {time.perf_counter() - started:.0f} s)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
