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

from dataclasses import dataclass, field

import cv2
import numpy as np
import numpy.typing as npt

from thermbench.sim.scene import Hits, Scene
from thermbench.sim.texture import fbm

F32 = npt.NDArray[np.float32]
U16 = npt.NDArray[np.uint16]


def _material_table(scene: Scene, hits: Hits, attr: str, missing: float) -> F32:
    values = np.array([getattr(m, attr) for m in scene.materials] + [missing], dtype=np.float32)
    return values[hits.material]  # index -1 picks ``missing``


def _texture_seed(scene: Scene, hits: Hits, salt: int) -> npt.NDArray[np.uint32]:
    return (hits.material.astype(np.int64) * 7919 + scene.seed * 104729 + salt).astype(np.uint32)


def apparent_temperature(scene: Scene, hits: Hits) -> F32:
    """Brightness temperature (degrees Celsius) each pixel of the thermal camera sees.

    Surface temperature is the material's mean, a vertical gradient, a large blotchy and a
    fine surface-anchored pattern and the joints; low-emissivity surfaces mostly reflect
    ``scene.reflected_c`` (aluminium foil reads cold). Misses see the sky (``scene.sky_c``),
    or the reflected temperature where the scene has no sky.
    """
    u, v = hits.surface_uv()
    seed = _texture_seed(scene, hits, 1)
    scale = _material_table(scene, hits, 'temperature_scale_m', 1.0)
    amp = _material_table(scene, hits, 'temperature_texture_k', 0.0)
    fine = fbm(u / scale, v / scale, seed, octaves=3)
    coarse = fbm(u / (6 * scale), v / (6 * scale), seed + np.uint32(17), octaves=2)
    sky = scene.reflected_c if scene.sky_c is None else scene.sky_c
    temp = _material_table(scene, hits, 'temperature_c', sky)
    temp = temp + amp * (fine + 2.0 * coarse)
    temp += _material_table(scene, hits, 'temperature_gradient_k_per_m', 0.0) * (
        hits.point[..., 2] - np.float32(1.2)
    )
    temp += _seam_field(scene, hits, u, v) * _material_table(scene, hits, 'seam_k', 0.0)
    eps = _material_table(scene, hits, 'emissivity', 1.0)
    return (eps * temp + (1 - eps) * np.float32(scene.reflected_c)).astype(np.float32)


def _seam_field(scene: Scene, hits: Hits, u: F32, v: F32) -> F32:
    spacing = _material_table(scene, hits, 'seam_spacing_m', 0.0)
    out = np.zeros(u.shape, dtype=np.float32)
    has = spacing > 0
    if np.any(has):
        sp = spacing[has]
        width = np.float32(0.012)
        su = np.clip(1 - np.abs(u[has] / sp - np.round(u[has] / sp)) * sp / width, 0, 1)
        sv = np.clip(1 - np.abs(v[has] / sp - np.round(v[has] / sp)) * sp / width, 0, 1)
        out[has] = np.maximum(su, sv)
    return out


def albedo_rgb(scene: Scene, hits: Hits) -> F32:
    """Visible reflectance per pixel and channel, (H, W, 3) in [0, 1]; misses: ``scene.sky_rgb``."""
    u, v = hits.surface_uv()
    seed = _texture_seed(scene, hits, 2)
    scale = _material_table(scene, hits, 'albedo_scale_m', 1.0)
    pattern = fbm(u / scale, v / scale, seed, octaves=3)
    base = _material_table(scene, hits, 'albedo', 1.0)  # times the sky's colour
    tex = _material_table(scene, hits, 'albedo_texture', 0.0)
    alb = base * (1 + tex * pattern) + _seam_field(scene, hits, u, v) * _material_table(
        scene, hits, 'seam_albedo', 0.0
    )
    tints = np.array([m.tint for m in scene.materials] + [scene.sky_rgb], dtype=np.float32)
    out: F32 = np.clip(alb[..., None] * tints[hits.material], 0.0, 1.0).astype(np.float32)
    return out


def illuminance(scene: Scene, hits: Hits) -> F32:
    """Light falling on each hit: the ambient level plus every lamp (no shadows), (H, W)."""
    light = np.full(hits.depth_m.shape, np.float32(scene.ambient), dtype=np.float32)
    for lamp in scene.lamps:
        d2 = np.sum((hits.point - np.asarray(lamp.position, np.float32)) ** 2, axis=-1)
        light += np.float32(lamp.power) / np.maximum(d2, np.float32(0.3))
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
        signal = albedo_rgb(scene, hits) * illuminance(scene, hits)[..., None]
        target = 0.18 / max(float(np.mean(signal)), 1e-6)
        want = float(np.clip(target, 0.05, self.max_gain))
        self._gain = want if self._gain is None else 0.8 * self._gain + 0.2 * want
        electrons = np.clip(signal, 0, 4) * np.float32(self.full_well_e / self.max_gain)
        noisy = (
            electrons
            + np.sqrt(electrons) * self.rng.standard_normal(electrons.shape, dtype=np.float32)
            + np.float32(self.read_noise_e)
            * self.rng.standard_normal(electrons.shape, dtype=np.float32)
        )
        linear = noisy * np.float32(self._gain * self.max_gain / self.full_well_e)
        # The black-level clamp: what is darker than the sensor's pedestal reads 0.
        linear = np.clip(linear - np.float32(self.black_level), 0, 1)
        rgb: npt.NDArray[np.uint8] = np.rint(255 * linear ** np.float32(1 / 2.2)).astype(np.uint8)
        return rgb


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
        valid &= _material_table(scene, hits, 'depth_valid', 0.0) > 0.5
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
