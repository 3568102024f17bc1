"""``thermbench.evaluation.depth``: the Eigen et al. metrics, median scaling, bad input."""

from __future__ import annotations

from typing import TYPE_CHECKING

import cv2
import numpy as np
import pytest

from thermbench.cli import main as cli
from thermbench.errors import InputError
from thermbench.evaluation.depth import depth_metrics

if TYPE_CHECKING:
    from pathlib import Path


def test_metrics_match_a_hand_computation() -> None:
    gt = np.array([[1.0, 2.0], [4.0, 0.0]])  # the 0 is invalid
    pred = np.array([[1.1, 1.6], [4.0, 9.0]])
    m = depth_metrics(pred=pred, gt=gt)
    g, p = np.array([1.0, 2.0, 4.0]), np.array([1.1, 1.6, 4.0])
    assert m.abs_rel == pytest.approx(np.mean(np.abs(g - p) / g))
    assert m.sq_rel == pytest.approx(np.mean((g - p) ** 2 / g))
    assert m.rmse == pytest.approx(np.sqrt(np.mean((g - p) ** 2)))
    assert m.rmse_log == pytest.approx(np.sqrt(np.mean(np.log(g / p) ** 2)))
    assert m.a1 == pytest.approx(2 / 3)  # 2 / 1.6 = 1.25 exactly is not below 1.25
    assert m.images == 1
    assert m.valid_fraction == pytest.approx(0.75)


def test_a1_counts_ratios_below_1_25_only() -> None:
    gt = np.array([[1.0, 1.0, 1.0, 1.0]])
    pred = np.array([[1.0, 1.3, 1.6, 2.0]])
    m = depth_metrics(pred=pred, gt=gt)
    assert (m.a1, m.a2, m.a3) == pytest.approx((0.25, 0.5, 0.75))  # 1.25^3 = 1.95 < 2


def test_metrics_are_averaged_per_image() -> None:
    gt = np.ones((2, 4, 4))
    pred = np.ones((2, 4, 4))
    pred[1] = 2.0
    assert depth_metrics(pred=pred, gt=gt).abs_rel == pytest.approx(0.5)


def test_median_scaling_makes_a_constant_factor_perfect() -> None:
    rng = np.random.default_rng(0)
    gt = rng.uniform(0.5, 8.0, (3, 16, 16))
    m = depth_metrics(pred=gt * 0.37, gt=gt, median_scaling=True)
    assert m.abs_rel == pytest.approx(0.0, abs=1e-12)
    assert m.a1 == 1.0
    assert depth_metrics(pred=gt * 0.37, gt=gt).abs_rel == pytest.approx(0.63)


def test_temporal_consistency_counts_flicker_beyond_the_ground_truth() -> None:
    gt = np.stack([np.full((4, 4), 2.0), np.full((4, 4), 2.5)])
    assert depth_metrics(pred=gt.copy(), gt=gt).temporal == pytest.approx(0.0)
    flicker = gt.copy()
    flicker[1] += 0.1
    assert depth_metrics(pred=flicker, gt=gt).temporal == pytest.approx(0.1)


def test_bad_depth_input_raises_input_error() -> None:
    with pytest.raises(InputError, match='differ in size'):
        depth_metrics(pred=np.ones((4, 4)), gt=np.ones((4, 5)))
    with pytest.raises(InputError, match='all zero'):
        depth_metrics(pred=np.ones((4, 4)), gt=np.zeros((4, 4)))


def _cli(argv: list[str]) -> int:
    return cli.main(argv)


def test_cli_reads_png_folders_and_npy(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rng = np.random.default_rng(1)
    (tmp_path / 'pred' / 'depth').mkdir(parents=True)
    (tmp_path / 'gt' / 'depth_gt').mkdir(parents=True)
    gt = rng.uniform(0.5, 5.0, (2, 8, 8))
    for i in range(2):
        cv2.imwrite(
            str(tmp_path / 'gt' / 'depth_gt' / f'{i}.png'), (gt[i] * 5000).astype(np.uint16)
        )
        cv2.imwrite(str(tmp_path / 'pred' / 'depth' / f'{i}.png'), (gt[i] * 5000).astype(np.uint16))
    assert (
        _cli(
            [
                'depth-eval',
                str(tmp_path / 'pred'),
                str(tmp_path / 'gt'),
                '--json',
                str(tmp_path / 'm.json'),
            ]
        )
        == 0
    )
    assert 'abs_rel' in capsys.readouterr().out
    assert (tmp_path / 'm.json').is_file()
    np.save(tmp_path / 'p.npy', gt)
    np.save(tmp_path / 'g.npy', gt[:, :, :7])
    assert _cli(['depth-eval', str(tmp_path / 'p.npy'), str(tmp_path / 'g.npy')]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and 'differ in size' in err[0]
    (tmp_path / 'empty').mkdir()
    assert _cli(['depth-eval', str(tmp_path / 'pred'), str(tmp_path / 'empty')]) == 2
    assert 'no depth PNG names common' in capsys.readouterr().err
