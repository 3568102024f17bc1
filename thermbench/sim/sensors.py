"""Sensor models: what a FLIR-Boson-like thermal core, an RGB camera and an active-stereo
depth camera make of a ray-cast scene.

The thermal model is calibrated to real Boson 320 RAW16 frames (``tests/data/boson_usb``,
docs/simulation.md): a raw level near 21,000 counts, about 50 counts per kelvin, a scene
spanning a few hundred counts, temporal noise of about 2.6 counts, column stripes of about
3 counts, and a non-radiometric offset that drifts with the camera's own temperature until
a flat-field correction (FFC) freezes the stream for a few frames and removes the drift
in one jump. It deliberately does not model radiometry beyond a linearised response: the
goal is raw frames that are hard in the way real ones are, not a radiometric simulator.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, TypeVar

import cv2
import numpy as np
import numpy.typing as npt

from thermbench.sim.scene import Hits, Quad, Scene
from thermbench.sim.texture import MAX_GROUPS, LatticeTables, fbm

if TYPE_CHECKING:
    from thermbench.geometry import FloatArray

F32 = npt.NDArray[np.float32]
U16 = npt.NDArray[np.uint16]
_Scalar = TypeVar('_Scalar', bound=np.generic)


class _Materials:
    """Per-pixel lookups of material properties for one set of hits.

    The pixel-to-material index is converted once; per-material constants (and anything
    computed from them alone) are looked up as tables, which gives the same float32 values
    as computing them pixel by pixel.
    """

    def __init__(self, scene: Scene, hits: Hits) -> None:
        self.scene = scene
        n = len(scene.materials)
        # Index -1 (a miss) picks the last entry, the value for ``missing``.
        self.index = np.where(hits.material < 0, n, hits.material).astype(np.intp)
        self._group: npt.NDArray[np.uint8] | None = None

    def values(self, attr: str, missing: float) -> F32:
        """The table of ``attr`` per material, ``missing`` last (float32)."""
        return np.array(
            [getattr(m, attr) for m in self.scene.materials] + [missing], dtype=np.float32
        )

    def take(self, table: npt.NDArray[_Scalar]) -> npt.NDArray[_Scalar]:
        """``table`` (per material, then the miss) looked up for every pixel."""
        out: npt.NDArray[_Scalar] = np.take(table, self.index, axis=0)
        return out

    def field(self, attr: str, missing: float) -> F32:
        """``attr`` of each pixel's material, ``missing`` where nothing was hit."""
        return self.take(self.values(attr, missing))

    def texture_seeds(self, salt: int) -> npt.NDArray[np.uint32]:
        """The texture seed of each material, then the miss (``salt`` tells textures apart)."""
        ids = np.append(np.arange(len(self.scene.materials), dtype=np.int64), -1)
        seeds: npt.NDArray[np.uint32] = (ids * 7919 + self.scene.seed * 104729 + salt).astype(
            np.uint32
        )
        return seeds

    def lattice(
        self, seeds: npt.NDArray[np.uint32], scale: F32, octaves: int
    ) -> tuple[LatticeTables | None, npt.NDArray[np.uint8] | None]:
        """Noise tables of each material's surfaces (``seeds`` and ``scale`` per material,
        then the miss) and each pixel's material as their group; None where the scene has
        too many materials for them."""
        if len(seeds) > MAX_GROUPS:
            return None, None
        if self._group is None:
            self._group = self.index.astype(np.uint8)
        tables = _lattice_tables(tuple(self.scene.quads), seeds.tobytes(), scale.tobytes(), octaves)
        return tables, self._group


def _texture_extents(quads: tuple[Quad, ...], groups: int) -> tuple[FloatArray, FloatArray]:
    """The (u, v) range (metres) of each material's surfaces, then of a miss, (groups, 2).

    A miss sees the camera's own position as its surface point (its normal axis is x, so
    u, v are y, z), so its range is the scene's bounding box; a material without surfaces
    has none (NaN).
    """
    lo = np.full((groups, 2), np.nan)
    hi = np.full((groups, 2), np.nan)
    for q in quads:
        m = q.material
        lo[m] = np.fmin(lo[m], q.lo)
        hi[m] = np.fmax(hi[m], q.hi)
    if quads:
        corners = np.array([[q.offset, *q.lo] for q in quads] + [[q.offset, *q.hi] for q in quads])
        axes = np.array([q.axis for q in quads] * 2)
        world = np.empty_like(corners)
        for a in range(3):
            b, c = [k for k in range(3) if k != a]
            sel = axes == a
            world[sel, a], world[sel, b], world[sel, c] = corners[sel].T
        lo[-1], hi[-1] = world.min(axis=0)[1:], world.max(axis=0)[1:]
    return lo, hi


