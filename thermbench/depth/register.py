"""Sensor depth re-projected into the thermal camera, and depth as TUM PNG values.

The RGB-D camera measures depth in its own image; ORB-SLAM3 needs it in the thermal
image, pixel for pixel. ``register_depth`` moves every measured point into the thermal
camera and z-buffers it there, so where two surfaces land on one thermal pixel the nearer
one wins, and thermal pixels the RGB-D camera could not see (disocclusions, the ring
outside its field of view, its holes) stay 0.

The thermal image is often finer than the depth image's footprint on it (160x128 thermal
from 128x96 depth, or a 50 degree thermal lens against a 69 degree depth camera: about
1.5 to 1.9 thermal pixels per depth pixel), so each depth pixel is splatted over the
thermal pixels its footprint covers. The footprint reaches halfway to each neighbour on
the same surface; where the neighbour is across a depth discontinuity the footprint is
mirrored from the other side (or, failing that, taken from the local magnification at the
pixel's own depth), so no depth is ever spread across an occlusion boundary.

Lens distortion: ``plumb_bob`` and ``equidistant`` coefficients are honoured on both
sides (source pixels undistorted with OpenCV, target pixels distorted with the forward
model), so the registered depth lines up with the raw, distorted thermal image ORB-SLAM3
looks depth up in. Other distortion models with non-zero coefficients are refused.

Deliberately not here: hole filling, smoothing or any depth that was not measured; and
temporal alignment (the caller pairs frames by stamp and says which depth goes with which
thermal frame).
"""

from __future__ import annotations

from functools import lru_cache
from typing import TYPE_CHECKING

import cv2
import numpy as np
import numpy.typing as npt

if TYPE_CHECKING:
    from thermbench.geometry import FloatArray, Intrinsics

F32 = npt.NDArray[np.float32]

#: Neighbouring depth pixels more than this fraction apart are different surfaces. The
#: simulated RealSense (and a real one) already drops steps above 10 % as edges.
MAX_STEP = 0.1
#: Footprints are widened by this much (target pixels) on every side, so rounding and the
#: small rotation between the cameras cannot open hairline gaps between neighbours.
MARGIN_PX = 0.05
#: Nearest depth a target camera can see (metres); anything closer is behind it.
NEAR_M = 1e-3


def _has_distortion(camera: Intrinsics) -> bool:
    return any(abs(float(d)) > 0 for d in camera.distortion)


def _check_model(camera: Intrinsics) -> None:
    if _has_distortion(camera) and camera.distortion_model not in ('plumb_bob', 'equidistant'):
        msg = (
            f'distortion model {camera.distortion_model!r} is not supported for depth '
            'registration (plumb_bob and equidistant are)'
        )
        raise ValueError(msg)


def _source_rays(camera: Intrinsics) -> tuple[F32, F32]:
    """Normalised ray coordinates (x/z, y/z) of every pixel centre, each (H, W), read-only."""
    # Keyed on plain values: a list of coefficients would make the camera unhashable.
    return _rays(
        camera.width,
        camera.height,
        (camera.fx, camera.fy, camera.cx, camera.cy),
        camera.distortion_model,
        tuple(float(d) for d in camera.distortion),
    )


@lru_cache(maxsize=8)
def _rays(
    width: int,
    height: int,
    k: tuple[float, float, float, float],
    model: str,
    distortion: tuple[float, ...],
) -> tuple[F32, F32]:
    fx, fy, cx, cy = k
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    if any(distortion):
        pts = np.stack([u.ravel(), v.ravel()], axis=-1).reshape(-1, 1, 2)
        matrix = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
        coeffs = np.asarray(distortion, dtype=np.float64)
        if model == 'equidistant':
            norm = cv2.fisheye.undistortPoints(pts, matrix, coeffs[:4])
        else:
            norm = cv2.undistortPoints(pts, matrix, coeffs)
        x = norm[:, 0, 0].reshape(u.shape)
        y = norm[:, 0, 1].reshape(u.shape)
    else:
        x = (u - cx) / fx
        y = (v - cy) / fy
    x32, y32 = x.astype(np.float32), y.astype(np.float32)
    x32.setflags(write=False)
    y32.setflags(write=False)
    return x32, y32


