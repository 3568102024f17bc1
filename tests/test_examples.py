"""The simulated recordings in examples/data: what their README promises holds."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import numpy as np
import pytest
from bagread import image, read_bag
from orbslam_child import needs_orbslam3

from thermbench.cli.main import main

EXAMPLES = Path(__file__).parents[1] / 'examples' / 'data'
NAMES = ['bright_line', 'dark_circle', 'street_walk', 'uav_corridor']


def _commands() -> dict[str, list[str]]:
    text = (EXAMPLES / 'README.md').read_text()
    found = {}
    for line in text.splitlines():
        if line.startswith('thermbench simulate '):
            argv = shlex.split(line)[1:]
            found[argv[1]] = argv
    return found


def test_examples_are_small_enough_to_ship() -> None:
    total = sum(p.stat().st_size for p in EXAMPLES.glob('*.bag'))
    assert sorted(p.stem for p in EXAMPLES.glob('*.bag')) == NAMES
    assert total < 36e6  # the three indoor ones under 25 MB, street_walk about 10 MB


@pytest.mark.parametrize('name', NAMES)
def test_every_example_contains_an_ffc_freeze(name: str) -> None:
    frames = [
        image(m) for _, m in read_bag(EXAMPLES / f'{name}.bag').messages['/thermal/image_raw']
    ]
    frozen = [i for i in range(1, len(frames)) if np.array_equal(frames[i], frames[i - 1])]
    assert len(frozen) >= 5
    assert frozen == list(range(frozen[0], frozen[0] + len(frozen)))  # one run of repeats


@pytest.mark.slow
@pytest.mark.parametrize('name', NAMES)
def test_readme_command_regenerates_the_example(tmp_path: Path, name: str) -> None:
    argv = _commands()[name]
    assert re.fullmatch(r'examples/data/\w+\.bag', argv[2])
    out = tmp_path / f'{name}.bag'
    argv[2] = str(out)
    assert main(argv) == 0
    shipped, fresh = read_bag(EXAMPLES / f'{name}.bag'), read_bag(out)
    assert shipped.msgtypes == fresh.msgtypes
    for topic in shipped.msgtypes:
        assert [t for t, _ in shipped.messages[topic]] == [t for t, _ in fresh.messages[topic]]
    for topic in ('/thermal/image_raw', '/camera/aligned_depth_to_color/image_raw'):
        for (_, a), (_, b) in zip(shipped.messages[topic], fresh.messages[topic], strict=True):
            # Equal but for the last bit of a float on another CPU's SIMD path.
            assert np.mean(image(a) != image(b)) < 1e-3


@pytest.mark.slow
@needs_orbslam3
def test_the_outdoor_example_converts_and_tracks(tmp_path: Path) -> None:
    import json

    import cv2

    pipeline = Path(__file__).parents[1] / 'pipelines' / 'ci_street_walk.toml'
    argv = ['run', str(pipeline), '--out', str(tmp_path), '--set', 'slam.runs=1']
    assert main([*argv, '--set', 'convert.end_s=4']) == 0
    out = tmp_path / 'ci_street_walk'
    metrics = json.loads((out / 'report.json').read_text())['metrics']
    assert metrics['runs_failed'] == 0
    assert metrics['ok_fraction_median'] > 0.8
    # Registered into the thermal camera, the depth still has the sky and the far street
    # empty and the near street measured.
    pngs = sorted((out / 'sequence' / 'depth').glob('*.png'))
    depth = np.stack([cv2.imread(str(p), cv2.IMREAD_UNCHANGED) for p in pngs[::10]])
    assert 0.2 < (depth > 0).mean() < 0.9
    assert depth.max() / 5000 < 12.0
