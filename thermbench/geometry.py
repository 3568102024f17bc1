"""Camera models and rigid transforms shared by every layer.

Poses are 4x4 float64 homogeneous matrices ``T_a_b`` that map points from frame ``b`` into
frame ``a`` (``p_a = T_a_b @ p_b``). Quaternions are ``(qx, qy, qz, qw)`` as in ROS and TUM.
Deliberately small: no lie-group machinery, only what converting and simulating need.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from thermbench.errors import InputError

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class Intrinsics:
    """A pinhole camera with optional distortion, as a ROS ``CameraInfo`` describes it.

    Attributes:
        width: Image width in pixels.
        height: Image height in pixels.
        fx: Focal length along x in pixels.
        fy: Focal length along y in pixels.
        cx: Principal point x in pixels.
        cy: Principal point y in pixels.
        distortion_model: ``plumb_bob`` (k1 k2 p1 p2 k3) or ``equidistant`` (k1..k4).
        distortion: The distortion coefficients in the model's order.

    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    distortion_model: str = 'plumb_bob'
    distortion: tuple[float, ...] = field(default=(0.0, 0.0, 0.0, 0.0, 0.0))

    @property
    def matrix(self) -> FloatArray:
        """The 3x3 camera matrix K."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def scaled(self, width: int, height: int) -> Intrinsics:
        """The same camera at another resolution (pixel-centre convention kept)."""
        sx, sy = width / self.width, height / self.height
        return Intrinsics(
            width=width,
            height=height,
            fx=self.fx * sx,
            fy=self.fy * sy,
            cx=(self.cx + 0.5) * sx - 0.5,
            cy=(self.cy + 0.5) * sy - 0.5,
            distortion_model=self.distortion_model,
            distortion=self.distortion,
        )

    def pixel_rays(self) -> FloatArray:
        """Unit-z rays through every pixel centre, shape ``(height, width, 3)``."""
        u, v = np.meshgrid(
            np.arange(self.width, dtype=np.float64), np.arange(self.height, dtype=np.float64)
        )
        return np.stack(
            [(u - self.cx) / self.fx, (v - self.cy) / self.fy, np.ones_like(u)], axis=-1
        )


def quat_matrix(quat_xyzw: npt.ArrayLike, *, normalise: bool = True) -> FloatArray:
    """(..., 3, 3) rotation matrices of ``(qx, qy, qz, qw)`` quaternions.

    scipy's ``Rotation.from_quat(q).as_matrix()`` in its order of operations (the same
    bits), without importing ``scipy.spatial`` (0.25 s) into every process that reads a
    pose. ``normalise=False`` for quaternions already of unit length (scipy's
    ``as_matrix`` alone): normalising again would change their last bits.
    """
    q = np.asarray(quat_xyzw, dtype=np.float64)
    if normalise:
        q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    xx, yy, zz, ww = x * x, y * y, z * z, w * w
    xy, zw, xz, yw, yz, xw = x * y, z * w, x * z, y * w, y * z, x * w
    rows = [
        [xx - yy - zz + ww, 2 * (xy - zw), 2 * (xz + yw)],
        [2 * (xy + zw), -xx + yy - zz + ww, 2 * (yz - xw)],
        [2 * (xz - yw), 2 * (yz + xw), -xx - yy + zz + ww],
    ]
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)


def pose_matrix(translation: npt.ArrayLike, quat_xyzw: npt.ArrayLike) -> FloatArray:
    """A 4x4 transform from a translation and a ``(qx, qy, qz, qw)`` quaternion."""
    t = np.eye(4)
    t[:3, :3] = quat_matrix(quat_xyzw)
    t[:3, 3] = np.asarray(translation, dtype=np.float64)
    return t


#: A rotation whose Gram matrix is within this of the identity is orthogonal to scipy's
#: ``from_matrix`` too (it allows 1e-12 off the diagonal, 1e-5 on it): it takes such a
#: matrix by its formula alone, as ``rotation_quat`` does.
ORTHOGONAL_ATOL = 1e-13


def rotation_quat(matrix: npt.ArrayLike) -> FloatArray:
    """The unit quaternion of one orthogonal 3x3 rotation matrix (the most stable of four formulas).

    scipy's ``Rotation.from_matrix(m).as_quat()`` for an orthogonal ``m``, in its order of
    operations (the same bits; tests/test_evaluation_trajectory.py checks). scipy first
    makes a matrix that is not orthogonal so by SVD: ``matrix_to_pose`` leaves those to it.
    """
    m = np.asarray(matrix, dtype=np.float64)
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    choice = int(np.argmax([m[0, 0], m[1, 1], m[2, 2], trace]))
    q = np.empty(4)
    if choice == 3:
        q[0], q[1], q[2] = m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]
        q[3] = 1 + trace
    else:
        i, j, k = choice, (choice + 1) % 3, (choice + 2) % 3
        q[i] = 1 - trace + 2 * m[i, i]
        q[j] = m[j, i] + m[i, j]
        q[k] = m[k, i] + m[i, k]
        q[3] = m[k, j] - m[j, k]
    out: FloatArray = q / np.linalg.norm(q)
    return out


def matrix_to_pose(t: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Translation and ``(qx, qy, qz, qw)`` quaternion (``qw >= 0``) of a 4x4 transform.

    scipy's quaternion (the same bits): by ``rotation_quat`` for an orthogonal rotation
    with a positive determinant (every pose of a tracker or a simulation), which spares
    the 0.25 s import of ``scipy.spatial`` and its per-call overhead; anything else
    (scipy orthogonalises it, or refuses it) by scipy itself.
    """
    r = np.asarray(t, dtype=np.float64)[:3, :3]
    if np.all(np.abs(r @ r.T - np.eye(3)) <= ORTHOGONAL_ATOL) and np.linalg.det(r) > 0:
        q = rotation_quat(r)
    else:
        from scipy.spatial.transform import Rotation  # scipy.spatial: 0.25 s to import

        q = Rotation.from_matrix(r).as_quat()
    if q[3] < 0:
        q = -q
    return t[:3, 3].copy(), q


