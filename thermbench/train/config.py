"""The training configuration: one TOML file, one dataclass per table.

```toml
[model]            # ModelConfig: encoder, recurrent, trn, width, ...
[data]             # sequences / val_sequences (converted dirs, globs), [data.simulate]
[data.augment]     # Augment: gain, offset, gradient, noise, hflip
[loss]             # LossWeights: silog, ssim, ordering, smoothness, ...
[optim]            # lr, weight_decay, batch, clip_length, steps, grad_clip, warmup
[train]            # output, seed, threads, log_every, checkpoint_every, val_every, init, freeze
```

Paths are relative to the working directory (like the CLI's own path options), so one
config serves wherever data and runs are kept. Unknown tables and keys are errors, so that
a typo does not silently train the default.

Deliberately not here: torch (the CLI validates a config before importing it).
"""

from __future__ import annotations

import dataclasses
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from thermbench.errors import InputError
from thermbench.io.paths import check_output_apart
from thermbench.train.data import Augment, check_seeds

Encoder = Literal['efficientnet_b0', 'mobilenet', 'resnet8']
Recurrent = Literal['convgru', 'reservoir', 'none']
ENCODERS: tuple[Encoder, ...] = ('efficientnet_b0', 'mobilenet', 'resnet8')
RECURRENTS: tuple[Recurrent, ...] = ('convgru', 'reservoir', 'none')
# The parts of a network ``[train] freeze`` can hold at their initial values.
PARTS = ('trn', 'encoder', 'recurrent', 'decoder')


@dataclass(frozen=True)
class ModelConfig:
    """One network of the family.

    Attributes:
        encoder: The backbone.
        recurrent: The block at the bottleneck.
        trn: Use T-RefNet (False: the noTRN ablation feeds the normalised frame directly).
        width: Channel multiplier of the encoder (1.0 = the published widths).
        depth_mult: Block-repeat multiplier of the EfficientNet and MobileNet stages.
        decoder_width: Channel multiplier of the decoder.
        trn_channels: T-RefNet's hidden channels.
        trn_bins: Bins of T-RefNet's equalisation stage (0: none, the sigmoid output as is).
        trn_plateau: Its histogram clip, times the height of the bin the average pixel
            sits in.
        trn_max_gain: Its steepest slope (output range per unit of input range).
        gru_channels: ConvGRU hidden channels (0 = the bottleneck's channels).
        reservoir_neurons: LIF neurons per bottleneck position.
        reservoir_latent: Channels of the latent projection into the reservoir.
        reservoir_leak: Membrane decay per frame, exp(-dt / tau_m).
        reservoir_radius: Spectral radius of the fixed recurrent matrix.
        reservoir_seed: Seeds the fixed input and recurrent matrices.
        min_depth, max_depth: The output range (metres).
        height, width_px: The input size the model is trained and exported at.

    """

    encoder: Encoder = 'efficientnet_b0'
    recurrent: Recurrent = 'convgru'
    trn: bool = True
    width: float = 0.5
    depth_mult: float = 0.5
    decoder_width: float = 0.5
    trn_channels: int = 8
    trn_bins: int = 0
    trn_plateau: float = 8.0
    trn_max_gain: float = 256.0
    gru_channels: int = 64
    reservoir_neurons: int = 32
    reservoir_latent: int = 32
    reservoir_leak: float = 0.8
    reservoir_radius: float = 0.9
    reservoir_seed: int = 7
    min_depth: float = 0.1
    max_depth: float = 10.0
    height: int = 128
    width_px: int = 160

    def to_dict(self) -> dict[str, Any]:
        """The fields as plain values (for checkpoints, TOML and ONNX metadata)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ModelConfig:
        """The inverse of ``to_dict``; unknown keys are an error."""
        built: ModelConfig = _build(cls, data, 'model')
        return built

    @property
    def name(self) -> str:
        """A short name in the paper's style, e.g. ``efficientnet_b0+convgru``."""
        return f'{self.encoder}+{self.recurrent}' + ('' if self.trn else ' noTRN')