@functools.lru_cache(maxsize=4)
def _lattice_tables(
    quads: tuple[Quad, ...], seeds: bytes, scale: bytes, octaves: int
) -> LatticeTables:
    """``LatticeTables`` of the materials' surfaces for texture seeds and scales (per
    material, then the miss), kept for the frames that follow."""
    seed_table = np.frombuffer(seeds, dtype=np.uint32)
    scale_table = np.frombuffer(scale, dtype=np.float32).astype(np.float64)
    lo, hi = _texture_extents(quads, len(seed_table))
    return LatticeTables(seed_table, lo / scale_table[:, None], hi / scale_table[:, None], octaves)


def apparent_temperature(scene: Scene, hits: Hits) -> F32:
    """Brightness temperature (degrees Celsius) each pixel of the thermal camera sees.

    Surface temperature is the material's mean, a vertical gradient, a large blotchy and a
    fine surface-anchored pattern and the joints; low-emissivity surfaces mostly reflect
    ``scene.reflected_c`` (aluminium foil reads cold). Misses see the sky (``scene.sky_c``),
    or the reflected temperature where the scene has no sky.
    """
    mats = _Materials(scene, hits)
    u, v = hits.surface_uv()
    seeds = mats.texture_seeds(1)
    seed = mats.take(seeds)
    scale = mats.values('temperature_scale_m', 1.0)
    fine_scale, coarse_scale = mats.take(scale), mats.take(6 * scale)
    tables, group = mats.lattice(seeds, scale, 3)
    fine = fbm(u / fine_scale, v / fine_scale, seed, octaves=3, lattice=tables, group=group)
    seed += np.uint32(17)
    tables, group = mats.lattice(seeds + np.uint32(17), 6 * scale, 2)
    coarse = fbm(u / coarse_scale, v / coarse_scale, seed, octaves=2, lattice=tables, group=group)
    # temp + amp * (fine + 2 coarse) + gradient * (z - 1.2) + seam * seam_k, as float32.
    coarse *= np.float32(2.0)
    fine += coarse
    fine *= mats.field('temperature_texture_k', 0.0)
    sky = scene.reflected_c if scene.sky_c is None else scene.sky_c
    temp = mats.field('temperature_c', sky)
    temp += fine
    height = np.subtract(hits.point[..., 2], np.float32(1.2), out=coarse)
    height *= mats.field('temperature_gradient_k_per_m', 0.0)
    temp += height
    seam = _seam_field(mats, u, v)
    seam *= mats.field('seam_k', 0.0)
    temp += seam
    # eps * temp + (1 - eps) * reflected.
    eps = mats.values('emissivity', 1.0)
    temp *= mats.take(eps)
    temp += mats.take((1 - eps) * np.float32(scene.reflected_c))
    return temp


def _seam_field(mats: _Materials, u: F32, v: F32) -> F32:
    spacing = mats.field('seam_spacing_m', 0.0)
    out = np.zeros(u.shape, dtype=np.float32)
    has = spacing > 0
    if np.any(has):
        sp = spacing[has]
        width = np.float32(0.012)
        su = _seam_profile(u[has], sp, width)
        sv = _seam_profile(v[has], sp, width)
        out[has] = np.maximum(su, sv, out=su)
    return out


def _seam_profile(x: F32, spacing: F32, width: np.float32) -> F32:
    """``clip(1 - |x / s - round(x / s)| * s / width, 0, 1)``: 1 on a joint, 0 off it."""
    q = x / spacing
    dist = np.round(q)
    np.subtract(q, dist, out=dist)
    np.abs(dist, out=dist)
    dist *= spacing
    dist /= width
    np.subtract(1, dist, out=dist)
    return np.clip(dist, 0, 1, out=dist)


