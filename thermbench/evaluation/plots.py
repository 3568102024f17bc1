"""Paper-style figures of ``ate`` results: trajectories, positions and per-axis errors.

Each figure is one panel group about a paper column wide (3.5 in) with 8 pt text, so it
can go into a paper as written. Figures are ``matplotlib.figure.Figure`` objects drawn on
their own Agg canvas, without ``pyplot``: importing this module selects no backend (a
notebook keeps its own) and no figure is registered anywhere. Every style is passed
explicitly: nothing is read from or written to the user's home or matplotlib rc files
(unlike evo, whose settings file is written on first import).

Deliberately not here: computing errors (``thermbench.evaluation.trajectory``), and
interactive windows.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from matplotlib import rc_context
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.ticker import MaxNLocator

from thermbench.io.paths import write_atomic

if TYPE_CHECKING:
    from collections.abc import Sequence

    from thermbench.evaluation.trajectory import AteResult, Trajectory

Format = Literal['png', 'pdf']

COLUMN_IN = 3.5
_STYLE: dict[Any, Any] = {  # Any keys: matplotlib types them as a Literal of rc names
    'font.size': 8,
    'axes.titlesize': 8,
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


def _color(i: int) -> str:
    return _COLORS[i % len(_COLORS)]


def _labels(results: Sequence[AteResult], labels: Sequence[str] | None) -> list[str]:
    if labels:
        return [labels[i] if i < len(labels) else r.label for i, r in enumerate(results)]
    return [r.label for r in results]


def _t0(groundtruth: Trajectory) -> float:
    return float(groundtruth.stamps_s[0])


def _figure(
    width_in: float, height_in: float, *, layout: Literal['constrained'] | None = None
) -> Figure:
    """A figure on its own Agg canvas (created inside the style's ``rc_context``)."""
    fig = Figure(figsize=(width_in, height_in), layout=layout)
    FigureCanvasAgg(fig)
    return fig


def figure_top_view(
    groundtruth: Trajectory, results: Sequence[AteResult], labels: Sequence[str] | None = None
) -> Figure:
    """The x-y plane: ground truth and every aligned estimate, equal axis scales."""
    with rc_context(_STYLE):
        xy = groundtruth.xyz[:, :2]
        span = np.maximum(np.ptp(xy, axis=0), 1e-3)
        # The figure's shape follows the trajectory's, so equal axes waste no space.
        height = float(np.clip(COLUMN_IN * span[1] / span[0] + 0.9, 1.8, 4.0))
        fig = _figure(COLUMN_IN, height, layout='constrained')
        ax = fig.subplots()
        ax.plot(groundtruth.xyz[:, 0], groundtruth.xyz[:, 1], color=_GT_COLOR, ls='--', lw=1.2,
                label='ground truth')  # fmt: skip
        for i, (r, name) in enumerate(zip(results, _labels(results, labels), strict=True)):
            ax.plot(r.errors.est_xyz[:, 0], r.errors.est_xyz[:, 1], color=_color(i), label=name)
        start = groundtruth.xyz[0]
        ax.plot(start[0], start[1], 'o', color=_GT_COLOR, ms=3, label='start')
        ax.set_xlabel('x [m]')
        ax.set_ylabel('y [m]')
        ax.set_aspect('equal', adjustable='datalim')
        ax.grid(True)
        fig.legend(loc='outside upper center', ncols=min(len(results) + 2, 5), frameon=False,
                   handlelength=1.5, columnspacing=1.0)  # fmt: skip
    return fig


def figure_3d(
    groundtruth: Trajectory, results: Sequence[AteResult], labels: Sequence[str] | None = None
) -> Figure:
    """A 3D view of ground truth and every aligned estimate."""
    with rc_context(_STYLE):
        fig = _figure(COLUMN_IN, 3.3)
        ax: Any = fig.add_axes(
            (0.0, 0.02, 0.86, 0.84), projection='3d'
        )  # Axes3D: mpl_toolkits has no type information
        gt = groundtruth.xyz
        ax.plot(
            gt[:, 0], gt[:, 1], gt[:, 2], color=_GT_COLOR, ls='--', lw=1.2, label='ground truth'
        )
        for i, (r, name) in enumerate(zip(results, _labels(results, labels), strict=True)):
            p = r.errors.est_xyz
            ax.plot(p[:, 0], p[:, 1], p[:, 2], color=_color(i), label=name)
        for axis, name in ((ax.xaxis, 'x'), (ax.yaxis, 'y'), (ax.zaxis, 'z')):
            axis.set_major_locator(MaxNLocator(4))
            axis.set_label_text(f'{name} [m]')
            axis.labelpad = 0
        ax.tick_params(pad=-2)
        # Near-equal scales, but no axis squashed below a third of the longest: a flat
        # trajectory should look flat without its height becoming unreadable.
        ranges = np.array([max(float(np.ptp(gt[:, k])), 1e-3) for k in range(3)])
        ax.set_box_aspect(tuple(np.maximum(ranges, ranges.max() / 3)))
        ax.view_init(elev=25, azim=-60)
        handles, names = ax.get_legend_handles_labels()
        fig.legend(handles, names, loc='upper center', ncols=min(len(names), 4), frameon=False,
                   handlelength=1.5, columnspacing=1.0)  # fmt: skip
    return fig


def figure_xyz(
    groundtruth: Trajectory, results: Sequence[AteResult], labels: Sequence[str] | None = None
) -> Figure:
    """x, y and z against time: ground truth and every aligned estimate."""
    t0 = _t0(groundtruth)
    with rc_context(_STYLE):
        fig = _figure(COLUMN_IN, 3.6, layout='constrained')
        axes = fig.subplots(3, 1, sharex=True)
        names = _labels(results, labels)
        for k, ax in enumerate(axes):
            ax.plot(groundtruth.stamps_s - t0, groundtruth.xyz[:, k], color=_GT_COLOR, ls='--',
                    lw=1.2, label='ground truth')  # fmt: skip
            for i, (r, name) in enumerate(zip(results, names, strict=True)):
                ax.plot(r.errors.stamps_s - t0, r.errors.est_xyz[:, k], color=_color(i), label=name)
            ax.set_ylabel(f'{_AXES[k]} [m]')
            ax.grid(True)
        axes[-1].set_xlabel('time [s]')
        handles, names = axes[0].get_legend_handles_labels()
        fig.legend(handles, names, loc='outside upper center', ncols=min(len(names), 4),
                   frameon=False, handlelength=1.5, columnspacing=1.0)  # fmt: skip
    return fig


def figure_axis_errors(
    groundtruth: Trajectory, results: Sequence[AteResult], labels: Sequence[str] | None = None
) -> Figure:
    """|e_x|, |e_y|, |e_z| against time, each estimate's mean error as a horizontal line.

    The estimates are named once, above the panels; each panel's legend gives the mean
    error (ME) of every estimate on that axis, in the estimate's colour.
    """
    t0 = _t0(groundtruth)
    with rc_context(_STYLE):
        fig = _figure(COLUMN_IN, 3.8, layout='constrained')
        axes = fig.subplots(3, 1, sharex=True)
        names = _labels(results, labels)
        for k, ax in enumerate(axes):
            top = 0.0
            mean_lines = []
            for i, r in enumerate(results):
                err = np.abs((r.errors.ex, r.errors.ey, r.errors.ez)[k])
                mean = float(err.mean())
                top = max(top, float(err.max()))
                ax.plot(r.errors.stamps_s - t0, err, color=_color(i), lw=0.7, alpha=0.9)
                mean_lines.append(
                    ax.axhline(mean, color=_color(i), ls='--', lw=1.1, label=f'ME {_metres(mean)}')
                )
            ax.set_ylabel(f'|e$_{_AXES[k]}$| [m]')
            ax.set_ylim(0, top * 1.45 if top > 0 else 1.0)  # room for the legend
            ax.yaxis.set_major_locator(MaxNLocator(4))
            ax.grid(True)
            ax.legend(handles=mean_lines, loc='upper right', frameon=False,
                      ncols=min(len(results), 3), handlelength=1.4, columnspacing=0.8,
                      borderaxespad=0.2)  # fmt: skip
        axes[-1].set_xlabel('time [s]')
        handles = [Line2D([], [], color=_color(i)) for i in range(len(results))]
        fig.legend(handles=handles, labels=names, loc='outside upper center',
                   ncols=min(len(results), 4), frameon=False, handlelength=1.5,
                   columnspacing=1.0)  # fmt: skip
    return fig


def _metres(value: float) -> str:
    return f'{value:.3f} m' if value < 0.1 else f'{value:.2f} m'


FIGURES = {
    'trajectory_top': figure_top_view,
    'trajectory_3d': figure_3d,
    'xyz': figure_xyz,
    'axis_errors': figure_axis_errors,
}


def figure_paths(out_dir: Path, fmt: Format = 'png') -> list[Path]:
    """Where ``write_figures`` writes, in its order."""
    return [Path(out_dir) / f'{name}.{fmt}' for name in FIGURES]


def write_figures(
    out_dir: Path,
    groundtruth: Trajectory,
    results: Sequence[AteResult],
    *,
    labels: Sequence[str] | None = None,
    fmt: Format = 'png',
) -> list[Path]:
    """Write every figure (``FIGURES``) into ``out_dir``; returns the paths.

    Each file is written under a temporary name and renamed, so a file with the final
    name is complete. Existing files are replaced: the caller decides about overwriting.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for (_, make), path in zip(FIGURES.items(), figure_paths(out_dir, fmt), strict=True):
        fig = make(groundtruth, results, labels)
        image = io.BytesIO()
        with rc_context(_STYLE):
            fig.savefig(image, format=fmt)
        write_atomic(path, image.getvalue())
        written.append(path)
    return written
