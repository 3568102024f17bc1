"""Thermal refinement: RAW16 frames to the 8-bit images ORB-SLAM3 extracts features from.

A refiner is a small stateful object: ``refiner(frame)`` maps one frame (uint16 RAW16, or
uint8 from a camera that only publishes its own AGC output) to a uint8 image of the same
shape, and ``reset()`` forgets everything it learnt from earlier frames; call it at the
start of a sequence and after each flat-field correction (``thermal.nuc``). Refiners are
configured by one string, ``METHOD[:PARAMS][+METHOD[:PARAMS]...]``, parsed by
``parse_refiner``; parameters are positional or ``name=value`` (``percentile:2,98``,
``temporal:clip=0``, ``fixed:21000,21500+bilateral``).

Two kinds of method:

- Mappings from counts to grey levels (``minmax``, ``percentile``, ``fixed``,
  ``temporal``, ``rearrange``). Given uint8 input they treat the grey levels as counts.
- 8-bit filters (``clahe``, ``gaussian``, ``bilateral``). Given a RAW16 frame, which
  happens when one comes first in a chain, they first apply ``percentile`` (a linear
  1-99 % stretch of that frame): stateless, and the classic preparation for CLAHE.

``temporal`` is the default. Non-radiometric cameras drift, then jump at each FFC, and a
scene's counts are dominated by a few hot or cold objects (docs/simulation.md: the room
spans ~460 counts, the texture ORB needs ~10); a per-frame min-max stretch gives the
texture a handful of grey levels and makes every grey level jump when a hot object
enters the view. ``temporal`` instead builds its tone curve from a histogram of counts
smoothed over time (so the curve follows the scene within about ``1/alpha`` frames
instead of jumping), equalises that histogram under a plateau (so grey levels go where
the pixels are, and a hot object gets about its share of the view, not the whole range
above the room), and then applies CLAHE (``clip=0`` turns that local stage off and
leaves a pure, global, monotonic tone curve). ``benchmarks/refine.py`` measures every
method on simulated sequences, ``benchmarks/refine_real.py`` on the real clips in
``tests/data``; the defaults were chosen on both (``Temporal``).

The module deliberately does not read bags, detect FFCs or normalise input for the depth
network (the model names its own normalisation, docs/model-contract.md); nor does it denoise
fixed-pattern stripes: what the camera's NUC leaves in the frame stays there.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar, TypeAlias, cast

import cv2
import numpy as np
import numpy.typing as npt

from thermbench.errors import InputError
from thermbench.thermal.names import REFINE_METHODS as METHOD_HELP

if TYPE_CHECKING:
    from collections.abc import Callable, Mapping, Sequence

Image8: TypeAlias = npt.NDArray[np.uint8]
#: A thermal frame: (H, W) uint16 RAW16 counts, or (H, W) uint8.
Frame: TypeAlias = npt.NDArray[np.uint16] | npt.NDArray[np.uint8]
Value: TypeAlias = int | float

#: The refinement ``thermbench convert`` uses unless told otherwise.
DEFAULT_REFINE = 'temporal'


def _check_frame(frame: Frame) -> Frame:
    """The frame, in native byte order; InputError unless it is 2-D uint16 or uint8."""
    dtype = frame.dtype
    if frame.ndim != 2 or dtype.kind != 'u' or dtype.itemsize > 2 or frame.size == 0:
        msg = (
            'a thermal frame must be a non-empty 2-D uint16 (RAW16) or uint8 image, '
            f'got {dtype} with shape {frame.shape}'
        )
        raise InputError(msg)
    if dtype.isnative:
        return frame
    # A big-endian mono16 buffer (uint8 has no byte order): cv2 wants native order.
    return frame.astype(np.uint16)


def _levels(frame: Frame) -> int:
    """How many distinct values the frame's dtype holds (the size of its histograms)."""
    return 65536 if frame.dtype == np.uint16 else 256


