"""The loads along the stroke as a PNG: the actuator force and the reactions against s.

Drawn through the plotting helpers of :mod:`gear_kinematics.offline.figures` (which imports
matplotlib, inside its functions, with the Agg backend); the command is
:mod:`gear_kinematics.cli.loads`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from gear_kinematics.model.loads import LoadSolution
from gear_kinematics.model.topology import FIXED_JOINTS
from gear_kinematics.offline.figures import _pyplot, _save

_REACTION_COLOURS = {'A': 'tab:blue', 'C': 'tab:orange', 'G': 'tab:green'}


def loads_figure(solution: LoadSolution, *, rated_force_N: float | None = None) -> Any:
    """F(s) above, |R_A|, |R_C| and |R_G| against s below; the rated force drawn if given.

    Returns the open matplotlib Figure (the caller closes it).
    """
    plt = _pyplot()
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(7.5, 7.0), sharex=True,
                                      layout='constrained')
    s, force = solution.s_mm, solution.actuator_force_N
    top.plot(s, force, color='k', label='F (positive in compression)')
    if rated_force_N is not None:
        top.axhline(rated_force_N, color='tab:red', linestyle='--',
                    label=f'rated force {rated_force_N:g} N')
        if np.min(force) < 0.0:              # in tension too: the rating holds both ways
            top.axhline(-rated_force_N, color='tab:red', linestyle='--')
    top.axhline(0.0, color='0.6', linewidth=0.8)
    top.set_ylabel('actuator force F [N]')
    top.set_title('Actuator force along the stroke')
    top.legend(loc='best', fontsize=8)
    top.grid(True, alpha=0.3)
    for joint in FIXED_JOINTS:
        r = solution.reaction_N[joint]
        magnitude = np.hypot(r[:, 0], r[:, 1])
        # The peak in the legend: a reaction far smaller than the others hugs the axis.
        bottom.plot(s, magnitude, color=_REACTION_COLOURS[joint],
                    label=f'|R_{joint}| (peak {np.max(magnitude):.4g} N)')
    bottom.set_xlabel('actuator length s [mm]')
    bottom.set_ylabel('reaction magnitude [N]')
    bottom.set_title('Reactions of the ground at the fixed joints A, C and G')
    bottom.legend(loc='best', fontsize=8)
    bottom.grid(True, alpha=0.3)
    return fig


def plot_loads(solution: LoadSolution, path: Path, *, rated_force_N: float | None = None
               ) -> Path:
    """Write :func:`loads_figure` to ``path``; PlotError if it cannot be written."""
    return _save(loads_figure(solution, rated_force_N=rated_force_N), path)
