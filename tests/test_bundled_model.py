"""The bundled default model, thermal only as in the paper: its depth and its T-RefNet image.

ORB-SLAM3 needs corners. On dark_circle converted with ``--depth model --refine model``
(the defaults), every 10th frame of the refined image must carry a median of at least 300
FAST corners at ORB-SLAM3's lower threshold (7) and spread over the grey scale (std above
40 grey levels), and ORB-SLAM3 must track at least 80 % of the frames in each of two runs
on the model's depth and image.
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from thermbench.convert import ConvertOptions, convert_bag
from thermbench.depth.registry import resolve_model
from thermbench.slam.run import run_slam

EXAMPLES = Path(__file__).parents[1] / 'examples' / 'data'


@pytest.fixture(scope='module')
def dark_circle_thermal_only(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """examples/data/dark_circle.bag with ``--depth model --refine model`` (the defaults)."""
    seq = tmp_path_factory.mktemp('thermal_only') / 'dark_circle'
    convert_bag(EXAMPLES / 'dark_circle.bag', seq, ConvertOptions(depth='model', refine='model'))
    return seq


def test_the_refined_image_spans_the_grey_scale_and_carries_corners(
    dark_circle_thermal_only: Path,
) -> None:
    frames = sorted((dark_circle_thermal_only / 'rgb').iterdir())[::10]
    images = [np.asarray(cv2.imread(str(f), cv2.IMREAD_GRAYSCALE)) for f in frames]
    fast = cv2.FastFeatureDetector.create(threshold=7)
    corners = [len(fast.detect(img)) for img in images]
    spread = [float(np.std(img)) for img in images]
    assert np.median(corners) >= 300, corners
    assert min(spread) > 40, spread  # (the old image passed this too: hot objects on black)
    meta = json.loads((dark_circle_thermal_only / 'thermbench.json').read_text())
    assert meta['options']['refine'] == 'model'
    assert Path(meta['model']['depth']['path']) == resolve_model(None)
    assert meta['model']['depth']['refined_upsample'] == 'guided'


def test_orbslam3_tracks_dark_circle_on_the_models_depth_and_image(
    dark_circle_thermal_only: Path, tmp_path: Path
) -> None:
    session = run_slam(dark_circle_thermal_only, out_root=tmp_path / 'runs', runs=2, jobs=2)
    ok = [r.tracking.ok_fraction for r in session.runs if r.tracking]
    print(f'dark_circle --depth model --refine model: tracked {[f"{x:.0%}" for x in ok]}')
    assert len(ok) == 2
    assert min(ok) >= 0.8
