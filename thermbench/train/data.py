"""Training data: TUM sequences with raw thermal and registered depth, cut into clips.

A training sequence is what ``thermbench convert --keep-raw --depth sensor`` writes:
``thermal_raw/<t>.png`` (raw 16-bit thermal), ``depth/<t>.png`` (uint16, metres times the
depth factor, registered into the thermal camera, 0 = hole) and ``associations.txt``.
``load_sequence`` reads one into memory, ``ClipSampler`` draws clips of T consecutive
frames (never across a time gap such as an FFC freeze, where the recurrent state would be
reset anyway) and applies thermal-suited augmentation, and ``make_training_sequences``
renders and converts fresh sequences with ``thermbench.sim``.

Deliberately not here: torch. Clips are numpy arrays; the trainer turns them into
tensors, so this module is usable (and testable) without the ``train`` extra.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np

from thermbench.errors import InputError
from thermbench.io.depthpng import DEPTH_FACTOR, read_depth_png
from thermbench.io.tum import read_associations

if TYPE_CHECKING:
    import numpy.typing as npt

    F32 = npt.NDArray[np.float32]

# The recorded test sequences are simulated with seed 0; training seeds start here.
FIRST_TRAIN_SEED = 100
# Seeds kept for the held-out evaluation (benchmarks/heldout.py, the model card): never
# trained or validated on.
HELDOUT_SEEDS = range(700, 720)


def check_seeds(seeds: list[int], what: str) -> None:
    """Refuse seeds of the test data (below ``FIRST_TRAIN_SEED``) or of ``HELDOUT_SEEDS``.

    Raises:
        InputError: Such a seed, named with ``what`` (e.g. ``[data.simulate] seeds``).

    """
    if bad := [s for s in seeds if s < FIRST_TRAIN_SEED]:
        msg = (
            f'{what}: seeds {bad} overlap the held-out test sequences; use '
            f'{FIRST_TRAIN_SEED} and up'
        )
        raise InputError(msg)
    if bad := [s for s in seeds if s in HELDOUT_SEEDS]:
        msg = (
            f'{what}: seeds {bad} are held out for evaluation '
            f'({HELDOUT_SEEDS.start}-{HELDOUT_SEEDS.stop - 1}); pick others'
        )
        raise InputError(msg)


@dataclass
class Sequence:
    """One sequence in memory.

    Attributes:
        name: The directory's name.
        stamps: (N,) frame stamps (seconds).
        raw: (N, H, W) float32 raw thermal counts.
        depth_m: (N, H, W) float32 ground-truth depth in metres, 0 where unknown.
        segments: (start, end) index ranges without a time gap.

    """

    name: str
    stamps: npt.NDArray[np.float64]
    raw: F32
    depth_m: F32
    segments: list[tuple[int, int]] = field(default_factory=list)

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) of the frames."""
        return int(self.raw.shape[2]), int(self.raw.shape[1])


def minmax(raw: F32) -> F32:
    """Per-frame min-max normalisation of (..., H, W) raw thermal to [0, 1].

    This is the ``minmax`` input of the ONNX contract (docs/model-contract.md).
    """
    lo = raw.min(axis=(-2, -1), keepdims=True)
    hi = raw.max(axis=(-2, -1), keepdims=True)
    out: F32 = ((raw - lo) / np.maximum(hi - lo, 1e-6)).astype(np.float32)
    return out


def _read_png(path: Path) -> npt.NDArray[np.uint16]:
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        msg = f'{path}: cannot read the PNG'
        raise InputError(msg)
    return np.asarray(img, dtype=np.uint16)


def load_sequence(
    seq_dir: Path, *, size: tuple[int, int] | None = None, depth_factor: float = DEPTH_FACTOR
) -> Sequence:
    """Read a converted sequence (raw thermal and depth) into memory.

    Args:
        seq_dir: A directory written by ``convert --keep-raw --depth sensor``.
        size: (width, height) to resize to; None keeps the recorded size. Depth is
            resized with nearest neighbour so that holes stay holes.
        depth_factor: Depth PNG value per metre.

    Raises:
        InputError: Not such a sequence (no associations, no raw thermal, no depth); a
            malformed ``associations.txt`` line is ``io.tum``'s ``SequenceError``.

    """
    assoc = seq_dir / 'associations.txt'
    if not assoc.is_file():
        msg = f'{seq_dir}: no associations.txt; convert the bag with --depth sensor first'
        raise InputError(msg)
    if not (seq_dir / 'thermal_raw').is_dir():
        msg = f'{seq_dir}: no thermal_raw/; convert the bag with --keep-raw'
        raise InputError(msg)
    stamps: list[float] = []
    raws: list[F32] = []
    depths: list[F32] = []
    for frame in read_associations(assoc):
        name = Path(frame.rgb_file).name
        raw = _read_png(seq_dir / 'thermal_raw' / name).astype(np.float32)
        depth = read_depth_png(seq_dir / frame.depth_file, depth_factor, dtype=np.float32)
        if size is not None and (raw.shape[1], raw.shape[0]) != size:
            raw = np.asarray(cv2.resize(raw, size, interpolation=cv2.INTER_AREA), np.float32)
        if (depth.shape[1], depth.shape[0]) != (raw.shape[1], raw.shape[0]):
            shape = (raw.shape[1], raw.shape[0])
            depth = np.asarray(
                cv2.resize(depth, shape, interpolation=cv2.INTER_NEAREST), np.float32
            )
        stamps.append(frame.rgb_stamp_s)
        raws.append(raw)
        depths.append(depth)
    if not raws:
        msg = f'{seq_dir}: associations.txt lists no frames'
        raise InputError(msg)
    t = np.asarray(stamps, dtype=np.float64)
    return Sequence(
        name=seq_dir.name,
        stamps=t,
        raw=np.stack(raws),
        depth_m=np.stack(depths),
        segments=split_at_gaps(t),
    )


