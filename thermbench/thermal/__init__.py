"""Thermal stages: refinement of RAW16 frames to 8 bit, NUC/FFC detection, colour maps.

``refine`` turns raw frames into images ORB features survive on (``parse_refiner`` and the
``METHOD+METHOD`` specs), ``nuc`` flags the frozen frames and offset jumps of flat-field
corrections, ``colormap`` renders 8-bit images in colour. Nothing here reads bags or
knows about sequences: each function or object works on numpy frames.
"""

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
