"""The refinement methods and colour maps by name, without numpy or OpenCV: what
``thermbench convert bag --help`` lists.

The refiner classes of ``thermbench.thermal.refine`` take their ``description`` from
here, and ``thermbench.thermal.colormap.COLORMAPS`` keeps those of these maps the OpenCV
build has; ``tests/test_cli_startup.py`` checks that the registries the conversion uses
hold exactly these names. Nothing here refines or colours.
"""

from __future__ import annotations

from collections.abc import Mapping

#: Every method a refinement spec may name, with its line for ``--help``.
REFINE_METHODS: Mapping[str, str] = {
    'temporal': (
        'default: time-smoothed plateau histogram equalisation + CLAHE; follows '
        'drift and scene smoothly, robust to hot and cold objects'
    ),
    'minmax': 'per-frame linear min..max stretch (FLIR basic AGC, bit-exact)',
    'percentile': 'per-frame linear stretch between two percentiles (1-99 %)',
    'fixed': 'fixed linear window LO,HI in raw counts (radiometric cameras)',
    'rearrange': 'histogram rearrangement (empty bins removed) + CLAHE (Shin et al. 2022)',
    'clahe': 'CLAHE, local contrast (RAW16 input: percentile stretch first)',
    'equalize': 'global histogram equalisation (RAW16 input: percentile stretch first)',
    'gaussian': 'Gaussian blur (RAW16 input: percentile stretch first)',
    'bilateral': 'edge-preserving bilateral filter (RAW16 input: percentile stretch first)',
}

#: Every colour map ``--colormap`` accepts: ``gray``, then OpenCV's built-in maps.
COLORMAP_NAMES: tuple[str, ...] = (
    'gray',
    'inferno',
    'magma',
    'plasma',
    'viridis',
    'cividis',
    'turbo',
    'jet',
    'hot',
    'bone',
    'autumn',
    'winter',
    'rainbow',
    'ocean',
    'summer',
    'spring',
    'cool',
    'hsv',
    'pink',
    'parula',
    'twilight',
    'twilight_shifted',
    'deepgreen',
)