def split_at_gaps(stamps: npt.NDArray[np.float64], *, factor: float = 2.5) -> list[tuple[int, int]]:
    """Index ranges [start, end) between gaps longer than ``factor`` x the median step."""
    if len(stamps) < 2:
        return [(0, len(stamps))]
    dt = np.diff(stamps)
    limit = factor * float(np.median(dt))
    cuts = [0, *(int(i) + 1 for i in np.flatnonzero(dt > limit)), len(stamps)]
    return [(a, b) for a, b in itertools.pairwise(cuts) if b > a]


@dataclass(frozen=True)
class Augment:
    """Thermal-suited augmentation, applied to the raw counts of a clip.

    A non-radiometric camera's counts drift with its own temperature (a gain and an
    offset that change slowly over the clip, plus a smooth spatial gradient as the
    housing warms unevenly) and carry temporal noise. Per-frame min-max removes a uniform
    gain and offset, so the gradient, the noise and the flips are what the network sees.

    Attributes:
        gain: Largest relative gain drift over a clip.
        offset: Largest offset drift over a clip, as a share of the frame's range.
        gradient: Largest linear spatial gradient, as a share of the frame's range.
        noise: Largest std of added white noise, as a share of the frame's range.
        hflip: Flip the clip left-right with probability 0.5.
        stripes: Largest std of a column and of a row fixed pattern (one offset per
            column and per row, fixed over the clip, as readout electronics leave), as a
            share of the frame's range; 0: none. The real clips' high-passed column and
            row means are 0.2-0.7 % of their 1-99 % span (tests/data).
        blur: Largest Gaussian blur sigma in pixels, drawn per clip (softer optics, or
            frames that were not area-resized from a larger sensor); 0: none.

    """

    gain: float = 0.1
    offset: float = 0.1
    gradient: float = 0.15
    noise: float = 0.02
    hflip: bool = True
    stripes: float = 0.0
    blur: float = 0.0

    def apply(self, raw: F32, depth: F32, rng: np.random.Generator) -> tuple[F32, F32]:
        """Augment a (T, H, W) raw clip and its depth; returns new arrays."""
        t, h, w = raw.shape
        span = float(raw.max() - raw.min()) or 1.0
        ramp = np.linspace(0.0, 1.0, t, dtype=np.float32)[:, None, None]
        gain = 1.0 + rng.uniform(-self.gain, self.gain) * ramp
        offset = rng.uniform(-self.offset, self.offset) * span * ramp
        gy, gx = rng.uniform(-self.gradient, self.gradient, size=2) * span
        yy, xx = np.meshgrid(
            np.linspace(-0.5, 0.5, h, dtype=np.float32),
            np.linspace(-0.5, 0.5, w, dtype=np.float32),
            indexing='ij',
        )
        out = raw * gain + offset + (gy * yy + gx * xx)[None]
        if self.blur > 0:
            k = rng.uniform(0.0, self.blur)
            if k > 0.3:
                out = np.stack([cv2.GaussianBlur(f, (0, 0), k) for f in out])
        sigma = rng.uniform(0.0, self.noise) * span
        out = out + rng.normal(0.0, sigma, size=out.shape).astype(np.float32)
        if self.stripes > 0:
            cols = np.asarray(rng.normal(0.0, rng.uniform(0.0, self.stripes) * span, w), np.float32)
            rows = np.asarray(rng.normal(0.0, rng.uniform(0.0, self.stripes) * span, h), np.float32)
            out = out + (rows[:, None] + cols[None, :])[None]
        d = depth
        if self.hflip and rng.random() < 0.5:
            out, d = out[..., ::-1], d[..., ::-1]
        return np.ascontiguousarray(out, dtype=np.float32), np.ascontiguousarray(d)


