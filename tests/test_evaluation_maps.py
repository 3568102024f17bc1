"""``ate`` on runs whose ORB-SLAM3 trajectory holds several maps, each in its own frame.

The runs are written by hand here as ``run-slam`` leaves them (``CameraTrajectory.txt``
and ``tracking.csv`` with its ``map`` column) and evaluated for real; the map measured
alone is checked against evo's APE on a file holding that map's poses only.
"""

from __future__ import annotations

import copy
import json
from typing import TYPE_CHECKING

import numpy as np
import pytest
from evo.core import metrics, sync
from evo.tools import file_interface
from scipy.spatial.transform import Rotation

from thermbench.cli.main import main
from thermbench.errors import InputError
from thermbench.evaluation.report import PipelineReport, pipeline_markdown
from thermbench.evaluation.trajectory import Trajectory, ate, ate_maps, ate_session

if TYPE_CHECKING:
    from pathlib import Path

N = 300


def ground_truth() -> Trajectory:
    s = np.arange(N) * 0.05
    xyz = np.c_[np.sin(0.6 * s), 0.5 * np.cos(0.4 * s), 0.2 * np.sin(1.1 * s) + 1.0]
    rot = Rotation.from_euler('zyx', np.c_[0.3 * s, 0.2 * np.sin(s), 0.1 * np.cos(0.5 * s)])
    return Trajectory(1.7e9 + s, xyz, rot.as_quat(), 'gt')


def in_frame(gt: Trajectory, index: np.ndarray, rotvec: list[float], shift: list[float]) -> str:
    """TUM lines of ``gt``'s poses ``index`` seen from another frame, with a little noise."""
    rng = np.random.default_rng(len(index))
    r = Rotation.from_rotvec(rotvec)
    xyz = r.apply(gt.xyz[index]) + shift + rng.normal(0, 0.005, (len(index), 3))
    quat = (r * Rotation.from_quat(gt.quat_xyzw[index])).as_quat()
    rows = np.c_[gt.stamps_s[index], xyz, quat]
    return ''.join(' '.join(f'{v:.6f}' for v in row) + '\n' for row in rows)


def write_gt(path: Path, gt: Trajectory) -> Path:
    np.savetxt(path, np.c_[gt.stamps_s, gt.xyz, gt.quat_xyzw], fmt='%.9f')
    return path


def write_run(run: Path, gt: Trajectory, reset_at: int | None, *, lost: int = 20) -> Path:
    """A run: map 0 up to ``reset_at``, ``lost`` frames without a pose, then map 1.

    Map 1 is in a frame rotated and moved away from map 0's, as a new map after a reset.
    Without ``reset_at`` one map tracks every frame.
    """
    run.mkdir(parents=True)
    frames = np.arange(N)
    rows = ['stamp,state,tracked_points,ms,map,keyframe']
    if reset_at is None:
        text = in_frame(gt, frames, [0.1, 0.2, 0.3], [1.0, 0.0, 0.0])
        rows += [f'{t:.6f},OK,200,5.00,0,0' for t in gt.stamps_s]
    else:
        first, second = frames[:reset_at], frames[reset_at + lost :]
        text = in_frame(gt, first, [0.1, 0.2, 0.3], [1.0, 0.0, 0.0])
        text += in_frame(gt, second, [0.0, 0.0, 2.0], [-4.0, 3.0, 0.5])
        for i, t in enumerate(gt.stamps_s):
            if i < reset_at:
                rows.append(f'{t:.6f},OK,200,5.00,0,0')
            elif i < reset_at + lost:
                state = 'RECENTLY_LOST' if i < reset_at + lost // 2 else 'NOT_INITIALIZED'
                rows.append(f'{t:.6f},{state},0,1.00,{0 if state == "RECENTLY_LOST" else 1},0')
            else:
                rows.append(f'{t:.6f},OK,200,5.00,1,0')
    (run / 'CameraTrajectory.txt').write_text(text)
    (run / 'tracking.csv').write_text('\n'.join(rows) + '\n')
    return run


def evo_rmse(gt_file: Path, est_file: Path) -> float:
    gt = file_interface.read_tum_trajectory_file(str(gt_file))
    est = file_interface.read_tum_trajectory_file(str(est_file))
    gt, est = sync.associate_trajectories(gt, est)
    est = copy.deepcopy(est)
    est.align(gt, correct_scale=False)
    ape = metrics.APE(metrics.PoseRelation.translation_part)
    ape.process_data((gt, est))
    return float(ape.get_statistic(metrics.StatisticsType.rmse))


@pytest.fixture
def gt_file(tmp_path: Path) -> Path:
    return write_gt(tmp_path / 'gt.txt', ground_truth())


def test_the_largest_map_is_measured_alone_and_equals_evo_on_its_poses(
    tmp_path: Path, gt_file: Path
) -> None:
    run = write_run(tmp_path / 'run_01', ground_truth(), reset_at=180)
    r = ate(groundtruth=gt_file, estimate=run)
    assert (r.maps, r.map_id, r.merged) == (2, 0, False)
    assert r.coverage.estimate_poses == 180
    assert r.map_share == pytest.approx(180 / N)
    alone = tmp_path / 'map0.txt'
    alone.write_text(''.join((run / 'CameraTrajectory.txt').read_text().splitlines(True)[:180]))
    assert r.translation.rmse == pytest.approx(evo_rmse(gt_file, alone), rel=1e-9)
    assert r.translation.rmse < 0.02
    assert any('the largest of 2 ORB-SLAM3 maps' in note for note in r.notes)