@dataclass(frozen=True)
class LossWeights:
    """Weights of the terms, and their parameters.

    Attributes:
        silog, ssim, ordering, smoothness: Term weights.
        silog_lambda: The variance weight lam of SIlog.
        ordinal_ratio: Ground-truth ratio beyond which a pair counts as ordered.
        ordinal_pairs: Pixel pairs sampled per image.

    """

    silog: float = 0.9
    ssim: float = 0.4
    ordering: float = 0.1
    smoothness: float = 0.1
    silog_lambda: float = 0.85
    ordinal_ratio: float = 0.03
    ordinal_pairs: int = 2000

    def to_dict(self) -> dict[str, Any]:
        """The fields as plain values."""
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class SimulateConfig:
    """Training sequences rendered by ``thermbench.sim`` (``make_training_sequences``).

    Attributes:
        dir: Where the converted sequences are cached.
        scenarios: Scenarios to render.
        seeds: Seeds (100 and up; 0 is the test data, ``HELDOUT_SEEDS`` are refused).
        val_seeds: Seeds rendered for validation only.
        duration_s: Length of each sequence.
        hires_seeds: Seeds rendered at twice the model's size and area-resized to it when
            loaded (as the ONNX runner resizes larger frames).
        ffc_intervals_s: Seconds between flat-field corrections; seed ``s`` takes entry
            ``s % len`` (empty: the simulator's default).

    """

    dir: str = 'sim'
    scenarios: tuple[str, ...] = ('bright_line', 'dark_circle', 'uav_corridor')
    seeds: tuple[int, ...] = (100, 101, 102, 103, 104, 105)
    val_seeds: tuple[int, ...] = (107,)
    duration_s: float = 10.0
    hires_seeds: tuple[int, ...] = ()
    ffc_intervals_s: tuple[float, ...] = ()


@dataclass(frozen=True)
class DataConfig:
    """Where the clips come from.

    Attributes:
        sequences: Converted training sequences (globs allowed).
        val_sequences: Converted validation sequences (never the test sequences).
        simulate: Render (more) training and validation sequences; None for none.
        augment: Augmentation of training clips; None for none.

    """

    sequences: tuple[str, ...] = ()
    val_sequences: tuple[str, ...] = ()
    simulate: SimulateConfig | None = None
    augment: Augment | None = field(default_factory=Augment)


@dataclass(frozen=True)
class OptimConfig:
    """AdamW with a linear warm-up and a cosine decay.

    Attributes:
        lr: Peak learning rate.
        weight_decay: AdamW weight decay.
        batch: Clips per step.
        clip_length: Frames per clip (T of the truncated BPTT).
        steps: Optimiser steps in all.
        grad_clip: Largest gradient norm.
        warmup: Warm-up steps.

    """

    lr: float = 2e-3
    weight_decay: float = 1e-4
    batch: int = 4
    clip_length: int = 4
    steps: int = 1000
    grad_clip: float = 1.0
    warmup: int = 50


@dataclass(frozen=True)
class RunConfig:
    """Where the run goes and how it reports.

    Attributes:
        output: Directory of checkpoints and logs.
        seed: Seeds initialisation and sampling.
        threads: torch threads.
        log_every: Steps between progress lines.
        checkpoint_every: Steps between checkpoints (last.pt).
        val_every: Steps between validations (best.pt keeps the best val AbsRel).
        init: A checkpoint whose weights the run starts from (fine-tuning; a fresh
            optimiser and schedule); '' starts from random weights. Its network must have
            the same parameters, which parameter-free settings (``trn_bins``) may differ in.
        freeze: Parts of the network (``PARTS``) that keep their initial weights and
            BatchNorm statistics: with ``init``, e.g. ``['trn']`` retrains the depth
            while T-RefNet's refined image stays exactly the initial model's.

    """

    output: str = 'runs/train'
    seed: int = 0
    threads: int = 2
    log_every: int = 20
    checkpoint_every: int = 100
    val_every: int = 200
    init: str = ''
    freeze: tuple[str, ...] = ()


@dataclass(frozen=True)
class TrainConfig:
    """The whole training configuration (see the module docstring)."""

    model: ModelConfig
    data: DataConfig
    loss: LossWeights
    optim: OptimConfig
    train: RunConfig
    base: Path = Path()

    def to_dict(self) -> dict[str, Any]:
        """JSON-able form (for checkpoints and the ONNX metadata)."""
        out = dataclasses.asdict(self)
        out['base'] = str(self.base)
        return out

    def path(self, p: str) -> Path:
        """``p`` resolved against ``base`` (the working directory)."""
        return (self.base / p).resolve()


def _build(cls: type[Any], table: dict[str, Any], where: str) -> Any:
    names = {f.name: f for f in dataclasses.fields(cls)}
    if unknown := sorted(set(table) - set(names)):
        msg = f'[{where}]: unknown keys {unknown}; known: {sorted(names)}'
        raise InputError(msg)
    values = {k: tuple(v) if isinstance(v, list) else v for k, v in table.items()}
    try:
        return cls(**values)
    except TypeError as err:
        msg = f'[{where}]: {err}'
        raise InputError(msg) from None


