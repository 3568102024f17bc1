"""The bag formats thermbench writes and their chunk compressions, without rosbags.

Kept apart from ``io.bagwrite`` so that ``thermbench simulate --help`` can list them
without importing the writers.
"""

from __future__ import annotations

from typing import Literal, get_args

BagFormat = Literal['ros1', 'ros2', 'mcap']
BAG_FORMATS: tuple[str, ...] = get_args(BagFormat)
#: Chunk compressions each format supports, the default first.
COMPRESSIONS: dict[str, tuple[str, ...]] = {
    'ros1': ('lz4', 'bz2', 'none'),
    'mcap': ('zstd', 'none'),
    'ros2': ('none',),
}