def _project(x: F32, y: F32, z: F32, camera: Intrinsics) -> tuple[F32, F32]:
    """Pixel coordinates of camera-frame points with z > 0, distortion applied."""
    x = x / z
    y = y / z
    if _has_distortion(camera):
        d = [np.float32(c) for c in camera.distortion] + [np.float32(0.0)] * 5
        r2 = x * x + y * y
        if camera.distortion_model == 'equidistant':
            r = np.sqrt(r2)
            theta = np.arctan(r)
            t2 = theta * theta
            theta_d = theta * (1 + t2 * (d[0] + t2 * (d[1] + t2 * (d[2] + t2 * d[3]))))
            scale = np.where(r > 1e-9, theta_d / np.maximum(r, np.float32(1e-9)), 1.0)
            x, y = x * scale, y * scale
        else:
            k1, k2, p1, p2, k3 = d[:5]
            radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
            xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
            yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
            x, y = xd, yd
    u: F32 = (np.float32(camera.fx) * x + np.float32(camera.cx)).astype(np.float32)
    v: F32 = (np.float32(camera.fy) * y + np.float32(camera.cy)).astype(np.float32)
    return u, v


def _half_steps(
    fields: tuple[F32, ...], z: F32, valid: npt.NDArray[np.bool_], axis: int
) -> tuple[list[tuple[F32, F32]], npt.NDArray[np.bool_]]:
    """Half the change of each field towards the previous and the next pixel along ``axis``.

    ``fields`` are per-source-pixel quantities in the target (u, v, depth). Returns, per
    field, (towards previous, towards next), and ``ok``. A side whose neighbour is missing
    or on another surface (depth step above ``MAX_STEP``) mirrors the other side; ``ok``
    is False where neither side is continuous (those hold 0 until the fallback).
    """
    lo = (slice(None), slice(None, -1)) if axis == 1 else (slice(None, -1), slice(None))
    hi = (slice(None), slice(1, None)) if axis == 1 else (slice(1, None), slice(None))
    z_lo, z_hi = z[lo], z[hi]
    # cont[k]: pixels k and k + 1 along the axis are on one surface.
    cont = (
        valid[lo]
        & valid[hi]
        & (np.abs(z_hi - z_lo) <= np.float32(MAX_STEP) * np.minimum(z_lo, z_hi))
    )
    has_n = np.zeros(z.shape, dtype=bool)
    has_p = np.zeros(z.shape, dtype=bool)
    has_n[lo] = cont  # pixel k's next neighbour is pair k
    has_p[hi] = cont  # pixel k + 1's previous neighbour is pair k
    no_p, no_n = ~has_p, ~has_n
    out: list[tuple[F32, F32]] = []
    for field in fields:
        half = (field[hi] - field[lo]) * np.float32(0.5)
        nxt = np.zeros(z.shape, dtype=np.float32)
        prv = np.zeros(z.shape, dtype=np.float32)
        nxt[lo] = half
        np.negative(half, out=prv[hi])
        # The surface goes on as it does on the known side (where neither side is known,
        # both stay at the mirror of 0 and ``ok`` says so).
        np.copyto(prv, -nxt, where=no_p)
        np.copyto(nxt, -prv, where=no_n)
        out.append((prv, nxt))
    return out, has_p | has_n


