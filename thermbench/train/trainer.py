"""Training and evaluation of a depth network (Algorithm 1 of the paper).

``train(config)`` samples clips of T consecutive frames, runs the network frame by frame
with the recurrent state carried within the clip (zeros at its start, as at a sequence
start or after an FFC at inference), sums the composite loss over the clip and
back-propagates through it (truncated BPTT). It writes ``last.pt`` every
``checkpoint_every`` steps, ``best.pt`` at the best validation AbsRel, and ``log.jsonl``;
it resumes from ``last.pt``.

``predict_sequence`` rolls a network over a whole sequence (state reset at each time
gap) and ``evaluate`` scores it with ``thermbench.evaluation.depth.depth_metrics``.
"""

from __future__ import annotations

import io
import json
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

import numpy as np
import torch

from thermbench.errors import InputError
from thermbench.evaluation.depth import DepthMetrics, depth_metrics
from thermbench.io.paths import write_atomic
from thermbench.train.config import ModelConfig, TrainConfig, check_output, expand_sequences
from thermbench.train.data import (
    ClipSampler,
    Sequence,
    load_sequence,
    make_training_sequences,
    minmax,
)
from thermbench.train.losses import depth_loss
from thermbench.train.models import DepthNet, build_model

if TYPE_CHECKING:
    import numpy.typing as npt


@dataclass
class TrainResult:
    """What a training run left behind.

    Attributes:
        output: The run directory.
        last: The last checkpoint.
        best: The checkpoint with the best validation AbsRel (``last`` without validation).
        steps: Steps done in all (including those before a resume).
        wall_s: Training time in all (including before a resume).
        val: The best checkpoint's mean validation metrics, if validated.
        history: One entry per step of this session (loss terms, validation).

    """

    output: Path
    last: Path
    best: Path
    steps: int
    wall_s: float
    val: dict[str, float] | None = None
    history: list[dict[str, Any]] = field(default_factory=list)


def training_sequences(config: TrainConfig) -> tuple[list[Path], list[Path]]:
    """The training and validation sequence directories (rendering simulated ones)."""
    train_dirs = expand_sequences(config, config.data.sequences)
    val_dirs = expand_sequences(config, config.data.val_sequences)
    sim = config.data.simulate
    if sim is not None:
        kwargs: dict[str, Any] = {
            'scenarios': list(sim.scenarios),
            'duration_s': sim.duration_s,
            'thermal_size': (config.model.width_px, config.model.height),
            'hires_seeds': sim.hires_seeds,
            'ffc_intervals_s': sim.ffc_intervals_s,
        }
        sim_dir = config.path(sim.dir)
        train_dirs += make_training_sequences(sim_dir, seeds=list(sim.seeds), **kwargs)
        if sim.val_seeds:
            val_dirs += make_training_sequences(sim_dir, seeds=list(sim.val_seeds), **kwargs)
    if not train_dirs:
        msg = 'no training data: set [data] sequences or [data.simulate]'
        raise InputError(msg)
    return train_dirs, val_dirs


def load_checkpoint(path: Path) -> tuple[DepthNet, dict[str, Any]]:
    """A network in eval mode and the checkpoint's dictionary.

    Raises:
        InputError: Not a thermbench training checkpoint.

    """
    try:
        ckpt: dict[str, Any] = torch.load(path, map_location='cpu', weights_only=False)
    except (OSError, RuntimeError, EOFError) as err:
        msg = f'{path}: cannot read the checkpoint: {err}'
        raise InputError(msg) from None
    if not isinstance(ckpt, dict) or 'model_config' not in ckpt:
        msg = f'{path}: not a thermbench training checkpoint'
        raise InputError(msg)
    model = build_model(ModelConfig.from_dict(ckpt['model_config']))
    model.load_state_dict(ckpt['model_state'])
    model.eval()
    return model, ckpt


def _init_from(model: DepthNet, path: Path) -> None:
    """Load the weights of checkpoint ``path`` into ``model`` (``[train] init``).

    Raises:
        InputError: Not a checkpoint, or one of a network with other parameters.

    """
    base, ckpt = load_checkpoint(path)
    ours, theirs = model.state_dict(), ckpt['model_state']
    differ = sorted(
        k
        for k in ours.keys() | theirs.keys()
        if k not in ours or k not in theirs or ours[k].shape != theirs[k].shape
    )
    if differ:
        msg = (
            f'[train] init {path}: its network ({base.config.name}) does not match [model] '
            f'({model.config.name}): {len(differ)} tensors differ, first {differ[0]!r}'
        )
        raise InputError(msg)
    model.load_state_dict(theirs)


