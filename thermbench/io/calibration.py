"""Calibration files given on the command line: camera intrinsics and camera extrinsics.

Intrinsics are read from a ROS ``camera_calibration`` YAML file (``image_width``,
``image_height``, ``camera_matrix``, ``distortion_model``, ``distortion_coefficients``) -
what ``cameracalibrator`` writes and what camera drivers load. Extrinsics are a YAML or
JSON mapping with ``translation: [x, y, z]`` and ``rotation: [qx, qy, qz, qw]``, or
``matrix`` (4x4, row-major): the transform ``T_target_source`` named in the flag's help.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from ruamel.yaml import YAML
from ruamel.yaml.error import YAMLError

from thermbench.errors import InputError
from thermbench.geometry import FloatArray, Intrinsics, pose_matrix


def _load(path: Path, what: str) -> dict[str, Any]:
    if not path.is_file():
        msg = f'{what} file {path} does not exist'
        raise InputError(msg)
    try:
        data = YAML(typ='safe').load(path.read_text())
    except (YAMLError, UnicodeDecodeError) as err:
        msg = f'{what} file {path} is not YAML or JSON ({str(err).splitlines()[0]})'
        raise InputError(msg) from None
    if not isinstance(data, dict):
        msg = f'{what} file {path} must hold a mapping of keys to values'
        raise InputError(msg)
    return data


def _numbers(path: Path, key: str, value: Any, count: int) -> list[float]:
    if isinstance(value, dict):
        value = value.get('data')
    try:
        out = [float(v) for v in value]
    except (TypeError, ValueError):
        out = []
    if len(out) != count or not np.all(np.isfinite(out)):
        msg = f'{path}: {key} must be {count} finite numbers'
        raise InputError(msg)
    return out


def read_intrinsics(path: Path) -> Intrinsics:
    """A camera from a ROS ``camera_calibration`` YAML file.

    Raises:
        InputError: The file is missing, not YAML, or lacks or garbles a required key.

    """
    data = _load(path, 'intrinsics')
    missing = [k for k in ('image_width', 'image_height', 'camera_matrix') if k not in data]
    if missing:
        msg = (
            f'{path} lacks {", ".join(missing)}; expected a ROS camera_calibration file '
            '(image_width, image_height, camera_matrix, distortion_model, '
            'distortion_coefficients)'
        )
        raise InputError(msg)
    k = _numbers(path, 'camera_matrix', data['camera_matrix'], 9)
    model = str(data.get('distortion_model', 'plumb_bob'))
    coeffs = data.get('distortion_coefficients', {'data': [0.0] * 5})
    raw = coeffs.get('data', []) if isinstance(coeffs, dict) else coeffs
    dist = _numbers(path, 'distortion_coefficients', raw, len(raw) if raw else 0)
    if model not in {'plumb_bob', 'rational_polynomial', 'equidistant'}:
        msg = f'{path}: distortion_model {model!r} is not plumb_bob or equidistant'
        raise InputError(msg)
    try:
        width, height = int(data['image_width']), int(data['image_height'])
    except (TypeError, ValueError):
        width = height = 0
    if width <= 0 or height <= 0 or k[0] <= 0 or k[4] <= 0:
        msg = f'{path}: image size and focal lengths must be positive'
        raise InputError(msg)
    return Intrinsics(
        width=width,
        height=height,
        fx=k[0],
        fy=k[4],
        cx=k[2],
        cy=k[5],
        distortion_model=model,
        distortion=tuple(dist) or (0.0,) * 5,
    )


def read_extrinsics(path: Path) -> FloatArray:
    """A rigid 4x4 transform from ``translation`` + ``rotation`` or ``matrix``.

    Raises:
        InputError: The file is missing, not YAML/JSON, or does not describe a rigid motion.

    """
    data = _load(path, 'extrinsics')
    if 'matrix' in data:
        rows = data['matrix']
        flat = [v for row in rows for v in row] if rows and isinstance(rows[0], list) else rows
        t = np.array(_numbers(path, 'matrix', flat, 16)).reshape(4, 4)
        rot = t[:3, :3]
        if not (
            np.allclose(rot @ rot.T, np.eye(3), atol=1e-4)
            and np.allclose(t[3], [0, 0, 0, 1])
            and np.linalg.det(rot) > 0
        ):
            msg = f'{path}: matrix is not a rigid transform (rotation and translation)'
            raise InputError(msg)
        return t
    if 'translation' not in data or 'rotation' not in data:
        msg = f'{path} needs translation: [x, y, z] and rotation: [qx, qy, qz, qw], or matrix'
        raise InputError(msg)
    q = np.array(_numbers(path, 'rotation', data['rotation'], 4))
    if not 0.9 < np.linalg.norm(q) < 1.1:
        msg = f'{path}: rotation is not a unit quaternion [qx, qy, qz, qw]'
        raise InputError(msg)
    return pose_matrix(_numbers(path, 'translation', data['translation'], 3), q / np.linalg.norm(q))
