"""Unit quaternions (TUM order, qx qy qz qw) in plain numpy, for ``ate``'s rotation numbers.

What ``scipy.spatial.transform.Rotation`` does for the evaluation (normalise, compose,
invert, rotate vectors, the angle, to and from a matrix), on (N, 4) arrays. ``ate`` needs
nothing more, and importing ``scipy.spatial`` (its k-d trees, hulls and sparse matrices
come with it) takes a quarter of a second: more than the whole evaluation of 100k poses
reads and computes otherwise. Each formula is scipy's (1.17), in its order of
operations: the same bits, which tests/test_evaluation_trajectory.py checks.

Deliberately not here: interpolation (slerp), Euler angles, rotation vectors; readers
that need those (KITTI poses, ``/tf`` chains) import scipy for themselves.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from thermbench.geometry import quat_matrix, rotation_quat

if TYPE_CHECKING:
    import numpy.typing as npt

    Array = npt.NDArray[np.float64]


def normalised(quat_xyzw: Array) -> Array:
    """(N, 4) quaternions scaled to unit length."""
    q = np.asarray(quat_xyzw, dtype=np.float64)
    out: Array = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return out


def compose(p: Array, q: Array) -> Array:
    """The rotation ``q`` followed by ``p`` (``p * q``), quaternions broadcast as numpy does."""
    p, q = np.asarray(p, dtype=np.float64), np.asarray(q, dtype=np.float64)
    pv, pw = p[..., :3], p[..., 3:]
    qv, qw = q[..., :3], q[..., 3:]
    vector = pw * qv + qw * pv + np.cross(pv, qv)
    x, y, z = (pv[..., k : k + 1] * qv[..., k : k + 1] for k in range(3))
    scalar = pw * qw - x - y - z  # subtracted one by one, as scipy does
    # Normalised again, as scipy does: rounding would pull a long chain off unit length.
    return normalised(np.concatenate([vector, scalar], axis=-1))


def inverse(q: Array) -> Array:
    """The inverse rotations (conjugate quaternions)."""
    out = np.array(q, dtype=np.float64)
    out[..., :3] *= -1.0
    return out


def angle(q: Array) -> Array:
    """The rotation angle of each quaternion in radians, in [0, pi]."""
    q = np.asarray(q, dtype=np.float64)
    out: Array = 2.0 * np.arctan2(np.linalg.norm(q[..., :3], axis=-1), np.abs(q[..., 3]))
    return out


def as_matrix(q: Array) -> Array:
    """(..., 3, 3) rotation matrices of unit quaternions."""
    return quat_matrix(q, normalise=False)


def apply(q: Array, vectors: Array) -> Array:
    """(N, 3) ``vectors`` rotated by the (N or 1, 4) unit quaternions ``q``."""
    out: Array = np.einsum('...ij,...j->...i', as_matrix(q), np.asarray(vectors, dtype=np.float64))
    return out


def from_matrix(matrix: Array) -> Array:
    """The unit quaternion of one 3x3 rotation matrix (``thermbench.geometry.rotation_quat``)."""
    return rotation_quat(matrix)
