"""What ``thermbench ate`` offers: trajectory formats, alignments, the pairing default.

Kept apart from ``formats`` and ``trajectory`` (which import evo and scipy) so that the
CLI can show them in ``--help`` without paying for those imports.
"""

from __future__ import annotations

from typing import Literal

TrajectoryFormat = Literal['auto', 'tum', 'euroc', 'kitti']
FORMATS: tuple[TrajectoryFormat, ...] = ('auto', 'tum', 'euroc', 'kitti')
Align = Literal['se3', 'sim3', 'origin', 'none']
ALIGNMENTS: tuple[Align, ...] = ('se3', 'sim3', 'origin', 'none')
#: evo's default ``--t_max_diff``: the largest stamp difference of a matched pair.
MAX_DT_S = 0.01
