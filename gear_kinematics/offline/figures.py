"""The paper's figures as PNG files (Sections 3.1-3.4): the one module that uses matplotlib.

Figures 7, 8, 9 and 11 come from the model alone, over the 500 stations of Table 2; with a
reference (a CSV export or a recording, see :mod:`gear_kinematics.offline.reference`) Figures
13-15 overlay it on the model for the joints B, H and F, with the deviations below; the design
domain of Section 3.4 is :func:`plot_dyad_domain`. matplotlib is imported inside the
functions, with the Agg backend, so importing this module (or any other) never needs it. The
command is :mod:`gear_kinematics.cli.plot`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from gear_kinematics.errors import PlotError
from gear_kinematics.model.dyad import admissible, analyse_dyad, DyadReport, interior_angle_deg
from gear_kinematics.model.geometry import Geometry
from gear_kinematics.model.kinematics import solve, unwrap_deg
from gear_kinematics.model.sweep import stroke_sweep, Sweep
from gear_kinematics.model.topology import FIXED_JOINTS, links_of, MOBILE_JOINTS
from gear_kinematics.offline import compare
from gear_kinematics.offline.compare import Comparison

#: Stations of the model curves: the paper's 500 (Table 2).
STATIONS = 500
#: The joints compared in Figures 13-15.
COMPARED_JOINTS = ('B', 'H', 'F')
_DPI = 120
_REF_MARKERS = ('o', 's', '^', 'D')
_REF_COLOURS = ('tab:orange', 'tab:green', 'tab:purple', 'tab:brown')


@dataclass(frozen=True)
class Figures:
    """The files one `plot` run wrote, in order."""

    paths: tuple[Path, ...]


def _pyplot() -> Any:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def _save(fig: Any, path: Path) -> Path:
    plt = _pyplot()
    try:
        if fig.get_layout_engine() is None:
            fig.tight_layout()
        fig.savefig(path, dpi=_DPI, bbox_inches='tight', pad_inches=0.15)
    except OSError as exc:
        raise PlotError(f'cannot write {path}: {exc.strerror or exc}') from None
    finally:
        plt.close(fig)
    return path


def plot_trajectories(sweep: Sweep, geometry: Geometry, path: Path) -> Path:
    """Figure 7: the paths of the nine mobile joints over the stroke, with the fixed joints."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7.5, 7.5))
    cmap = plt.get_cmap('tab10')
    for i, p in enumerate(MOBILE_JOINTS):
        xy = sweep.solution.position[p]
        ax.plot(xy[:, 0], xy[:, 1], color=cmap(i), label=p)
        ax.plot(*xy[0], 'o', color=cmap(i), markersize=4)
        ax.plot(*xy[-1], 's', color=cmap(i), markersize=4)
        ax.annotate(p, xy[0], textcoords='offset points', xytext=(5, 5))
    _fixed(ax, geometry)
    ax.plot([], [], 'ko', markersize=4, label='t = 0 (wheel down)')
    ax.plot([], [], 'ks', markersize=4, label=f't = {geometry.stroke_time_s:g} s (retracted)')
    ax.set_title('Trajectories of the mobile joints (Figure 7)')
    _plane(ax)
    ax.legend(loc='best', fontsize=8, ncol=2)
    return _save(fig, path)


def _plane(ax: Any, adjustable: str = 'datalim') -> None:
    ax.set_xlabel('x [mm]')
    ax.set_ylabel('y [mm]')
    ax.set_aspect('equal', adjustable=adjustable)
    ax.grid(True, alpha=0.3)


def _fixed(ax: Any, geometry: Geometry) -> None:
    for name, xy in zip(FIXED_JOINTS, (geometry.A_mm, geometry.C_mm, geometry.G_mm), strict=True):
        ax.plot(*xy, marker='^', color='black', markersize=10, linestyle='none')
        ax.annotate(name, xy, textcoords='offset points', xytext=(6, -12), fontweight='bold')
    ax.plot([], [], marker='^', color='black', linestyle='none', label='fixed joints A, C, G')


