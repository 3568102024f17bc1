"""``thermbench.evaluation.trajectory``: evo's numbers, per-axis errors, coverage, bad input."""

from __future__ import annotations

import copy
from typing import TYPE_CHECKING

import numpy as np
import pytest
from evo.core import metrics, sync
from evo.tools import file_interface
from scipy.spatial.transform import Rotation

from thermbench.errors import InputError
from thermbench.evaluation.trajectory import Trajectory, ate, coverage, read_tum

if TYPE_CHECKING:
    from pathlib import Path

STATS = ('rmse', 'mean', 'median', 'std', 'min', 'max')


def make_gt(n: int = 600, period: float = 0.033) -> Trajectory:
    s = np.arange(n) * period
    xyz = np.c_[np.sin(0.6 * s), 0.5 * np.cos(0.4 * s), 0.2 * np.sin(1.1 * s) + 1.0]
    rot = Rotation.from_euler('zyx', np.c_[0.3 * s, 0.2 * np.sin(s), 0.1 * np.cos(0.5 * s)])
    return Trajectory(1.7e9 + s, xyz, rot.as_quat(), 'gt')


def orbslam_like(gt: Trajectory, *, seed: int = 3, scale: float = 0.6) -> Trajectory:
    """The ground truth in another frame, scaled (monocular) and noisy, stamps jittered."""
    rng = np.random.default_rng(seed)
    r = Rotation.from_euler('xyz', [0.3, -0.2, 1.1])
    xyz = scale * r.apply(gt.xyz) + np.array([0.5, -2.0, 0.3]) + rng.normal(0, 0.01, gt.xyz.shape)
    rot = (
        r
        * Rotation.from_quat(gt.quat_xyzw)
        * Rotation.from_rotvec(rng.normal(0, 0.01, gt.xyz.shape))
    )
    stamps = gt.stamps_s + rng.uniform(-0.004, 0.004, len(gt))
    return Trajectory(stamps, xyz, rot.as_quat(), 'est')


def write(path: Path, t: Trajectory) -> Path:
    np.savetxt(path, np.c_[t.stamps_s, t.xyz, t.quat_xyzw], fmt='%.9f')
    return path


def evo_stats(
    gt_file: Path, est_file: Path, align: str, relation: metrics.PoseRelation
) -> dict[str, float]:
    gt = file_interface.read_tum_trajectory_file(str(gt_file))
    est = file_interface.read_tum_trajectory_file(str(est_file))
    gt, est = sync.associate_trajectories(gt, est)  # evo's default max_diff, as ours
    est = copy.deepcopy(est)
    if align in ('se3', 'sim3'):
        est.align(gt, correct_scale=align == 'sim3')
    elif align == 'origin':
        est.align_origin(gt)
    ape = metrics.APE(relation)
    ape.process_data((gt, est))
    return dict(ape.get_all_statistics())


@pytest.mark.parametrize('align', ['se3', 'sim3', 'origin', 'none'])
@pytest.mark.parametrize('case', ['orbslam_like', 'hand_made'])
def test_euclidean_and_rotation_statistics_equal_evo_ape(
    tmp_path: Path, align: str, case: str
) -> None:
    if case == 'orbslam_like':
        gt = make_gt()
        est = orbslam_like(gt)
    else:  # a square with one pose off by (0.1, 0, 0) and a small rotation
        xyz = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 0.5]], dtype=float)
        q = Rotation.identity(5).as_quat()
        gt = Trajectory(np.arange(5.0), xyz, q)
        moved = xyz.copy()
        moved[2] += [0.1, 0, 0]
        est = Trajectory(np.arange(5.0), moved, Rotation.from_rotvec([[0, 0, 0.05]] * 5).as_quat())
    g, e = write(tmp_path / 'gt.txt', gt), write(tmp_path / 'est.txt', est)
    r = ate(groundtruth=g, estimate=e, align=align)  # type: ignore[arg-type]
    ref = evo_stats(g, e, align, metrics.PoseRelation.translation_part)
    for k in STATS:
        assert getattr(r.translation, k) == pytest.approx(ref[k], abs=1e-9), k
    rot = evo_stats(g, e, align, metrics.PoseRelation.rotation_angle_deg)
    for k in STATS:
        assert getattr(r.rotation_deg, k) == pytest.approx(rot[k], abs=1e-6), k


def test_rpe_equals_evo_rpe_in_metres_and_frames(tmp_path: Path) -> None:
    gt = make_gt()
    g, e = write(tmp_path / 'gt.txt', gt), write(tmp_path / 'est.txt', orbslam_like(gt, scale=1.0))
    gt_e = file_interface.read_tum_trajectory_file(str(g))
    est_e = file_interface.read_tum_trajectory_file(str(e))
    gt_e, est_e = sync.associate_trajectories(gt_e, est_e)
    est_e = copy.deepcopy(est_e)
    est_e.align(gt_e)
    for delta, unit, evo_unit in ((0.5, 'm', metrics.Unit.meters), (10, 'f', metrics.Unit.frames)):
        rpe = metrics.RPE(metrics.PoseRelation.translation_part, delta, evo_unit, all_pairs=False)
        rpe.process_data((gt_e, est_e))
        ref = rpe.get_all_statistics()
        r = ate(groundtruth=g, estimate=e, delta=delta, delta_unit=unit)  # type: ignore[arg-type]
        assert r.rpe is not None
        for k in STATS:
            assert getattr(r.rpe, k) == pytest.approx(ref[k], abs=1e-9), (unit, k)


