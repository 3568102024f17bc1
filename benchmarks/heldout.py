"""A depth model on simulated held-out seeds: AbsRel, RMSE, a1 per scenario and size.

    python benchmarks/heldout.py --work DIR [--model NAME_OR_PATH] [--seeds 5]
        [--sizes 320x256,640x512] [--duration 8]

Renders (once; cached under ``--work``) one simulated sequence per scenario, seed and
thermal size from ``HELDOUT_SEEDS`` (700-719, which no training or validation may use:
``thermbench.train`` refuses them), converted as training data is
(``--keep-raw --depth sensor``; colour and depth at half the thermal width, 4:3, 15 Hz),
then runs the ONNX model on each through onnxruntime as thermbench's runner does (min-max,
area-resize to the model's input, inverse depth resized back, state fed back and reset at
each gap) and scores it at the thermal size against the registered sensor depth.

Prints one row per scenario and size (the mean over the seeds, and the worst seed's
AbsRel), then per size the mean over the scenarios and the worst scenario. The model is a
bundled name, a path to an ``.onnx`` file, or nothing (the bundled default).

Deliberately not here: training, and real frames (``benchmarks/refine_real.py``).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from thermbench.depth.registry import resolve_model
from thermbench.evaluation.depth import depth_metrics
from thermbench.train.card import predict_onnx
from thermbench.train.data import HELDOUT_SEEDS, load_sequence, make_training_sequences

SCENARIOS = ('bright_line', 'dark_circle', 'uav_corridor')


def _size(text: str) -> tuple[int, int]:
    w, _, h = text.partition('x')
    return int(w), int(h)


def render(work: Path, size: tuple[int, int], seeds: list[int], duration_s: float) -> list[Path]:
    """The held-out sequences at ``size`` (rendered into ``work`` unless cached)."""
    w, h = size
    color = (w // 2, w // 2 * 3 // 4)
    return make_training_sequences(
        work / f'{w}x{h}_{duration_s:g}s',
        scenarios=list(SCENARIOS),
        seeds=seeds,
        duration_s=duration_s,
        thermal_size=size,
        color_size=color,
        check=False,
    )


def score(model: Path, seq_dir: Path) -> dict[str, float]:
    """AbsRel, RMSE and a1 of ``model`` over one sequence (frames with depth only)."""
    seq = load_sequence(seq_dir)
    pred = predict_onnx(model, seq)
    keep = (seq.depth_m > 0).any(axis=(1, 2))
    m = depth_metrics(pred=pred[keep], gt=seq.depth_m[keep], min_depth=0.1, max_depth=10.0)
    return {'abs_rel': m.abs_rel, 'rmse': m.rmse, 'a1': m.a1}


def main() -> int:
    """Render, score and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--work', type=Path, required=True, help='cache of rendered sequences')
    parser.add_argument('--model', default=None, help='bundled name or .onnx path')
    parser.add_argument('--seeds', type=int, default=len(HELDOUT_SEEDS), help='first N seeds')
    parser.add_argument('--sizes', default='320x256,640x512', help='thermal sizes, WxH,...')
    parser.add_argument('--duration', type=float, default=8.0, help='seconds per sequence')
    parser.add_argument('--render-only', action='store_true', help='render the cache, no model')
    args = parser.parse_args()
    seeds = list(HELDOUT_SEEDS)[: args.seeds]
    model = None if args.render_only else resolve_model(args.model)
    print(f'# model {model}; seeds {seeds[0]}-{seeds[-1]} ({len(seeds)}), {args.duration:g} s')
    print('| size | scenario | AbsRel | worst seed AbsRel | RMSE (m) | a1 |')
    print('|---|---|---|---|---|---|')
    summary: list[str] = []
    for text in args.sizes.split(','):
        t0 = time.perf_counter()
        dirs = render(args.work, _size(text), seeds, args.duration)
        print(
            f'# {text}: {len(dirs)} sequences ready in {time.perf_counter() - t0:.0f} s',
            file=sys.stderr,
            flush=True,
        )
        if model is None:
            continue
        per: dict[str, float] = {}
        for scenario in SCENARIOS:
            rows = [score(model, d) for d in dirs if d.name.startswith(scenario + '_')]
            mean = {k: float(np.mean([r[k] for r in rows])) for k in rows[0]}
            worst = max(r['abs_rel'] for r in rows)
            per[scenario] = mean['abs_rel']
            print(
                f'| {text} | {scenario} | {mean["abs_rel"]:.3f} | {worst:.3f} | '
                f'{mean["rmse"]:.3f} | {mean["a1"]:.3f} |',
                flush=True,
            )
        worst_name = max(per, key=lambda k: per[k])
        summary.append(
            f'| {text} | **mean** | **{np.mean(list(per.values())):.3f}** | '
            f'worst scenario {worst_name} {per[worst_name]:.3f} | | |'
        )
    for line in summary:
        print(line)
    return 0


if __name__ == '__main__':
    sys.exit(main())