def _histogram(frame: Frame) -> npt.NDArray[np.int64]:
    """Pixels per value, from 0 to the frame's maximum (~1 ms for 640x512, no sort)."""
    return np.bincount(frame.ravel())


def _u8(image: object) -> Image8:
    """cv2's result as the uint8 array it is (no copy; cv2's stubs type it loosely)."""
    return np.asarray(image, dtype=np.uint8)


def _apply_lut(lut: npt.NDArray[np.uint8], frame: Frame) -> Image8:
    if frame.dtype == np.uint8:
        return _u8(cv2.LUT(frame, lut))
    out: Image8 = np.take(lut, frame)
    return out


def _linear_lut(lo: float, hi: float, levels: int) -> npt.NDArray[np.uint8]:
    """lo -> 0, hi -> 255, rounded to the nearest grey level and clipped outside."""
    scale = 255.0 / max(hi - lo, 1e-9)
    values = (np.arange(levels, dtype=np.float64) - lo) * scale
    return np.clip(np.rint(values), 0, 255).astype(np.uint8)


def _rank_values(hist: npt.NDArray[np.int64], fractions: Sequence[float]) -> list[int]:
    """Nearest-rank percentiles: the smallest value with at least ``f`` of pixels at or below."""
    cum = np.cumsum(hist)
    total = int(cum[-1])
    ranks = [max(math.ceil(f * total), 1) for f in fractions]
    return [int(i) for i in np.searchsorted(cum, ranks)]


class Refiner(ABC):
    """One refinement step: a frame in, a uint8 image of the same shape out.

    Subclasses are the methods in ``REFINE_METHODS``; ``RefinerChain`` composes them.
    """

    #: The method's name in a refinement spec.
    name: ClassVar[str]
    #: One line for ``--help``.
    description: ClassVar[str]
    #: The method's parameters, in positional order.
    params: ClassVar[tuple[Param, ...]] = ()

    def reset(self) -> None:  # noqa: B027 - stateless methods have nothing to forget
        """Forget the past: the next frame is mapped as if it were the first."""

    @abstractmethod
    def __call__(self, frame: Frame) -> Image8:
        """The refined (H, W) uint8 image of ``frame``."""

    @property
    def spec(self) -> str:
        """The canonical spec of this step, every parameter named (parses back to it)."""
        if not self.params:
            return self.name
        args = ','.join(f'{p.name}={_format(getattr(self, p.name))}' for p in self.params)
        return f'{self.name}:{args}'

    def __repr__(self) -> str:
        return f'<{type(self).__name__} {self.spec}>'


@dataclass(frozen=True)
class Param:
    """A method parameter as a spec names it.

    Attributes:
        name: Keyword in a spec and in the constructor.
        kind: ``int`` or ``float``.
        default: The value when the spec leaves it out; None makes it required.
        check: Returns an error text for a bad value, None for a good one.
        help: What it means, with units.

    """

    name: str
    kind: type[int] | type[float]
    default: Value | None
    check: Callable[[float], str | None]
    help: str


def _format(value: Value) -> str:
    """A parameter as a spec writes it: ``2`` rather than ``2.0``."""
    if isinstance(value, float) and value.is_integer():
        return str(int(value))
    return str(value)


def _positive(v: float) -> str | None:
    return None if v > 0 else 'must be > 0'


def _non_negative(v: float) -> str | None:
    return None if v >= 0 else 'must be >= 0'


def _unit_interval(v: float) -> str | None:
    return None if 0 < v <= 1 else 'must be in (0, 1]'


def _percent(v: float) -> str | None:
    return None if 0 <= v <= 100 else 'must be in [0, 100]'


def _flag(v: float) -> str | None:
    return None if v in (0, 1) else 'must be 0 or 1'


def _counts(v: float) -> str | None:
    return None if 0 <= v <= 65535 else 'must be in [0, 65535] counts'


def _at_least(n: int) -> Callable[[float], str | None]:
    def check(v: float) -> str | None:
        return None if v >= n else f'must be >= {n}'

    return check