def test_constant_offset_on_one_axis_shows_on_that_axis_only() -> None:
    gt = make_gt()
    est = Trajectory(gt.stamps_s, gt.xyz + np.array([0.0, 0.25, 0.0]), gt.quat_xyzw)
    r = ate(groundtruth=gt, estimate=est, align='none')
    assert r.y.rmse == pytest.approx(0.25)
    assert r.y.mean_abs == pytest.approx(0.25)
    assert r.x.rmse == pytest.approx(0.0, abs=1e-12)
    assert r.z.rmse == pytest.approx(0.0, abs=1e-12)


def test_per_axis_rmses_combine_to_the_euclidean_rmse() -> None:
    gt = make_gt()
    r = ate(groundtruth=gt, estimate=orbslam_like(gt), align='sim3')
    assert np.sqrt(r.x.rmse**2 + r.y.rmse**2 + r.z.rmse**2) == pytest.approx(
        r.translation.rmse, rel=1e-12
    )
    assert r.alignment.scale == pytest.approx(1 / 0.6, rel=1e-2)


def test_estimate_covering_a_tenth_has_coverage_of_a_tenth() -> None:
    gt = make_gt(n=1000)
    part = slice(400, 500)
    est = Trajectory(gt.stamps_s[part], gt.xyz[part], gt.quat_xyzw[part])
    r = ate(groundtruth=gt, estimate=est)
    assert r.coverage.fraction == pytest.approx(0.1, abs=0.005)
    assert r.coverage.matched == 100
    assert r.coverage.longest_gap_s == pytest.approx(gt.stamps_s[-1] - gt.stamps_s[499], rel=1e-6)


def test_a_gap_in_the_estimate_is_not_covered() -> None:
    stamps = np.arange(100.0)
    matched = np.r_[stamps[:40], stamps[60:]]
    c = coverage(stamps, matched, len(matched))
    assert c.fraction == pytest.approx(78 / 99)
    assert c.longest_gap_s == pytest.approx(21.0)


def test_ok_share_comes_from_tracking_csv_beside_the_estimate(tmp_path: Path) -> None:
    gt = make_gt()
    run = tmp_path / 'run_01'
    run.mkdir()
    write(run / 'CameraTrajectory.txt', gt)
    rows = ['stamp,state,tracked_points,ms,keyframe']
    rows += [f'{t},OK,{0 if i % 4 == 0 else 50},1.0,0' for i, t in enumerate(gt.stamps_s)]
    (run / 'tracking.csv').write_text('\n'.join(rows) + '\n')
    r = ate(groundtruth=gt, estimate=run)
    assert r.ok_fraction == pytest.approx(0.75)
    assert r.label == 'run_01'


