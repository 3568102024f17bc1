"""The shipped ORB-SLAM3 settings in orbslam3_configs/: valid, current, and loadable."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from orbslam_child import Frames, needs_orbslam3, run_orbslam3, thermal_frames

from thermbench.geometry import Intrinsics
from thermbench.sim import SCENARIOS
from thermbench.sim.record import SimOptions, build_scenario
from thermbench.slam.settings import (
    load_settings,
    orbslam3_settings,
    parse_settings,
    validate_settings,
)
from thermbench.slam.vocabulary import default_vocabulary

CONFIGS = Path(__file__).parents[1] / 'orbslam3_configs'
FILES = sorted(CONFIGS.glob('*.yaml'))
SIZES = ((640, 512), (320, 256), (160, 128))


def _boson(width: int, height: int) -> Intrinsics:
    # The 50 deg HFOV lens: fx = (W / 2) / tan(25 deg), principal point at the centre.
    fx = round((width / 2) / math.tan(math.radians(25.0)), 3)
    return Intrinsics(width, height, fx, fx, (width - 1) / 2, (height - 1) / 2)


def _sim_camera(scenario: str, size: tuple[int, int]) -> Intrinsics:
    scenario_, _ = build_scenario(SimOptions(scenario, thermal_size=size, seed=0))
    return scenario_.rig.thermal


def _sim_file(scenario: str, size: tuple[int, int]) -> list[Path]:
    """The files named for ``scenario`` at ``size``: sim_<scenarios>_<W>x<H>.yaml."""
    suffix = f'_{size[0]}x{size[1]}.yaml'
    return [
        p
        for p in FILES
        if p.name.startswith('sim_') and p.name.endswith(suffix) and scenario in p.name
    ]


def _expected(path: Path) -> str:
    """What orbslam3_settings writes for the camera the file is named after."""
    if path.name.startswith('boson'):
        size = {'boson640': (640, 512), 'boson320': (320, 256)}[path.name.split('_')[0]]
        return orbslam3_settings(_boson(*size), fps=60)
    size_text = path.stem.rsplit('_', 1)[1]
    width, height = (int(x) for x in size_text.split('x'))
    scenario = next(s for s in SCENARIOS if s in path.name)
    return orbslam3_settings(_sim_camera(scenario, (width, height)), fps=30)


def test_there_is_a_config_for_each_boson_and_simulated_size() -> None:
    names = {p.name for p in FILES}
    assert {'boson640_50deg.yaml', 'boson320_50deg.yaml'} <= names
    assert len(FILES) >= 5


@pytest.mark.parametrize('path', FILES, ids=lambda p: p.name)
def test_each_config_parses_and_validates_for_its_image_size(path: Path) -> None:
    text = path.read_text()
    assert text.startswith('%YAML:1.0\n')  # OpenCV needs the directive on the first line
    header = text.split('\n')[1]
    assert header.startswith('# ') and ('Boson' in header or 'simulator' in header)
    settings = load_settings(path)
    size = (settings['Camera.width'], settings['Camera.height'])
    assert all(isinstance(v, int) for v in size)
    validate_settings(settings, image_size=size, source=str(path))  # type: ignore[arg-type]
    assert path.name in (CONFIGS / 'README.md').read_text()


@pytest.mark.parametrize('path', FILES, ids=lambda p: p.name)
def test_each_config_is_what_the_settings_writer_gives_for_its_camera(path: Path) -> None:
    # Fails when the simulator's camera or the writer's defaults change: regenerate then.
    assert load_settings(path) == parse_settings(_expected(path))


@pytest.mark.parametrize('size', SIZES, ids=lambda s: f'{s[0]}x{s[1]}')
def test_every_simulated_camera_has_exactly_one_config(size: tuple[int, int]) -> None:
    for scenario in SCENARIOS:
        files = _sim_file(scenario, size)
        assert len(files) == 1, (scenario, size, files)
        settings = load_settings(files[0])
        camera = _sim_camera(scenario, size)
        assert settings['Camera1.fx'] == camera.fx
        assert settings['Camera1.fy'] == camera.fy
    # One file per distinct camera: scenarios share a file only if they share a camera.
    cameras = {_sim_camera(s, size) for s in SCENARIOS}
    assert len({f for s in SCENARIOS for f in _sim_file(s, size)}) == len(cameras)


def test_the_boson_focal_length_is_the_50_degree_lens() -> None:
    for name, width in (('boson640_50deg.yaml', 640), ('boson320_50deg.yaml', 320)):
        fx = load_settings(CONFIGS / name)['Camera1.fx']
        assert isinstance(fx, float)
        assert math.degrees(2 * math.atan(width / 2 / fx)) == pytest.approx(50.0, abs=1e-3)


@pytest.fixture(scope='module')
def frames_by_size() -> dict[tuple[int, int], Frames]:
    return {size: thermal_frames(size, n=1) for size in SIZES}


@needs_orbslam3
@pytest.mark.parametrize('path', FILES, ids=lambda p: p.name)
def test_orbslam3_starts_with_each_config_and_the_shipped_vocabulary(
    path: Path, frames_by_size: dict[tuple[int, int], Frames], tmp_path: Path
) -> None:
    settings = load_settings(path)
    size = (int(settings['Camera.width']), int(settings['Camera.height']))  # type: ignore[arg-type]
    result = run_orbslam3(default_vocabulary(), path, frames_by_size[size], tmp_path)
    assert result.returncode == 0, result.output[-2000:]
    assert 'Vocabulary loaded!' in result.output
    assert result.report is not None
    state, points = result.report['states'][0]
    assert state == 'OK', result.output[-2000:]  # RGB-D starts a map on the first frame
    assert points > 100
