"""``thermbench depth-eval PRED GT``: Eigen et al. depth metrics and temporal consistency.

Streams the maps (one pair in memory at a time); prints one table row with units and
optionally writes the metrics as JSON. Nothing heavy is imported to register the flags.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING, Any

from thermbench.cli.ate import check_writable, write_result
from thermbench.cli.flags import examples
from thermbench.errors import InputError
from thermbench.io.paths import refuse_existing

if TYPE_CHECKING:
    from thermbench.evaluation.depth import DepthMetrics, DepthPairs

EPILOG = """\
metrics (per image over pixels with min-depth < ground truth < max-depth, then the mean
over images; g ground truth, p prediction clipped to the range, median-scaled first
with --median-scaling):
  abs_rel   mean |g - p| / g                          (no unit)
  sq_rel    mean (g - p)^2 / g                        (m)
  rmse      sqrt(mean (g - p)^2)                      (m)
  rmse_log  sqrt(mean (ln g - ln p)^2)                (no unit)
  a1 a2 a3  share with max(p/g, g/p) < 1.25, 1.25^2, 1.25^3 (%; fractions in --json)
  temporal  flicker: for each pair of consecutive images (file-name order, which is time
            order for TUM names), the mean over pixels valid in both ground truths of
            |(p_t - p_t-1) - (g_t - g_t-1)|, then the mean over pairs (m). 0 when the
            prediction changes from frame to frame exactly as the true depth does; it
            grows with depth that jumps between frames while the scene does not. '-' for
            a single image.
  valid     mean share of pixels with valid ground truth (%)

