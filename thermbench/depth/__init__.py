"""Depth for the thermal camera: sensor depth re-projected into it (``register``)."""

from thermbench.depth.register import register_depth
from thermbench.io.depthpng import depth_to_png

__all__ = ['depth_to_png', 'register_depth']