def albedo_rgb(scene: Scene, hits: Hits) -> F32:
    """Visible reflectance per pixel and channel, (H, W, 3) in [0, 1]; misses: ``scene.sky_rgb``."""
    mats = _Materials(scene, hits)
    u, v = hits.surface_uv()
    seeds = mats.texture_seeds(2)
    scales = mats.values('albedo_scale_m', 1.0)
    scale = mats.take(scales)
    tables, group = mats.lattice(seeds, scales, 3)
    pattern = fbm(u / scale, v / scale, mats.take(seeds), octaves=3, lattice=tables, group=group)
    # base * (1 + tex * pattern) + seam * seam_albedo, as float32.
    pattern *= mats.field('albedo_texture', 0.0)
    np.add(1, pattern, out=pattern)
    pattern *= mats.field('albedo', 1.0)  # a miss: times the sky's colour
    seam = _seam_field(mats, u, v)
    seam *= mats.field('seam_albedo', 0.0)
    pattern += seam
    tints = np.array([m.tint for m in scene.materials] + [scene.sky_rgb], dtype=np.float32)
    # pattern[..., None] * tint, one channel at a time (a 3-wide broadcast is slow).
    out: F32 = np.empty((*pattern.shape, 3), dtype=np.float32)
    for c in range(3):
        np.multiply(pattern, mats.take(np.ascontiguousarray(tints[:, c])), out=out[..., c])
    return np.clip(out, 0.0, 1.0, out=out)


def illuminance(scene: Scene, hits: Hits) -> F32:
    """Light falling on each hit: the ambient level plus every lamp (no shadows), (H, W)."""
    light = np.full(hits.depth_m.shape, np.float32(scene.ambient), dtype=np.float32)
    planes = [np.ascontiguousarray(hits.point[..., k]) for k in range(3)]
    d2 = np.empty_like(light)
    tmp = np.empty_like(light)
    for lamp in scene.lamps:
        # The squared distance, summed over x, y, z in that order.
        for k, (plane, at) in enumerate(zip(planes, lamp.position, strict=True)):
            np.subtract(plane, np.float32(at), out=tmp)
            np.square(tmp, out=tmp)
            if k == 0:
                d2[...] = tmp
            else:
                d2 += tmp
        np.maximum(d2, np.float32(0.3), out=d2)
        np.divide(np.float32(lamp.power), d2, out=d2)
        light += d2
    return light


@dataclass(frozen=True)
class ThermalModel:
    """Parameters of the thermal core; the defaults follow a FLIR Boson 320 (see module doc).

    Attributes:
        level_counts: Raw counts of a 21 degC scene right after an FFC.
        counts_per_k: Responsivity.
        temporal_noise: Standard deviation of per-frame noise (counts).
        column_fpn: Standard deviation of column stripes (counts).
        pixel_fpn: Standard deviation of per-pixel fixed offsets (counts).
        vignetting: Loss of responsivity at the image corners (fraction).
        drift_counts_per_k: Offset change per kelvin the camera warms up since the last FFC.
        narcissus_counts_per_k: Radial offset (corners) per kelvin of camera warm-up.
        warmup_k: How much the camera warms up in all after power-on.
        warmup_tau_s: Time constant of the warm-up.
        wander_counts: Random walk of the frame level per sqrt(second).
        ffc_interval_s: Seconds between flat-field corrections.
        ffc_first_s: Time of the first FFC; None picks ``min(interval, 0.45 * duration)``
            (a recently powered-up camera calibrates soon after a recording starts).
        ffc_freeze_s: How long the stream freezes during an FFC.
        blur_px: Optics blur (Gaussian sigma at 320 px width; scaled with resolution).

    """

    level_counts: float = 21000.0
    counts_per_k: float = 50.0
    temporal_noise: float = 2.6
    column_fpn: float = 3.0
    pixel_fpn: float = 1.5
    vignetting: float = 0.08
    drift_counts_per_k: float = 120.0
    narcissus_counts_per_k: float = 25.0
    warmup_k: float = 10.0
    warmup_tau_s: float = 240.0
    wander_counts: float = 1.7
    ffc_interval_s: float = 60.0
    ffc_first_s: float | None = None
    ffc_freeze_s: float = 0.3
    blur_px: float = 0.6