def config_from_dict(data: dict[str, Any], *, base: Path = Path()) -> TrainConfig:
    """Validate a parsed TOML document into a ``TrainConfig``.

    Raises:
        InputError: Unknown tables or keys, or values of the wrong kind.

    """
    known = {'model', 'data', 'loss', 'optim', 'train'}
    if unknown := sorted(set(data) - known):
        msg = f'unknown tables {unknown}; known: {sorted(known)}'
        raise InputError(msg)
    model: ModelConfig = _build(ModelConfig, dict(data.get('model', {})), 'model')
    if model.encoder not in ENCODERS:
        msg = f'[model] encoder {model.encoder!r}: use one of {", ".join(ENCODERS)}'
        raise InputError(msg)
    if model.recurrent not in RECURRENTS:
        msg = f'[model] recurrent {model.recurrent!r}: use one of {", ".join(RECURRENTS)}'
        raise InputError(msg)
    bins_ok = model.trn_bins >= 4 and model.trn_plateau > 0 and model.trn_max_gain > 0
    if model.trn_bins and not bins_ok:
        msg = (
            f'[model] trn_bins {model.trn_bins}, trn_plateau {model.trn_plateau}, trn_max_gain '
            f'{model.trn_max_gain}: use at least 4 bins (or 0: off) and positive plateau and gain'
        )
        raise InputError(msg)
    d = dict(data.get('data', {}))
    sim = d.pop('simulate', None)
    aug = d.pop('augment', {})
    data_cfg = _build(DataConfig, d, 'data')
    data_cfg = dataclasses.replace(
        data_cfg,
        simulate=None if sim is None else _build(SimulateConfig, sim, 'data.simulate'),
        augment=None if aug is False else _build(Augment, aug, 'data.augment'),
    )
    if data_cfg.simulate is not None:
        check_seeds(list(data_cfg.simulate.seeds), '[data.simulate] seeds')
        check_seeds(list(data_cfg.simulate.val_seeds), '[data.simulate] val_seeds')
    run: RunConfig = _build(RunConfig, dict(data.get('train', {})), 'train')
    _check_freeze(run.freeze, model)
    return TrainConfig(
        model=model,
        data=data_cfg,
        loss=_build(LossWeights, dict(data.get('loss', {})), 'loss'),
        optim=_build(OptimConfig, dict(data.get('optim', {})), 'optim'),
        train=run,
        base=base,
    )


def _check_freeze(freeze: tuple[str, ...], model: ModelConfig) -> None:
    """Refuse ``[train] freeze`` entries the network has no part for, or all of its parts."""
    if not isinstance(freeze, tuple):
        msg = f'[train] freeze {freeze!r}: give a list, e.g. freeze = [{PARTS[0]!r}]'
        raise InputError(msg)
    absent = {'trn': not model.trn, 'recurrent': model.recurrent == 'none'}
    if bad := [p for p in freeze if p not in PARTS or absent.get(p, False)]:
        msg = f'[train] freeze {bad}: this network has no such part; use some of ' + ', '.join(
            p for p in PARTS if not absent.get(p, False)
        )
        raise InputError(msg)
    if all(p in freeze for p in PARTS if not absent.get(p, False)):
        msg = f'[train] freeze {list(freeze)}: nothing would be trained; leave a part out'
        raise InputError(msg)


def load_config(path: Path, overrides: dict[str, dict[str, Any]] | None = None) -> TrainConfig:
    """Read and validate a training TOML file; ``overrides`` replace table keys.

    Raises:
        InputError: A missing or malformed file, or a bad key or value.

    """
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        msg = f'{path}: no such training config'
        raise InputError(msg) from None
    except tomllib.TOMLDecodeError as err:
        msg = f'{path}: not valid TOML: {err}'
        raise InputError(msg) from None
    for table, values in (overrides or {}).items():
        data.setdefault(table, {}).update(values)
    return config_from_dict(data, base=Path.cwd())


def expand_sequences(config: TrainConfig, patterns: tuple[str, ...]) -> list[Path]:
    """``[data]`` sequence entries as directories, globs expanded (sorted).

    Raises:
        InputError: An entry matches nothing.

    """
    out: list[Path] = []
    for pat in patterns:
        full = config.path(pat)
        if any(c in pat for c in '*?['):
            anchor = next(p for p in full.parents if not any(c in p.name for c in '*?['))
            hits = sorted(anchor.glob(str(full.relative_to(anchor))))
        else:
            hits = [full]
        if not hits:
            msg = f'[data] {pat!r} matches no sequence'
            raise InputError(msg)
        out += hits
    return out


def data_inputs(config: TrainConfig) -> list[Path]:
    """Everything a run reads besides its own output: sequences, the sim cache, ``init``."""
    inputs = expand_sequences(config, config.data.sequences + config.data.val_sequences)
    if config.data.simulate is not None:
        inputs.append(config.path(config.data.simulate.dir))
    if config.train.init:
        inputs.append(config.path(config.train.init))
    return inputs


def check_output(config: TrainConfig) -> Path:
    """The run's output directory, refused when it is, holds or lies inside its data.

    Returns:
        ``[train] output``, resolved.

    Raises:
        InputError: The output overlaps a sequence, the simulation cache or ``init``;
            or a ``[data]`` entry matches nothing.

    """
    out = config.path(config.train.output)
    check_output_apart(out, data_inputs(config), what='the training output')
    return out
