"""Shared fixtures: simulated bags (made once per session) and the real Boson frames."""

from __future__ import annotations

from pathlib import Path

import pytest

from thermbench.sim import SimOptions, simulate

DATA = Path(__file__).parent / 'data'


@pytest.fixture(scope='session')
def boson_dir() -> Path:
    """Real FLIR Boson 320 RAW16 frames and FLIR's own AGC output (see data/boson_usb)."""
    return DATA / 'boson_usb'


@pytest.fixture(scope='session')
def sim_bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """``bright_line`` in all three formats, 3 s at 160x128 (thermal) and 128x96 (RGB-D)."""
    root = tmp_path_factory.mktemp('sim')
    options = SimOptions(
        'bright_line',
        duration_s=3.0,
        thermal_size=(160, 128),
        color_size=(128, 96),
        seed=3,
        ffc_interval_s=60.0,
    )
    bags = {}
    for fmt, name in (('ros1', 'line.bag'), ('ros2', 'line_ros2'), ('mcap', 'line.mcap')):
        simulate(root / name, options, fmt=fmt)  # type: ignore[arg-type]
        bags[fmt] = root / name
    return bags