@dataclass
class ThermalSensor:
    """A stateful thermal core: call ``capture`` with frames in time order.

    Attributes:
        width: Image width (pixels).
        height: Image height (pixels).
        model: The sensor parameters.
        rng: This sensor's random stream (noise, fixed pattern, FFC residuals).
        duration_s: Length of the recording (places the first FFC).
        ffc_times_s: When FFCs start (filled in from the model).

    """

    width: int
    height: int
    model: ThermalModel
    rng: np.random.Generator
    duration_s: float
    ffc_times_s: list[float] = field(default_factory=list)

    def __post_init__(self) -> None:
        m, rng = self.model, self.rng
        first = m.ffc_first_s
        if first is None:
            first = min(m.ffc_interval_s, 0.45 * self.duration_s)
        self.ffc_times_s = [float(t) for t in np.arange(first, self.duration_s, m.ffc_interval_s)]
        yy, xx = np.mgrid[0 : self.height, 0 : self.width].astype(np.float32)
        r2 = ((xx - self.width / 2) ** 2 + (yy - self.height / 2) ** 2) / (
            (self.width / 2) ** 2 + (self.height / 2) ** 2
        )
        self._r2 = r2.astype(np.float32)
        self._gain = (
            m.counts_per_k * (1 - m.vignetting * r2) * (1 + 0.003 * rng.standard_normal(r2.shape))
        ).astype(np.float32)
        self._fpn = self._fixed_pattern(rng)
        self._power_on_s = float(rng.uniform(20.0, 90.0))  # camera on before recording
        self._cam_at_ffc = self.camera_temperature(0.0)
        self._residual = 0.0
        self._wander = 0.0
        self._last_t: float | None = None
        self._next_ffc = 0
        self._frozen: U16 | None = None
        self._freeze_until = -np.inf

    def _fixed_pattern(self, rng: np.random.Generator) -> F32:
        m = self.model
        cols = m.column_fpn * rng.standard_normal(self.width).astype(np.float32)
        pix = m.pixel_fpn * rng.standard_normal((self.height, self.width)).astype(np.float32)
        return (cols[None, :] + pix).astype(np.float32)

    def camera_temperature(self, t_s: float) -> float:
        """Camera-core warm-up (kelvin above ambient) at ``t_s`` seconds into the recording."""
        m = self.model
        return m.warmup_k * (1 - float(np.exp(-(t_s + self._power_on_s) / m.warmup_tau_s)))

    def capture(self, t_s: float, temperature_c: F32) -> U16:
        """The raw16 frame the core outputs at ``t_s`` for a scene of ``temperature_c``."""
        m, rng = self.model, self.rng
        if t_s < self._freeze_until and self._frozen is not None:
            # The shutter is closed: the core repeats the last frame it had, bit for bit.
            return self._frozen
        if self._next_ffc < len(self.ffc_times_s) and t_s >= self.ffc_times_s[self._next_ffc]:
            self._next_ffc += 1
            self._freeze_until = self.ffc_times_s[self._next_ffc - 1] + m.ffc_freeze_s
            # The FFC measures the current offsets against the shutter and removes the drift;
            # a small residual and partly renewed column pattern remain.
            self._cam_at_ffc = self.camera_temperature(t_s)
            self._residual = float(rng.normal(0.0, 6.0))
            self._fpn = (0.7 * self._fpn + 0.3 * self._fixed_pattern(rng)).astype(np.float32)
            if self._frozen is not None:
                return self._frozen
        dt = 0.0 if self._last_t is None else max(t_s - self._last_t, 0.0)
        self._last_t = t_s
        self._wander = 0.98 ** (dt * 30) * self._wander + m.wander_counts * np.sqrt(dt) * float(
            rng.standard_normal()
        )
        warm = self.camera_temperature(t_s) - self._cam_at_ffc
        sigma = m.blur_px * self.width / 320
        scene = cv2.GaussianBlur(temperature_c, (0, 0), sigma) if sigma > 0.2 else temperature_c
        counts = (
            m.level_counts
            + self._gain * (scene - np.float32(21.0))
            + np.float32(m.drift_counts_per_k * warm + self._residual + self._wander)
            + np.float32(m.narcissus_counts_per_k * warm) * self._r2
            + self._fpn
            + np.float32(m.temporal_noise) * rng.standard_normal(scene.shape, dtype=np.float32)
        )
        frame: U16 = np.clip(np.rint(counts), 0, 65535).astype(np.uint16)
        self._frozen = frame
        return frame


