"""The paper's figures as PNG files (Sections 3.1-3.4): the one module that uses matplotlib.

Figures 7, 8, 9 and 11 come from the model alone, over the 500 stations of Table 2; with a
reference (a CSV export or a recording, see :mod:`gear_kinematics.offline.reference`) Figures
13-15 overlay it on the model for the joints B, H and F, with the deviations below; the design
domain of Section 3.4 is :func:`plot_dyad_domain`. Each ``*_figure`` function returns the
open matplotlib Figure (the caller closes it); :func:`write_figures` writes them all. Curves
of the model are drawn over the samples, legends off the data, names off the links.
matplotlib is imported inside the functions, with the Agg backend, so importing this module
(or any other) never needs it. The command is :mod:`gear_kinematics.cli.plot`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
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
#: What a compared series is: a reference solver's export (a CSV), or a recording of the node.
REFERENCE = 'reference'
RECORDING = 'recording'
_DPI = 120
_REF_MARKERS = ('o', 's', '^', 'D')
_REF_COLOURS = ('tab:orange', 'tab:green', 'tab:purple', 'tab:brown')
# The model is drawn over the samples, so that dense samples never hide it.
_SAMPLE_Z, _MODEL_Z = 2.0, 3.0
# A reference denser than this draws 1 marker in k, about _MARKERS of them (the deviation
# panels draw every sample).
_DENSE, _MARKERS = 200, 100
_MINUS = '\N{MINUS SIGN}'
_LABEL_OFFSET_PT = 10.0      # distance of a joint's name from the joint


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


def trajectories_figure(sweep: Sweep, geometry: Geometry) -> Any:
    """Figure 7: the paths of the nine mobile joints over the stroke, with the fixed joints."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7.5, 7.5), layout='constrained')
    cmap = plt.get_cmap('tab10')
    paths = []
    for i, p in enumerate(MOBILE_JOINTS):
        xy = sweep.solution.position[p]
        ax.plot(xy[:, 0], xy[:, 1], color=cmap(i), label=p)
        ax.plot(*xy[0], 'o', color=cmap(i), markersize=4)
        ax.plot(*xy[-1], 's', color=cmap(i), markersize=4)
        step = xy[::10]
        paths += list(zip(map(tuple, step[:-1]), map(tuple, step[1:]), strict=True))
    _fixed(ax, geometry)
    ax.plot([], [], 'ko', markersize=4, label='t = 0 (wheel down)')
    ax.plot([], [], 'ks', markersize=4, label=f't = {geometry.stroke_time_s:g} s (retracted)')
    ax.set_title('Trajectories of the mobile joints (Figure 7)')
    _plane(ax)
    ax.legend(loc='best', fontsize=8, ncol=2)
    # Names at wheel-down, each off the paths (every 10th station is close enough).
    fixed = zip(FIXED_JOINTS, (geometry.A_mm, geometry.C_mm, geometry.G_mm), strict=True)
    _label_joints(ax, {**dict(fixed), **{p: tuple(sweep.solution.position[p][0])
                                         for p in MOBILE_JOINTS}}, paths, bold=FIXED_JOINTS)
    return fig


def _plane(ax: Any, adjustable: str = 'datalim') -> None:
    ax.set_xlabel('x [mm]')
    ax.set_ylabel('y [mm]')
    ax.set_aspect('equal', adjustable=adjustable)
    ax.grid(True, alpha=0.3)


def _fixed(ax: Any, geometry: Geometry) -> None:
    """The fixed joints' markers (their names are placed by :func:`_label_joints`)."""
    for xy in (geometry.A_mm, geometry.C_mm, geometry.G_mm):
        ax.plot(*xy, marker='^', color='black', markersize=10, linestyle='none')
    ax.plot([], [], marker='^', color='black', linestyle='none', label='fixed joints A, C, G')