def register_depth(
    depth_m: F32,
    *,
    source: Intrinsics,
    target: Intrinsics,
    t_target_source: FloatArray,
) -> F32:
    """Re-project a depth image into another camera, z-buffered, without inventing depth.

    Args:
        depth_m: (h, w) float32 depth along the source camera's optical axis in metres;
            0 (or a non-finite value) where there is no measurement.
        source: The camera ``depth_m`` is in (the RGB-D camera; h, w must match it).
        target: The camera to register into (the thermal camera).
        t_target_source: 4x4 ``T_target_source`` mapping source-frame points into the
            target frame (optical frames: x right, y down, z forward).

    Returns:
        (target.height, target.width) float32 depth along the target's optical axis in
        metres, 0 where no measured surface is visible.

    Raises:
        ValueError: Shape mismatch, or a distortion model other than plumb_bob/equidistant.

    """
    depth = np.asarray(depth_m)
    if depth.shape != (source.height, source.width):
        shape = 'x'.join(str(n) for n in depth.shape[::-1])
        msg = f'depth is {shape} but the source camera is {source.width}x{source.height}'
        raise ValueError(msg)
    _check_model(source)
    _check_model(target)
    width, height = target.width, target.height
    z = depth.astype(np.float32)
    valid = np.isfinite(z) & (z > 0)
    z = np.where(valid, z, np.float32(0.0))

    rx, ry = _source_rays(source)
    tf = np.asarray(t_target_source, dtype=np.float64)
    r = tf[:3, :3].astype(np.float32)
    t = tf[:3, 3].astype(np.float32)

    def to_target(x: F32, y: F32, zz: F32) -> tuple[F32, F32, F32]:
        """Source-frame ray coordinates (x/z, y/z) at depth zz -> target u, v, depth."""
        zt = zz * (r[2, 0] * x + r[2, 1] * y + r[2, 2]) + t[2]
        zt = np.maximum(zt, np.float32(NEAR_M))
        u, v = _project(
            zz * (r[0, 0] * x + r[0, 1] * y + r[0, 2]) + t[0],
            zz * (r[1, 0] * x + r[1, 1] * y + r[1, 2]) + t[1],
            zt,
            target,
        )
        return u, v, zt

    # One (H, W) component at a time: no (H, W, 3) temporaries. Points at or behind the
    # target's image plane are dropped first (to_target clamps them).
    valid &= z * (r[2, 0] * rx + r[2, 1] * ry + r[2, 2]) + t[2] > np.float32(NEAR_M)
    pu, pv, zt = to_target(rx, ry, np.where(valid, z, np.float32(1.0)))

    # Per axis of the source image: half-steps (towards previous, next neighbour) of the
    # target u, v and depth. The footprint reaches halfway to each neighbour.
    steps = []
    for axis, (dx, dy) in ((1, (1.0 / source.fx, 0.0)), (0, (0.0, 1.0 / source.fy))):
        fields, ok = _half_steps((pu, pv, zt), z, valid, axis)
        lonely = np.nonzero(valid & ~ok)
        if len(lonely[0]):
            # No neighbour on the same surface along this axis: use the magnification at
            # the pixel's own depth (where a neighbour on a surface facing the source
            # camera would land).
            zl = z[lonely]
            mu, mv, mz = to_target(rx[lonely] + np.float32(dx), ry[lonely] + np.float32(dy), zl)
            for (prv, nxt), moved, here in zip(
                fields, (mu, mv, mz), (pu[lonely], pv[lonely], zt[lonely]), strict=True
            ):
                half = (moved - here) * np.float32(0.5)
                prv[lonely], nxt[lonely] = -half, half
        steps.append(fields)
    ((xu_p, xu_n), (xv_p, xv_n), (xz_p, xz_n)), ((yu_p, yu_n), (yv_p, yv_n), (yz_p, yz_n)) = steps

    # The footprint's corners are the sums of one x and one y half-step, so its bounding
    # box is the sum of the per-axis extremes (the cameras are nearly aligned, so the box
    # is barely bigger than the footprint). Pixel centres c with lo <= c < hi are covered.
    m = np.float32(MARGIN_PX)
    x0 = np.ceil(pu + np.minimum(xu_p, xu_n) + np.minimum(yu_p, yu_n) - m)
    x1 = np.ceil(pu + np.maximum(xu_p, xu_n) + np.maximum(yu_p, yu_n) + m)
    y0 = np.ceil(pv + np.minimum(xv_p, xv_n) + np.minimum(yv_p, yv_n) - m)
    y1 = np.ceil(pv + np.maximum(xv_p, xv_n) + np.maximum(yv_p, yv_n) + m)
    zero = np.float32(0.0)
    ix0 = np.clip(np.where(valid, x0, zero), 0, width).astype(np.int64).ravel()
    iy0 = np.clip(np.where(valid, y0, zero), 0, height).astype(np.int64).ravel()
    ix1 = np.clip(np.where(valid, x1, zero), 0, width).astype(np.int64).ravel()
    iy1 = np.clip(np.where(valid, y1, zero), 0, height).astype(np.int64).ravel()
    nx = np.maximum(ix1 - ix0, 0)
    count = nx * np.maximum(iy1 - iy0, 0)  # invalid pixels cover nothing

    # Depth varies across a footprint (a wall seen obliquely): its gradient in the target
    # image, from the full steps J (target u, v per source pixel) and dz: g = J^-T dz.
    ju_x, jv_x, dz_x = xu_n - xu_p, xv_n - xv_p, xz_n - xz_p
    ju_y, jv_y, dz_y = yu_n - yu_p, yv_n - yv_p, yz_n - yz_p
    det = ju_x * jv_y - ju_y * jv_x
    good = valid & (np.abs(det) > np.float32(1e-6))
    inv = np.where(good, np.float32(1.0) / np.where(good, det, np.float32(1.0)), zero)
    gu = ((jv_y * dz_x - jv_x * dz_y) * inv).ravel()
    gv = ((ju_x * dz_y - ju_y * dz_x) * inv).ravel()
    u0, v0, z0 = pu.ravel(), pv.ravel(), zt.ravel()

    # Expand every footprint into its pixels without a Python loop: repeat each sample by
    # its pixel count and number the copies; then keep the nearest sample per pixel.
    total = int(count.sum())
    zbuf = np.full(width * height, np.inf, dtype=np.float32)
    if total:
        owner = np.repeat(np.arange(len(count)), count)
        local = np.arange(total, dtype=np.int64) - (np.cumsum(count) - count)[owner]
        nxo = nx[owner]
        px = ix0[owner] + local % nxo
        py = iy0[owner] + local // nxo
        zo = z0[owner]
        # float32 throughout: a float64 operand would put minimum.at on its slow path.
        off_u = px.astype(np.float32) - u0[owner]
        off_v = py.astype(np.float32) - v0[owner]
        zi = zo + gu[owner] * off_u + gv[owner] * off_v
        # Within a footprint depth stays within what its continuous neighbours allow.
        step = np.float32(MAX_STEP) * zo
        zi = np.clip(zi, zo - step, zo + step)
        np.minimum.at(zbuf, py * width + px, zi)
    zbuf[np.isinf(zbuf)] = 0.0
    return zbuf.reshape(height, width)


def depth_to_png(depth_m: npt.ArrayLike, factor: float = 5000.0) -> npt.NDArray[np.uint16]:
    """Depth in metres as TUM depth PNG values: ``round(depth * factor)``, 0 for no data.

    Depth that does not fit in 16 bits (beyond ``65535 / factor`` m, 13.1 m at 5000) and
    ``+inf`` become 0, never a saturated 65535 that would read as a real, wrong surface.

    Raises:
        ValueError: NaN or negative depth, or a factor that is not positive.

    """
    if not (np.isfinite(factor) and factor > 0):
        msg = f'depth factor must be positive, got {factor}'
        raise ValueError(msg)
    depth = np.asarray(depth_m, dtype=np.float64)
    if np.isnan(depth).any():
        msg = f'depth has {int(np.isnan(depth).sum())} NaN values; use 0 for no data'
        raise ValueError(msg)
    if (depth < 0).any():
        msg = f'depth has negative values (min {float(depth.min()):.3f} m); use 0 for no data'
        raise ValueError(msg)
    with np.errstate(over='ignore', invalid='ignore'):
        scaled = np.rint(depth * factor)
    scaled[~np.isfinite(scaled) | (scaled > 65535)] = 0
    return scaled.astype(np.uint16)
