"""Paper-style figures of ``ate`` results: trajectories, positions and per-axis errors.

Each figure is one panel group about a paper column wide (3.5 in) with 8 pt text, so it
can go into a paper as written, as PNG (300 dpi) and PDF (vector, editable text). A title
names what is shown: the sequence, the pipeline and the alignment (``report.figure_title``,
which a report's captions begin with too).
Trajectories keep their gaps: where the poses skip more than ``GAP_FACTOR`` times their
usual step (a flat-field correction, lost tracking), the line stops and starts again
instead of drawing a straight line across. The top and the 3D view have one scale on
every axis, so noise on a short axis looks as large as it is.

Figures are ``matplotlib.figure.Figure`` objects drawn on their own Agg canvas, without
``pyplot``: importing this module selects no backend (a notebook keeps its own) and no
figure is registered anywhere. Every style is passed explicitly: nothing is read from or
written to the user's home or matplotlib rc files (unlike evo, whose settings file is
written on first import).

Deliberately not here: computing errors (``thermbench.evaluation.trajectory``), the
words of titles and captions (``thermbench.evaluation.report``, one wording for both),
and interactive windows.
"""

from __future__ import annotations

import io
import textwrap
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from matplotlib import rc_context
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.ticker import FixedLocator, MaxNLocator

from thermbench.io.paths import write_atomic

if TYPE_CHECKING:
    from collections.abc import Sequence

    import numpy.typing as npt

    from thermbench.evaluation.trajectory import AteResult, Trajectory

Format = Literal['png', 'pdf']
FORMATS: tuple[Format, ...] = ('png', 'pdf')
"""What ``write_figures`` writes by default: each figure as PNG and as PDF."""

GAP_FACTOR = 3.0
"""A step between poses longer than this many times the median step is a gap."""

COLUMN_IN = 3.5
_STYLE: dict[Any, Any] = {  # Any keys: matplotlib types them as a Literal of rc names
    'font.size': 8,
    'axes.titlesize': 8,
    'figure.titlesize': 8,
    'axes.labelsize': 8,
    'legend.fontsize': 7,
    'xtick.labelsize': 7,
    'ytick.labelsize': 7,
    'lines.linewidth': 1.0,
    'axes.linewidth': 0.6,
    'grid.linewidth': 0.4,
    'grid.alpha': 0.5,
    'savefig.dpi': 300,
    'pdf.fonttype': 42,  # TrueType: editable text in the PDF, as journals ask
}
_GT_COLOR = 'black'
# Colour-blind safe (Okabe-Ito), distinct in gray print by lightness.
_COLORS = ('#0072B2', '#D55E00', '#009E73', '#CC79A7', '#E69F00', '#56B4E9', '#F0E442')
_AXES = ('x', 'y', 'z')
_VIEW = (30, -60)  # elevation and azimuth of the 3D view, degrees
_LEAST_SIDE = 0.35  # the 3D box's shortest side, as a share of its longest
_LABELPAD = (10, 6, 0)  # of x, y and z in the 3D view, points
_TITLE_CHARS = 62  # what fits a column at 8 pt; a longer title wraps


def _color(i: int) -> str:
    return _COLORS[i % len(_COLORS)]


def _labels(results: Sequence[AteResult], labels: Sequence[str] | None) -> list[str]:
    if labels:
        return [labels[i] if i < len(labels) else r.label for i, r in enumerate(results)]
    return [r.label for r in results]


def _t0(groundtruth: Trajectory) -> float:
    return float(groundtruth.stamps_s[0])


