"""The paper's depth table on the recorded (held-out) sequences: each variant, trained small.

Usage:
    python benchmarks/depth_table.py --work /tmp/depth_table --steps 150

Converts examples/data/{bright_line,dark_circle,uav_corridor}.bag (simulated with seed 0)
with --keep-raw --depth sensor, renders training sequences with seeds 100-105 (and 107
for validation) at the same sizes, trains every variant for --steps steps (checkpoints
are cached under --work/runs/<variant>/ and reused when they reached --steps), and
prints AbsRel, RMSE, a1, a2, a3 averaged over the three sequences, with the training
time of each variant. Two baselines need no learning: the mean training depth, and a
plane fit d = a + b u + c v to all training depth (the same map for every frame).

Time (measured on 2 shared cores at a load of 3-6, one torch thread per run): rendering
the training data takes about 4 min once. At 160x128 a step (batch 4, clips of 4 frames)
costs 1.5-3 s, so --steps 100 took 134-235 s of training per variant plus 1-3 min of
evaluation, about 40 min for the eight. At --size 80x64 a step is about four times
cheaper: --steps 400 took 178-362 s per variant, about 45 min for the eight.
--bundled adds the bundled ONNX models (scored through onnxruntime) and takes a minute.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from thermbench.convert import ConvertOptions, convert_bag
from thermbench.evaluation.depth import depth_metrics
from thermbench.train.config import config_from_dict
from thermbench.train.data import Sequence, load_sequence

ROOT = Path(__file__).resolve().parent.parent
TEST = ('bright_line', 'dark_circle', 'uav_corridor')
KEYS = ('abs_rel', 'rmse', 'a1', 'a2', 'a3')

# (label, model table)
VARIANTS: list[tuple[str, dict[str, Any]]] = [
    ('ResNet8+GRU', {'encoder': 'resnet8', 'recurrent': 'convgru'}),
    ('ResNet8+RC', {'encoder': 'resnet8', 'recurrent': 'reservoir'}),
    ('MobileNet+GRU', {'encoder': 'mobilenet', 'recurrent': 'convgru'}),
    ('MobileNet+RC', {'encoder': 'mobilenet', 'recurrent': 'reservoir'}),
    ('Eff-B0+GRU', {'encoder': 'efficientnet_b0', 'recurrent': 'convgru'}),
    ('Eff-B0+RC', {'encoder': 'efficientnet_b0', 'recurrent': 'reservoir'}),
    # T-RefNet ending in its equalisation stage (the bundled default's network).
    (
        'Eff-B0+RC eq',
        {'encoder': 'efficientnet_b0', 'recurrent': 'reservoir', 'trn_bins': 256},
    ),
    ('Eff-B0 noRB', {'encoder': 'efficientnet_b0', 'recurrent': 'none'}),
    ('Eff-B0+GRU noTRN', {'encoder': 'efficientnet_b0', 'recurrent': 'convgru', 'trn': False}),
]


def _slug(label: str) -> str:
    return label.lower().replace('+', '_').replace(' ', '_').replace('-', '')


def test_sequences(work: Path) -> list[Sequence]:
    """The simulated test sequences, converted once into ``work/test``."""
    seqs = []
    for name in TEST:
        out = work / 'test' / name
        if not (out / 'associations.txt').is_file():
            bag = ROOT / 'examples' / 'data' / f'{name}.bag'
            convert_bag(bag, out, ConvertOptions(keep_raw=True, depth='sensor'), force=True)
        seqs.append(load_sequence(out))
    return seqs


def _metrics(pred: np.ndarray[Any, Any], seq: Sequence) -> dict[str, float]:
    keep = (seq.depth_m > 0).any(axis=(1, 2))
    m = depth_metrics(pred=pred[keep], gt=seq.depth_m[keep], min_depth=0.1, max_depth=10.0)
    return {k: float(getattr(m, k)) for k in KEYS}


def baselines(
    train_seqs: list[Sequence], tests: list[Sequence]
) -> dict[str, list[dict[str, float]]]:
    """Mean training depth and the plane fit, scored on each test sequence."""
    depth = np.concatenate([s.depth_m for s in train_seqs])
    valid = (depth > 0) & (depth < 10.0)
    mean = float(depth[valid].mean())
    _, h, w = depth.shape
    vv, uu = np.mgrid[0:h, 0:w]
    a = np.stack([np.ones_like(uu), uu, vv], -1).reshape(-1, 3).astype(np.float64)
    counts = valid.sum(0).reshape(-1)
    sums = np.where(valid, depth, 0).sum(0).reshape(-1)
    # Least squares over every valid training pixel: weighted by its count.
    coef, *_ = np.linalg.lstsq(
        a * np.sqrt(counts)[:, None], sums / np.sqrt(np.maximum(counts, 1)), rcond=None
    )
    plane = (a @ coef).reshape(h, w).astype(np.float32)
    out: dict[str, list[dict[str, float]]] = {'Mean depth': [], 'Plane fit': []}
    for seq in tests:
        shape = seq.depth_m.shape
        out['Mean depth'].append(_metrics(np.full(shape, mean, np.float32), seq))
        out['Plane fit'].append(_metrics(np.broadcast_to(plane, shape).copy(), seq))
    return out


def train_variant(
    label: str,
    model: dict[str, Any],
    *,
    work: Path,
    steps: int,
    threads: int,
    size: tuple[int, int] = (160, 128),
) -> tuple[Path, float]:
    """Train (or reuse) one variant; returns its best checkpoint and training seconds."""
    import torch

    from thermbench.train.trainer import train

    sub = '' if size == (160, 128) else f'{size[0]}x{size[1]}'
    out = work / 'runs' / sub / _slug(label)
    last = out / 'last.pt'
    if last.exists():
        ckpt = torch.load(last, map_location='cpu', weights_only=False)
        if int(ckpt['step']) >= steps:
            return out / 'best.pt', float(ckpt['wall_s'])
    cfg = config_from_dict(
        {
            'model': {**model, 'width_px': size[0], 'height': size[1]},
            'data': {'simulate': {'dir': str(work / 'sim')}},
            'optim': {'steps': steps, 'batch': 4, 'clip_length': 4},
            'train': {
                'output': str(out),
                'threads': threads,
                'val_every': max(1, steps // 3),
                'log_every': max(1, steps // 10),
            },
        }
    )
    result = train(cfg, resume=True)
    return result.best, result.wall_s


def main(argv: list[str] | None = None) -> int:
    """Train what is missing, evaluate everything, print the table."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--work', type=Path, required=True, help='cache of data and checkpoints')
    parser.add_argument('--steps', type=int, default=150, help='training steps per variant')
    parser.add_argument('--threads', type=int, default=1, help='torch threads while training')
    parser.add_argument(
        '--size', default='160x128', help='model input WxH (frames are resized to it)'
    )
    parser.add_argument('--only', nargs='*', help='train and show only these labels')
    parser.add_argument(
        '--bundled', action='store_true', help='also score thermbench/data/models/*.onnx'
    )
    parser.add_argument('--json', type=Path, help='also write the numbers here')
    args = parser.parse_args(argv)

    from thermbench.train.trainer import evaluate, load_checkpoint, training_sequences

    w, h = (int(v) for v in args.size.split('x'))
    tests = test_sequences(args.work)
    cfg = config_from_dict({'data': {'simulate': {'dir': str(args.work / 'sim')}}})
    train_dirs, _ = training_sequences(cfg)
    rows: dict[str, list[dict[str, float]]] = baselines(
        [load_sequence(d) for d in train_dirs], tests
    )
    times: dict[str, float] = {}
    for label, model in VARIANTS:
        if args.only and label not in args.only:
            continue
        t0 = time.perf_counter()
        best, wall = train_variant(
            label, model, work=args.work, steps=args.steps, threads=args.threads, size=(w, h)
        )
        net, _ = load_checkpoint(best)
        per = evaluate(net, tests)
        rows[label] = [{k: float(getattr(per[s.name], k)) for k in KEYS} for s in tests]
        times[label] = wall
        print(
            f'{label}: {wall:.0f} s training, {time.perf_counter() - t0:.0f} s here',
            file=sys.stderr,
        )

    if args.bundled:
        from thermbench.train.card import predict_onnx

        for onnx_path in sorted((ROOT / 'thermbench' / 'data' / 'models').glob('*.onnx')):
            label = f'bundled {onnx_path.stem}'
            rows[label] = [_metrics(predict_onnx(onnx_path, s), s) for s in tests]

    print(
        f'Depth on the simulated sequences ({", ".join(TEST)}; mean of the three), '
        f'{args.steps} steps per variant at {w}x{h}\n'
    )
    print('| Model | AbsRel | RMSE | a1 | a2 | a3 | per sequence AbsRel | train s |')
    print('|---|---|---|---|---|---|---|---|')
    for label, per_seq in rows.items():
        mean = {k: float(np.mean([r[k] for r in per_seq])) for k in KEYS}
        each = ' / '.join(f'{r["abs_rel"]:.3f}' for r in per_seq)
        t = f'{times[label]:.0f}' if label in times else '-'
        print(
            f'| {label} | {mean["abs_rel"]:.3f} | {mean["rmse"]:.3f} | {mean["a1"]:.3f} | '
            f'{mean["a2"]:.3f} | {mean["a3"]:.3f} | {each} | {t} |'
        )
    if args.json:
        args.json.write_text(
            json.dumps({'steps': args.steps, 'rows': rows, 'train_s': times}, indent=2)
        )
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
