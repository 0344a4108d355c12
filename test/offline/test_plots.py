"""`plot`: the figures of Sections 3.1-3.4 render to real, non-blank PNG files."""

from __future__ import annotations

from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest

import gear_kinematics as gk
from gear_kinematics.cli.main import main
from gear_kinematics.model.dyad import analyse_dyad
from gear_kinematics.offline import compare, figures
from gear_kinematics.offline.figures import plot_dyad_domain
from gear_kinematics.offline.reference import ReferenceSeries, ReferenceTable

GEOMETRY = gk.load_geometry()
PNG_MAGIC = b'\x89PNG\r\n\x1a\n'
# Figures 7, 8, 9 and 11 and the Section 3.4 design domain, from the model alone.
MODEL_FIGURES = ('fig07_trajectories.png', 'fig08_limiting_positions.png',
                 'fig09_interior_angle_H.png', 'fig11_input_angle_alpha.png',
                 'dyad_design_domain.png')
# Figures 13-15, with a reference.
COMPARED_FIGURES = ('fig13_trajectories_compared.png', 'fig14_velocity_compared.png',
                    'fig15_acceleration_compared.png')


def gim_like_reference() -> ReferenceTable:
    """Build the model at GIM's 121 instants (Table 2), with a bias and GIM's velocity lag."""
    t_s = np.linspace(0.0, 8.0, 121)
    sol = gk.solve(GEOMETRY, GEOMETRY.s_at(t_s), GEOMETRY.rate_mm_s, 0.0)
    series = {}
    for p in ('B', 'H', 'F'):
        speed = np.linalg.norm(sol.velocity[p], axis=1)
        values = {'x': sol.position[p][:, 0] + 0.2, 'y': sol.position[p][:, 1],
                  'v': np.concatenate([[np.nan], speed[:-1]]),      # Section 2.3
                  'a': np.linalg.norm(sol.acceleration[p], axis=1) * 1.002}
        for q, v in values.items():
            series[(p, q)] = ReferenceSeries(v, np.isfinite(v))
    return ReferenceTable('gim_like.csv', t_s, series)


def assert_real_png(path: Path) -> None:
    """Check for a PNG that decodes, with drawn content: not blank, not one flat colour."""
    import matplotlib.image as mpimg

    assert path.is_file() and path.stat().st_size > 10_000
    assert path.read_bytes()[:8] == PNG_MAGIC
    image = mpimg.imread(path)
    assert image.ndim == 3 and image.shape[0] > 300 and image.shape[1] > 300
    rgb = image[..., :3]
    non_white = np.mean(np.any(rgb < 0.95, axis=-1))
    assert 0.02 < non_white < 0.9, non_white
    colours = np.unique((rgb * 255).astype(np.uint8).reshape(-1, 3), axis=0)
    assert len(colours) > 20


@pytest.fixture(scope='module')
def written(tmp_path_factory: pytest.TempPathFactory) -> figures.Figures:
    out = tmp_path_factory.mktemp('figs') / 'nested' / 'dir'     # created by write_figures
    comparison = compare.compare_reference(GEOMETRY, gim_like_reference())
    return figures.write_figures(GEOMETRY, out, [comparison])


def test_all_figures_written(written: figures.Figures) -> None:
    """Figures 7, 8, 9, 11, 13, 14, 15 and the design domain, in that order."""
    names = tuple(path.name for path in written.paths)
    assert names == MODEL_FIGURES + COMPARED_FIGURES


@pytest.mark.parametrize('name', MODEL_FIGURES + COMPARED_FIGURES)
def test_figure_is_a_real_png(written: figures.Figures, name: str) -> None:
    """Each file decodes and has drawn content (axes, curves, legend)."""
    (path,) = [p for p in written.paths if p.name == name]
    assert_real_png(path)


def test_cli_plot_prints_the_files(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """`plot --out DIR` without a reference: the model figures only, one path per line."""
    code = main(['plot', '--out', str(tmp_path)])
    out, err = capsys.readouterr()
    assert code == 0 and err == ''
    assert out.splitlines() == [str(tmp_path / name) for name in MODEL_FIGURES]


def test_cli_plot_bad_reference(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A missing reference is a one-line error with exit 2, before any figure is drawn."""
    code = main(['plot', '--out', str(tmp_path / 'figs'), '--reference',
                 str(tmp_path / 'none.csv')])
    out, err = capsys.readouterr()
    assert code == 2 and out == '' and len(err.splitlines()) == 1
    assert 'cannot read' in err and not (tmp_path / 'figs').exists()


def test_plot_dyad_domain_still_works(tmp_path: Path) -> None:
    """figures.plot_dyad_domain (Section 3.4, Eqs. 34-38), as `dyad --plot` draws it."""
    path = tmp_path / 'domain.png'
    plot_dyad_domain(analyse_dyad(GEOMETRY), path)
    assert_real_png(path)


def test_core_and_cli_do_not_import_matplotlib() -> None:
    """Layering (STYLE.md): matplotlib is imported only when a figure is drawn."""
    code = ('import sys, gear_kinematics.cli.main, gear_kinematics.offline.compare, '
            'gear_kinematics.offline.figures, gear_kinematics.offline.analyze; '
            'gear_kinematics.cli.main.build_parser(); '
            'sys.exit("matplotlib" in sys.modules)')
    assert subprocess.run([sys.executable, '-c', code], check=False).returncode == 0
