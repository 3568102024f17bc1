"""Colour maps for refined thermal images (``--colormap``): 8-bit grey to BGR.

For looking at, and for the rare pipeline that wants three channels: ORB-SLAM3 converts
BGR back to grey itself, so a colour map never adds information for tracking (and a
non-monotonic one such as ``jet`` or ``hsv`` scrambles the grey order it sees). This
module only wraps OpenCV's built-in maps; it does not refine or scale anything.
"""

from __future__ import annotations

from typing import TypeAlias

import cv2
import numpy as np
import numpy.typing as npt

from thermbench.errors import InputError
from thermbench.thermal.names import COLORMAP_NAMES

Image8: TypeAlias = npt.NDArray[np.uint8]

#: ``gray`` leaves the image grey (three equal channels); the rest are OpenCV's maps.
_CV2_MAPS: dict[str, int] = {
    name: getattr(cv2, f'COLORMAP_{name.upper()}')
    for name in COLORMAP_NAMES
    if name != 'gray' and hasattr(cv2, f'COLORMAP_{name.upper()}')
}

#: Every colour map ``apply_colormap`` accepts (``gray`` and what this OpenCV build has).
COLORMAPS: tuple[str, ...] = ('gray', *_CV2_MAPS)


def apply_colormap(gray: Image8, name: str) -> Image8:
    """The (H, W, 3) BGR uint8 image of an (H, W) uint8 image under colour map ``name``.

    Raises:
        InputError: Unknown colour map (the message lists the valid ones), or an image
            that is not 2-D uint8.

    """
    key = name.strip().lower()
    if key not in COLORMAPS:
        msg = f'unknown colour map {name!r}; choose from {", ".join(COLORMAPS)}'
        raise InputError(msg)
    if gray.ndim != 2 or gray.dtype != np.uint8:
        msg = f'a colour map needs a 2-D uint8 image, got {gray.dtype} with shape {gray.shape}'
        raise InputError(msg)
    if key == 'gray':
        return np.asarray(cv2.cvtColor(gray, cv2.COLOR_GRAY2BGR), dtype=np.uint8)
    return np.asarray(cv2.applyColorMap(gray, _CV2_MAPS[key]), dtype=np.uint8)


__all__ = ['COLORMAPS', 'apply_colormap']
