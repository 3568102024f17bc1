"""The ``ate`` figures are fit for a paper: titled, gaps kept, one scale, readable, PNG + PDF.

The trajectories are the bundled bright_line recording's (simulated): its ground truth as
``convert`` writes it, and an estimate at the thermal frames' stamps, which skip the
flat-field corrections as every estimate of that sequence does.
"""

from __future__ import annotations

import itertools
from typing import TYPE_CHECKING, Any

import numpy as np
import pytest

from thermbench.cli import main as cli
from thermbench.convert import convert_bag
from thermbench.evaluation.plots import (
    FIGURES,
    GAP_FACTOR,
    figure_3d,
    figure_top_view,
    figure_xyz,
    with_gaps,
    write_figures,
)
from thermbench.evaluation.report import figure_title
from thermbench.evaluation.trajectory import AteResult, Trajectory, ate, read_tum

if TYPE_CHECKING:
    from pathlib import Path

    from matplotlib.figure import Figure

from test_cli_ate import PNG_MAGIC
from test_progress import BAG


@pytest.fixture(scope='module')
def sequence(tmp_path_factory: pytest.TempPathFactory) -> Path:
    seq = tmp_path_factory.mktemp('plots') / 'bright_line'
    convert_bag(BAG, seq)
    return seq


def _frame_stamps(seq: Path) -> np.ndarray:
    lines = (seq / 'rgb.txt').read_text().splitlines()
    return np.array([float(line.split()[0]) for line in lines if not line.startswith('#')])


def _estimate(seq: Path, gt: Trajectory, *, seed: int) -> Trajectory:
    """The ground truth at the frames' stamps, with 2 cm of noise per axis."""
    stamps = _frame_stamps(seq)
    stamps = stamps[(stamps >= gt.stamps_s[0]) & (stamps <= gt.stamps_s[-1])]
    at = np.clip(np.searchsorted(gt.stamps_s, stamps), 0, len(gt.stamps_s) - 1)
    noise = np.random.default_rng(seed).normal(0, 0.02, (len(stamps), 3))
    return Trajectory(gt.stamps_s[at], gt.xyz[at] + noise, gt.quat_xyzw[at], f'run_{seed + 1:02d}')


@pytest.fixture(scope='module')
def drawn(sequence: Path) -> tuple[Trajectory, list[AteResult]]:
    gt = read_tum(sequence / 'groundtruth.txt')
    results = [
        ate(groundtruth=gt, estimate=_estimate(sequence, gt, seed=i), align='se3') for i in range(3)
    ]
    return gt, results


def test_the_title_names_sequence_pipeline_and_alignment_in_every_figure(
    sequence: Path, drawn: tuple[Trajectory, list[AteResult]]
) -> None:
    gt, results = drawn
    title = figure_title('bright_line', 'demo: ORB-SLAM3 rgbd, 3 runs', results)
    assert title == 'bright_line | demo: ORB-SLAM3 rgbd, 3 runs | SE(3)-aligned'
    for name, make in FIGURES.items():
        fig = make(gt, results, None, title=title)
        heads = [' '.join(legend.get_title().get_text().split()) for legend in fig.legends]
        assert title in heads, name
    sim3 = ate(groundtruth=gt, estimate=_estimate(sequence, gt, seed=5), align='sim3', n_align=50)
    assert (
        figure_title('s', 'p', [sim3])
        == 's | p | Sim(3)-aligned (with scale) on the first 50 poses'
    )


def test_with_gaps_puts_a_nan_into_every_long_step_only() -> None:
    t, v = with_gaps(np.array([0.0, 1.0, 2.0, 3.0, 10.0, 11.0, 12.0]), np.arange(7.0))
    assert t.tolist() == [0.0, 1.0, 2.0, 3.0, 6.5, 10.0, 11.0, 12.0]
    assert np.isnan(v[4]) and np.isnan(v).sum() == 1
    steady = np.arange(5.0) * 0.1 + np.array([0, 0, 0.01, 0, 0])  # jitter is no gap
    assert not np.isnan(with_gaps(steady, np.zeros((5, 3)))[1]).any()


def test_lines_stop_at_the_flat_field_corrections_and_not_elsewhere(
    drawn: tuple[Trajectory, list[AteResult]],
) -> None:
    gt, results = drawn
    steps = np.diff(results[0].errors.stamps_s)
    gaps = int((steps > GAP_FACTOR * np.median(steps)).sum())
    assert gaps >= 1  # bright_line's thermal camera corrects its flat field mid-sequence
    for make in (figure_top_view, figure_xyz, figure_3d):
        fig = make(gt, results)
        lines = [line for ax in fig.axes for line in ax.get_lines() if len(line.get_xdata()) > 2]
        for line in lines:
            breaks = int(np.isnan(np.asarray(line.get_ydata(), dtype=float)).sum())
            if line.get_label() == 'ground truth':
                assert breaks == 0, make.__name__  # motion capture runs through the FFC
            else:
                assert breaks == gaps, (make.__name__, line.get_label())


