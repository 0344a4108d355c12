"""`plot`: the figures of Sections 3.1-3.4 render to real, non-blank PNG files."""

from __future__ import annotations

from pathlib import Path
import subprocess
import sys
from typing import Any

import numpy as np
import pytest

import gear_kinematics as gk
from gear_kinematics.cli.main import main
from gear_kinematics.cli.plot import load_comparisons
from gear_kinematics.model.dyad import analyse_dyad
from gear_kinematics.model.sweep import stroke_sweep, Sweep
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
    """Layering: matplotlib is imported only when a figure is drawn."""
    code = ('import sys, gear_kinematics.cli.main, gear_kinematics.offline.compare, '
            'gear_kinematics.offline.figures, gear_kinematics.offline.analyze; '
            'gear_kinematics.cli.main.build_parser(); '
            'sys.exit("matplotlib" in sys.modules)')
    assert subprocess.run([sys.executable, '-c', code], check=False).returncode == 0


# --- readable figures --------------------------------------------------------------------------

SUFFIX = {'x': 'x_mm', 'y': 'y_mm', 'v': 'v_mm_s', 'a': 'a_mm_s2'}   # the CSV's columns


def write_reference_csv(table: ReferenceTable, path: Path) -> Path:
    """A reference CSV of the columns of ``table`` (empty cells where a value is missing)."""
    names = [f'{p}_{SUFFIX[q]}' for p, q in table.series]
    rows = [','.join(['t_s', *names])]
    for i, t in enumerate(table.t_s):
        cells = [repr(float(t))] + ['' if not s.valid[i] else repr(float(s.values[i]))
                                    for s in table.series.values()]
        rows.append(','.join(cells))
    path.write_text('\n'.join(rows) + '\n')
    return path