def test_each_map_is_its_own_result_and_all_maps_as_one_is_flagged(
    tmp_path: Path, gt_file: Path
) -> None:
    run = write_run(tmp_path / 'run_01', ground_truth(), reset_at=100)
    each = ate_maps(groundtruth=gt_file, estimate=run, map='each')
    assert [(r.label, r.map_id, r.coverage.estimate_poses) for r in each] == [
        ('run_01 map 0', 0, 100),
        ('run_01 map 1', 1, N - 120),
    ]
    assert all(r.translation.rmse < 0.02 and r.maps == 2 for r in each)
    largest = ate(groundtruth=gt_file, estimate=run)
    assert largest.map_id == 1 and largest.translation.rmse == each[1].translation.rmse
    merged = ate(groundtruth=gt_file, estimate=run, map='all')
    assert merged.merged and merged.map_id is None and merged.coverage.estimate_poses == N - 20
    # The number that means nothing: two frames aligned as one.
    assert merged.translation.rmse > 20 * largest.translation.rmse
    assert any('aligned as one (--map all)' in note for note in merged.notes)
    with pytest.raises(InputError, match='ate_maps'):
        ate(groundtruth=gt_file, estimate=run, map='each')


def test_one_map_gives_the_same_numbers_whatever_the_choice(tmp_path: Path, gt_file: Path) -> None:
    run = write_run(tmp_path / 'run_01', ground_truth(), reset_at=None)
    results = [ate(groundtruth=gt_file, estimate=run, map=m) for m in ('largest', 'all')]
    results += ate_maps(groundtruth=gt_file, estimate=run, map='each')
    assert {(r.maps, r.map_id, r.merged, r.map_share) for r in results} == {(1, 0, False, 1.0)}
    assert len({r.translation.rmse for r in results}) == 1
    assert results[0].translation.rmse == pytest.approx(
        evo_rmse(gt_file, run / 'CameraTrajectory.txt'), rel=1e-9
    )


def test_a_tracking_csv_without_map_ids_is_measured_as_before(
    tmp_path: Path, gt_file: Path
) -> None:
    run = write_run(tmp_path / 'run_01', ground_truth(), reset_at=None)
    rows = (run / 'tracking.csv').read_text().splitlines()
    (run / 'tracking.csv').write_text('\n'.join(','.join(r.split(',')[:4]) for r in rows) + '\n')
    r = ate(groundtruth=gt_file, estimate=run)
    assert (r.maps, r.map_id, r.map_share, r.merged) == (None, None, None, False)
    assert r.ok_fraction == 1.0


def test_a_session_median_is_over_each_runs_largest_map_and_says_so(
    tmp_path: Path, gt_file: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    gt = ground_truth()
    session = tmp_path / 'seq' / '20260101-000000'
    write_run(session / 'run_01', gt, reset_at=None)
    write_run(session / 'run_02', gt, reset_at=200)
    s = ate_session(groundtruth=gt_file, session=session, map='each')
    assert [r.label for r in s.runs] == ['run_01', 'run_02 map 0', 'run_02 map 1']
    assert [(r.label, r.map_id) for r in s.headline] == [('run_01', 0), ('run_02 map 0', 0)]
    assert s.summary['rmse'].n == 2 and s.summary['maps'].max == 2
    assert s.summary['rmse'].max < 0.02  # no median over two maps aligned as one
    out = tmp_path / 'ate.json'
    assert main(['ate', str(gt_file), str(session), '--json', str(out)]) == 0
    printed = capsys.readouterr().out
    assert 'median (2 of 2 runs; largest map of run_02)' in printed
    assert '2 (map 0)' in printed and "maps: ORB-SLAM3's maps in the run" in printed
    data = json.loads(out.read_text())
    assert data['sessions'][0]['maps_per_run'] == [1, 2]
    assert data['options']['map'] == 'largest'
    assert [e['map_id'] for e in data['estimates']] == [0, 0]
    assert main(['ate', str(gt_file), str(session / 'run_02'), '--map', 'all']) == 0
    assert '2 merged' in capsys.readouterr().out


def test_an_unknown_map_choice_is_a_usage_error(
    tmp_path: Path, gt_file: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = write_run(tmp_path / 'run_01', ground_truth(), reset_at=100)
    with pytest.raises(SystemExit) as exit_:
        main(['ate', str(gt_file), str(run), '--map', 'first'])
    assert exit_.value.code == 2
    assert "--map: invalid choice: 'first'" in capsys.readouterr().err


def test_a_pipeline_report_says_which_map_its_numbers_are_of() -> None:
    def md(**metrics: float) -> str:
        return pipeline_markdown(PipelineReport('p', metrics=metrics))

    one = md(maps_median=1.0, maps_max=1.0)
    assert 'largest map' not in one and 'No map resets' in one
    two = md(maps_median=1.0, maps_max=2.0)
    assert "each run's numbers are of its largest map, aligned alone" in two
    merged = md(maps_max=2.0, merged_max=1.0)
    assert 'aligned as one' in merged and 'mean little' in merged


def test_an_estimate_holding_one_of_two_tracked_maps_says_so(tmp_path: Path, gt_file: Path) -> None:
    """ORB-SLAM3's keyframe saver keeps the last map only: tracking.csv knows of both."""
    run = write_run(tmp_path / 'run_01', ground_truth(), reset_at=100)
    lines = (run / 'CameraTrajectory.txt').read_text().splitlines(True)
    (run / 'CameraTrajectory.txt').write_text(''.join(lines[100:]))
    r = ate(groundtruth=gt_file, estimate=run)
    assert (r.maps, r.map_id, r.merged) == (2, 1, False)
    assert r.map_share == pytest.approx((N - 120) / N)
    assert any('holds poses of map 1 only' in note for note in r.notes)