""" + examples(
    'thermbench convert bag examples/data/dark_circle.bag dark_model --end 2 --depth model',
    'thermbench depth-eval dark_model dark_model --json depth.json',
    'thermbench depth-eval dark_model dark_model --median-scaling --plot figures --plot-format pdf',
)

COLUMNS = (
    # (header, unit, DepthMetrics field, scale, format)
    ('images', '', 'images', 1, 'd'),
    ('abs_rel', '', 'abs_rel', 1, '.4f'),
    ('sq_rel', 'm', 'sq_rel', 1, '.4f'),
    ('rmse', 'm', 'rmse', 1, '.4f'),
    ('rmse_log', '', 'rmse_log', 1, '.4f'),
    ('a1', '%', 'a1', 100, '.2f'),
    ('a2', '%', 'a2', 100, '.2f'),
    ('a3', '%', 'a3', 100, '.2f'),
    ('temporal', 'm', 'temporal', 1, '.4f'),
    ('valid', '%', 'valid_fraction', 100, '.1f'),
)
"""The printed table: one column per metric, its unit under its name."""


def register(sub: Any) -> None:
    """Add the ``depth-eval`` subcommand."""
    p: argparse.ArgumentParser = sub.add_parser(
        'depth-eval',
        help='depth error (AbsRel, RMSE, a1..a3, temporal) of predicted against true depth',
        description='PRED and GT are TUM sequence directories (depth/ for PRED, depth_gt/\n'
        'for GT: `convert bag --depth model` writes both), folders of 16-bit PNGs matched\n'
        'by file name, or .npy stacks in metres. Maps are read one pair at a time, so\n'
        'memory does not grow with the sequence.',
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        'pred', metavar='PRED', type=Path, help='predicted depth: sequence, PNG folder or .npy'
    )
    p.add_argument(
        'gt', metavar='GT', type=Path, help='ground-truth depth: sequence, PNG folder or .npy'
    )
    p.add_argument(
        '--factor', type=float, default=5000.0, help='PNG units per metre (default %(default)s)'
    )
    p.add_argument(
        '--min-depth',
        type=float,
        default=1e-3,
        metavar='M',
        help='ground truth at or below this is invalid (metres, default 0.001)',
    )
    p.add_argument(
        '--max-depth',
        type=float,
        default=10.0,
        metavar='M',
        help='ground truth at or above this is invalid; predictions are clipped to it '
        '(metres, default 10)',
    )
    p.add_argument(
        '--median-scaling',
        action='store_true',
        help='scale each prediction by median(gt) / median(pred) first (scale-less models)',
    )
    p.add_argument(
        '--json', type=Path, metavar='FILE', help='also write the metrics and file names here'
    )
    p.add_argument(
        '--plot',
        type=Path,
        nargs='?',
        const=Path('depth_figures'),
        metavar='DIR',
        help='write depth_strip.png into DIR (default depth_figures/): thermal | prediction '
        '| ground truth | error for a few frames spread over the sequence',
    )
    p.add_argument(
        '--plot-format', dest='fmt', choices=('png', 'pdf'), default='png',
        help='figure file format (default png)',
    )  # fmt: skip
    p.add_argument(
        '--plot-frames', type=int, default=4, metavar='N',
        help='rows of the strip (default 4)',
    )  # fmt: skip
    p.add_argument('--force', action='store_true', help='replace existing output files')
    p.set_defaults(run=run)


def table(m: DepthMetrics) -> str:
    """The metrics as three lines: names, units, values (``-`` for no temporal pair)."""
    cells: list[tuple[str, str, str]] = []
    for head, unit, key, scale, fmt in COLUMNS:
        value = getattr(m, key)
        text = '-' if value is None else format(value * scale, fmt)
        cells.append((head, unit, text))
    widths = [max(len(c) for c in col) for col in cells]
    return '\n'.join(
        '  '.join(col[i].rjust(w) for col, w in zip(cells, widths, strict=True)).rstrip()
        for i in range(3)
    )


def run(args: argparse.Namespace) -> int:
    """Print the metrics as a table; optionally write them as JSON."""
    from thermbench.evaluation.depth import depth_pairs, evaluate_depth
    from thermbench.progress import progress

    outputs = [] if args.json is None else [args.json]
    if args.plot is not None:
        if args.plot_frames < 1:
            msg = f'--plot-frames must be at least 1, got {args.plot_frames}'
            raise InputError(msg)
        outputs.append(args.plot / f'depth_strip.{args.fmt}')
    refuse_existing(outputs, force=args.force)
    check_writable(outputs[:1] if args.json else [], folders=[args.plot] if args.plot else [])
    pairs = depth_pairs(args.pred, args.gt, factor=args.factor)
    with_truth: list[int] = []  # the strip shows images with ground truth only
    m = evaluate_depth(
        progress(pairs, total=len(pairs), desc='depth-eval'),
        min_depth=args.min_depth,
        max_depth=args.max_depth,
        median_scaling=args.median_scaling,
        on_image=lambda i, row: with_truth.append(i) if row is not None else None,
    )
    print(table(m))
    if args.json is not None:
        out = {'pred': str(args.pred), 'gt': str(args.gt), 'files': pairs.names, **asdict(m)}
        write_result(args.json, json.dumps(out, indent=2) + '\n')
    if args.plot is not None:
        print(f'wrote {_plot(args, pairs, m, with_truth)}')
    return 0


def _plot(
    args: argparse.Namespace, pairs: DepthPairs, m: DepthMetrics, with_truth: list[int]
) -> Path:
    """The strip of a few scored images spread over the sequence, scored as the metrics were."""
    from thermbench.evaluation.depth import DepthAccumulator
    from thermbench.evaluation.depthplot import StripFrame, read_thermal, spread, write_depth_strip

    scorer = DepthAccumulator(
        min_depth=args.min_depth, max_depth=args.max_depth, median_scaling=args.median_scaling
    )
    thermal = next((d / 'rgb' for d in (args.pred, args.gt) if (d / 'rgb').is_dir()), None)
    frames = []
    for k in spread(len(with_truth), args.plot_frames):
        i = with_truth[k]
        name = pairs.names[i]
        pred, gt = pairs.read(i)
        scored, valid = scorer.scaled(pred, gt)
        frames.append(
            StripFrame(_label(name, pairs.names[0]), read_thermal(thermal, name), scored, gt, valid)
        )
    same = args.pred == args.gt
    title = (
        f'{args.pred.name}: depth/ against depth_gt/' if same else f'{args.pred} against {args.gt}'
    )
    title += f'; AbsRel {m.abs_rel:.3f}, RMSE {m.rmse:.3f} m, {m.images} images'
    title += ', median-scaled' if args.median_scaling else ''
    try:
        return write_depth_strip(args.plot, frames, title=title, fmt=args.fmt)
    except OSError as err:
        msg = f'{args.plot}: cannot write the figure ({err.strerror or err}); free space or '
        msg += 'choose another --plot'
        raise InputError(msg) from None


def _label(name: str, first: str) -> str:
    """``t = 1.23 s`` into the sequence for TUM stamp names, else the name itself."""
    try:
        return f't = {float(Path(name).stem) - float(Path(first).stem):.2f} s'
    except ValueError:
        return name