@torch.no_grad()
def predict_sequence(model: DepthNet, seq: Sequence) -> npt.NDArray[np.float32]:
    """(N, H, W) depth for every frame, state reset at each time gap."""
    model.eval()
    cfg = model.config
    out = np.zeros(seq.depth_m.shape, dtype=np.float32)
    resize = seq.size != (cfg.width_px, cfg.height)
    for a, b in seq.segments:
        states = model.initial_state()
        for i in range(a, b):
            x = torch.from_numpy(minmax(seq.raw[i]))[None, None]
            if resize:
                x = torch.nn.functional.interpolate(x, size=(cfg.height, cfg.width_px), mode='area')
            res = model(x, *states)
            states = list(res[2 if cfg.trn else 1 :])
            depth = res[0]
            if resize:  # inverse depth, as thermbench's runner resizes it
                inv = torch.nn.functional.interpolate(
                    1.0 / depth, size=seq.depth_m.shape[1:], mode='bilinear', align_corners=False
                )
                depth = 1.0 / inv
            out[i] = depth[0, 0].numpy()
    return out


def evaluate(model: DepthNet, sequences: list[Sequence]) -> dict[str, DepthMetrics]:
    """depth_metrics per sequence (over frames with any ground truth)."""
    cfg = model.config
    result: dict[str, DepthMetrics] = {}
    for seq in sequences:
        pred = predict_sequence(model, seq)
        keep = (seq.depth_m > 0).any(axis=(1, 2))
        result[seq.name] = depth_metrics(
            pred=pred[keep],
            gt=seq.depth_m[keep],
            min_depth=cfg.min_depth,
            max_depth=cfg.max_depth,
        )
    return result


def mean_metrics(metrics: dict[str, DepthMetrics]) -> dict[str, float]:
    """The unweighted mean over sequences of AbsRel, RMSE and a1..a3."""
    keys = ('abs_rel', 'rmse', 'a1', 'a2', 'a3')
    return {k: float(np.mean([getattr(m, k) for m in metrics.values()])) for k in keys}


def _lr(step: int, config: TrainConfig) -> float:
    o = config.optim
    if step < o.warmup:
        return o.lr * (step + 1) / o.warmup
    frac = (step - o.warmup) / max(1, o.steps - o.warmup)
    return o.lr * (0.05 + 0.95 * 0.5 * (1 + math.cos(math.pi * min(1.0, frac))))


def _save(path: Path, payload: dict[str, Any]) -> None:
    # Serialised in memory first: a failing torch.save leaves neither a half checkpoint
    # nor a temporary file behind.
    buffer = io.BytesIO()
    torch.save(payload, buffer)
    write_atomic(path, buffer.getvalue())


