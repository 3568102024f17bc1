"""Thermal stages: refinement of RAW16 frames to 8 bit, NUC/FFC detection, colour maps.

``refine`` turns raw frames into images ORB features survive on (``parse_refiner`` and the
``METHOD+METHOD`` specs), ``nuc`` flags the frozen frames and offset jumps of flat-field
corrections, ``colormap`` renders 8-bit images in colour. Nothing here reads bags or
knows about sequences: each function or object works on numpy frames.

The names below are loaded on first use, so that ``thermbench.thermal.names`` (what
``thermbench convert bag --help`` lists) does not pay for numpy and OpenCV.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from thermbench.thermal.colormap import COLORMAPS, apply_colormap
    from thermbench.thermal.nuc import FrameStatus, NucDetector, NucEvent, median_difference
    from thermbench.thermal.refine import (
        DEFAULT_REFINE,
        REFINE_METHODS,
        Frame,
        Image8,
        Refiner,
        RefinerChain,
        Temporal,
        describe_refiners,
        parse_refiner,
    )

__all__ = [
    'COLORMAPS',
    'DEFAULT_REFINE',
    'REFINE_METHODS',
    'Frame',
    'FrameStatus',
    'Image8',
    'NucDetector',
    'NucEvent',
    'Refiner',
    'RefinerChain',
    'Temporal',
    'apply_colormap',
    'describe_refiners',
    'median_difference',
    'parse_refiner',
]

_HOME = {
    'COLORMAPS': 'colormap',
    'apply_colormap': 'colormap',
    'FrameStatus': 'nuc',
    'NucDetector': 'nuc',
    'NucEvent': 'nuc',
    'median_difference': 'nuc',
    **dict.fromkeys(
        (
            'DEFAULT_REFINE',
            'REFINE_METHODS',
            'Frame',
            'Image8',
            'Refiner',
            'RefinerChain',
            'Temporal',
            'describe_refiners',
            'parse_refiner',
        ),
        'refine',
    ),
}


def __getattr__(name: str) -> Any:
    if name not in _HOME:
        msg = f'module {__name__!r} has no attribute {name!r}'
        raise AttributeError(msg)
    return getattr(importlib.import_module(f'{__name__}.{_HOME[name]}'), name)