def _segment_distance_px(c: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """Distance from each point ``c`` (K, 2) to the nearest of ``segments`` (S, 2, 2)."""
    a, ab = segments[:, 0], segments[:, 1] - segments[:, 0]
    ap = c[:, None, :] - a[None]
    length2 = np.maximum(np.sum(ab * ab, axis=1), 1e-12)
    u = np.clip(np.sum(ap * ab[None], axis=2) / length2, 0.0, 1.0)
    nearest = a[None] + u[..., None] * ab[None]
    return np.asarray(np.min(np.hypot(*(c[:, None, :] - nearest).transpose(2, 0, 1)), axis=1))


_Point = tuple[float, ...]   # a point of the plane, mm


def _label_joints(ax: Any, points: Mapping[str, _Point],
                  segments: Sequence[tuple[_Point, _Point]],
                  bold: Sequence[str] = ()) -> None:
    """Name each joint at the free spot around it: away from the links, joints and names.

    The spot is chosen in display coordinates, after the layout, among 24 directions at
    :data:`_LABEL_OFFSET_PT`: the one farthest from every link, every joint, every name
    placed before and the edges of the axes.
    """
    fig = ax.figure
    fig.draw_without_rendering()                       # the final transData of the layout
    to_px = ax.transData.transform
    px = fig.dpi / 72.0
    segs = np.array([[to_px(p), to_px(q)] for p, q in segments], dtype=float).reshape(-1, 2, 2)
    joints = np.array([to_px(xy) for xy in points.values()], dtype=float)
    box = ax.get_window_extent()
    angles = np.radians(np.arange(0.0, 360.0, 15.0))
    ring = _LABEL_OFFSET_PT * px * np.column_stack([np.cos(angles), np.sin(angles)])
    placed: list[np.ndarray] = []
    for name, xy in points.items():
        c = to_px(xy) + ring * (1.25 if name in bold else 1.0)    # clear of a fixed joint's ^
        clearance = _segment_distance_px(c, segs) if segs.size else np.full(len(c), np.inf)
        others = np.vstack([joints, *placed]) if placed else joints
        gaps = np.hypot(*(c[:, None, :] - others[None]).transpose(2, 0, 1))
        clearance = np.minimum(clearance, np.min(gaps, axis=1))
        edge = np.min([c[:, 0] - box.x0, box.x1 - c[:, 0], c[:, 1] - box.y0,
                       box.y1 - c[:, 1]], axis=0)
        clearance = np.minimum(clearance, 2.0 * edge)
        k = int(np.argmax(clearance))
        placed.append(c[k][None])
        dx, dy = (c[k] - to_px(xy)) / px
        ax.annotate(name, xy, textcoords='offset points', xytext=(dx, dy), ha='center',
                    va='center', fontweight='bold' if name in bold else 'normal')


def skeleton_figure(geometry: Geometry) -> Any:
    """Figure 8: the skeleton at both limiting positions, t = 0 and t = T (Section 3.1).

    Each joint's name sits at the free spot around it, off the links (:func:`_label_joints`);
    the legend is below the panels, off the drawing.
    """
    plt = _pyplot()
    t_s = np.array([0.0, geometry.stroke_time_s])
    sol = solve(geometry, geometry.s_at(t_s), geometry.rate_mm_s, 0.0)
    alpha = unwrap_deg(sol.angle_deg['alpha'])
    fig, axes = plt.subplots(1, 2, figsize=(11.0, 8.0), sharex=True, sharey=True,
                             layout='constrained')
    fig.get_layout_engine().set(h_pad=0.08)           # room between the suptitle and titles
    titles = ('(a) extended, wheel down', '(b) fully retracted, wheel up')
    fixed = {'A': geometry.A_mm, 'C': geometry.C_mm, 'G': geometry.G_mm}
    drawn = []
    for k, (ax, title) in enumerate(zip(axes, titles, strict=True)):
        pts = {**fixed, **{p: tuple(sol.position[p][k]) for p in MOBILE_JOINTS}}
        segments = []
        for links, colour, width, label in (
                (links_of('actuator'), 'tab:red', 5.0, 'actuator AB'),
                (links_of('block'), 'tab:blue', 2.5, 'rigid block BC-CD-CI-JE-EF-KL'),
                (links_of('dyad'), 'tab:green', 2.5, 'guiding dyad GH-HI')):
            for a, b in links:
                ax.plot([pts[a][0], pts[b][0]], [pts[a][1], pts[b][1]], color=colour,
                        linewidth=width, solid_capstyle='round')
                segments.append((pts[a], pts[b]))
            ax.plot([], [], color=colour, linewidth=width, label=label)
        for p in MOBILE_JOINTS:
            ax.plot(*pts[p], 'o', color='white', markeredgecolor='black', markersize=6)
        _fixed(ax, geometry)
        ax.set_title(f'{title}\nAB = {sol.s_mm[k]:.2f} mm, alpha = {alpha[k]:.2f} deg')
        _plane(ax, adjustable='box')  # shared axes: both panels at one scale
        drawn.append((ax, pts, segments))
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc='outside lower center', ncol=len(labels), fontsize=8)
    fig.suptitle('Limiting configurations of the mechanism (Figure 8)')
    for ax, pts, segments in drawn:                   # after the layout is complete
        _label_joints(ax, pts, segments, bold=FIXED_JOINTS)
    return fig


def interior_angle_h_figure(sweep: Sweep, geometry: Geometry) -> Any:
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
    return fig


def alpha_figure(sweep: Sweep) -> Any:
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
    return fig


