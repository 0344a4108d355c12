"""Figures, drawn headless with matplotlib (imported here only, so the core never needs it)."""

from __future__ import annotations

import math
import os

import numpy as np

from gear_kinematics.model.dyad import admissible, DyadReport


def plot_dyad_domain(report: DyadReport, path: str | os.PathLike[str]) -> None:
    """Draw the admissible (g, h) domain of the guiding dyad (Section 3.4, Eqs. 34-38).

    The boundaries are the stretch and fold dead centres (Eqs. 34, 35) and the gamma_min
    transmission-angle limits (Eqs. 36, 37); the analysed and the corrective pairs are marked.
    """
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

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
