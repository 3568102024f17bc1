"""The bundled model's refined image at the camera's size, on real frames: sharp, no border.

The bundled T-RefNet runs at 160x128; the real Optris clip is 382x288 and the Boson's
320x256. Enlarged by interpolation its image was blurred, with bright halos at strong
edges and a bright band along the border (the network's padding): measured on the last
Optris frame, the outer 2 rows and columns were 45 % saturated and the edge overshoot 2.3x
the input's own. The runner now fits the network's tone mapping at its size and applies
it to the full-size frame (``thermbench.depth.upsample``).

Measures, on the min-max input ``x`` and the refined image ``y``, both in [0, 1]:

- border: the share of the outer 2 rows and columns at 250 or above (8 bit);
- halo: along the normal of the strongest 1 % of the input's edges, how far the output's
  profile goes beyond its own two ends (over, plus under), summed over edges and divided by
  the summed step between the ends; the min-max input's own value is the reference
  (real scenes are not clean steps);
- detail: the correlation of the output's structure finer than 160x128 with the input's
  (an interpolated 160x128 image has none of its own).
"""

from __future__ import annotations

import re
from pathlib import Path

import cv2
import numpy as np
import pytest

from thermbench.depth.registry import resolve_model
from thermbench.depth.runner import DepthModel

DATA = Path(__file__).parent / 'data'
CLIPS = {
    'optris': (DATA / 'thermalvis_optris' / 'frames_optris_pi450', 'frame*.png'),
    'boson': (DATA / 'boson_usb', 'raw16_*.tiff'),
}


def _frames(name: str) -> list[np.ndarray]:
    folder, pattern = CLIPS[name]
    paths = sorted(folder.glob(pattern), key=lambda p: int(re.findall(r'\d+', p.name)[-1]))
    return [cv2.imread(str(p), cv2.IMREAD_UNCHANGED) for p in paths]


def _minmax(raw: np.ndarray) -> np.ndarray:
    x = raw.astype(np.float32)
    return (x - x.min()) / (x.max() - x.min())


def _last_refined(name: str, upsample: str) -> tuple[np.ndarray, np.ndarray]:
    """The min-max last frame and the model's refined image of it, the state carried."""
    frames = _frames(name)
    h, w = frames[0].shape
    model = DepthModel(
        resolve_model(None), frame_size=(w, h), need_refined=True, refined_upsample=upsample
    )
    refined = None
    for raw in frames:
        refined = model.step(raw).refined
    assert refined is not None
    return _minmax(frames[-1]), refined.astype(np.float32) / 255


def _saturated_border(y: np.ndarray) -> float:
    ring = np.concatenate([y[:2].ravel(), y[-2:].ravel(), y[:, :2].ravel(), y[:, -2:].ravel()])
    return float(np.mean(ring >= 250 / 255))


def _halo(y: np.ndarray, x: np.ndarray, reach: int) -> float:
    smooth = cv2.GaussianBlur(x, (0, 0), 1.0)
    gx = cv2.Sobel(smooth, cv2.CV_32F, 1, 0)
    gy = cv2.Sobel(smooth, cv2.CV_32F, 0, 1)
    mag = np.hypot(gx, gy)
    strong = (mag >= np.percentile(mag, 99)) & (mag >= cv2.dilate(mag, np.ones((3, 3))))
    m = reach + 2
    strong[:m], strong[-m:], strong[:, :m], strong[:, -m:] = False, False, False, False
    rows, cols = np.nonzero(strong)
    nx, ny = gx[rows, cols] / mag[rows, cols], gy[rows, cols] / mag[rows, cols]
    t = np.arange(-reach, reach + 1, dtype=np.float32)
    map_x = (cols[:, None] + t * nx[:, None]).astype(np.float32)
    map_y = (rows[:, None] + t * ny[:, None]).astype(np.float32)
    profile = cv2.remap(y, map_x, map_y, cv2.INTER_LINEAR)
    a, b = profile[:, :2].mean(1), profile[:, -2:].mean(1)
    over = np.maximum(profile.max(1) - np.maximum(a, b), 0)
    under = np.maximum(np.minimum(a, b) - profile.min(1), 0)
    return float((over + under).sum() / np.abs(b - a).sum())


def _detail(y: np.ndarray, x: np.ndarray) -> float:
    """Correlation of what a 160x128 image cannot hold (the rest after area down- and
    linear up-sampling) in the output and in the input."""

    def fine(a: np.ndarray) -> np.ndarray:
        h, w = a.shape
        small = cv2.resize(a, (160, 128), interpolation=cv2.INTER_AREA)
        return (a - cv2.resize(small, (w, h), interpolation=cv2.INTER_LINEAR))[8:-8, 8:-8]

    return float(np.corrcoef(fine(y).ravel(), fine(x).ravel())[0, 1])


@pytest.fixture(scope='module', params=list(CLIPS))
def clip(request: pytest.FixtureRequest) -> str:
    return request.param


def test_the_refined_image_has_the_cameras_size_and_no_saturated_border(clip: str) -> None:
    x, y = _last_refined(clip, 'guided')
    assert y.shape == x.shape
    assert _saturated_border(y) < 0.15, clip  # measured: optris 0.00, boson 0.01
    # The interpolated 160x128 image, as before: 0.45 and 0.30 saturated.
    assert _saturated_border(_last_refined(clip, 'linear')[1]) > 0.25, clip


def test_the_refined_image_has_no_halo_beyond_the_inputs_own_on_the_moving_optris_clip() -> None:
    x, y = _last_refined('optris', 'guided')
    reach = 9  # 3 model pixels (2.4 camera pixels each) and a margin
    reference = _halo(x, x, reach)
    # measured: min-max 0.13, guided 0.11, the interpolated image 0.31
    assert _halo(y, x, reach) <= 1.05 * reference
    assert _halo(_last_refined('optris', 'linear')[1], x, reach) > 1.2 * reference


def test_the_refined_image_carries_the_cameras_fine_detail(clip: str) -> None:
    x, y = _last_refined(clip, 'guided')
    linear = _last_refined(clip, 'linear')[1]
    # measured: guided 0.74 (optris), 0.94 (boson); interpolated 0.30, 0.22
    assert _detail(y, x) > 0.6, clip
    assert _detail(linear, x) < 0.45, clip
