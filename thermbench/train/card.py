"""Bundle a trained checkpoint: the ONNX file and its model card, scored through onnxruntime.

``bundle`` exports the checkpoint, checks it against PyTorch over a rollout, times it in
onnxruntime (2 threads, the default CPU budget of the toolkit), scores it on test
sequences by running the ONNX file itself (state fed back, reset at each time gap) and
writes ``<name>.onnx`` and ``<name>.md`` side by side.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from thermbench.evaluation.depth import DepthMetrics, depth_metrics
from thermbench.train.data import HELDOUT_SEEDS, Sequence, load_sequence, minmax
from thermbench.train.export import (
    architecture,
    compare_rollout,
    export_onnx,
    measure_fps,
)
from thermbench.train.models import count_parameters
from thermbench.train.trainer import load_checkpoint


@dataclass
class Bundle:
    """What ``bundle`` measured.

    Attributes:
        onnx: The model file.
        card: The model card.
        fps: Frames per second in onnxruntime at the model's size, 2 threads.
        max_diff: Largest |ONNX - PyTorch| over the rollout check.
        metrics: Per test sequence.

    """

    onnx: Path
    card: Path
    fps: float
    max_diff: float
    metrics: dict[str, DepthMetrics]


def predict_onnx(onnx_path: Path, seq: Sequence, *, threads: int = 2) -> np.ndarray[Any, Any]:
    """(N, H, W) depth of the ONNX model over ``seq``, as thermbench's runner does it.

    Each frame is min-max normalised, resized to the model's input (area), and the
    inverse depth is resized back to the frame (bilinear); the state is fed back and
    reset at each time gap.
    """
    import cv2
    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.intra_op_num_threads = threads
    sess = ort.InferenceSession(str(onnx_path), opts, providers=['CPUExecutionProvider'])
    inputs = {i.name: i.shape for i in sess.get_inputs()}
    outputs = [o.name for o in sess.get_outputs()]
    model_size = (int(inputs['thermal'][3]), int(inputs['thermal'][2]))
    out = np.zeros(seq.depth_m.shape, dtype=np.float32)
    for a, b in seq.segments:
        feed = {n: np.zeros(s, np.float32) for n, s in inputs.items() if n != 'thermal'}
        for i in range(a, b):
            x = minmax(seq.raw[i])
            if seq.size != model_size:
                x = np.asarray(cv2.resize(x, model_size, interpolation=cv2.INTER_AREA), np.float32)
            feed['thermal'] = np.asarray(x, np.float32)[None, None]
            res = dict(zip(outputs, sess.run(outputs, feed), strict=True))
            depth = res['depth'][0, 0]
            if seq.size != model_size:
                inv = cv2.resize(1.0 / depth, seq.size, interpolation=cv2.INTER_LINEAR)
                depth = 1.0 / inv
            out[i] = depth
            for n in inputs:
                if n.startswith('state_in_'):
                    feed[n] = res['state_out_' + n.removeprefix('state_in_')]
    return out


_PART_NAMES = {
    'trn': 'T-RefNet',
    'encoder': 'the encoder',
    'recurrent': 'the recurrent block',
    'decoder': 'the decoder',
}


def _rendering(cfg: dict[str, Any], width: int, height: int) -> str:
    """How the run's ``[data.simulate]`` sequences were rendered, in words."""
    sim = cfg.get('data', {}).get('simulate') or {}
    text = f'at {width}x{height} thermal, 128x96 RGB-D at 15 Hz'
    text += f', {sim.get("duration_s", 10.0):g} s each'
    if hires := sim.get('hires_seeds'):
        text += (
            f' (seeds {", ".join(map(str, hires))} at twice that size, area-resized to '
            f'{width}x{height} as the runner resizes larger frames)'
        )
    if ffc := sim.get('ffc_intervals_s'):
        text += f', an FFC every {" / ".join(f"{v:g}" for v in ffc)} s (by seed)'
    return text


def _augmentation(cfg: dict[str, Any]) -> str:
    """The run's ``[data.augment]`` in words."""
    aug = cfg.get('data', {}).get('augment')
    if not aug:
        return 'none'
    parts = [
        f'gain (up to {aug.get("gain", 0):g}) and offset (up to {aug.get("offset", 0):g} of '
        'the range) drift over the clip',
        f'a spatial gradient (up to {aug.get("gradient", 0):g})',
        f'white noise (std up to {aug.get("noise", 0):g})',
    ]
    if aug.get('stripes'):
        parts.append(f'column and row fixed pattern (std up to {aug["stripes"]:g})')
    if aug.get('blur'):
        parts.append(f'Gaussian blur (sigma up to {aug["blur"]:g} px)')
    if aug.get('hflip'):
        parts.append('flips')
    return ', '.join(parts) + ", all as shares of the frame's range"


