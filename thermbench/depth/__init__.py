"""Depth for the thermal camera: sensor depth re-projected into it (``register``)."""

from thermbench.depth.register import depth_to_png, register_depth

__all__ = ['depth_to_png', 'register_depth']
