"""``thermbench.convert.ImageStage``: the refiner/model chain and when it forgets its state.

The stage is what ``convert_bag`` calls for every thermal frame; these tests pin what its
``reset`` (an FFC event), ``skip`` (``--every``) and the models' own gap reset do, with the
real temporal refiner and real ONNX models run by onnxruntime.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import onnx_fixtures as fx
import pytest

from thermbench.convert import ImageStage
from thermbench.depth.runner import DepthModel
from thermbench.thermal.refine import parse_refiner

W, H = 40, 32


def _frames(n: int) -> list[np.ndarray]:
    """Boson-like raw frames with different content, so that a history changes the output."""
    rng = np.random.default_rng(3)
    ramp = np.linspace(0, 400, W)[np.newaxis, :] * np.ones((H, 1))
    return [
        (21000 + ramp * (i + 1) + rng.normal(0, 30, (H, W))).astype(np.uint16) for i in range(n)
    ]


def _stage(tmp_path: Path) -> ImageStage:
    model = DepthModel(
        fx.accumulating(tmp_path / 'acc.onnx', width=W, height=H),
        frame_size=(W, H),
        need_depth=True,
    )
    return ImageStage(refiner=parse_refiner('temporal'), depth_model=model)


def test_reset_makes_the_next_frame_map_as_if_it_were_the_first(tmp_path: Path) -> None:
    a, b = _frames(2)
    fresh_image, fresh_depth = _stage(tmp_path)(b, 0.0)
    stage = _stage(tmp_path)
    stage(a, 0.0)
    remembered_image, remembered_depth = stage(b, 0.03)
    # Without a reset both the refiner's history and the model's state carry ``a`` over.
    assert not np.array_equal(remembered_image, fresh_image)
    assert remembered_depth is not None and fresh_depth is not None
    assert not np.allclose(remembered_depth, fresh_depth)
    stage.reset()
    image, depth = stage(b, 0.06)
    np.testing.assert_array_equal(image, fresh_image)
    assert depth is not None
    np.testing.assert_array_equal(depth, fresh_depth)
    assert stage.depth_model is not None and stage.depth_model.resets == 2  # made + reset


def test_skip_feeds_the_refiner_but_not_the_models(tmp_path: Path) -> None:
    a, b = _frames(2)
    fresh_image, fresh_depth = _stage(tmp_path)(b, 0.0)
    stage = _stage(tmp_path)
    stage.skip(a)
    assert stage.depth_model is not None and stage.depth_model.frames == 0
    image, depth = stage(b, 0.0)
    assert not np.array_equal(image, fresh_image)  # the refiner saw ``a``
    assert depth is not None
    np.testing.assert_array_equal(depth, fresh_depth)  # the model did not


def test_a_gap_in_time_resets_the_model_but_not_the_refiner(tmp_path: Path) -> None:
    a, b = _frames(2)
    fresh_depth = _stage(tmp_path)(b, 0.0)[1]
    stage = _stage(tmp_path)
    stage(a, 0.0)
    _, depth = stage(b, 5.0)  # more than the model's max_gap_s (0.5 s)
    assert depth is not None and fresh_depth is not None
    np.testing.assert_array_equal(depth, fresh_depth)
    assert stage.depth_model is not None and stage.depth_model.resets == 2


def test_refined_image_comes_from_the_model_then_the_after_steps(tmp_path: Path) -> None:
    model = DepthModel(
        fx.affine(tmp_path / 'affine.onnx', width=W, height=H),
        frame_size=(W, H),
        need_depth=True,
        need_refined=True,
    )
    (raw,) = _frames(1)
    refined = model.step(raw, 0.0).refined
    assert refined is not None
    plain, _ = ImageStage(depth_model=model)(raw, 1.0)
    np.testing.assert_array_equal(plain, refined)
    after = parse_refiner('clahe')
    stepped, _ = ImageStage(depth_model=model, after=after)(raw, 2.0)
    np.testing.assert_array_equal(stepped, parse_refiner('clahe')(refined))
    coloured, _ = ImageStage(depth_model=model, colormap='inferno')(raw, 3.0)
    assert coloured.shape == (H, W, 3) and coloured.dtype == np.uint8


def test_a_stage_without_an_image_source_is_refused() -> None:
    with pytest.raises(ValueError, match='refiner or a model'):
        ImageStage()