@pytest.mark.parametrize(
    ('text', 'message'),
    [
        ('1 2 3 4 0 0 0\n', 'expected 8 columns'),
        ('1 2 3 nan 0 0 0 1\n', 'NaN'),
        ('1 0 0 0 0 0 0 1\n2 0 0 0 0 0 0 0\n', 'zero quaternion'),
        ('# only a comment\n', 'no poses'),
        ('1 2 3 4 5 6 7 8 9 10 11 12\n', 'KITTI poses: pass --format kitti'),
    ],
)
def test_bad_trajectory_files_name_the_file(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / 'bad.txt'
    path.write_text(text)
    with pytest.raises(InputError, match=message) as err:
        read_tum(path)
    assert str(path) in str(err.value)


def test_nanoseconds_kept_so_by_an_explicit_scale_are_refused(tmp_path: Path) -> None:
    path = tmp_path / 'ns.txt'
    path.write_text('1700000000000000000 0 0 0 0 0 0 1\n')
    with pytest.raises(InputError, match='stamps look like nanoseconds, but --stamp-scale 1'):
        read_tum(path, stamp_scale=1.0)
    assert read_tum(path).stamps_s[0] == pytest.approx(1.7e9)  # detected without a scale


def test_lines_repeating_the_previous_one_are_skipped(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    # ORB-SLAM3 writes the last line again for the frames after a map reset.
    path = tmp_path / 'CameraTrajectory.txt'
    path.write_text(
        '1 0 0 0 0 0 0 1\n2 1 0 0 0 0 0 1\n2 1 0 0 0 0 0 1\n2 1 0 0 0 0 0 1\n3 2 0 0 0 0 0 1\n'
    )
    traj = read_tum(path)
    np.testing.assert_array_equal(traj.stamps_s, [1, 2, 3])
    np.testing.assert_array_equal(traj.xyz[:, 0], [0, 1, 2])
    assert '2 repeated lines' in caplog.text


def test_no_overlap_too_few_poses_and_degenerate_sim3_are_input_errors() -> None:
    gt = make_gt()
    later = Trajectory(gt.stamps_s + 1000.0, gt.xyz, gt.quat_xyzw)
    with pytest.raises(InputError, match='no pose within'):
        ate(groundtruth=gt, estimate=later)
    two = Trajectory(gt.stamps_s[:2], gt.xyz[:2], gt.quat_xyzw[:2])
    with pytest.raises(InputError, match='needs at least 3'):
        ate(groundtruth=gt, estimate=two)
    still = Trajectory(gt.stamps_s, np.zeros_like(gt.xyz), gt.quat_xyzw)
    with pytest.raises(InputError, match='same place'):
        ate(groundtruth=gt, estimate=still, align='sim3')
    line = Trajectory(
        gt.stamps_s, np.c_[gt.stamps_s - gt.stamps_s[0], 0 * gt.xyz[:, :2]], gt.quat_xyzw
    )
    with pytest.raises(InputError, match='collinear'):
        ate(groundtruth=gt, estimate=line, align='sim3')


def test_stamp_scale_reads_nanosecond_files(tmp_path: Path) -> None:
    gt = make_gt()
    ns = Trajectory(np.round(gt.stamps_s * 1e9), gt.xyz, gt.quat_xyzw)
    path = write(tmp_path / 'ns.txt', ns)
    r = ate(groundtruth=gt, estimate=path, stamp_scale=1e-9)
    assert r.coverage.matched == len(gt)
    assert r.translation.rmse < 1e-6


# --- evo's association and alignment, vectorised: the same bits ------------------------


@pytest.mark.parametrize('seed', range(20))
def test_association_gives_evos_pairs_on_any_stamps(seed: int) -> None:
    from thermbench.evaluation.trajectory import _matching_indices

    rng = np.random.default_rng(seed)
    base = float(rng.choice([0.0, 5.0, 1.7e9]))
    s1 = base + np.cumsum(rng.uniform(0, 0.05, int(rng.integers(1, 800))))
    s2 = np.sort(base + rng.uniform(-1, len(s1) * 0.03, int(rng.integers(1, 800))))
    if seed % 3 == 0:
        s2 = np.round(s2, 2)  # stamps repeated, ties between neighbours
    for max_dt, offset in ((0.01, 0.0), (0.002, 0.003), (0.05, -0.01)):
        ids_1, ids_2 = sync.matching_time_indices(s1, s2, max_dt, offset)
        mine = _matching_indices(s1, s2, max_dt, offset)
        assert (mine[0].tolist(), mine[1].tolist()) == (ids_1, ids_2)


@pytest.mark.parametrize('with_scale', [False, True])
def test_umeyama_gives_evos_alignment_bit_for_bit(with_scale: bool) -> None:
    from evo.core import geometry

    from thermbench.evaluation.trajectory import umeyama

    rng = np.random.default_rng(2)
    for n in (3, 10, 5000):
        x = rng.normal(size=(3, n)) * 50
        y = 0.7 * Rotation.random(random_state=n).apply(x.T).T + rng.normal(size=(3, n))
        ref = geometry.umeyama_alignment(x, y, with_scale)
        mine = umeyama(x, y, with_scale=with_scale)
        assert mine[0].tobytes() == ref[0].tobytes() and mine[1].tobytes() == ref[1].tobytes()
        assert mine[2] == ref[2]
    with pytest.raises(InputError, match='Degenerate covariance rank'):
        umeyama(np.zeros((3, 5)), y[:, :5], with_scale=with_scale)


def test_rotations_give_scipys_bits() -> None:
    from thermbench.evaluation import rotations as q
    from thermbench.evaluation.trajectory import umeyama
    from thermbench.geometry import quat_matrix

    rng = np.random.default_rng(5)
    a, b, v = rng.normal(size=(2000, 4)), rng.normal(size=(2000, 4)), rng.normal(size=(2000, 3))
    ra, rb = Rotation.from_quat(a), Rotation.from_quat(b)
    qa, qb = q.normalised(a), q.normalised(b)
    pairs = [
        ((ra * rb).as_quat(), q.compose(qa, qb)),
        ((ra.inv() * rb).magnitude(), q.angle(q.compose(q.inverse(qa), qb))),
        (ra.inv().apply(v), q.apply(q.inverse(qa), v)),
        (ra.as_matrix(), q.as_matrix(qa)),
        (ra.as_matrix(), quat_matrix(a)),  # io.tum's poses: normalised, then the matrix
    ]
    x = rng.normal(size=(3, 50))
    aligned = umeyama(x, x[::-1], with_scale=False)[0]  # an SVD's, off unit by rounding
    for m in [*Rotation.random(20, random_state=1).as_matrix(), aligned]:
        pairs.append((Rotation.from_matrix(m).as_quat(), q.from_matrix(m)))
    for ref, mine in pairs:
        assert np.asarray(mine).tobytes() == np.asarray(ref).tobytes()
