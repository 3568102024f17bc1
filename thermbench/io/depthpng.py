"""Depth as TUM depth PNG values, both ways: metres to uint16 and back.

A TUM depth PNG holds ``round(depth_m * factor)`` as a 16-bit single-channel image, 0 where
nothing was measured (``factor`` 5000 per metre as in the TUM RGB-D benchmark). This module
is the one place that encodes (``depth_to_png``, used by the sequence writer and depth
registration) and decodes (``png_to_depth``, ``read_depth_png``, used by depth evaluation
and training data); it sits in ``io`` so that every layer above may use it.

Deliberately not here: writing PNG files (``SequenceWriter`` encodes and writes them in
its worker threads) and choosing the factor (the sequence's ``thermbench.json`` says it).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import cv2
import numpy as np

from thermbench.errors import InputError

if TYPE_CHECKING:
    from pathlib import Path

    import numpy.typing as npt

DEPTH_FACTOR = 5000.0
"""TUM's depth PNG value per metre."""


def depth_to_png(depth_m: npt.ArrayLike, factor: float = DEPTH_FACTOR) -> npt.NDArray[np.uint16]:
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


def png_to_depth(
    values: npt.ArrayLike, factor: float = DEPTH_FACTOR, *, dtype: Any = np.float64
) -> npt.NDArray[Any]:
    """TUM depth PNG values as depth in metres (``value / factor``; 0 stays 0, no data).

    ``dtype`` is the result's (float64, or float32 for training data): the division is
    done in it, so float32 results are what float32 arithmetic gives.
    """
    return np.asarray(values, dtype=dtype) / factor


def read_depth_png(
    path: Path, factor: float = DEPTH_FACTOR, *, dtype: Any = np.float64
) -> npt.NDArray[Any]:
    """One 16-bit depth PNG file in metres (``value / factor``; 0 = no data).

    Raises:
        InputError: The file cannot be read as a single-channel image.

    """
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None or img.ndim != 2:
        msg = f'{path}: not a single-channel depth PNG'
        raise InputError(msg)
    return png_to_depth(img, factor, dtype=dtype)
