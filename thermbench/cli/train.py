"""``thermbench train CONFIG`` and ``thermbench export CHECKPOINT -o MODEL.onnx``.

Both need the optional ``train`` extra (torch). torch is imported only when one of them
runs, so every other command and ``--help`` work without it.
"""

from __future__ import annotations

import argparse
import importlib.util
from pathlib import Path
from typing import Any

from thermbench.cli.flags import examples
from thermbench.errors import InputError, ThermbenchError
from thermbench.io.paths import check_output_apart, refuse_existing

_TRAIN = ('thermbench train thermbench/train/configs/tiny.toml',)
_EXPORT = ('thermbench export runs/tiny/best.pt -o tiny.onnx --check-frames 2',)

_NO_TORCH = (
    'thermbench {cmd} needs PyTorch: pip install -e .[train] '
    '(or pip install torch==2.13.0 --index-url https://download.pytorch.org/whl/cpu)'
)


def register(sub: Any) -> None:
    """Add the ``train`` and ``export`` subcommands."""
    p: argparse.ArgumentParser = sub.add_parser(
        'train',
        help='train a thermal-to-depth network (needs the train extra)',
        description='Train a T-RefNet + encoder + recurrent block + decoder network on '
        'sequences converted with --keep-raw --depth sensor (or rendered by the simulator), '
        'as the TOML CONFIG describes. Writes last.pt, best.pt and log.jsonl to the output '
        'directory; --resume continues from last.pt.',
        epilog=examples(*_TRAIN),
    )
    p.add_argument(
        'config',
        metavar='CONFIG',
        type=Path,
        help='the TOML training configuration (thermbench/train/configs/ has examples)',
    )
    p.add_argument('--resume', action='store_true', help='continue from <output>/last.pt')
    p.add_argument('--steps', type=int, metavar='N', help='override optim.steps')
    p.add_argument('--output', type=Path, metavar='DIR', help='override train.output')
    p.add_argument(
        '--init',
        type=Path,
        metavar='CHECKPOINT',
        help='start from these weights (fine-tuning; override train.init)',
    )
    p.add_argument(
        '--export', type=Path, metavar='MODEL.onnx', help='export the best checkpoint at the end'
    )
    p.add_argument(
        '--force',
        action='store_true',
        help='replace the --export file if it exists (refused before training without it; a '
        'run already in the output is continued with --resume, never replaced)',
    )
    p.set_defaults(run=run_train)

    e: argparse.ArgumentParser = sub.add_parser(
        'export',
        help='export a training checkpoint to ONNX (needs the train extra)',
        description='Write a checkpoint of thermbench train as one ONNX file with explicit '
        'recurrent state (state_in_*/state_out_*) and thermbench metadata, and check it '
        'against PyTorch over a rollout of frames.',
        epilog=examples(*_TRAIN, *_EXPORT),
    )
    e.add_argument(
        'checkpoint',
        metavar='CHECKPOINT',
        type=Path,
        help='a checkpoint thermbench train wrote (best.pt or last.pt)',
    )
    e.add_argument(
        '-o', '--output', type=Path, required=True, metavar='MODEL.onnx', help='the file to write'
    )
    e.add_argument(
        '--check-frames',
        type=int,
        default=10,
        metavar='N',
        help='frames of the ONNX-vs-PyTorch rollout check (0 skips it; default 10)',
    )
    e.add_argument('--fps', action='store_true', help='also time it in onnxruntime (2 threads)')
    e.add_argument('--force', action='store_true', help='replace the output if it exists')
    e.set_defaults(run=run_export)


def _need_torch(cmd: str) -> None:
    if importlib.util.find_spec('torch') is None:
        raise ThermbenchError(_NO_TORCH.format(cmd=cmd))


def run_train(args: argparse.Namespace) -> int:
    """Train, then say where the checkpoints are."""
    from thermbench.train.config import check_output, data_inputs, load_config

    overrides: dict[str, dict[str, Any]] = {}
    if args.steps is not None:
        overrides['optim'] = {'steps': args.steps}
    train_over: dict[str, Any] = {}
    if args.output is not None:
        train_over['output'] = str(args.output.resolve())
    if args.init is not None:
        if not args.init.is_file():
            msg = f'{args.init}: no such checkpoint (--init)'
            raise InputError(msg)
        train_over['init'] = str(args.init.resolve())
    if train_over:
        overrides['train'] = train_over
    config = load_config(args.config, overrides)  # validated before torch loads
    out = check_output(config)
    if args.export is not None:
        check_output_apart(
            args.export, [*data_inputs(config), out / 'best.pt', out / 'last.pt'], what='--export'
        )
        refuse_existing([args.export], force=args.force)
    _need_torch('train')
    from thermbench.train.trainer import train

    result = train(config, resume=args.resume)
    val = '' if result.val is None else f', best val AbsRel {result.val["abs_rel"]:.4f}'
    print(f'trained {result.steps} steps in {result.wall_s:.0f} s{val}: {result.best}')
    if args.export is not None:
        return _export(result.best, args.export, check_frames=10, fps=False)
    return 0


def run_export(args: argparse.Namespace) -> int:
    """Export a checkpoint and report the rollout check."""
    if not args.checkpoint.is_file():
        msg = f'{args.checkpoint}: no such checkpoint'
        raise InputError(msg)
    check_output_apart(args.output, [args.checkpoint], what='--output')
    refuse_existing([args.output], force=args.force)
    _need_torch('export')
    return _export(args.checkpoint, args.output, check_frames=args.check_frames, fps=args.fps)


def _export(checkpoint: Path, out: Path, *, check_frames: int, fps: bool) -> int:
    """Export and check into a file beside ``out``, renamed over it once the check passed."""
    tmp = out.with_name(f'.{out.name}.tmp')
    try:
        line = _export_checked(checkpoint, tmp, check_frames=check_frames, fps=fps, shown=out)
        tmp.replace(out)
    finally:
        tmp.unlink(missing_ok=True)
    print(line)
    return 0


def _export_checked(
    checkpoint: Path, tmp: Path, *, check_frames: int, fps: bool, shown: Path
) -> str:
    import numpy as np

    from thermbench.train.export import compare_rollout, export_onnx, measure_fps
    from thermbench.train.trainer import load_checkpoint

    model, ckpt = load_checkpoint(checkpoint)
    export_onnx(model, tmp, config=ckpt.get('config'))
    line = f'wrote {shown} ({tmp.stat().st_size / 1e6:.1f} MB, {model.config.name})'
    if check_frames > 0:
        c = model.config
        frames = np.random.default_rng(0).random((check_frames, c.height, c.width_px))
        diff = compare_rollout(model, tmp, frames.astype(np.float32))
        if diff > 1e-3:
            msg = f'{shown}: ONNX differs from PyTorch by {diff:.2e} over {check_frames} frames'
            raise ThermbenchError(msg)
        line += f'; max |ONNX - PyTorch| over {check_frames} frames {diff:.1e}'
    if fps:
        line += f'; {measure_fps(tmp):.0f} frames/s (onnxruntime, 2 threads)'
    return line
