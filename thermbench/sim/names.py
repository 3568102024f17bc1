"""The scenario names, without the scenes: what ``thermbench simulate --help`` lists.

``thermbench.sim.scenarios.SCENARIOS`` holds the scenes under exactly these names.
"""

from __future__ import annotations

SCENARIO_NAMES: tuple[str, ...] = (
    'bright_line',
    'dark_circle',
    'uav_corridor',
    'street_walk',
)