def invert(t: FloatArray) -> FloatArray:
    """The inverse of a rigid 4x4 transform."""
    inv = np.eye(4)
    inv[:3, :3] = t[:3, :3].T
    inv[:3, 3] = -t[:3, :3].T @ t[:3, 3]
    return inv


def look_at(eye: npt.ArrayLike, target: npt.ArrayLike, up: npt.ArrayLike = (0, 0, 1)) -> FloatArray:
    """Camera-to-world pose of an optical frame (x right, y down, z forward) at ``eye``.

    Raises:
        ValueError: ``target`` equals ``eye`` or the view direction is parallel to ``up``.

    """
    eye_v = np.asarray(eye, dtype=np.float64)
    z = np.asarray(target, dtype=np.float64) - eye_v
    norm = np.linalg.norm(z)
    if norm == 0:
        msg = 'look_at: target equals eye'
        raise ValueError(msg)
    z /= norm
    x = np.cross(z, np.asarray(up, dtype=np.float64))
    if np.linalg.norm(x) < 1e-9:
        msg = 'look_at: view direction parallel to up'
        raise ValueError(msg)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    t = np.eye(4)
    t[:3, 0], t[:3, 1], t[:3, 2], t[:3, 3] = x, y, z, eye_v
    return t


def parse_resolution(text: str, *, flag: str) -> tuple[int, int]:
    """An image size ``'640x512'`` as ``(width, height)`` in pixels: ``(640, 512)``.

    One rule for every ``WxH`` a user writes (``simulate --thermal-resolution``,
    ``model bench --size``, a pipeline's ``[input.simulate] resolution``); ``flag`` names
    the option in the message.

    Raises:
        InputError: Not ``WxH`` with both between 32 and 4096.

    """
    match = re.fullmatch(r'\s*(\d+)\s*[xX]\s*(\d+)\s*', text)
    if not match:
        msg = f'{flag} {text!r} is not WIDTHxHEIGHT, e.g. 640x512'
        raise InputError(msg)
    width, height = int(match[1]), int(match[2])
    if not (32 <= width <= 4096 and 32 <= height <= 4096):
        msg = f'{flag} {text!r}: width and height must be between 32 and 4096 pixels'
        raise InputError(msg)
    return width, height
