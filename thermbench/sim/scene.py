"""Scenes of axis-aligned rectangles and boxes, ray cast in numpy.

Rooms, corridors, streets and the objects in them are built from axis-aligned rectangles
(``Quad``); a box is six of them. That is enough for the paper's indoor scenarios and a
street (the sky is what a ray that hits nothing sees: it is at infinity), keeps
the ray cast a handful of vectorised array operations per rectangle, and gives every hit
two in-plane world coordinates that anchor the procedural textures to the surface.

What a surface looks like (temperature, emissivity, albedo) lives in ``Material``; how a
sensor turns that into counts or colour lives in ``thermbench.sim.sensors``.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from thermbench.geometry import FloatArray, Intrinsics, invert
from thermbench.io.calibration import undistort_points

F32 = npt.NDArray[np.float32]


@dataclass(frozen=True)
class Material:
    """How a surface appears to the thermal camera, the colour camera and the depth camera.

    Attributes:
        name: A label, e.g. ``wall`` or ``foil``.
        temperature_c: Mean surface temperature in degrees Celsius.
        temperature_texture_k: Amplitude of the fine temperature pattern (kelvin).
        temperature_scale_m: Feature size of that pattern (metres).
        temperature_gradient_k_per_m: Vertical temperature gradient (warm air rises).
        emissivity: Thermal emissivity; the rest of the radiance is the reflected scene.
        albedo: Mean visible reflectance in [0, 1].
        albedo_texture: Amplitude of the visible pattern (fraction of the albedo).
        albedo_scale_m: Feature size of the visible pattern (metres).
        tint: Relative RGB colour.
        seam_spacing_m: Joints (tiles, panels) every so many metres; 0 for none.
        seam_k: Temperature of the joints relative to the surface (kelvin).
        seam_albedo: Albedo change on the joints.
        depth_valid: False for surfaces an active-stereo camera cannot measure (mirrors, foil).

    """

    name: str
    temperature_c: float = 21.0
    temperature_texture_k: float = 0.25
    temperature_scale_m: float = 0.08
    temperature_gradient_k_per_m: float = 0.3
    emissivity: float = 0.95
    albedo: float = 0.5
    albedo_texture: float = 0.35
    albedo_scale_m: float = 0.12
    tint: tuple[float, float, float] = (1.0, 1.0, 1.0)
    seam_spacing_m: float = 0.0
    seam_k: float = 0.0
    seam_albedo: float = 0.0
    depth_valid: bool = True


@dataclass(frozen=True)
class Quad:
    """An axis-aligned rectangle: ``axis`` is its normal axis (0 x, 1 y, 2 z) at ``offset``.

    ``lo`` and ``hi`` bound it along the other two axes, in increasing axis order (for
    ``axis=1`` these are x then z).
    """

    axis: int
    offset: float
    lo: tuple[float, float]
    hi: tuple[float, float]
    material: int


@dataclass(frozen=True)
class Lamp:
    """A point light for the colour camera; ``power`` is its illuminance at 1 m."""

    position: tuple[float, float, float]
    power: float


@dataclass
class Scene:
    """Geometry, materials and light of one scenario.

    Attributes:
        quads: Every rectangle of the scene.
        materials: Indexed by ``Quad.material``.
        lamps: Point lights (colour camera only; lamps are hot objects in thermal if modelled).
        ambient: Illuminance everywhere (0.01 is a dark room, 1.0 a lit one).
        reflected_c: Temperature that low-emissivity surfaces reflect (degrees Celsius).
        seed: Seeds the surface textures.
        sky_c: What the thermal camera sees where a ray hits nothing: the sky at infinity
            outdoors (a clear sky reads far below the air temperature); None sees
            ``reflected_c`` (indoors every ray hits a surface).
        sky_rgb: The colour of those rays in the colour camera (times ``ambient``); black
            by default.

    """

    quads: list[Quad] = field(default_factory=list)
    materials: list[Material] = field(default_factory=list)
    lamps: list[Lamp] = field(default_factory=list)
    ambient: float = 1.0
    reflected_c: float = 10.0
    seed: int = 0
    sky_c: float | None = None
    sky_rgb: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def material(self, mat: Material) -> int:
        """Register a material and return its index."""
        self.materials.append(mat)
        return len(self.materials) - 1

    def add_quad(
        self,
        axis: int,
        offset: float,
        lo: tuple[float, float],
        hi: tuple[float, float],
        material: int,
    ) -> None:
        """Add one rectangle (see ``Quad``)."""
        self.quads.append(Quad(axis, float(offset), lo, hi, material))

    def add_box(
        self,
        lo: tuple[float, float, float],
        hi: tuple[float, float, float],
        material: int,
        *,
        open_faces: tuple[str, ...] = (),
    ) -> None:
        """Add the six faces of an axis-aligned box (a room is a box seen from inside).

        ``open_faces`` leaves faces out: ``-x +x -y +y -z +z``.
        """
        for axis in range(3):
            others = [a for a in range(3) if a != axis]
            flo = (lo[others[0]], lo[others[1]])
            fhi = (hi[others[0]], hi[others[1]])
            name = 'xyz'[axis]
            if f'-{name}' not in open_faces:
                self.add_quad(axis, lo[axis], flo, fhi, material)
            if f'+{name}' not in open_faces:
                self.add_quad(axis, hi[axis], flo, fhi, material)


@dataclass
class Hits:
    """What each pixel's ray hit.

    Attributes:
        depth_m: Distance along the optical axis (z), ``inf`` where nothing was hit; (H, W).
        distance_m: Euclidean distance from the camera centre; (H, W).
        material: Material index, -1 where nothing was hit; (H, W) int16.
        axis: Normal axis of the surface hit; (H, W) int8.
        point: World coordinates of the hit; (H, W, 3) float32 (from ``cast``, a view of
            one contiguous plane per coordinate).

    """

    depth_m: F32
    distance_m: F32
    material: npt.NDArray[np.int16]
    axis: npt.NDArray[np.int8]
    point: F32

    def surface_uv(self) -> tuple[F32, F32]:
        """The two in-plane world coordinates of each hit (texture coordinates, metres)."""
        x, y, z = self.point[..., 0], self.point[..., 1], self.point[..., 2]
        u = np.where(self.axis == 0, y, x)
        v = np.where(self.axis == 2, y, z)
        return u.astype(np.float32, copy=False), v.astype(np.float32, copy=False)


def _corners(quad: Quad) -> FloatArray:
    """The four corners of a quad in world coordinates, in order around it, (4, 3)."""
    b, c = [k for k in range(3) if k != quad.axis]
    out = np.zeros((4, 3))
    out[:, quad.axis] = quad.offset
    out[:, b] = (quad.lo[0], quad.hi[0], quad.hi[0], quad.lo[0])
    out[:, c] = (quad.lo[1], quad.lo[1], quad.hi[1], quad.hi[1])
    return out


_NEAR_M = 1e-3


def _windows(
    quads: list[Quad], t_cam_world: FloatArray, camera: Intrinsics
) -> list[tuple[slice, slice] | None]:
    """The pixel rectangle each quad can cover (clipped at the near plane), None if unseen.

    Every quad's corners are moved into the camera by their own 3x3 product (the rounding
    of a batched product may differ); the clipping and projection that follow are the same
    float64 operations for all quads at once.
    """
    if not quads:
        return []
    rot, shift = t_cam_world[:3, :3], t_cam_world[:3, 3]
    pts = np.stack([(rot @ _corners(q).T).T + shift for q in quads])  # (Q, 4, 3)
    a, b = pts, np.roll(pts, -1, axis=1)  # each edge k -> k + 1 (mod 4)
    front_a, front_b = a[..., 2] > _NEAR_M, b[..., 2] > _NEAR_M
    crosses = front_a != front_b
    with np.errstate(divide='ignore', invalid='ignore'):
        w = (_NEAR_M - a[..., 2]) / (b[..., 2] - a[..., 2])
        clipped = a + w[..., None] * (b - a)
        cand = np.concatenate([pts, clipped], axis=1)  # (Q, 8, 3)
        use = np.concatenate([front_a, crosses], axis=1)
        u = camera.fx * cand[..., 0] / cand[..., 2] + camera.cx
        v = camera.fy * cand[..., 1] / cand[..., 2] + camera.cy
    seen = np.any(use, axis=1).tolist()
    u_lo = np.where(use, u, np.inf).min(axis=1)
    u_hi = np.where(use, u, -np.inf).max(axis=1)
    v_lo = np.where(use, v, np.inf).min(axis=1)
    v_hi = np.where(use, v, -np.inf).max(axis=1)
    out: list[tuple[slice, slice] | None] = []
    for k in range(len(quads)):
        if not seen[k]:
            out.append(None)
            continue
        u0 = max(int(np.floor(u_lo[k])), 0)
        u1 = min(int(np.ceil(u_hi[k])) + 1, camera.width)
        v0 = max(int(np.floor(v_lo[k])), 0)
        v1 = min(int(np.ceil(v_hi[k])) + 1, camera.height)
        out.append(None if u0 >= u1 or v0 >= v1 else (slice(v0, v1), slice(u0, u1)))
    return out


@functools.lru_cache(maxsize=8)
def _camera_rays(camera: Intrinsics) -> tuple[F32, F32]:
    """Unit-z ray of every pixel (H, W, 3) and its length (H, W), float32, read-only."""
    rays = camera.pixel_rays().astype(np.float32)
    length = np.linalg.norm(rays, axis=-1)
    rays.flags.writeable = False
    length.flags.writeable = False
    return rays, length


def cast(scene: Scene, t_world_cam: FloatArray, camera: Intrinsics) -> Hits:
    """Ray cast every pixel of ``camera`` at pose ``t_world_cam`` (camera-to-world, optical).

    Each rectangle is only intersected with the rays of the pixel window its projection
    covers, so small objects cost little however many there are. A camera with lens
    distortion is rendered through its lens (``_cast_through_lens``).

    Returns:
        The nearest hit of each pixel.

    """
    if any(camera.distortion):
        return _cast_through_lens(scene, t_world_cam, camera)
    rays_cam, ray_length = _camera_rays(camera)  # (H, W, 3), z = 1
    rot = t_world_cam[:3, :3].astype(np.float32)
    origin = t_world_cam[:3, 3].astype(np.float32)
    dirs = rays_cam @ rot.T  # world direction per pixel, scaled so that depth = t
    planes = [np.ascontiguousarray(dirs[..., k]) for k in range(3)]
    shape = dirs.shape[:2]
    best = np.full(shape, np.inf, dtype=np.float32)
    material = np.full(shape, -1, dtype=np.int16)
    axis_hit = np.zeros(shape, dtype=np.int8)
    windows = _windows(scene.quads, invert(t_world_cam), camera)
    with np.errstate(divide='ignore', invalid='ignore'):
        for quad, win in zip(scene.quads, windows, strict=True):
            if win is None:
                continue
            a = quad.axis
            b, c = [k for k in range(3) if k != a]
            t = np.divide(np.float32(quad.offset) - origin[a], planes[a][win])
            sub_best = best[win]
            hit = t > 1e-3
            hit &= t < sub_best
            # The hit's two in-plane coordinates against the quad's bounds.
            for k, (lo, hi) in ((b, (quad.lo[0], quad.hi[0])), (c, (quad.lo[1], quad.hi[1]))):
                p = np.multiply(t, planes[k][win])
                p += origin[k]
                hit &= p >= lo
                hit &= p <= hi
            np.copyto(sub_best, t, where=hit)
            np.copyto(material[win], quad.material, where=hit)
            np.copyto(axis_hit[win], a, where=hit)
    missed = ~np.isfinite(best)
    safe = np.where(missed, np.float32(0.0), best)
    # One contiguous plane per coordinate (x, y, z), seen as (H, W, 3): the same products
    # and sums as ``safe[..., None] * dirs + origin``, without a 3-wide inner loop.
    planes_xyz = np.empty((3, *shape), dtype=np.float32)
    for k in range(3):
        np.multiply(safe, planes[k], out=planes_xyz[k])
        planes_xyz[k] += origin[k]
    point = planes_xyz.transpose(1, 2, 0)
    distance = safe * ray_length
    distance[missed] = np.inf
    return Hits(best, distance, material, axis_hit, point)


#: A distorted camera looks its pixels up in a pinhole render this many times finer.
LENS_OVERSAMPLE = 2
#: Largest pinhole render (per side, in multiples of the distorted image's) a lens may need.
_MAX_LENS_SPREAD = 6


def _lens_rays(camera: Intrinsics) -> tuple[FloatArray, FloatArray]:
    """Normalised ray (x/z, y/z) of every pixel centre of a distorted camera, each (H, W)."""
    u, v = np.meshgrid(
        np.arange(camera.width, dtype=np.float64), np.arange(camera.height, dtype=np.float64)
    )
    rays = undistort_points(np.stack([u.ravel(), v.ravel()], axis=-1), camera)
    return rays[:, 0].reshape(u.shape), rays[:, 1].reshape(u.shape)


def _cast_through_lens(scene: Scene, t_world_cam: FloatArray, camera: Intrinsics) -> Hits:
    """``cast`` for a camera with lens distortion: what each distorted pixel's ray hits.

    The scene is cast once through a finer pinhole camera that covers every ray of the
    lens; each distorted pixel takes the surface its ray's nearest pinhole sample hit and
    is intersected with that surface's plane along its own exact ray, so depth is exact
    except within a fraction of a pixel of a depth edge.

    Raises:
        ValueError: The lens sees too wide a field to render this way.

    """
    x, y = _lens_rays(camera)
    fx, fy = LENS_OVERSAMPLE * camera.fx, LENS_OVERSAMPLE * camera.fy
    width = int(np.ceil((x.max() - x.min()) * fx)) + 3
    height = int(np.ceil((y.max() - y.min()) * fy)) + 3
    if width > _MAX_LENS_SPREAD * LENS_OVERSAMPLE * camera.width or height > (
        _MAX_LENS_SPREAD * LENS_OVERSAMPLE * camera.height
    ):
        msg = f'the {camera.distortion_model} lens sees too wide a field to simulate'
        raise ValueError(msg)
    pinhole = Intrinsics(
        width, height, fx, fy, 1.0 - float(x.min()) * fx, 1.0 - float(y.min()) * fy
    )
    fine = cast(scene, t_world_cam, pinhole)
    iu = np.clip(np.floor(fx * x + pinhole.cx + 0.5), 0, width - 1).astype(np.int64)
    iv = np.clip(np.floor(fy * y + pinhole.cy + 0.5), 0, height - 1).astype(np.int64)
    material = fine.material[iv, iu]
    axis = fine.axis[iv, iu]
    hit = material >= 0
    rays_cam = np.stack([x, y, np.ones_like(x)], axis=-1)
    dirs = rays_cam @ t_world_cam[:3, :3].T
    origin = t_world_cam[:3, 3]
    # The plane the sample hit: its coordinate along the surface's normal axis.
    offset = np.take_along_axis(fine.point[iv, iu], axis[..., None].astype(np.int64), -1)[..., 0]
    along = np.take_along_axis(dirs, axis[..., None].astype(np.int64), -1)[..., 0]
    start = origin[axis.astype(np.int64)]
    with np.errstate(divide='ignore', invalid='ignore'):
        t = (offset - start) / along
    good = hit & np.isfinite(t) & (t > 1e-3)
    depth = np.where(good, t, fine.depth_m[iv, iu]).astype(np.float64)
    depth[~hit] = np.inf
    safe = np.where(hit, depth, 0.0)
    point = origin + safe[..., None] * dirs
    distance = safe * np.linalg.norm(rays_cam, axis=-1)
    distance[~hit] = np.inf
    return Hits(
        depth.astype(np.float32),
        distance.astype(np.float32),
        material,
        axis,
        point.astype(np.float32),
    )