def _every(comparison: Comparison) -> int:
    """Draw 1 marker in this many: about :data:`_MARKERS` of a dense reference."""
    n = comparison.samples
    return math.ceil(n / _MARKERS) if n > _DENSE else 1


def _label(comparison: Comparison, kind: str, quantity: str = '') -> str:
    label = f'{kind} {Path(comparison.source).name}'
    k = comparison.velocity_offset.offset
    notes = [f'velocity offset {k}'] if k and quantity == 'v' else []
    every = _every(comparison)
    if every > 1:
        notes.append(f'1 marker in {every} of {comparison.samples}')
    return label + (f' ({", ".join(notes)})' if notes else '')


def _kinds(comparisons: Sequence[Comparison], kinds: Sequence[str] | None) -> tuple[str, ...]:
    chosen = tuple(kinds) if kinds is not None else (REFERENCE,) * len(comparisons)
    if len(chosen) != len(comparisons) or not set(chosen) <= {REFERENCE, RECORDING}:
        raise ValueError(f'kinds: one of {REFERENCE!r} or {RECORDING!r} per comparison, '
                         f'got {kinds!r} for {len(comparisons)}')
    return chosen


def deviation_label(kinds: Sequence[str], unit: str) -> str:
    """The deviation axis's name: 'recording - model', 'reference - model' or both kinds."""
    names = tuple(dict.fromkeys(kinds)) or (REFERENCE,)
    if len(names) == 1:
        return f'{names[0]} {_MINUS} model [{unit}]'
    return f'{" or ".join(names)}\n{_MINUS} model [{unit}]'     # two lines: the panel is low


def _samples(ax: Any, x: np.ndarray, y: np.ndarray, n: int, every: int = 1,
             label: str | None = None) -> None:
    """One reference's samples: small, hollow, translucent markers under the model's line."""
    ax.plot(x, y, linestyle='none', marker=_REF_MARKERS[n % 4], color=_REF_COLOURS[n % 4],
            markersize=3.5, markerfacecolor='none', markeredgewidth=0.8, alpha=0.7,
            markevery=every, zorder=_SAMPLE_Z, label=label)


def _figure_legend(fig: Any, axes: Any) -> None:
    """One legend for every panel, below them: never over a curve."""
    entries: dict[str, Any] = {}
    for ax in np.ravel(axes):
        for handle, label in zip(*ax.get_legend_handles_labels(), strict=True):
            entries.setdefault(label, handle)
    fig.legend(list(entries.values()), list(entries), loc='outside lower center',
               ncol=min(len(entries), 3), fontsize=8, markerscale=1.5)


def compared_trajectories_figure(sweep: Sweep, comparisons: Sequence[Comparison],
                                 kinds: Sequence[str] | None = None) -> Any:
    """Figure 13: the paths of B, H and F, model and references.

    ``kinds`` says of each comparison whether it is a :data:`REFERENCE` or a
    :data:`RECORDING` (default: every one a reference). The model's line is drawn over the
    samples.
    """
    plt = _pyplot()
    kind = _kinds(comparisons, kinds)
    joints = _compared_joints(comparisons, ('x', 'y'))
    fig, axes = plt.subplots(1, len(joints), figsize=(5.0 * len(joints), 5.4), squeeze=False,
                             layout='constrained')
    for ax, p in zip(axes[0], joints, strict=True):
        xy = sweep.solution.position[p]
        ax.plot(xy[:, 0], xy[:, 1], color='tab:blue', linewidth=1.5, zorder=_MODEL_Z,
                label='analytical model')
        for n, c in enumerate(comparisons):
            qx, qy = c.get(p, 'x'), c.get(p, 'y')
            if qx is None or qy is None:
                continue
            ok = qx.valid & qy.valid
            _samples(ax, qx.reference[ok], qy.reference[ok], n, _every(c), _label(c, kind[n]))
        ax.set_title(f'Joint {p}')
        _plane(ax)
    _figure_legend(fig, axes)
    fig.suptitle('Compared trajectories (Figure 13)')
    return fig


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