@dataclass
class ColorSensor:
    """An RGB camera with auto exposure capped at a maximum gain, shot and read noise.

    In a lit room the exposure settles on a mid-grey image; in the dark it runs into its
    gain limit and the image is nearly black and noisy, as a real camera's is.
    """

    rng: np.random.Generator
    max_gain: float = 6.0
    full_well_e: float = 20000.0
    read_noise_e: float = 3.0
    black_level: float = 0.012
    _gain: float | None = None

    def capture(self, scene: Scene, hits: Hits) -> npt.NDArray[np.uint8]:
        """The rgb8 frame for these hits."""
        signal = albedo_rgb(scene, hits)
        light = illuminance(scene, hits)
        for c in range(3):  # signal *= light[..., None], a channel at a time
            signal[..., c] *= light
        target = 0.18 / max(float(np.mean(signal)), 1e-6)
        want = float(np.clip(target, 0.05, self.max_gain))
        self._gain = want if self._gain is None else 0.8 * self._gain + 0.2 * want
        electrons = np.clip(signal, 0, 4, out=signal)
        electrons *= np.float32(self.full_well_e / self.max_gain)
        # electrons + sqrt(electrons) * shot + read_noise * read, as float32.
        noisy = self.rng.standard_normal(electrons.shape, dtype=np.float32)
        noisy *= np.sqrt(electrons)
        noisy += electrons
        read = self.rng.standard_normal(electrons.shape, dtype=np.float32)
        read *= np.float32(self.read_noise_e)
        noisy += read
        linear = noisy
        linear *= np.float32(self._gain * self.max_gain / self.full_well_e)
        # The black-level clamp: what is darker than the sensor's pedestal reads 0.
        linear -= np.float32(self.black_level)
        np.clip(linear, 0, 1, out=linear)
        return _gamma_encode(linear)


#: The colour camera's output gamma (sRGB-like), as float32 like the pixels it applies to.
_GAMMA = np.float32(1 / 2.2)
_ONE_BITS = 0x3F800000  # the bit pattern of float32 1.0


def _gamma_direct(linear: F32) -> npt.NDArray[np.uint8]:
    """``rint(255 * linear ** (1 / 2.2))`` as uint8: the definition of the colour output."""
    out: npt.NDArray[np.uint8] = np.rint(255 * linear**_GAMMA).astype(np.uint8)
    return out


@functools.cache
def _gamma_steps() -> tuple[int, npt.NDArray[np.uint8], npt.NDArray[np.uint32]] | None:
    """Tables that give ``_gamma_direct`` of a float32 in [0, 1] from its bit pattern.

    The output is an integer step function of the input, and float32 bit patterns of
    non-negative numbers are ordered like the numbers: the 255 steps are found by bisection
    with this machine's own ``np.power`` and checked against it on every input within 512
    representable numbers of each step (a power function off by hundreds of units in the
    last place is the only way to disagree further out). Bucketed by the top bits, each
    bucket holds at most one step: ``(shift, level at bucket start, step in bucket)``.
    None when a check fails (the direct formula is used then).
    """
    levels = np.arange(1, 256)
    lo = np.zeros(255, dtype=np.int64)
    hi = np.full(255, _ONE_BITS, dtype=np.int64)
    while np.any(hi - lo > 1):
        mid = (lo + hi) // 2
        up = _gamma_direct(mid.astype(np.uint32).view(np.float32)) >= levels
        hi, lo = np.where(up, mid, hi), np.where(up, lo, mid)
    steps = hi.astype(np.uint32)
    if _gamma_direct(np.zeros(1, np.float32))[0] != 0 or np.any(np.diff(steps) <= 0):
        return None
    near = (steps[:, None].astype(np.int64) + np.arange(-512, 513)).ravel()
    near = near[(near >= 0) & (near <= _ONE_BITS)].astype(np.uint32)
    by_steps = np.searchsorted(steps, near, side='right').astype(np.uint8)
    if not np.array_equal(by_steps, _gamma_direct(near.view(np.float32))):
        return None
    for shift in range(16, 8, -1):
        bucket = steps >> np.uint32(shift)
        if np.all(np.diff(bucket) > 0):
            break
    else:
        return None
    starts = np.arange((_ONE_BITS >> shift) + 1, dtype=np.uint32) << np.uint32(shift)
    start_level = np.searchsorted(steps, starts, side='right').astype(np.uint8)
    step_in = np.full(len(starts), np.iinfo(np.uint32).max, dtype=np.uint32)
    inside = steps > starts[bucket]
    step_in[bucket[inside]] = steps[inside]
    return shift, start_level, step_in