def plot_skeleton(geometry: Geometry, path: Path) -> Path:
    """Figure 8: the skeleton at both limiting positions, t = 0 and t = T (Section 3.1)."""
    plt = _pyplot()
    t_s = np.array([0.0, geometry.stroke_time_s])
    sol = solve(geometry, geometry.s_at(t_s), geometry.rate_mm_s, 0.0)
    alpha = unwrap_deg(sol.angle_deg['alpha'])
    fig, axes = plt.subplots(1, 2, figsize=(12.0, 8.0), sharex=True, sharey=True,
                             layout='constrained')
    titles = ('(a) extended, wheel down', '(b) fully retracted, wheel up')
    fixed = {'A': geometry.A_mm, 'C': geometry.C_mm, 'G': geometry.G_mm}
    for k, (ax, title) in enumerate(zip(axes, titles, strict=True)):
        pts = {**fixed, **{p: tuple(sol.position[p][k]) for p in MOBILE_JOINTS}}
        for links, colour, width, label in (
                (links_of('actuator'), 'tab:red', 5.0, 'actuator AB'),
                (links_of('block'), 'tab:blue', 2.5, 'rigid block BC-CD-CI-JE-EF-KL'),
                (links_of('dyad'), 'tab:green', 2.5, 'guiding dyad GH-HI')):
            for a, b in links:
                ax.plot([pts[a][0], pts[b][0]], [pts[a][1], pts[b][1]], color=colour,
                        linewidth=width, solid_capstyle='round')
            ax.plot([], [], color=colour, linewidth=width, label=label)
        for p in MOBILE_JOINTS:
            ax.plot(*pts[p], 'o', color='white', markeredgecolor='black', markersize=6)
            ax.annotate(p, pts[p], textcoords='offset points', xytext=(6, 4))
        _fixed(ax, geometry)
        ax.set_title(f'{title}\nAB = {sol.s_mm[k]:.2f} mm, alpha = {alpha[k]:.2f} deg')
        _plane(ax, adjustable='box')  # shared axes: both panels at one scale
    axes[0].legend(loc='lower right', fontsize=8)
    fig.suptitle('Limiting configurations of the mechanism (Figure 8)')
    return _save(fig, path)


def plot_interior_angle_h(sweep: Sweep, geometry: Geometry, path: Path) -> Path:
    """Figure 9: the interior angle at H, with the dead centres and the gamma_min limits."""
    plt = _pyplot()
    t = sweep.t_s
    mu = interior_angle_deg(sweep.solution.d2_mm, geometry.GH_mm, geometry.HI_mm)
    gamma = geometry.gamma_min_deg
    fig, ax = plt.subplots(figsize=(8.0, 5.0))
    ax.plot(t, mu, color='tab:blue', linewidth=2, label='interior angle at H, mu_H')
    ax.axhline(180.0, color='tab:red', label='stretch dead centre (180 deg)')
    ax.axhline(0.0, color='tab:purple', label='fold dead centre (0 deg)')
    ax.axhline(180.0 - gamma, color='tab:orange', linestyle='--',
               label=f'180 - gamma_min = {180 - gamma:g} deg')
    ax.axhline(gamma, color='tab:cyan', linestyle='--', label=f'gamma_min = {gamma:g} deg')
    bad = (mu > 180.0 - gamma) | (mu < gamma)
    if np.any(bad):
        ax.fill_between(t, 0, 180, where=bad, color='tab:red', alpha=0.12, step='mid',
                        label='gamma_min criterion not met')
    i = int(np.argmin(mu))
    ax.annotate(f'min {mu[i]:.1f} deg at t = {t[i]:.2f} s', (t[i], mu[i]),
                textcoords='offset points', xytext=(0, -18), ha='center')
    ax.set_xlabel('t [s]')
    ax.set_ylabel('mu_H [deg]')
    ax.set_ylim(-10.0, 195.0)
    ax.set_title('Angle between GH and HI at joint H (Figure 9)')
    ax.grid(True, alpha=0.3)
    ax.legend(loc='upper right', bbox_to_anchor=(1.0, 0.74), fontsize=8)
    return _save(fig, path)


def plot_alpha(sweep: Sweep, path: Path) -> Path:
    """Figure 11: the input angle alpha (direction of B->A), unwrapped (Section 3.1)."""
    plt = _pyplot()
    t = sweep.t_s
    alpha = unwrap_deg(sweep.solution.angle_deg['alpha'])
    fig, ax = plt.subplots(figsize=(8.0, 5.0))
    ax.plot(t, alpha, color='tab:blue', linewidth=2, label='alpha')
    i = int(np.argmin(alpha))
    ax.plot(t[i], alpha[i], 'ko', label=f'minimum {alpha[i]:.2f} deg at t = {t[i]:.2f} s')
    ax.set_xlabel('t [s]')
    ax.set_ylabel('alpha [deg]')
    ax.set_title('Input angle alpha (Figure 11)')
    ax.grid(True, alpha=0.3)
    ax.legend(loc='best', fontsize=8)
    return _save(fig, path)


def _label(comparison: Comparison, quantity: str = '') -> str:
    label = Path(comparison.source).name
    k = comparison.velocity_offset.offset
    return label + (f' (velocity offset {k})' if k and quantity == 'v' else '')