def train(config: TrainConfig, *, resume: bool = False, log: TextIO | None = None) -> TrainResult:
    """Train the network ``config`` describes; see the module docstring.

    Args:
        config: The validated configuration.
        resume: Continue from ``<output>/last.pt`` when it exists.
        log: Where progress lines go (default stderr).

    Raises:
        InputError: Bad data paths, or an output directory with a run in it and no
            ``resume``.

    """
    log = log or sys.stderr
    torch.set_num_threads(config.train.threads)
    out = check_output(config)
    last, best = out / 'last.pt', out / 'best.pt'
    if last.exists() and not resume:
        msg = f'{out}: holds a run already; pass --resume to continue it or pick another output'
        raise InputError(msg)
    torch.manual_seed(config.train.seed)

    mc = config.model
    train_dirs, val_dirs = training_sequences(config)
    size = (mc.width_px, mc.height)
    train_seqs = [load_sequence(d, size=size) for d in train_dirs]
    val_seqs = [load_sequence(d, size=size) for d in val_dirs]
    sampler = ClipSampler(
        train_seqs,
        length=config.optim.clip_length,
        augment=config.data.augment,
        seed=config.train.seed,
    )
    model = build_model(mc)
    if config.train.init and not (resume and last.exists()):
        _init_from(model, config.path(config.train.init))
    model.freeze(config.train.freeze)
    params = [p for p in model.parameters() if p.requires_grad]
    optim = torch.optim.AdamW(params, lr=config.optim.lr, weight_decay=config.optim.weight_decay)
    step, wall, best_abs_rel = 0, 0.0, math.inf
    history: list[dict[str, Any]] = []
    best_val: dict[str, float] | None = None
    if resume and last.exists():
        _, ckpt = load_checkpoint(last)
        model.load_state_dict(ckpt['model_state'])
        optim.load_state_dict(ckpt['optim_state'])
        step, wall = int(ckpt['step']), float(ckpt['wall_s'])
        best_abs_rel = float(ckpt.get('best_abs_rel', math.inf))
        sampler.rng = np.random.default_rng(config.train.seed + step)
        print(f'resumed {last} at step {step}', file=log, flush=True)
    # Only now: bad data or a mismatched init leave no empty run directory behind.
    out.mkdir(parents=True, exist_ok=True)
    (out / 'config.json').write_text(json.dumps(config.to_dict(), indent=2, default=str))
    gen = torch.Generator().manual_seed(config.train.seed)

    def payload() -> dict[str, Any]:
        return {
            'model_config': mc.to_dict(),
            'model_state': model.state_dict(),
            'optim_state': optim.state_dict(),
            'step': step,
            'wall_s': wall,
            'best_abs_rel': best_abs_rel,
            'config': config.to_dict(),
            'init': config.train.init,
            'train_sequences': [str(d) for d in train_dirs],
            'val_sequences': [str(d) for d in val_dirs],
        }

    with (out / 'log.jsonl').open('a') as jlog:
        t_log = time.perf_counter()
        while step < config.optim.steps:
            t0 = time.perf_counter()
            model.train()
            thermal_np, depth_np = sampler.batch(config.optim.batch)
            thermal, depth = torch.from_numpy(thermal_np), torch.from_numpy(depth_np)
            for g in optim.param_groups:
                g['lr'] = _lr(step, config)
            states = model.initial_state(config.optim.batch)
            total = torch.zeros(())
            terms: dict[str, float] = {}
            for t in range(config.optim.clip_length):
                res = model(thermal[:, t], *states)
                pred = res[0]
                image = res[1] if mc.trn else thermal[:, t]
                states = list(res[2 if mc.trn else 1 :])
                loss, parts = depth_loss(
                    pred,
                    depth[:, t],
                    image,
                    config.loss,
                    max_depth=mc.max_depth,
                    generator=gen,
                )
                total = total + loss / config.optim.clip_length
                for k, v in parts.items():
                    terms[k] = terms.get(k, 0.0) + v / config.optim.clip_length
            optim.zero_grad(set_to_none=True)
            total.backward()  # type: ignore[no-untyped-call]
            torch.nn.utils.clip_grad_norm_(params, config.optim.grad_clip)
            optim.step()
            step += 1
            wall += time.perf_counter() - t0
            entry: dict[str, Any] = {'step': step, 'loss': float(total.detach()), **terms}
            if step % config.train.log_every == 0 or step == config.optim.steps:
                rate = config.train.log_every / max(1e-9, time.perf_counter() - t_log)
                t_log = time.perf_counter()
                print(
                    f'step {step}/{config.optim.steps} loss {entry["loss"]:.4f} '
                    + ' '.join(f'{k} {v:.4f}' for k, v in terms.items())
                    + f' ({rate:.2f} steps/s, {wall:.0f} s)',
                    file=log,
                    flush=True,
                )
            validate = val_seqs and (
                step % config.train.val_every == 0 or step == config.optim.steps
            )
            if validate:
                metrics = mean_metrics(evaluate(model, val_seqs))
                entry['val'] = metrics
                print(
                    f'  val AbsRel {metrics["abs_rel"]:.4f} RMSE {metrics["rmse"]:.3f} '
                    f'a1 {metrics["a1"]:.3f}',
                    file=log,
                    flush=True,
                )
                if metrics['abs_rel'] < best_abs_rel:
                    best_abs_rel = metrics['abs_rel']
                    _save(best, payload())
            jlog.write(json.dumps(entry) + '\n')
            history.append(entry)
            if step % config.train.checkpoint_every == 0 or step == config.optim.steps:
                _save(last, payload())
    if not best.exists():
        _save(best, payload())
    if val_seqs:
        best_model, _ = load_checkpoint(best)
        best_val = mean_metrics(evaluate(best_model, val_seqs))
        print(f'best val AbsRel {best_val["abs_rel"]:.4f}', file=log, flush=True)
    return TrainResult(out, last, best, step, wall, best_val, history)