def _gamma_encode(linear: F32) -> npt.NDArray[np.uint8]:
    """``_gamma_direct(linear)`` for ``linear`` in [0, 1], from tables where they were built."""
    tables = _gamma_steps()
    bits = np.ascontiguousarray(linear).view(np.uint32)
    if tables is None or bits.size == 0 or int(bits.max()) > _ONE_BITS:
        return _gamma_direct(linear)  # NaN or -0.0: not what the tables cover
    shift, start_level, step_in = tables
    bucket = bits >> np.uint32(shift)
    out: npt.NDArray[np.uint8] = np.take(start_level, bucket)
    out += bits >= np.take(step_in, bucket)
    return out


@dataclass
class DepthSensor:
    """An active-stereo depth camera like a RealSense D4xx, aligned to the colour camera.

    Depth is measured as disparity on the stereo imagers (their own focal length, whatever
    the output resolution): the error is a fraction of a pixel of disparity, so it grows
    with the square of the range, and values fall on the 1/32-pixel disparity steps a D4xx
    reports, converted to whole millimetres. Nothing beyond ``max_range_m`` or closer than
    ``min_range_m``; depth edges, surfaces the projector cannot use
    (``Material.depth_valid``) and random blobs are holes.
    """

    rng: np.random.Generator
    fx: float
    stereo_fx: float = 385.0
    baseline_m: float = 0.05
    subpixel: float = 0.08
    disparity_step: float = 1 / 32
    min_range_m: float = 0.25
    max_range_m: float = 6.0
    hole_fraction: float = 0.02

    def capture(self, scene: Scene, hits: Hits) -> U16:
        """The 16UC1 depth frame (millimetres, 0 = no data) for these hits."""
        z = hits.depth_m
        valid = np.isfinite(z) & (z > self.min_range_m) & (z < self.max_range_m)
        valid &= _Materials(scene, hits).field('depth_valid', 0.0) > 0.5
        zf = np.where(valid, z, 1.0).astype(np.float32)
        fb = np.float32(self.stereo_fx * self.baseline_m)
        # Stereo matching errors are correlated over the matching window.
        noise = cv2.GaussianBlur(
            self.rng.standard_normal(zf.shape).astype(np.float32), (0, 0), 1.0
        ) * np.float32(3.5)
        disparity = fb / zf + np.float32(self.subpixel) * noise
        step = np.float32(self.disparity_step)
        disparity = np.maximum(np.rint(disparity / step) * step, step)
        measured = fb / disparity
        # Stereo matching fails across depth discontinuities: edges become holes.
        zv = np.where(valid, zf, 0).astype(np.float32)
        grad = np.maximum(
            np.abs(cv2.Sobel(zv, cv2.CV_32F, 1, 0, ksize=3)),
            np.abs(cv2.Sobel(zv, cv2.CV_32F, 0, 1, ksize=3)),
        )
        # Sobel is 8x the per-pixel step: a step of over 10 % of the range is an edge.
        valid &= grad < np.float32(0.8) * zv
        blobs = cv2.GaussianBlur(self.rng.standard_normal(zf.shape).astype(np.float32), (0, 0), 2.5)
        valid &= blobs < np.quantile(blobs, 1 - self.hole_fraction)
        # The left band that only one of the two imagers sees (RealSense's invalid band).
        band = round(self.fx * self.baseline_m / self.max_range_m)
        valid[:, :band] = False
        mm = np.where(valid, np.rint(measured * 1000), 0)
        return np.clip(mm, 0, 65535).astype(np.uint16)