def with_gaps(
    stamps_s: npt.NDArray[np.float64], values: npt.NDArray[np.float64]
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Stamps and values with a NaN row inserted into every gap, so a line breaks there.

    Args:
        stamps_s: (N,) increasing stamps.
        values: (N,) or (N, K) values at those stamps.

    Returns:
        (M,) stamps and (M,) or (M, K) values, M = N + the number of gaps: a step longer
        than ``GAP_FACTOR`` times the median step gets a NaN row at its middle.
    """
    stamps_s = np.asarray(stamps_s, dtype=np.float64)
    values = np.asarray(values, dtype=np.float64)
    if stamps_s.size < 3:
        return stamps_s, values
    steps = np.diff(stamps_s)
    usual = float(np.median(steps))
    gaps = np.flatnonzero(steps > GAP_FACTOR * usual) if usual > 0 else np.array([], int)
    if gaps.size == 0:
        return stamps_s, values
    mid = stamps_s[gaps] + steps[gaps] / 2
    nan = np.full((gaps.size, *values.shape[1:]), np.nan)
    return np.insert(stamps_s, gaps + 1, mid), np.insert(values, gaps + 1, nan, axis=0)


def _gt_xyz(groundtruth: Trajectory) -> npt.NDArray[np.float64]:
    return with_gaps(groundtruth.stamps_s, groundtruth.xyz)[1]


def _est_xyz(result: AteResult) -> npt.NDArray[np.float64]:
    return with_gaps(result.errors.stamps_s, result.errors.est_xyz)[1]


def _figure(
    width_in: float, height_in: float, *, layout: Literal['constrained'] | None = None
) -> Figure:
    """A figure on its own Agg canvas (created inside the style's ``rc_context``)."""
    fig = Figure(figsize=(width_in, height_in), layout=layout)
    FigureCanvasAgg(fig)
    return fig


def _wrap(title: str) -> str:
    """The title in lines that fit a column, broken at its `` | `` where it can be."""
    lines: list[str] = []
    for part in title.split(' | '):
        if lines and len(lines[-1]) + 3 + len(part) <= _TITLE_CHARS:
            lines[-1] += f' | {part}'
        else:
            lines += textwrap.wrap(part, _TITLE_CHARS) or ['']
    return '\n'.join(lines)


def _legend(fig: Figure, handles: list[Any], labels: list[str], title: str, **where: Any) -> None:
    """The figure's legend above the panels, headed by the title (wrapped to the width).

    The title heads the legend rather than standing apart (``suptitle``), so that the
    constrained layout stacks the two instead of drawing one over the other.
    """
    fig.legend(handles, labels, title=_wrap(title) if title else None, alignment='center',
               ncols=_legend_columns(labels), frameon=False, handlelength=1.5,
               columnspacing=1.0, **where)  # fmt: skip


def _legend_columns(labels: Sequence[str]) -> int:
    """One row where the entries fit a column's width, else rows of three or four."""
    if sum(len(label) + 5 for label in labels) <= 64:
        return len(labels)
    return min(len(labels), 4 if len(labels) != 5 else 3)


def figure_top_view(
    groundtruth: Trajectory,
    results: Sequence[AteResult],
    labels: Sequence[str] | None = None,
    *,
    title: str = '',
) -> Figure:
    """The x-y plane: ground truth and every aligned estimate, equal axis scales."""
    with rc_context(_STYLE):
        xy = groundtruth.xyz[:, :2]
        span = np.maximum(np.ptp(xy, axis=0), 1e-3)
        # The figure's shape follows the trajectory's, so equal axes waste no space.
        height = float(np.clip(COLUMN_IN * span[1] / span[0] + 1.2, 2.0, 4.3))
        fig = _figure(COLUMN_IN, height, layout='constrained')
        ax = fig.subplots()
        gt = _gt_xyz(groundtruth)
        ax.plot(gt[:, 0], gt[:, 1], color=_GT_COLOR, ls='--', lw=1.2, label='ground truth')
        for i, (r, name) in enumerate(zip(results, _labels(results, labels), strict=True)):
            p = _est_xyz(r)
            ax.plot(p[:, 0], p[:, 1], color=_color(i), label=name)
        start = groundtruth.xyz[0]
        ax.plot(start[0], start[1], 'o', color=_GT_COLOR, ms=3, label='start')
        ax.set_xlabel('x [m]')
        ax.set_ylabel('y [m]')
        ax.set_aspect('equal', adjustable='datalim')
        for axis in (ax.xaxis, ax.yaxis):
            axis.set_major_locator(MaxNLocator(5, steps=[1, 2, 2.5, 5, 10]))
        ax.grid(True)
        handles, names = ax.get_legend_handles_labels()
        _legend(fig, handles, names, title, loc='outside upper center')
    return fig


def _cube_limits(
    points: npt.NDArray[np.float64], *, least: float = 0.25
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Axis limits (3, 2) and box sides (3,) with one scale on every axis.

    Each axis shows its data's span, but at least ``least`` of the longest span (the
    limits widen around the data's middle): a flat trajectory looks flat, and its height
    still has room for a tick or two.
    """
    lo, hi = np.nanmin(points, axis=0), np.nanmax(points, axis=0)
    span = np.maximum(hi - lo, 1e-3) * 1.06
    sides = np.maximum(span, span.max() * least)
    middle = (lo + hi) / 2
    return np.c_[middle - sides / 2, middle + sides / 2], sides


def figure_3d(
    groundtruth: Trajectory,
    results: Sequence[AteResult],
    labels: Sequence[str] | None = None,
    *,
    title: str = '',
) -> Figure:
    """A 3D view of ground truth and every aligned estimate, one scale on every axis."""
    gt = _gt_xyz(groundtruth)
    estimates = [_est_xyz(r) for r in results]
    limits, sides = _cube_limits(np.concatenate([gt, *estimates]), least=_LEAST_SIDE)
    # A flat trajectory makes a flat box: the figure is lower instead of empty below.
    tall = float(np.clip(sides[2] / sides[:2].max(), 0.25, 1.0))
    legend_in = 0.25 + 0.15 * (_wrap(title).count('\n') + 1 if title else 0)
    height = 2.2 + 1.2 * (tall - 0.25) / 0.75 + legend_in
    with rc_context(_STYLE):
        fig = _figure(COLUMN_IN, height)
        ax: Any = fig.add_axes(
            (-0.07, 0.0, 1.0, 1 - legend_in / height), projection='3d'
        )  # Axes3D: mpl_toolkits has no type information
        ax.plot(gt[:, 0], gt[:, 1], gt[:, 2], color=_GT_COLOR, ls='--', lw=1.2,
                label='ground truth')  # fmt: skip
        for i, (p, name) in enumerate(zip(estimates, _labels(results, labels), strict=True)):
            ax.plot(p[:, 0], p[:, 1], p[:, 2], color=_color(i), label=name)
        for k, (axis, name) in enumerate(((ax.xaxis, 'x'), (ax.yaxis, 'y'), (ax.zaxis, 'z'))):
            # Fewer ticks on a short side, so that no two labels run into each other; the
            # z axis has none in its lowest 30 %, where the y axis' labels end.
            ticks = int(np.clip(round(4 * sides[k] / sides.max()), 3 if k == 2 else 2, 4))
            values = MaxNLocator(ticks, steps=[1, 2, 2.5, 5, 10]).tick_values(*limits[k])
            lo, hi = limits[k]
            bottom = lo + (0.3 if k == 2 else 0.0) * (hi - lo)
            axis.set_major_locator(FixedLocator(values[(values >= bottom) & (values <= hi)]))
            axis.set_label_text(f'{name} [m]')
            axis.labelpad = _LABELPAD[k]
        ax.set_xlim(*limits[0])
        ax.set_ylim(*limits[1])
        ax.set_zlim(*limits[2])
        ax.tick_params(pad=-2)
        # The box leaves room around it for the tick and axis labels inside the figure.
        ax.set_box_aspect(tuple(sides), zoom=0.9)
        ax.view_init(elev=_VIEW[0], azim=_VIEW[1])
        handles, names = ax.get_legend_handles_labels()
        _legend(fig, handles, names, title, loc='upper center', bbox_to_anchor=(0.5, 1.0))
    return fig


def figure_xyz(
    groundtruth: Trajectory,
    results: Sequence[AteResult],
    labels: Sequence[str] | None = None,
    *,
    title: str = '',
) -> Figure:
    """x, y and z against time: ground truth and every aligned estimate."""
    t0 = _t0(groundtruth)
    with rc_context(_STYLE):
        fig = _figure(COLUMN_IN, 3.9, layout='constrained')
        axes = fig.subplots(3, 1, sharex=True)
        names = _labels(results, labels)
        gt_t, gt = with_gaps(groundtruth.stamps_s - t0, groundtruth.xyz)
        lines = [with_gaps(r.errors.stamps_s - t0, r.errors.est_xyz) for r in results]
        for k, ax in enumerate(axes):
            ax.plot(gt_t, gt[:, k], color=_GT_COLOR, ls='--', lw=1.2, label='ground truth')
            for i, ((t, p), name) in enumerate(zip(lines, names, strict=True)):
                ax.plot(t, p[:, k], color=_color(i), label=name)
            ax.set_ylabel(f'{_AXES[k]} [m]')
            ax.yaxis.set_major_locator(MaxNLocator(5, steps=[1, 2, 2.5, 5, 10], min_n_ticks=3))
            ax.grid(True)
        axes[-1].set_xlabel('time [s]')
        handles, names = axes[0].get_legend_handles_labels()
        _legend(fig, handles, names, title, loc='outside upper center')
    return fig


def figure_axis_errors(
    groundtruth: Trajectory,
    results: Sequence[AteResult],
    labels: Sequence[str] | None = None,
    *,
    title: str = '',
) -> Figure:
    """|e_x|, |e_y|, |e_z| against time, each estimate's mean error as a dashed line.

    The estimates are named once, above the panels, with what the dashed line is; each
    panel's legend gives the mean absolute error of every estimate on that axis, in the
    estimate's colour.
    """
    t0 = _t0(groundtruth)
    with rc_context(_STYLE):
        fig = _figure(COLUMN_IN, 4.1, layout='constrained')
        axes = fig.subplots(3, 1, sharex=True)
        names = _labels(results, labels)
        for k, ax in enumerate(axes):
            top = 0.0
            mean_lines = []
            for i, r in enumerate(results):
                err = np.abs((r.errors.ex, r.errors.ey, r.errors.ez)[k])
                mean = float(err.mean())
                top = max(top, float(err.max()))
                t, shown = with_gaps(r.errors.stamps_s - t0, err)
                ax.plot(t, shown, color=_color(i), lw=0.7, alpha=0.9)
                label = f'mean {_metres(mean)}'
                mean_lines.append(ax.axhline(mean, color=_color(i), ls='--', lw=1.1, label=label))
            ax.set_ylabel(f'|e$_{_AXES[k]}$| [m]')
            ax.set_ylim(0, top * 1.45 if top > 0 else 1.0)  # room for the legend
            ax.yaxis.set_major_locator(MaxNLocator(4, steps=[1, 2, 2.5, 5, 10]))
            ax.grid(True)
            ax.legend(handles=mean_lines, loc='upper right', frameon=False,
                      ncols=min(len(results), 3), handlelength=1.0, columnspacing=0.6,
                      borderaxespad=0.2)  # fmt: skip
        axes[-1].set_xlabel('time [s]')
        handles = [Line2D([], [], color=_color(i)) for i in range(len(results))]
        handles.append(Line2D([], [], color='0.35', ls='--', lw=1.1))
        _legend(fig, handles, [*names, 'mean absolute error'], title, loc='outside upper center')
    return fig


def _metres(value: float) -> str:
    return f'{value:.3f} m' if value < 0.1 else f'{value:.2f} m'


FIGURES = {
    'trajectory_top': figure_top_view,
    'trajectory_3d': figure_3d,
    'xyz': figure_xyz,
    'axis_errors': figure_axis_errors,
}


def figure_paths(out_dir: Path, formats: Format | Sequence[Format] = FORMATS) -> list[Path]:
    """Where ``write_figures`` writes, in its order: every figure in each format."""
    kinds = (formats,) if isinstance(formats, str) else tuple(formats)
    return [Path(out_dir) / f'{name}.{fmt}' for fmt in kinds for name in FIGURES]


def write_figures(
    out_dir: Path,
    groundtruth: Trajectory,
    results: Sequence[AteResult],
    *,
    labels: Sequence[str] | None = None,
    title: str = '',
    formats: Format | Sequence[Format] = FORMATS,
) -> list[Path]:
    """Write every figure (``FIGURES``) into ``out_dir``; returns the paths.

    Args:
        out_dir: The folder (made if missing).
        groundtruth: Drawn as a dashed black line.
        results: The aligned estimates, one colour each.
        labels: Their names in the legends; None: each result's label.
        title: Above every figure; ``report.figure_title`` makes one naming the sequence,
            the pipeline and the alignment. Empty: no title.
        formats: ``png``, ``pdf`` or both (default): each figure in each format.

    Returns:
        The paths written, as ``figure_paths`` lists them (PNGs first).

    Each file is written under a temporary name and renamed, so a file with the final
    name is complete. Existing files are replaced: the caller decides about overwriting.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    kinds = (formats,) if isinstance(formats, str) else tuple(formats)
    figures = {
        name: make(groundtruth, results, labels, title=title) for name, make in FIGURES.items()
    }
    written = []
    for fmt in kinds:
        for name, fig in figures.items():
            image = io.BytesIO()
            with rc_context(_STYLE):
                fig.savefig(image, format=fmt)
            path = out_dir / f'{name}.{fmt}'
            write_atomic(path, image.getvalue())
            written.append(path)
    return written