def plot_compared_trajectories(sweep: Sweep, comparisons: Sequence[Comparison],
                               path: Path) -> Path:
    """Figure 13: the paths of B, H and F, model and references."""
    plt = _pyplot()
    joints = _compared_joints(comparisons, ('x', 'y'))
    fig, axes = plt.subplots(1, len(joints), figsize=(5.0 * len(joints), 5.0), squeeze=False,
                             layout='constrained')
    for ax, p in zip(axes[0], joints, strict=True):
        xy = sweep.solution.position[p]
        ax.plot(xy[:, 0], xy[:, 1], color='tab:blue', linewidth=2, label='analytical model')
        for n, c in enumerate(comparisons):
            qx, qy = c.get(p, 'x'), c.get(p, 'y')
            if qx is None or qy is None:
                continue
            ok = qx.valid & qy.valid
            ax.plot(qx.reference[ok], qy.reference[ok], linestyle='none',
                    marker=_REF_MARKERS[n % 4], color=_REF_COLOURS[n % 4], markersize=3,
                    markerfacecolor='none', label=_label(c))
        ax.set_title(f'Joint {p}')
        _plane(ax)
        ax.legend(loc='best', fontsize=8)
    fig.suptitle('Compared trajectories (Figure 13)')
    return _save(fig, path)


def _compared_joints(comparisons: Sequence[Comparison], quantities: Sequence[str]
                     ) -> tuple[str, ...]:
    return tuple(p for p in COMPARED_JOINTS
                 if any(c.get(p, q) is not None for c in comparisons for q in quantities))


def _model_curve(sweep: Sweep, geometry: Geometry, joint: str, quantity: str,
                 comparison: Comparison) -> np.ndarray:
    sol = sweep.solution
    if quantity == 'a':
        return np.asarray(np.hypot(*sol.acceleration[joint].T))
    if comparison.velocity_mode.get(joint) == 'tangent':
        sign = comparison.velocity_sign.get(joint, 1.0)
        return sign * compare.tangential_velocity_mm_s(geometry, sol, joint)
    return np.asarray(np.hypot(*sol.velocity[joint].T))


def plot_compared_quantity(sweep: Sweep, geometry: Geometry, comparisons: Sequence[Comparison],
                           quantity: str, path: Path) -> Path:
    """Figures 14 (quantity 'v') and 15 ('a'): B, H and F against time, with the deviations.

    The velocity is the one compared: the speed, or the velocity along the path tangent for a
    signed reference (see :func:`gear_kinematics.offline.compare.compare_reference`).
    """
    plt = _pyplot()
    joints = _compared_joints(comparisons, (quantity,))
    fig, axes = plt.subplots(2, len(joints), figsize=(5.0 * len(joints), 6.5), squeeze=False,
                             sharex=True, gridspec_kw={'height_ratios': (3, 1)},
                             layout='constrained')
    unit = compare.UNITS[quantity].replace('2', '^2')
    for col, p in enumerate(joints):
        top, bottom = axes[0, col], axes[1, col]
        drawn: set[tuple[str, float]] = set()
        for n, c in enumerate(comparisons):
            item = c.get(p, quantity)
            if item is None:
                continue
            key = (c.velocity_mode.get(p, 'speed'), c.velocity_sign.get(p, 1.0))
            if quantity == 'a':
                key = ('a', 1.0)
            if key not in drawn:
                label = 'analytical model' + (' (along the path tangent)'
                                              if key[0] == 'tangent' else '')
                top.plot(sweep.t_s, _model_curve(sweep, geometry, p, quantity, c),
                         color='tab:blue', linewidth=2, linestyle='-' if not drawn else '--',
                         label=label)
                drawn.add(key)
            ok = item.valid
            style = dict(linestyle='none', marker=_REF_MARKERS[n % 4],
                         color=_REF_COLOURS[n % 4], markersize=3, markerfacecolor='none')
            top.plot(item.t_s[ok], item.reference[ok], label=_label(c, quantity), **style)
            bottom.plot(item.t_s[ok], item.reference[ok] - item.analytical[ok], **style)
        top.set_title(f'Joint {p}')
        top.set_ylabel(f'{compare.LABELS[quantity]} [{unit}]')
        top.grid(True, alpha=0.3)
        top.legend(loc='best', fontsize=8)
        bottom.axhline(0.0, color='tab:blue', linewidth=1)
        bottom.set_xlabel('t [s]')
        bottom.set_ylabel(f'reference - model [{unit}]')
        bottom.grid(True, alpha=0.3)
    number = 14 if quantity == 'v' else 15
    fig.suptitle(f'Compared {compare.LABELS[quantity]} (Figure {number})')
    return _save(fig, path)