def compared_quantity_figure(sweep: Sweep, geometry: Geometry,
                             comparisons: Sequence[Comparison], quantity: str,
                             kinds: Sequence[str] | None = None) -> Any:
    """Figures 14 (quantity 'v') and 15 ('a'): B, H and F against time, with the deviations.

    The velocity is the one compared: the speed, or the velocity along the path tangent for a
    signed reference (see :func:`gear_kinematics.offline.compare.compare_reference`).
    ``kinds`` says of each comparison whether it is a :data:`REFERENCE` or a
    :data:`RECORDING` (default: every one a reference), which names the deviation axis. The
    model's line is drawn over the samples; the deviation panels draw every sample.
    """
    plt = _pyplot()
    kind = _kinds(comparisons, kinds)
    joints = _compared_joints(comparisons, (quantity,))
    fig, axes = plt.subplots(2, len(joints), figsize=(5.0 * len(joints), 7.0), squeeze=False,
                             sharex=True, gridspec_kw={'height_ratios': (3, 1)},
                             layout='constrained')
    unit = compare.UNITS[quantity].replace('2', '^2')
    used = [kind[n] for n, c in enumerate(comparisons)
            if any(c.get(p, quantity) is not None for p in joints)]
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
                         color='tab:blue', linewidth=1.5, zorder=_MODEL_Z,
                         linestyle='-' if not drawn else '--', label=label)
                drawn.add(key)
            ok = item.valid
            _samples(top, item.t_s[ok], item.reference[ok], n, _every(c),
                     _label(c, kind[n], quantity))
            _samples(bottom, item.t_s[ok], item.reference[ok] - item.analytical[ok], n)
        top.set_title(f'Joint {p}')
        top.set_ylabel(f'{compare.LABELS[quantity]} [{unit}]')
        top.grid(True, alpha=0.3)
        bottom.axhline(0.0, color='tab:blue', linewidth=1, zorder=_MODEL_Z)
        bottom.set_xlabel('t [s]')
        bottom.set_ylabel(deviation_label(used, unit))
        bottom.grid(True, alpha=0.3)
    _figure_legend(fig, axes)
    number = 14 if quantity == 'v' else 15
    fig.suptitle(f'Compared {compare.LABELS[quantity]} (Figure {number})')
    return fig


def plot_dyad_domain(report: DyadReport, path: str | os.PathLike[str]) -> Path:
    """Write :func:`dyad_domain_figure` to ``path`` (PNG)."""
    return _save(dyad_domain_figure(report), Path(path))


def dyad_domain_figure(report: DyadReport) -> Any:
    """The admissible (g, h) domain of the guiding dyad (Section 3.4, Eqs. 34-38).

    The boundaries are the stretch and fold dead centres (Eqs. 34, 35) and the gamma_min
    transmission-angle limits (Eqs. 36, 37); the analysed and the corrective pairs are marked.
    The legend is below the axes, off the boundaries.
    """
    plt = _pyplot()
    d_max, d_min, gamma = report.d2_max_mm, report.d2_min_mm, report.gamma_min_deg
    # From zero to past the stretch boundary, so all four boundaries of Eqs. 34-37 show.
    top = 1.15 * max(d_max, report.g_mm, report.h_mm, report.corrective_g_mm)
    g = np.linspace(1e-3, top, 800)
    gg, hh = np.meshgrid(g, g)
    c = math.cos(math.radians(gamma))
    fig, ax = plt.subplots(figsize=(7.0, 7.4), dpi=120, layout='constrained')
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
    fig.legend(loc='outside lower center', ncol=2, fontsize=8)     # off the boundaries
    return fig


def write_figures(geometry: Geometry, out_dir: str | os.PathLike[str],
                  comparisons: Sequence[Comparison] = (),
                  kinds: Sequence[str] | None = None) -> Figures:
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
    kinds : sequence of str, optional
        Of each comparison, :data:`REFERENCE` (a solver's export) or :data:`RECORDING` (a
        recording of the node): the deviation axes say which was compared. Default: every
        one a reference.
    """
    kinds = _kinds(comparisons, kinds)
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise PlotError(f'cannot create {out}: {exc.strerror or exc}') from None
    sweep = stroke_sweep(geometry, STATIONS)
    paths = [_save(trajectories_figure(sweep, geometry), out / 'fig07_trajectories.png'),
             _save(skeleton_figure(geometry), out / 'fig08_limiting_positions.png'),
             _save(interior_angle_h_figure(sweep, geometry), out / 'fig09_interior_angle_H.png'),
             _save(alpha_figure(sweep), out / 'fig11_input_angle_alpha.png'),
             plot_dyad_domain(analyse_dyad(geometry), out / 'dyad_design_domain.png')]
    if comparisons:
        if _compared_joints(comparisons, ('x', 'y')):
            paths.append(_save(compared_trajectories_figure(sweep, comparisons, kinds),
                               out / 'fig13_trajectories_compared.png'))
        for quantity, name in (('v', 'fig14_velocity_compared.png'),
                               ('a', 'fig15_acceleration_compared.png')):
            if _compared_joints(comparisons, (quantity,)):
                paths.append(_save(compared_quantity_figure(sweep, geometry, comparisons,
                                                            quantity, kinds), out / name))
    return Figures(tuple(paths))


# --- Tolerance analysis: tornado chart and histograms --------------------------------------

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