@pytest.fixture(scope='module')
def sources(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    """A GIM-like reference CSV and an exact recording of the node (MCAP), on disk."""
    from test_analyze import node_messages, stroke, write_mcap
    folder = tmp_path_factory.mktemp('sources')
    csv = write_reference_csv(gim_like_reference(), folder / 'gim_like.csv')
    mcap = write_mcap(folder / 'node_run.mcap', node_messages(stroke(10.0), extras=False))
    return {'csv': str(csv), 'mcap': str(mcap)}


@pytest.fixture(scope='module')
def sweep() -> Sweep:
    return stroke_sweep(GEOMETRY, figures.STATIONS)


def _closed(fig: Any) -> Any:
    """Draw ``fig`` (layout done, legends placed) and release it from pyplot."""
    import matplotlib.pyplot as plt
    fig.draw_without_rendering()
    plt.close(fig)
    return fig


@pytest.mark.parametrize(('reference', 'bag', 'kinds', 'name'), [
    ('csv', None, ['reference'], 'reference \N{MINUS SIGN} model'),
    ('mcap', None, ['recording'], 'recording \N{MINUS SIGN} model'),
    (None, 'mcap', ['recording'], 'recording \N{MINUS SIGN} model'),
    ('csv', 'mcap', ['reference', 'recording'], 'reference or recording\n\N{MINUS SIGN} model'),
])
def test_deviation_axes_say_what_was_compared(sources: dict[str, str], sweep: Sweep,
                                              reference: str | None, bag: str | None,
                                              kinds: list[str], name: str) -> None:
    """Figures 14-15: 'recording - model' for a recording, 'reference - model' for a CSV.

    The kind comes from the command's own reading of --reference and --bag.
    """
    comparisons, found = load_comparisons(GEOMETRY, reference and sources[reference],
                                          bag and sources[bag])
    assert found == kinds
    for quantity, unit in (('v', 'mm/s'), ('a', 'mm/s^2')):
        fig = _closed(figures.compared_quantity_figure(sweep, GEOMETRY, comparisons, quantity,
                                                       found))
        bottoms = fig.axes[3:6]
        assert [ax.get_ylabel() for ax in bottoms] == [f'{name} [{unit}]'] * 3


def test_kinds_default_to_reference_and_must_match() -> None:
    """Without kinds every comparison is a reference; a wrong count or name is an error."""
    comparison = compare.compare_reference(GEOMETRY, gim_like_reference())
    assert figures.deviation_label([], 'mm') == 'reference \N{MINUS SIGN} model [mm]'
    for bad in (['recording', 'recording'], ['csv']):
        with pytest.raises(ValueError, match='kinds'):
            figures.compared_trajectories_figure(stroke_sweep(GEOMETRY, 20), [comparison], bad)


def _model_over_samples(ax: Any) -> None:
    samples = [line for line in ax.lines if line.get_linestyle() == 'None' and
               len(line.get_xdata())]
    model = [line for line in ax.lines if line.get_linestyle() != 'None' and
             len(line.get_xdata())]
    assert samples and model
    assert min(line.get_zorder() for line in model) > max(s.get_zorder() for s in samples)


def test_the_model_line_is_drawn_over_the_samples(sources: dict[str, str],
                                                  sweep: Sweep) -> None:
    """Figures 13-15: every model curve (and zero line) has a higher zorder than the samples.

    A dense recording (800 instants) draws about 100 markers; its deviations draw them all.
    """
    comparisons, kinds = load_comparisons(GEOMETRY, sources['csv'], sources['mcap'])
    trajectories = _closed(figures.compared_trajectories_figure(sweep, comparisons, kinds))
    velocity = _closed(figures.compared_quantity_figure(sweep, GEOMETRY, comparisons, 'v',
                                                        kinds))
    for ax in [*trajectories.axes, *velocity.axes]:
        _model_over_samples(ax)
    recorded = [line for line in velocity.axes[0].lines if 'node_run' in line.get_label()]
    assert recorded[0].get_markevery() == 8 and '1 marker in 8 of 800' in recorded[0].get_label()
    deviations = [line for line in velocity.axes[3].lines if line.get_linestyle() == 'None']
    assert [line.get_markevery() for line in deviations] == [1, 1]


def _densified(xy: np.ndarray) -> np.ndarray:
    """Points of a polyline (display coordinates), 25 along each of its segments."""
    xy = xy[np.all(np.isfinite(xy), axis=1)]
    if len(xy) < 2:
        return xy
    steps = np.linspace(0.0, 1.0, 25)[None, :, None]
    return (xy[:-1, None] + steps * (xy[1:, None] - xy[:-1, None])).reshape(-1, 2)


def _display_points(ax: Any) -> np.ndarray:
    """Every drawn line and contour of ``ax`` in display coordinates, densified."""
    parts = [_densified(line.get_transform().transform(line.get_xydata()))
             for line in ax.lines if len(line.get_xdata())]
    parts += [_densified(c.get_transform().transform(path.vertices)) for c in ax.collections
              for path in c.get_paths() if len(path.vertices)]
    return np.vstack(parts)


def _model_figures(sweep: Sweep, comparisons: list[compare.Comparison], kinds: list[str]
                   ) -> dict[str, Any]:
    return {
        'fig07': figures.trajectories_figure(sweep, GEOMETRY),
        'fig08': figures.skeleton_figure(GEOMETRY),
        'fig09': figures.interior_angle_h_figure(sweep, GEOMETRY),
        'fig11': figures.alpha_figure(sweep),
        'domain': figures.dyad_domain_figure(analyse_dyad(GEOMETRY)),
        'fig13': figures.compared_trajectories_figure(sweep, comparisons, kinds),
        'fig14': figures.compared_quantity_figure(sweep, GEOMETRY, comparisons, 'v', kinds),
        'fig15': figures.compared_quantity_figure(sweep, GEOMETRY, comparisons, 'a', kinds),
    }


def test_no_legend_covers_data(sources: dict[str, str], sweep: Sweep) -> None:
    """In all eight figures no point of a curve, line or contour lies under a legend."""
    comparisons, kinds = load_comparisons(GEOMETRY, sources['csv'], sources['mcap'])
    for name, fig in _model_figures(sweep, comparisons, kinds).items():
        _closed(fig)
        legends = [*fig.legends, *(ax.get_legend() for ax in fig.axes if ax.get_legend())]
        assert legends, name
        for legend in legends:
            box = legend.get_window_extent()
            for ax in fig.axes:
                xy = _display_points(ax)
                inside = ((box.x0 <= xy[:, 0]) & (xy[:, 0] <= box.x1) &
                          (box.y0 <= xy[:, 1]) & (xy[:, 1] <= box.y1))
                assert not np.any(inside), (name, ax.get_title(), xy[inside][:3])


@pytest.mark.parametrize('name', ['fig07', 'fig08'])
def test_joint_names_are_clear_of_the_links_and_of_each_other(sweep: Sweep,
                                                              name: str) -> None:
    """Figures 7 and 8: no joint's name lies on a link (or path), a joint or another name.

    Figure 8's title is clear of the panel titles too.
    """
    build = {'fig07': lambda: figures.trajectories_figure(sweep, GEOMETRY),
             'fig08': lambda: figures.skeleton_figure(GEOMETRY)}[name]
    fig = _closed(build())
    for ax in fig.axes:
        boxes = [text.get_window_extent() for text in ax.texts]
        assert len(boxes) == 12                              # A, C, G and the nine joints
        drawn = [line for line in ax.lines if len(line.get_xdata()) > 1]
        for box in boxes:
            for line in drawn:
                pad = line.get_linewidth() * fig.dpi / 72.0 / 2.0
                xy = _densified(line.get_transform().transform(line.get_xydata()))
                inside = ((box.x0 - pad <= xy[:, 0]) & (xy[:, 0] <= box.x1 + pad) &
                          (box.y0 - pad <= xy[:, 1]) & (xy[:, 1] <= box.y1 + pad))
                assert not np.any(inside), (name, ax.get_title(), box)
        for i, a in enumerate(boxes):
            assert not any(a.overlaps(b) for b in boxes[i + 1:])
    for title in [text for text in fig.texts if text.get_text() == fig.get_suptitle()]:
        above = title.get_window_extent()
        for ax in fig.axes:
            panel = ax.title.get_window_extent()
            assert above.y0 - panel.y1 > 4.0                 # pixels of white between them