def plot_dyad_domain(report: DyadReport, path: str | os.PathLike[str]) -> None:
    """Draw the admissible (g, h) domain of the guiding dyad (Section 3.4, Eqs. 34-38).

    The boundaries are the stretch and fold dead centres (Eqs. 34, 35) and the gamma_min
    transmission-angle limits (Eqs. 36, 37); the analysed and the corrective pairs are marked.
    """
    plt = _pyplot()
    d_max, d_min, gamma = report.d2_max_mm, report.d2_min_mm, report.gamma_min_deg
    # From zero to past the stretch boundary, so all four boundaries of Eqs. 34-37 show.
    top = 1.15 * max(d_max, report.g_mm, report.h_mm, report.corrective_g_mm)
    g = np.linspace(1e-3, top, 800)
    gg, hh = np.meshgrid(g, g)
    c = math.cos(math.radians(gamma))
    fig, ax = plt.subplots(figsize=(7.0, 6.0), dpi=120)
    ax.contourf(gg, hh, admissible(gg, hh, d_max, d_min, gamma).astype(float),
                levels=[0.5, 1.5], colors=['#cfe8cf'])
    lines = [
        (gg + hh - d_max, 'tab:red', '-', f'stretch dead centre g + h = {d_max:.2f} mm'),
        (np.abs(gg - hh) - d_min, 'tab:purple', '-', f'fold dead centre |g - h| = {d_min:.2f} mm'),
        (gg ** 2 + hh ** 2 + 2 * gg * hh * c - d_max ** 2, 'tab:orange', '--',
         f'mu_H = 180 - {gamma:g} deg at max d2 (Eq. 36)'),
        (gg ** 2 + hh ** 2 - 2 * gg * hh * c - d_min ** 2, 'tab:blue', '--',
         f'mu_H = {gamma:g} deg at min d2 (Eq. 37)'),
    ]
    for field, colour, style, label in lines:
        ax.contour(gg, hh, field, levels=[0.0], colors=[colour], linestyles=[style])
        ax.plot([], [], color=colour, linestyle=style, label=label)
    ax.plot(report.g_mm, report.h_mm, 'ko', label=f'analysed pair ({report.g_mm:.2f}, '
            f'{report.h_mm:.2f}) mm')
    ax.plot(report.corrective_g_mm, report.corrective_h_mm, 'g*', markersize=12,
            label=f'corrective pair ({report.corrective_g_mm:.2f}, '
            f'{report.corrective_h_mm:.2f}) mm')
    ax.fill_between([], [], color='#cfe8cf', label='admissible (Eqs. 34-37)')
    ax.set_xlabel('g = GH [mm]')
    ax.set_ylabel('h = HI [mm]')
    ax.set_title(f'Guiding dyad design domain, gamma_min = {gamma:g} deg')
    ax.set_aspect('equal')
    ax.grid(True, alpha=0.3)
    ax.legend(loc='lower left', fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def write_figures(geometry: Geometry, out_dir: str | os.PathLike[str],
                  comparisons: Sequence[Comparison] = ()) -> Figures:
    """Write every figure into ``out_dir`` (created if needed) and return the paths.

    Parameters
    ----------
    geometry : Geometry
        The mechanism.
    out_dir : path
        Directory of the PNG files.
    comparisons : sequence of Comparison
        References compared with the model
        (:func:`gear_kinematics.offline.compare.compare_reference`);
        with any, Figures 13-15 are drawn too.
    """
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise PlotError(f'cannot create {out}: {exc.strerror or exc}') from None
    sweep = stroke_sweep(geometry, STATIONS)
    paths = [plot_trajectories(sweep, geometry, out / 'fig07_trajectories.png'),
             plot_skeleton(geometry, out / 'fig08_limiting_positions.png'),
             plot_interior_angle_h(sweep, geometry, out / 'fig09_interior_angle_H.png'),
             plot_alpha(sweep, out / 'fig11_input_angle_alpha.png')]
    domain = out / 'dyad_design_domain.png'
    try:
        plot_dyad_domain(analyse_dyad(geometry), domain)
    except OSError as exc:
        raise PlotError(f'cannot write {domain}: {exc.strerror or exc}') from None
    paths.append(domain)
    if comparisons:
        if _compared_joints(comparisons, ('x', 'y')):
            paths.append(plot_compared_trajectories(sweep, comparisons,
                                                    out / 'fig13_trajectories_compared.png'))
        for quantity, name in (('v', 'fig14_velocity_compared.png'),
                               ('a', 'fig15_acceleration_compared.png')):
            if _compared_joints(comparisons, (quantity,)):
                paths.append(plot_compared_quantity(sweep, geometry, comparisons, quantity,
                                                    out / name))
    return Figures(tuple(paths))


# --- Tolerance analysis (issue 13): tornado chart and histograms ------------------------------

def plot_tornado(bars: dict[str, float], path: Path, *, xlabel: str, title: str) -> Path:
    """A tornado chart: one horizontal bar per parameter, the largest magnitude on top.

    ``bars`` maps parameter name -> signed value (a sensitivity, or a sensitivity times the
    parameter's tolerance); zero bars are left out.
    """
    plt = _pyplot()
    items = sorted(((p, v) for p, v in bars.items() if v != 0.0), key=lambda kv: abs(kv[1]))
    fig, ax = plt.subplots(figsize=(7.0, 0.32 * max(len(items), 3) + 1.4), dpi=_DPI)
    names = [p for p, _ in items]
    values = [v for _, v in items]
    colours = ['tab:red' if v < 0.0 else 'tab:blue' for v in values]
    ax.barh(range(len(items)), values, color=colours)
    ax.set_yticks(range(len(items)), names, fontsize=8)
    ax.axvline(0.0, color='k', linewidth=0.8)
    ax.set_xlabel(xlabel)
    ax.set_title(title, fontsize=10)
    ax.grid(True, axis='x', alpha=0.3)
    return _save(fig, path)


def _limit_line(ax: Any, values: np.ndarray, x: float, colour: str, style: str, label: str,
                unit: str = 'deg') -> None:
    """A vertical limit line; one far off the data's range is named in the legend only."""
    if values.size:
        lo, hi = float(values.min()), float(values.max())
        span = max(hi - lo, 1e-9)
        if not lo - 3.0 * span <= x <= hi + 3.0 * span:
            distance = lo - x if x < lo else x - hi
            ax.plot([], [], color=colour, linestyle=style,
                    label=f'{label}: off scale, {distance:.3g} {unit} from the nearest sample')
            return
    ax.axvline(x, color=colour, linestyle=style, linewidth=1.5, label=label)


def _failures_note(samples: int, failures: int) -> str:
    return f'{samples} samples; {failures} that cannot assemble left out'


def plot_stretch_margin_histogram(margin_mm: np.ndarray, path: Path, *, nominal_mm: float,
                                  samples: int, failures: int) -> Path:
    """Histogram of the wheel-down stretch margin g + h - d2, with the dead-centre line at 0."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7.0, 4.2), dpi=_DPI)
    if margin_mm.size:
        ax.hist(margin_mm, bins=80, color='tab:blue', alpha=0.75)
    ax.axvline(0.0, color='tab:red', linewidth=1.5, label='stretch dead centre (margin 0)')
    ax.axvline(nominal_mm, color='k', linestyle='--', linewidth=1.0,
               label=f'nominal {nominal_mm:.2f} mm')
    ax.set_xlabel('stretch margin g + h - d2 at wheel-down [mm]')
    ax.set_ylabel('geometries')
    ax.set_title(f'Stretch margin under tolerances ({_failures_note(samples, failures)})',
                 fontsize=10)
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)
    return _save(fig, path)


def plot_mu_h_extremes_histogram(mu_max_deg: np.ndarray, mu_min_deg: np.ndarray, path: Path,
                                 *, gamma_min_deg: float, samples: int, failures: int) -> Path:
    """Histograms of the largest and smallest interior angle at H over each stroke.

    With the gamma_min band's limits (gamma_min, 180 - gamma_min) and the dead centres
    (0 and 180 deg).
    """
    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(10.0, 4.2), dpi=_DPI)
    for ax, values, label, limit, dead in (
            (axes[0], mu_min_deg, 'min mu_H over the stroke', gamma_min_deg, 0.0),
            (axes[1], mu_max_deg, 'max mu_H over the stroke', 180.0 - gamma_min_deg, 180.0)):
        if values.size:
            ax.hist(values, bins=80, color='tab:blue', alpha=0.75)
        _limit_line(ax, values, limit, 'tab:orange', '--', f'gamma_min limit {limit:g} deg')
        _limit_line(ax, values, dead, 'tab:red', '-', f'dead centre {dead:g} deg')
        ax.set_xlabel(f'{label} [deg]')
        ax.set_ylabel('geometries')
        ax.legend(fontsize=8)
        ax.grid(True, alpha=0.3)
    fig.suptitle(f'Interior angle at H under tolerances ({_failures_note(samples, failures)})',
                 fontsize=10)
    return _save(fig, path)