def test_top_and_3d_views_have_one_scale_on_every_axis(
    drawn: tuple[Trajectory, list[AteResult]],
) -> None:
    gt, results = drawn
    top = figure_top_view(gt, results).axes[0]
    assert top.get_aspect() == 1.0
    ax: Any = figure_3d(gt, results).axes[0]
    spans = np.array([np.ptp(ax.get_xlim()), np.ptp(ax.get_ylim()), np.ptp(ax.get_zlim())])
    metres_per_box = spans / np.asarray(ax.get_box_aspect())
    assert metres_per_box == pytest.approx(np.full(3, metres_per_box[0]))
    # z (5 cm of motion) is shown at the scale of x (1.4 m), not stretched to fill the box.
    assert spans[2] < 0.5 * spans[0]


def _text_boxes(fig: Figure) -> list[tuple[str, Any]]:
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()  # type: ignore[attr-defined]
    boxes = []
    for ax in fig.axes:
        axes3 = [getattr(ax, f'{k}axis') for k in ('x', 'y', 'z') if hasattr(ax, f'{k}axis')]
        for axis in axes3:
            for tick in axis.get_major_ticks():
                label = tick.label1
                if label.get_visible() and label.get_text():
                    boxes.append((label.get_text(), label.get_window_extent(renderer)))
            boxes.append((axis.label.get_text(), axis.label.get_window_extent(renderer)))
    return boxes


def test_no_two_labels_of_the_3d_view_overlap_and_all_lie_inside_the_figure(
    drawn: tuple[Trajectory, list[AteResult]],
) -> None:
    gt, results = drawn
    fig = figure_3d(gt, results, title=figure_title('bright_line', 'demo', results))
    boxes = _text_boxes(fig)
    assert len(boxes) >= 9  # every axis named, and at least two ticks on x and y, one on z
    whole = fig.bbox
    for text, box in boxes:
        assert whole.x0 <= box.x0 and box.x1 <= whole.x1, text
        assert whole.y0 <= box.y0 and box.y1 <= whole.y1, text
    clashes = [(a, b) for (a, p), (b, q) in itertools.combinations(boxes, 2) if p.overlaps(q)]
    assert not clashes


def test_every_position_panel_has_at_least_three_ticks(
    drawn: tuple[Trajectory, list[AteResult]],
) -> None:
    gt, results = drawn
    fig = figure_xyz(gt, results)
    fig.canvas.draw()
    for ax in fig.axes:
        lo, hi = ax.get_ylim()
        shown = [v for v in ax.get_yticks() if lo <= v <= hi]
        assert len(shown) >= 3, ax.get_ylabel()


def test_figures_are_written_as_png_and_pdf_unless_one_is_asked_for(
    drawn: tuple[Trajectory, list[AteResult]], tmp_path: Path
) -> None:
    gt, results = drawn
    both = write_figures(tmp_path / 'both', gt, results[:1], title='t')
    assert [p.name for p in both] == [f'{n}.{f}' for f in ('png', 'pdf') for n in FIGURES]
    for path in both:
        assert path.read_bytes()[:4] == (PNG_MAGIC[:4] if path.suffix == '.png' else b'%PDF')
    pdf = write_figures(tmp_path / 'pdf', gt, results[:1], formats='pdf')
    assert sorted(p.suffix for p in (tmp_path / 'pdf').iterdir()) == ['.pdf'] * len(FIGURES)
    assert len(pdf) == len(FIGURES)


def test_ate_plot_writes_both_formats_and_plot_format_one(sequence: Path, tmp_path: Path) -> None:
    gt = read_tum(sequence / 'groundtruth.txt')
    est = tmp_path / 'est.txt'
    e = _estimate(sequence, gt, seed=0)
    np.savetxt(est, np.c_[e.stamps_s, e.xyz, e.quat_xyzw], fmt='%.9f')
    gt_file = str(sequence / 'groundtruth.txt')
    assert cli.main(['ate', gt_file, str(est), '--plot', str(tmp_path / 'a')]) == 0
    assert sorted(p.name for p in (tmp_path / 'a').iterdir()) == sorted(
        f'{n}.{f}' for f in ('png', 'pdf') for n in FIGURES
    )
    argv = ['ate', gt_file, str(est), '--plot', str(tmp_path / 'b'), '--plot-format', 'png']
    assert cli.main([*argv, '--title', 'my title']) == 0
    assert {p.suffix for p in (tmp_path / 'b').iterdir()} == {'.png'}