class ClipSampler:
    """Random clips of ``length`` consecutive frames from a set of sequences.

    Each call to ``batch`` returns (thermal, depth): (B, T, 1, H, W) float32 arrays, the
    thermal min-max normalised per frame after augmentation, depth in metres with 0 in
    holes. Clips never cross a time gap.
    """

    def __init__(
        self,
        sequences: list[Sequence],
        *,
        length: int,
        augment: Augment | None,
        seed: int = 0,
    ) -> None:
        """Index the clip starts of ``sequences``.

        Raises:
            InputError: No sequence holds a clip of ``length`` frames.

        """
        self.sequences = sequences
        self.length = length
        self.augment = augment
        self.rng = np.random.default_rng(seed)
        self.starts = [
            (i, s)
            for i, seq in enumerate(sequences)
            for a, b in seq.segments
            for s in range(a, b - length + 1)
        ]
        if not self.starts:
            msg = f'no sequence holds {length} consecutive frames without a gap'
            raise InputError(msg)

    def clip(self, index: int, start: int) -> tuple[F32, F32]:
        """The clip of sequence ``index`` from ``start`` (augmented if configured)."""
        seq = self.sequences[index]
        raw = seq.raw[start : start + self.length]
        depth = seq.depth_m[start : start + self.length]
        if self.augment is not None:
            raw, depth = self.augment.apply(raw, depth, self.rng)
        return minmax(raw)[:, None], depth[:, None]

    def batch(self, size: int) -> tuple[F32, F32]:
        """``size`` random clips stacked: (B, T, 1, H, W) thermal and depth."""
        picks = self.rng.integers(0, len(self.starts), size=size)
        clips = [self.clip(*self.starts[int(k)]) for k in picks]
        return np.stack([c[0] for c in clips]), np.stack([c[1] for c in clips])


def make_training_sequences(
    out_dir: Path,
    *,
    scenarios: list[str],
    seeds: list[int],
    duration_s: float = 10.0,
    thermal_size: tuple[int, int] = (160, 128),
    color_size: tuple[int, int] = (128, 96),
    rgbd_rate_hz: float = 15.0,
    hires_seeds: tuple[int, ...] = (),
    ffc_intervals_s: tuple[float, ...] = (),
    check: bool = True,
) -> list[Path]:
    """Render and convert one sequence per scenario and seed; reuse those already there.

    The defaults match the recorded test sequences (examples/data) except for the seed,
    which moves the layout, textures, motion jitter and noise. Seeds below
    ``FIRST_TRAIN_SEED`` and the ``HELDOUT_SEEDS`` are refused unless ``check`` is off
    (the held-out evaluation renders those).

    Args:
        out_dir: The cache directory.
        scenarios: Scenarios to render.
        seeds: One sequence per scenario and seed.
        duration_s: Length of each sequence.
        thermal_size: Thermal resolution (width, height).
        color_size: Colour and depth resolution.
        rgbd_rate_hz: Colour and depth frame rate (the rate of the associated frames).
        hires_seeds: Seeds rendered at twice ``thermal_size`` and ``color_size``
            (``load_sequence`` area-resizes them back, as the ONNX runner resizes larger
            frames); their directories end in ``_2x``.
        ffc_intervals_s: Seconds between flat-field corrections; seed ``s`` takes entry
            ``s % len`` (empty: the simulator's default); directories end in ``_ffc<s>``.
        check: Refuse test and held-out seeds.

    Returns:
        The sequence directories, ``out_dir/<scenario>_s<seed>[_2x][_ffc<s>]``.

    Raises:
        InputError: A seed that collides with the test or held-out sequences.

    """
    from thermbench.convert import ConvertOptions, convert_bag
    from thermbench.sim import SimOptions, simulate

    if check:
        check_seeds(list(seeds), 'training seeds')
    out_dir.mkdir(parents=True, exist_ok=True)
    dirs: list[Path] = []
    for scenario in scenarios:
        for seed in seeds:
            name = f'{scenario}_s{seed}'
            scale = 2 if seed in hires_seeds else 1
            ffc_s = SimOptions.ffc_interval_s  # the simulator's default
            if scale > 1:
                name += '_2x'
            if ffc_intervals_s:
                ffc_s = ffc_intervals_s[seed % len(ffc_intervals_s)]
                name += f'_ffc{ffc_s:g}'
            seq = out_dir / name
            dirs.append(seq)
            if (seq / 'associations.txt').is_file():
                continue
            bag = out_dir / f'{name}.bag'
            options = SimOptions(
                scenario=scenario,
                duration_s=duration_s,
                thermal_size=(thermal_size[0] * scale, thermal_size[1] * scale),
                color_size=(color_size[0] * scale, color_size[1] * scale),
                seed=seed,
                rgbd_rate_hz=rgbd_rate_hz,
                ffc_interval_s=ffc_s,
            )
            simulate(bag, options, fmt='ros1', force=True)
            convert_bag(bag, seq, ConvertOptions(keep_raw=True, depth='sensor'), force=True)
            bag.unlink()
    return dirs