def _diameter(v: float) -> str | None:
    # Beyond ~15 px cv2's bilateral filter gets very slow and stops being a denoiser.
    return None if 1 <= v <= 15 else 'must be in [1, 15] pixels'


def _check_params(method: str, params: Sequence[Param], values: Sequence[Value]) -> None:
    for p, v in zip(params, values, strict=True):
        if err := p.check(v):
            msg = f'{method} {p.name}={_format(v)} {err}'
            raise InputError(msg)


# --- mappings from counts to grey levels -------------------------------------------------


class MinMax(Refiner):
    """Per-frame linear min..max stretch, bit-exact with FLIR's basic AGC.

    ``floor(255 * (raw - min) / (max - min))`` in integer arithmetic (the relation FLIR's
    BosonUSB sample output obeys on every pixel); a constant frame maps to 0.
    """

    name = 'minmax'
    description = METHOD_HELP['minmax']

    def __call__(self, frame: Frame) -> Image8:
        frame = _check_frame(frame)
        lo, hi = int(frame.min()), int(frame.max())
        span = max(hi - lo, 1)
        lut = (np.arange(hi - lo + 1, dtype=np.int64) * 255 // span).astype(np.uint8)
        # frame - lo cannot wrap: every value is >= lo.
        out: Image8 = np.take(lut, frame - frame.dtype.type(lo))
        return out


class Percentile(Refiner):
    """Per-frame linear stretch between two percentiles of the frame (nearest rank)."""

    name = 'percentile'
    description = METHOD_HELP['percentile']
    params = (
        Param('lo', float, 1.0, _percent, 'low percentile, mapped to 0'),
        Param('hi', float, 99.0, _percent, 'high percentile, mapped to 255'),
    )

    def __init__(self, lo: float = 1.0, hi: float = 99.0) -> None:
        _check_params(self.name, self.params, (lo, hi))
        if not lo < hi:
            msg = f'percentile needs LO < HI, got {_format(lo)},{_format(hi)}'
            raise InputError(msg)
        self.lo = float(lo)
        self.hi = float(hi)

    def __call__(self, frame: Frame) -> Image8:
        frame = _check_frame(frame)
        lo, hi = _rank_values(_histogram(frame), (self.lo / 100, self.hi / 100))
        return _apply_lut(_linear_lut(lo, max(hi, lo + 1), _levels(frame)), frame)


class Fixed(Refiner):
    """A fixed radiometric window: LO counts -> 0, HI counts -> 255, clipped outside.

    The only mapping that gives a scene point the same grey level in every frame; right
    for radiometric cameras, wrong for drifting non-radiometric ones.
    """

    name = 'fixed'
    description = METHOD_HELP['fixed']
    params = (
        Param('lo', int, None, _counts, 'counts mapped to 0'),
        Param('hi', int, None, _counts, 'counts mapped to 255'),
    )

    def __init__(self, lo: int, hi: int) -> None:
        _check_params(self.name, self.params, (lo, hi))
        if not lo < hi:
            msg = f'fixed needs LO < HI, got {lo},{hi}'
            raise InputError(msg)
        self.lo = int(lo)
        self.hi = int(hi)
        self._luts = {n: _linear_lut(self.lo, self.hi, n) for n in (256, 65536)}

    def __call__(self, frame: Frame) -> Image8:
        frame = _check_frame(frame)
        return _apply_lut(self._luts[_levels(frame)], frame)


class Temporal(Refiner):
    """The default: a tone curve that follows the scene smoothly over time.

    Per frame:

    1. The histogram of counts (one bin per count) is folded into an exponentially
       smoothed histogram, ``H += alpha * (h - H)``: the curve follows the scene within
       about ``1/alpha`` frames, slow drift included, instead of jumping with every
       frame's extremes. ``reset()`` (sequence start, after an FFC's offset jump) makes the
       next frame's own histogram the whole history, so it re-acquires at once.
    2. ``H`` is clipped at a plateau, ``plateau`` times the height of the bin the average
       pixel sits in (``sum(H**2) / sum(H)``), and equalised: grey levels go where the
       pixels are, the empty gaps between the room and hot or cold objects get none, and
       an object entering the view gets about its share of the view, so the rest of the
       scene keeps nearly its grey levels. The plateau only bites on a narrow peak (a
       large surface at one temperature), which would otherwise take most of the scale;
       lower values move the curve towards ``rearrange`` (measured: more texture in
       bright_line, but a brightness that jumps more). The slope is capped at
       ``max_gain`` grey levels per count, so a featureless view is not stretched into
       pure noise.
    0. Before all of it, the sensor's fixed pattern is toned down, since contrast gain
       amplifies it and ORB then finds corners that stay put while the scene moves
       (measured: with them, ORB-SLAM3's RGB-D trajectory on bright_line jitters to
       0.11-0.14 m ATE; without, 0.08 m): ``destripe`` removes column stripes (each
       column's median offset from its horizontal neighbourhood), ``denoise`` is a
       Gaussian of that many pixels against pixel offsets and temporal noise.
       ``destripe=0,denoise=0`` turns both off.
    3. CLAHE (``clip``, 8x8 tiles) on the curve's image. The global curve alone is what
       wins in a room dominated by hot objects (dark_circle: 20x the ORB matches of
       minmax); this stage is what lifts fine texture in a room whose extremes stay in
       view (bright_line: 2x more again), and on real frames, whose texture is a few
       counts on a span of several hundred. It is local and frame by frame, as any CLAHE:
       a pixel's grey level then also depends on its tile's content, though the curve
       under it is the smoothed one.

    How the defaults were chosen (``clip`` 5, raised from 2; ``denoise`` kept at 1 px): on
    five clips at once, never on one. The real Optris PI450 (moving,
    ``tests/data/thermalvis_optris``) and Boson 320 (static, ``tests/data/boson_usb``)
    frames, and the simulated dark_circle, bright_line and uav_corridor
    (``benchmarks/refine_real.py``, ``benchmarks/refine.py``), each scored by its
    cross-checked ORB matches per frame pair over those of a 1-99 % stretch + CLAHE on the
    same clip, over a grid of ``denoise`` 0..1 px by ``clip`` 2..8; then ORB-SLAM3's ATE
    on bright_line (5 runs per setting) for the best. The former defaults (clip 2, tuned
    on the simulator alone) lose on the real Boson view, which holds little but sensor
    noise: there a blurred frame keeps almost no FAST corner (32 matches against the
    reference's 233). Less blur wins that back, but every ``denoise`` under 1 px moved
    bright_line's ATE from 0.09-0.11 m to 0.12-0.16 m; a stronger local stage instead
    wins it back with the blur kept: at clip 5 the worst of the five clips is 1.4x the
    reference (Boson), and bright_line's ATE stays at 0.11 m (clip 6: 0.125 m; clip 8:
    fewer Optris matches). ``alpha``, ``plateau`` and ``max_gain`` move the real clips'
    matches by under 5 % and were left as they were.

    A scene point's grey level thus changes when the scene does, not when one frame's
    extremes do. The image's mean brightness is steadier than minmax's wherever objects
    enter and leave the view; where they do not, both are steady and the mean simply
    follows what the camera looks at. Amplifying contrast amplifies the sensor's fixed
    pattern too: some of the extra matches are on column stripes that do not move with
    the scene (``benchmarks/refine.py`` counts them).
    """

    name = 'temporal'
    description = METHOD_HELP['temporal']
    params = (
        Param('alpha', float, 0.1, _unit_interval, 'smoothing per frame (1 = no memory)'),
        Param('plateau', float, 2.0, _positive, 'histogram clip, times the mean bin height'),
        Param('max_gain', float, 4.0, _positive, 'steepest slope, grey levels per count'),
        Param('clip', float, 5.0, _non_negative, 'CLAHE clip limit of the local stage (0: off)'),
        Param('destripe', int, 1, _flag, 'remove column stripes first (1) or not (0)'),
        Param('denoise', float, 1.0, _non_negative, 'Gaussian sigma in pixels first (0: off)'),
    )

    def __init__(  # noqa: PLR0917 - positional order is the spec's (temporal:0.1,2,...)
        self,
        alpha: float = 0.1,
        plateau: float = 2.0,
        max_gain: float = 4.0,
        clip: float = 5.0,
        destripe: int = 1,
        denoise: float = 1.0,
    ) -> None:
        _check_params(self.name, self.params, (alpha, plateau, max_gain, clip, destripe, denoise))
        self.destripe = int(destripe)
        self.denoise = float(denoise)
        self.alpha = float(alpha)
        self.plateau = float(plateau)
        self.max_gain = float(max_gain)
        self.clip = float(clip)
        self._clahe = cv2.createCLAHE(clipLimit=self.clip, tileGridSize=(8, 8)) if clip else None
        self._hist: npt.NDArray[np.float64] | None = None
        self._lo = 0  # the count of ``_hist[0]``
        self._shape: tuple[tuple[int, ...], int] = ((), 0)

    def reset(self) -> None:
        self._hist = None

    def tone_curve(self, frame: Frame) -> npt.NDArray[np.uint8]:
        """Fold ``frame`` into the history and return the global curve (a LUT over counts).

        ``__call__`` is ``CLAHE(tone_curve(frame)[frame])``; exposed so the curve can be
        inspected and tested on its own.
        """
        frame = _check_frame(frame)
        lo, hi = int(frame.min()), int(frame.max())
        h = _histogram(frame)[lo:]
        levels = _levels(frame)
        # The history is kept over the span of counts seen since the last reset only (a few
        # thousand of the 65536): outside it every bin is zero, and the work stays small.
        if self._hist is None or self._shape != (frame.shape, levels):
            self._hist, self._lo, self._shape = h.astype(np.float64), lo, (frame.shape, levels)
        else:
            start, stop = min(self._lo, lo), max(self._lo + self._hist.size, hi + 1)
            if (start, stop) != (self._lo, self._lo + self._hist.size):
                grown = np.zeros(stop - start)
                grown[self._lo - start : self._lo - start + self._hist.size] = self._hist
                self._hist, self._lo = grown, start
            self._hist *= 1.0 - self.alpha
            self._hist[lo - self._lo : hi + 1 - self._lo] += self.alpha * h
            # Forget counts not seen for long (below a millionth of a pixel): this keeps
            # the window from growing with drift and the floats from decaying into
            # subnormals, which are slow.
            np.putmask(self._hist, self._hist < 1e-6, 0.0)
            seen = np.flatnonzero(self._hist)
            self._hist = self._hist[seen[0] : seen[-1] + 1]
            self._lo += int(seen[0])
        hist = self._hist
        total = float(hist.sum())
        # The plateau scales with the bin height the average pixel sits in (sum h^2 / sum h):
        # unlike a mean over a percentile span it cannot jump when an object's share of
        # the view crosses a percentile, so the curve moves as smoothly as the histogram.
        limit = self.plateau * float(np.square(hist).sum()) / max(total, 1.0)
        clipped = np.minimum(hist, limit)
        ccum = np.cumsum(clipped)
        kept = float(ccum[-1])
        # Equalisation gives a bin of height b a slope of 255 * b / kept grey levels per
        # count; a larger denominator caps it, and the curve is centred on mid-grey.
        denom = max(kept, 255.0 * float(clipped.max()) / self.max_gain)
        curve = (ccum - 0.5 * clipped) * (255.0 / denom) + 127.5 * (1.0 - kept / denom)
        window = np.clip(np.rint(curve), 0, 255).astype(np.uint8)
        lut = np.empty(levels, dtype=np.uint8)
        start = self._lo
        lut[:start] = window[0]
        lut[start : start + window.size] = window
        lut[start + window.size :] = window[-1]
        return lut

    def condition(self, frame: Frame) -> Frame:
        """The frame with column stripes removed and smoothed (step 0), still in counts."""
        frame = _check_frame(frame)
        if not self.destripe and not self.denoise:
            return frame
        f = frame.astype(np.float32)
        if self.destripe:
            # Every 4th row is enough for a column's median offset, at a quarter the cost.
            stripes = np.median((f - cv2.blur(f, (9, 1)))[::4], axis=0)
            # Near the image's left and right edges the box filter sees the border, not
            # neighbours: a horizontal gradient would read as a stripe there.
            stripes[:4] = stripes[-4:] = 0.0
            f -= stripes[None, :]
        if self.denoise:
            f = np.asarray(cv2.GaussianBlur(f, (0, 0), self.denoise), dtype=np.float32)
        top = float(np.iinfo(frame.dtype).max)
        return cast('Frame', np.clip(np.rint(f), 0, top).astype(frame.dtype))

    def __call__(self, frame: Frame) -> Image8:
        frame = self.condition(frame)
        out = _apply_lut(self.tone_curve(frame), frame)
        if self._clahe is not None:
            out = _u8(self._clahe.apply(out))
        return out


class Rearrange(Refiner):
    """Histogram rearrangement then CLAHE, after Shin et al., RA-L 2022.

    The frame's range ``[min, max]`` is split into ``bins`` equal bins; bins no pixel falls
    in are removed and the occupied ones laid side by side, each getting an equal share
    of 0..255 (counts inside a bin keep their linear order). The gaps between the room and
    hot or cold objects thus cost no grey levels. Then CLAHE with ``clip`` (8x8 tiles;
    ``clip=0`` skips it). Stateless: the original works frame by frame. Written from the
    paper's description; the defaults (256 bins, clip 2) are this module's choice.
    """

    name = 'rearrange'
    description = METHOD_HELP['rearrange']
    params = (
        Param('bins', int, 256, _at_least(2), 'histogram bins over the frame range'),
        Param('clip', float, 2.0, _non_negative, 'CLAHE clip limit (0: off)'),
    )

    def __init__(self, bins: int = 256, clip: float = 2.0) -> None:
        _check_params(self.name, self.params, (bins, clip))
        self.bins = int(bins)
        self.clip = float(clip)
        self._clahe = cv2.createCLAHE(clipLimit=self.clip, tileGridSize=(8, 8)) if clip else None

    def lut(self, frame: Frame) -> tuple[int, npt.NDArray[np.uint8]]:
        """The frame's minimum and the rearrangement LUT over ``frame - minimum``."""
        frame = _check_frame(frame)
        lo, hi = int(frame.min()), int(frame.max())
        span = hi - lo + 1
        counts = np.bincount((frame - frame.dtype.type(lo)).ravel(), minlength=span)
        offset = np.arange(span, dtype=np.float64)
        position = offset * (self.bins / span)  # bin index + place inside the bin
        index = position.astype(np.int64)
        occupied = np.bincount(index, weights=counts, minlength=self.bins) > 0
        before = np.cumsum(occupied, dtype=np.float64) - occupied  # occupied bins below
        # An occupied bin spans [before, before + 1) of the output scale; counts in empty
        # bins (none in this frame) sit at the edge between their neighbours.
        place = before[index] + np.where(occupied[index], position - index, 0.0)
        # Scale so the highest count maps to 255 (its place is just below the bin count).
        top = max(float(place[-1]), 1e-9)
        return lo, np.clip(np.rint(place * (255.0 / top)), 0, 255).astype(np.uint8)

    def __call__(self, frame: Frame) -> Image8:
        lo, lut = self.lut(frame)
        out: Image8 = np.take(lut, frame - frame.dtype.type(lo))
        if self._clahe is not None:
            out = _u8(self._clahe.apply(out))
        return out


# --- 8-bit filters -----------------------------------------------------------------------


class _Filter8(Refiner):
    """A filter on 8-bit images; RAW16 input is first stretched by ``percentile`` (1-99 %)."""

    _prepare: ClassVar[Percentile] = Percentile()

    def __call__(self, frame: Frame) -> Image8:
        frame = _check_frame(frame)
        if frame.dtype != np.uint8:
            return self.filter(self._prepare(frame))
        return self.filter(frame.astype(np.uint8, copy=False))

    @abstractmethod
    def filter(self, image: Image8) -> Image8:
        """The filtered image."""


class Clahe(_Filter8):
    """OpenCV's CLAHE; a RAW16 frame is first stretched by ``percentile`` (1-99 %)."""

    name = 'clahe'
    description = METHOD_HELP['clahe']
    params = (
        Param('clip', float, 2.0, _positive, 'clip limit'),
        Param('tiles', int, 8, _at_least(1), 'tiles per image side'),
    )

    def __init__(self, clip: float = 2.0, tiles: int = 8) -> None:
        _check_params(self.name, self.params, (clip, tiles))
        self.clip = float(clip)
        self.tiles = int(tiles)
        self._clahe = cv2.createCLAHE(clipLimit=self.clip, tileGridSize=(self.tiles, self.tiles))

    def filter(self, image: Image8) -> Image8:
        return _u8(self._clahe.apply(image))


class Equalize(_Filter8):
    """Global histogram equalisation (OpenCV's ``equalizeHist``).

    Spreads an 8-bit image that uses a narrow part of the range, such as T-RefNet's
    output (``--refine model+equalize+clahe``), over all 256 levels.
    """

    name = 'equalize'
    description = METHOD_HELP['equalize']

    def filter(self, image: Image8) -> Image8:
        return _u8(cv2.equalizeHist(image))


class Gaussian(_Filter8):
    """Gaussian blur (suppresses temporal noise before feature extraction)."""

    name = 'gaussian'
    description = METHOD_HELP['gaussian']
    params = (Param('sigma', float, 1.0, _positive, 'standard deviation in pixels'),)

    def __init__(self, sigma: float = 1.0) -> None:
        _check_params(self.name, self.params, (sigma,))
        self.sigma = float(sigma)

    def filter(self, image: Image8) -> Image8:
        return _u8(cv2.GaussianBlur(image, (0, 0), self.sigma))


class Bilateral(_Filter8):
    """Edge-preserving bilateral filter."""

    name = 'bilateral'
    description = METHOD_HELP['bilateral']
    params = (
        Param('d', int, 5, _diameter, 'neighbourhood diameter in pixels'),
        Param('sigma_color', float, 20.0, _positive, 'range sigma in grey levels'),
        Param('sigma_space', float, 3.0, _positive, 'spatial sigma in pixels'),
    )

    def __init__(self, d: int = 5, sigma_color: float = 20.0, sigma_space: float = 3.0) -> None:
        _check_params(self.name, self.params, (d, sigma_color, sigma_space))
        self.d = int(d)
        self.sigma_color = float(sigma_color)
        self.sigma_space = float(sigma_space)

    def filter(self, image: Image8) -> Image8:
        return _u8(cv2.bilateralFilter(image, self.d, self.sigma_color, self.sigma_space))


# --- chains and specs --------------------------------------------------------------------


class RefinerChain(Refiner):
    """Steps applied in turn; ``reset()`` resets every step."""

    name = 'chain'
    description = 'METHOD+METHOD...: steps applied in turn'

    def __init__(self, steps: Sequence[Refiner]) -> None:
        if not steps:
            msg = 'a refiner chain needs at least one step'
            raise InputError(msg)
        self.steps = tuple(steps)

    def reset(self) -> None:
        for step in self.steps:
            step.reset()

    def __call__(self, frame: Frame) -> Image8:
        out: Frame = frame
        for step in self.steps:
            out = step(out)
        return out  # type: ignore[return-value]

    @property
    def spec(self) -> str:
        return '+'.join(step.spec for step in self.steps)


_METHODS: dict[str, type[Refiner]] = {
    cls.name: cls
    for cls in (
        Temporal,
        MinMax,
        Percentile,
        Fixed,
        Rearrange,
        Clahe,
        Equalize,
        Gaussian,
        Bilateral,
    )
}

#: Every method a spec may name, with one line for ``--help``.
REFINE_METHODS: Mapping[str, str] = {name: cls.description for name, cls in _METHODS.items()}


def describe_refiners() -> str:
    """Every method with its parameters and defaults, one block each (for ``--help``)."""
    lines = []
    for name, cls in _METHODS.items():
        args = ','.join(p.name.upper() for p in cls.params)
        lines.append(f'{name}:{args}' if args else name)
        lines.append(f'    {cls.description}')
        for p in cls.params:
            default = 'required' if p.default is None else f'default {_format(p.default)}'
            lines.append(f'    {p.name}: {p.help} ({default})')
    return '\n'.join(lines)


def _parse_value(method: str, param: Param, text: str) -> Value:
    try:
        value: Value = param.kind(text)
    except ValueError:
        kind = 'an integer' if param.kind is int else 'a number'
        msg = f'{method} {param.name}={text!r} is not {kind}'
        raise InputError(msg) from None
    if isinstance(value, float) and not math.isfinite(value):
        msg = f'{method} {param.name}={text!r} is not finite'
        raise InputError(msg)
    if err := param.check(value):
        msg = f'{method} {param.name}={text} {err}'
        raise InputError(msg)
    return value


def _parse_step(text: str) -> Refiner:
    method, sep, args = text.partition(':')
    method = method.strip().lower()
    if method not in _METHODS:
        msg = f'unknown refinement method {method!r}; choose from {", ".join(_METHODS)}'
        raise InputError(msg)
    cls = _METHODS[method]
    params = {p.name: p for p in cls.params}
    values: dict[str, Value] = {}
    items = [a.strip() for a in args.split(',')] if sep else []
    if len(items) > len(cls.params):
        names = ','.join(p.name.upper() for p in cls.params) or 'no parameters'
        msg = f'{method} takes {names}, got {len(items)} values'
        raise InputError(msg)
    for i, item in enumerate(items):
        key, eq, raw = item.partition('=')
        if eq:
            name = key.strip().lower()
            if name not in params:
                msg = f'{method} has no parameter {name!r}; it takes {", ".join(params)}'
                raise InputError(msg)
        else:
            name, raw = cls.params[i].name, key
        if name in values:
            msg = f'{method} parameter {name} given twice'
            raise InputError(msg)
        values[name] = _parse_value(method, params[name], raw.strip())
    if missing := [p.name for p in cls.params if p.default is None and p.name not in values]:
        names = ','.join(p.name.upper() for p in cls.params)
        msg = f'{method} needs {names} (missing {", ".join(missing)}), e.g. {method}:21000,21500'
        raise InputError(msg)
    return cls(**values)


def parse_refiner(spec: str) -> Refiner:
    """The refiner a spec names: ``METHOD[:PARAMS][+METHOD[:PARAMS]...]``.

    Args:
        spec: e.g. ``temporal``, ``temporal+clahe``, ``percentile:2,98+bilateral``,
            ``fixed:21000,21500``, ``temporal:clip=0``.

    Returns:
        A single step, or a ``RefinerChain`` for several.

    Raises:
        InputError: Unknown method or bad parameter; the message names the spec and, for
            an unknown method, lists the valid ones.

    """
    try:
        steps = [_parse_step(part) for part in spec.split('+')]
    except InputError as err:
        msg = f'bad refinement {spec!r}: {err}'
        raise InputError(msg) from None
    return steps[0] if len(steps) == 1 else RefinerChain(steps)


__all__ = [
    'DEFAULT_REFINE',
    'REFINE_METHODS',
    'Bilateral',
    'Clahe',
    'Equalize',
    'Fixed',
    'Frame',
    'Gaussian',
    'Image8',
    'MinMax',
    'Param',
    'Percentile',
    'Rearrange',
    'Refiner',
    'RefinerChain',
    'Temporal',
    'describe_refiners',
    'parse_refiner',
]