def bundle(
    checkpoint: Path, name: str, out_dir: Path, *, tests: list[Path], notes: str = ''
) -> Bundle:
    """Export ``checkpoint`` as ``out_dir/<name>.onnx`` and write ``<name>.md``."""
    model, ckpt = load_checkpoint(checkpoint)
    onnx_path = export_onnx(model, out_dir / f'{name}.onnx', config=ckpt.get('config'))
    c = model.config
    seqs = [load_sequence(t) for t in tests]
    if seqs and seqs[0].size == (c.width_px, c.height):
        frames = minmax(seqs[0].raw[:10])
    else:
        frames = np.random.default_rng(0).random((10, c.height, c.width_px)).astype(np.float32)
    diff = compare_rollout(model, onnx_path, frames)
    fps = measure_fps(onnx_path, threads=2, frames=50)
    metrics: dict[str, DepthMetrics] = {}
    for seq in seqs:
        pred = predict_onnx(onnx_path, seq)
        keep = (seq.depth_m > 0).any(axis=(1, 2))
        metrics[seq.name] = depth_metrics(
            pred=pred[keep], gt=seq.depth_m[keep], min_depth=c.min_depth, max_depth=c.max_depth
        )
    rb = count_parameters(model.rb) if model.rb is not None else 0
    rows = '\n'.join(
        f'| {k} | {m.abs_rel:.3f} | {m.rmse:.3f} | {m.a1:.3f} | {m.a2:.3f} | {m.a3:.3f} | '
        f'{m.temporal if m.temporal is not None else float("nan"):.3f} |'
        for k, m in metrics.items()
    )
    if metrics:
        mean = {
            k: float(np.mean([getattr(m, k) for m in metrics.values()]))
            for k in ('abs_rel', 'rmse', 'a1', 'a2', 'a3')
        }
        rows += (
            f'\n| **mean** | **{mean["abs_rel"]:.3f}** | {mean["rmse"]:.3f} | {mean["a1"]:.3f} '
            f'| {mean["a2"]:.3f} | {mean["a3"]:.3f} | |'
        )
    cfg = ckpt.get('config', {})
    train_seqs = [Path(p).name for p in ckpt.get('train_sequences', [])]
    val_seqs = [Path(p).name for p in ckpt.get('val_sequences', [])]
    optim = cfg.get('optim', {})
    refined = ', `refined` ([0, 1], the T-RefNet image)' if c.trn else ''
    trn = 'on' if c.trn else 'off'
    if c.trn and c.trn_bins:
        trn += (
            f' (ending in a differentiable equalisation: {c.trn_bins} bins, plateau '
            f'{c.trn_plateau}, gain at most {c.trn_max_gain})'
        )
    init = ckpt.get('init') or ''
    held = ' and '.join(_PART_NAMES[p] for p in cfg.get('train', {}).get('freeze') or ())
    how = f'fine-tuning; {held} held at them, `[train] freeze`' if held else 'fine-tuning'
    start = f'Started from the weights of `{init}` ({how}), then ' if init else ''
    card = f"""# {name}

{architecture(model)}.

- Encoder `{c.encoder}` (width {c.width}, depth {c.depth_mult}), recurrent block
  `{c.recurrent}` ({rb} parameters in the recurrent part), T-RefNet {trn},
  decoder width {c.decoder_width}; {count_parameters(model)} parameters in all,
  {onnx_path.stat().st_size / 1e6:.1f} MB.
- Input `thermal` float32 [1,1,{c.height},{c.width_px}]: the raw frame, min-max normalised
  per frame to [0, 1] (`thermbench.input = minmax`); frames of another size are resized to
  it. Outputs `depth` (metres, {c.min_depth}-{c.max_depth}){refined}
  and the recurrent state (`state_out_*`, fed back as `state_in_*`; zeros at a sequence start
  and after an FFC or a gap).

## Training

- Data: {len(train_seqs)} simulated sequences ({', '.join(train_seqs)}), rendered with
  `thermbench.sim` {_rendering(cfg, c.width_px, c.height)}, converted with
  `--keep-raw --depth sensor`; validation on {', '.join(val_seqs) or 'none'}. The test sequences
  (examples/data, seed 0) and the held-out seeds {HELDOUT_SEEDS.start}-{HELDOUT_SEEDS.stop - 1}
  were never trained or validated on.
- {start}{ckpt.get('step')} steps of AdamW (lr {optim.get('lr')}, batch {optim.get('batch')}
  clips of {optim.get('clip_length')} frames, truncated BPTT within a clip), loss 0.9 SIlog +
  0.4 SSIM + 0.1 ordering + 0.1 edge-aware smoothness; {float(ckpt.get('wall_s', 0)) / 60:.1f}
  min on one CPU core (shared with other jobs).
- Augmentation: {_augmentation(cfg)}.

## Metrics on the simulated sequences (examples/data, through onnxruntime)

| sequence | AbsRel | RMSE (m) | a1 | a2 | a3 | temporal (m) |
|---|---|---|---|---|---|---|
{rows}

## Speed and export check

- {fps:.0f} frames/s at {c.width_px}x{c.height} in onnxruntime 1.x (CPU, 2 threads, 50 frames
  after 10 of warm-up, state fed back).
- Largest |ONNX - PyTorch| over a 10-frame rollout with the state fed back: {diff:.1e}.
{notes}
"""
    card_path = out_dir / f'{name}.md'
    card_path.write_text(card)
    return Bundle(onnx_path, card_path, fps, diff, metrics)
