"""Real trajectory files are evaluated as evo evaluates them, or refused with the flag.

Every number is compared with evo's own API (``file_interface`` readers,
``sync.associate_trajectories`` at evo's default ``max_diff``, ``metrics.APE``) on the
same files: repeated stamps (as in the TUM RGB-D benchmark's ground truth), unsorted
stamps, EuRoC/ASL CSV, nanoseconds in one file and seconds in the other, KITTI pose files
and pose topics inside bags.
"""

from __future__ import annotations

import copy
import logging
import subprocess
import sys
from typing import TYPE_CHECKING, Any

import numpy as np
import pytest
from evo.core import metrics, sync
from evo.core.trajectory import PosePath3D, PoseTrajectory3D
from evo.tools import file_interface
from scipy.spatial.transform import Rotation

from thermbench.cli import main as cli
from thermbench.errors import InputError
from thermbench.evaluation.trajectory import Trajectory, ate

if TYPE_CHECKING:
    from pathlib import Path

    import numpy.typing as npt

    Array = npt.NDArray[np.float64]

from test_evaluation_trajectory import make_gt, orbslam_like, write


def read_trajectory(path: Path, **options: object) -> Trajectory:
    # Imported here so that each test, not the module, fails where the reader is missing.
    from thermbench.evaluation.formats import read_trajectory as read

    return read(path, **options)  # type: ignore[arg-type]


def _evo_ape(
    gt: PoseTrajectory3D | PosePath3D,
    est: PoseTrajectory3D | PosePath3D,
    *,
    align: str = 'se3',
    max_diff: float | None = 0.01,
) -> tuple[float, int]:
    """evo_ape's translation RMSE and matched poses (``max_diff`` None: no sync, KITTI)."""
    if max_diff is not None:
        assert isinstance(gt, PoseTrajectory3D) and isinstance(est, PoseTrajectory3D)
        gt, est = sync.associate_trajectories(gt, est, max_diff=max_diff)
    est = copy.deepcopy(est)
    if align in ('se3', 'sim3'):
        est.align(gt, correct_scale=align == 'sim3')
    ape = metrics.APE(metrics.PoseRelation.translation_part)
    ape.process_data((gt, est))
    return float(ape.get_statistic(metrics.StatisticsType.rmse)), gt.num_poses


def _ours(gt: Path | str, est: Path | str, **options: object) -> tuple[float, int]:
    r = ate(groundtruth=gt, estimate=est, **options)  # type: ignore[arg-type]
    return r.translation.rmse, r.coverage.matched


def _mocap(n: int = 1000, rate_hz: float = 100.0) -> Trajectory:
    """Motion-capture-like ground truth: 100 Hz, the shape of make_gt."""
    return make_gt(n=n, period=1.0 / rate_hz)


def _camera(gt: Trajectory, *, seed: int = 1, every: int = 3) -> Trajectory:
    """A 33 Hz estimate of the ground truth, in another frame, noisy, stamps jittered."""
    est = orbslam_like(gt, seed=seed, scale=1.0)
    keep = slice(0, None, every)
    return Trajectory(est.stamps_s[keep], est.xyz[keep], est.quat_xyzw[keep], 'est')


def _warnings(caplog: pytest.LogCaptureFixture) -> list[str]:
    return [r.getMessage() for r in caplog.records if r.levelno >= logging.WARNING]


# --- repeated and unsorted stamps ------------------------------------------------------


def test_repeated_stamps_with_other_poses_give_evos_rmse_with_one_warning(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    # The TUM RGB-D benchmark's ground truth repeats a stamp with another pose now and
    # then (4 decimals at 100+ Hz); evo keeps both lines.
    gt = _mocap()
    stamps = gt.stamps_s.copy()
    stamps[1::7] = stamps[0:-1:7][: len(stamps[1::7])]  # every 7th pose takes its predecessor's
    gt_file = write(tmp_path / 'groundtruth.txt', Trajectory(stamps, gt.xyz, gt.quat_xyzw))
    est_file = write(tmp_path / 'est.txt', _camera(gt))
    with caplog.at_level(logging.WARNING):
        ours = _ours(gt_file, est_file)
    ref = _evo_ape(
        file_interface.read_tum_trajectory_file(gt_file),
        file_interface.read_tum_trajectory_file(est_file),
    )
    assert ours[1] == ref[1]
    assert ours[0] == pytest.approx(ref[0], abs=1e-12)
    warned = _warnings(caplog)
    assert len(warned) == 1 and 'repeat with another pose: kept, as evo keeps them' in warned[0]


def test_repeated_stamps_are_not_refused_by_the_cli(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    gt_file = tmp_path / 'gt.txt'
    gt_file.write_text(
        '1.0 0 0 0 0 0 0 1\n1.0 0.01 0 0 0 0 0 1\n2.0 1 0 0 0 0 0 1\n3.0 1 1 0 0 0 0 1\n'
    )
    est = tmp_path / 'est.txt'
    est.write_text('1.0 0 0 0 0 0 0 1\n2.0 1 0 0 0 0 0 1\n3.0 1 1 0 0 0 0 1\n')
    assert cli.main(['ate', str(gt_file), str(est)]) == 0
    assert capsys.readouterr().out.splitlines()[1].split()[1] == '3'


def test_unsorted_stamps_are_sorted_with_a_warning_and_give_evos_rmse(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    gt = _mocap()
    est = _camera(gt)
    order = np.arange(len(est))
    rng = np.random.default_rng(0)
    swap = rng.choice(len(est) - 1, 20, replace=False)
    order[swap], order[swap + 1] = order[swap + 1], order[swap]
    shuffled = Trajectory(est.stamps_s[order], est.xyz[order], est.quat_xyzw[order])
    gt_file = write(tmp_path / 'gt.txt', gt)
    est_file = write(tmp_path / 'est.txt', shuffled)
    for align in ('se3', 'sim3', 'none'):
        caplog.clear()
        with caplog.at_level(logging.WARNING):
            ours = _ours(gt_file, est_file, align=align)
        ref = _evo_ape(
            file_interface.read_tum_trajectory_file(gt_file),
            file_interface.read_tum_trajectory_file(est_file),
            align=align,
        )
        assert ours[1] == ref[1]
        assert ours[0] == pytest.approx(ref[0], abs=1e-9), align
        warned = _warnings(caplog)
        assert len(warned) == 1 and 'step back: sorted' in warned[0]
    assert np.all(np.diff(read_trajectory(est_file).stamps_s) >= 0)


def test_default_max_dt_is_evos(tmp_path: Path) -> None:
    gt = _mocap(rate_hz=30.0, n=400)
    est = orbslam_like(gt, seed=2, scale=1.0)
    rng = np.random.default_rng(5)
    late = Trajectory(est.stamps_s + rng.uniform(-0.016, 0.016, len(est)), est.xyz, est.quat_xyzw)
    gt_file, est_file = write(tmp_path / 'gt.txt', gt), write(tmp_path / 'est.txt', late)
    ours = _ours(gt_file, est_file)
    ref = _evo_ape(
        file_interface.read_tum_trajectory_file(gt_file),
        file_interface.read_tum_trajectory_file(est_file),
        max_diff=0.01,  # evo_ape's --t_max_diff default
    )
    assert ours[1] == ref[1] < len(gt)  # 0.02 s would match more
    assert ours[0] == pytest.approx(ref[0], abs=1e-12)


def test_help_says_the_default_max_dt_is_evos(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        cli.main(['ate', '--help'])
    text = ' '.join(capsys.readouterr().out.split())
    assert "default 0.01 s, evo's default" in text
    assert 'Where thermbench reads differently from evo' in text


# --- EuRoC / ASL CSV -------------------------------------------------------------------

EUROC_HEADER = (
    '#timestamp [ns], p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], '
    'q_RS_y [], q_RS_z [], v_RS_R_x [m s^-1], v_RS_R_y [m s^-1], v_RS_R_z [m s^-1], '
    'b_w_RS_S_x [rad s^-1], b_w_RS_S_y [rad s^-1], b_w_RS_S_z [rad s^-1], '
    'b_a_RS_S_x [m s^-2], b_a_RS_S_y [m s^-2], b_a_RS_S_z [m s^-2]'
)


def _write_euroc(path: Path, t: Trajectory, *, header: bool = True, columns: int = 17) -> Path:
    ns = np.round(t.stamps_s * 1e9).astype(np.int64)
    rng = np.random.default_rng(3)
    lines = [EUROC_HEADER] if header else []
    for s, p, q in zip(ns, t.xyz, t.quat_xyzw, strict=True):
        extra = rng.normal(0, 1, columns - 8)
        row = [str(s), *(f'{v:.9f}' for v in (*p, q[3], q[0], q[1], q[2], *extra))]
        lines.append(','.join(row))
    path.write_text('\n'.join(lines) + '\n')
    return path


@pytest.mark.parametrize('how', ['auto', 'flag'])
def test_euroc_csv_is_read_by_its_header_as_evo_reads_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], how: str
) -> None:
    gt = _mocap()
    gt_file = _write_euroc(tmp_path / 'data.csv', gt)
    est_file = write(tmp_path / 'est.txt', _camera(gt))
    ref = _evo_ape(
        file_interface.read_euroc_csv_trajectory(gt_file),
        file_interface.read_tum_trajectory_file(est_file),
    )
    extra = ['--gt-format', 'euroc'] if how == 'flag' else []
    json_file = tmp_path / 'ate.json'
    assert cli.main(['ate', str(gt_file), str(est_file), '--json', str(json_file), *extra]) == 0
    import json

    data = json.loads(json_file.read_text())['estimates'][0]
    assert data['coverage']['matched'] == ref[1]
    assert data['translation']['rmse'] == pytest.approx(ref[0], abs=1e-12)
    assert capsys.readouterr().err == ''  # the header says ns: no warning


def test_a_header_in_another_order_is_read_by_its_names(tmp_path: Path) -> None:
    gt = _mocap(n=200)
    path = tmp_path / 'gt.csv'
    rows = ['# qw, qx, qy, qz, timestamp [s], x, y, z']
    rows += [
        ','.join(f'{v:.9f}' for v in (q[3], q[0], q[1], q[2], s, *p))
        for s, p, q in zip(gt.stamps_s, gt.xyz, gt.quat_xyzw, strict=True)
    ]
    path.write_text('\n'.join(rows) + '\n')
    t = read_trajectory(path)
    np.testing.assert_allclose(t.stamps_s, gt.stamps_s, atol=1e-6)
    np.testing.assert_allclose(t.xyz, gt.xyz, atol=1e-8)
    np.testing.assert_allclose(np.abs(np.sum(t.quat_xyzw * gt.quat_xyzw, axis=1)), 1, atol=1e-8)


def test_an_eight_column_csv_without_header_is_refused_with_the_remedy(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    gt = _mocap(n=300)
    gt_file = _write_euroc(tmp_path / 'gt.csv', gt, header=False, columns=8)
    est_file = write(tmp_path / 'est.txt', _camera(gt))
    assert cli.main(['ate', str(gt_file), str(est_file)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert 'quaternion order' in err[0] and '--gt-format tum or --gt-format euroc' in err[0]
    # Said so, it is read as evo's EuRoC reader reads it.
    ref = _evo_ape(
        file_interface.read_euroc_csv_trajectory(gt_file),
        file_interface.read_tum_trajectory_file(est_file),
    )
    t = read_trajectory(gt_file, fmt='euroc')
    assert _ours(t, est_file)[0] == pytest.approx(ref[0], abs=1e-12)


# --- rostopic echo -p CSV -----------------------------------------------------------

#: What ``rostopic echo -p`` names the pose fields of each message type.
_ROSTOPIC = {
    'PoseStamped': ('field.pose.position.', 'field.pose.orientation.'),
    'Odometry': ('field.pose.pose.position.', 'field.pose.pose.orientation.'),
    'TransformStamped': ('field.transform.translation.', 'field.transform.rotation.'),
}


def _write_rostopic(path: Path, t: Trajectory, kind: str = 'PoseStamped') -> Path:
    """``rostopic echo -p`` of a pose topic: receive times 5 ms after the stamps, ns."""
    pos, rot = _ROSTOPIC[kind]
    head = ['%time', 'field.header.seq', 'field.header.stamp', 'field.header.frame_id']
    if kind == 'Odometry':
        head.append('field.child_frame_id')
    head += [pos + a for a in 'xyz'] + [rot + a for a in 'xyzw']
    if kind == 'Odometry':
        head += [f'field.pose.covariance{i}' for i in range(3)]  # 36 in a real file
    lines = [','.join(head)]
    for i, (s, p, q) in enumerate(zip(t.stamps_s, t.xyz, t.quat_xyzw, strict=True)):
        ns = round(s * 1e9)
        frame = '' if i == 3 else 'world'  # an empty frame_id is a field too
        row = [str(ns + 5_000_000), str(i), str(ns), frame]
        row += ['body'] if kind == 'Odometry' else []
        row += [repr(float(v)) for v in (*p, *q)]
        row += ['0.0'] * 3 if kind == 'Odometry' else []
        lines.append(','.join(row))
    path.write_text('\n'.join(lines) + '\n')
    return path


@pytest.mark.parametrize('kind', list(_ROSTOPIC))
def test_a_rostopic_echo_csv_is_read_by_its_header_at_the_message_stamps(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], kind: str
) -> None:
    # Before: refused as '11 comma-separated columns and no header naming them'.
    gt = _mocap(n=300)
    csv = _write_rostopic(tmp_path / 'mocap.csv', gt, kind)
    t = read_trajectory(csv)
    np.testing.assert_allclose(t.stamps_s, gt.stamps_s, atol=1e-6)  # header.stamp, not %time
    np.testing.assert_array_equal(t.xyz, gt.xyz)
    np.testing.assert_allclose(t.quat_xyzw, gt.quat_xyzw, atol=1e-15)
    # thermbench ate on it gives evo's APE of the same poses as a TUM file.
    tum = write(tmp_path / 'gt.txt', gt)
    est = write(tmp_path / 'est.txt', _camera(gt))
    ref = _evo_ape(
        file_interface.read_tum_trajectory_file(tum),
        file_interface.read_tum_trajectory_file(est),
    )
    assert _ours(csv, est)[1] == ref[1]
    assert _ours(csv, est)[0] == pytest.approx(ref[0], abs=1e-9)
    assert cli.main(['ate', str(csv), str(est)]) == 0
    assert capsys.readouterr().err == ''


@pytest.mark.parametrize(
    ('line', 'field', 'value', 'needle'),
    [
        (6, 3, None, 'mocap.csv:6: 10 fields where the header names 11'),
        (8, 4, 'nan?', "mocap.csv:8: field.pose.position.x is not a number ('nan?')"),
        (1, 4, 'field.pose.place.x', 'mocap.csv: a rostopic echo -p CSV without a pose'),
    ],
    ids=['fields', 'number', 'no_pose'],
)
def test_a_malformed_rostopic_csv_is_one_line_naming_file_and_line(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    line: int,
    field: int,
    value: str | None,
    needle: str,
) -> None:
    gt = _mocap(n=50)
    csv = _write_rostopic(tmp_path / 'mocap.csv', gt)
    rows = [r.split(',') for r in csv.read_text().splitlines()]
    if value is None:
        del rows[line - 1][field]
    else:
        rows[line - 1][field] = value
    csv.write_text('\n'.join(','.join(r) for r in rows) + '\n')
    est = write(tmp_path / 'est.txt', _camera(gt))
    assert cli.main(['ate', str(csv), str(est)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0], err
    # Only the header: said so.
    csv.write_text(','.join(rows[0]) + '\n')
    with pytest.raises(InputError, match='no poses, only the header line'):
        read_trajectory(csv)


def test_a_tum_file_with_commas_is_read_when_said_so(tmp_path: Path) -> None:
    gt = _mocap(n=300)
    path = tmp_path / 'gt.csv'
    np.savetxt(path, np.c_[gt.stamps_s, gt.xyz, gt.quat_xyzw], fmt='%.9f', delimiter=',')
    with pytest.raises(InputError, match='quaternion order'):
        read_trajectory(path)
    np.testing.assert_allclose(read_trajectory(path, fmt='tum').quat_xyzw, gt.quat_xyzw, atol=1e-8)


# --- nanoseconds and seconds -----------------------------------------------------------


@pytest.mark.parametrize('which', ['gt', 'est'])
def test_nanoseconds_in_one_file_and_seconds_in_the_other_are_each_scaled(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], which: str
) -> None:
    gt = _mocap()
    est = _camera(gt)

    def ns(t: Trajectory) -> Trajectory:
        return Trajectory(np.round(t.stamps_s * 1e9), t.xyz, t.quat_xyzw)

    gt_file = write(tmp_path / 'gt.txt', ns(gt) if which == 'gt' else gt)
    est_file = write(tmp_path / 'est.txt', ns(est) if which == 'est' else est)
    evo_gt = file_interface.read_tum_trajectory_file(gt_file)
    evo_est = file_interface.read_tum_trajectory_file(est_file)
    scaled = evo_gt if which == 'gt' else evo_est
    scaled.timestamps = scaled.timestamps / 1e9
    ref = _evo_ape(evo_gt, evo_est)
    assert _ours(gt_file, est_file)[0] == pytest.approx(ref[0], abs=1e-12)
    assert cli.main(['ate', str(gt_file), str(est_file)]) == 0
    assert capsys.readouterr().out.splitlines()[1].split()[1] == str(ref[1])
    # Explicit per-file scales say the same; the shared one still scales both.
    flag = f'--{which}-stamp-scale'
    assert cli.main(['ate', str(gt_file), str(est_file), flag, '1e-9']) == 0
    assert capsys.readouterr().out.splitlines()[1].split()[1] == str(ref[1])
    assert cli.main(['ate', str(gt_file), str(est_file), '--stamp-scale', '1e-9']) == 2
    assert 'no pose within' in capsys.readouterr().err


def test_an_explicit_scale_that_keeps_nanoseconds_names_its_flag(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    gt = _mocap(n=300)
    gt_file = write(tmp_path / 'gt.txt', Trajectory(gt.stamps_s * 1e9, gt.xyz, gt.quat_xyzw))
    est_file = write(tmp_path / 'est.txt', _camera(gt))
    assert cli.main(['ate', str(gt_file), str(est_file), '--gt-stamp-scale', '1']) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and 'pass --gt-stamp-scale 1e-9' in err[0]


# --- KITTI -----------------------------------------------------------------------------


def _write_kitti(path: Path, t: Trajectory) -> Path:
    mats = np.tile(np.eye(4), (len(t), 1, 1))
    mats[:, :3, :3] = Rotation.from_quat(t.quat_xyzw).as_matrix()
    mats[:, :3, 3] = t.xyz
    np.savetxt(path, mats[:, :3, :].reshape(len(t), 12), fmt='%.9e')
    return path


@pytest.mark.parametrize('align', ['se3', 'sim3', 'none'])
def test_kitti_files_match_by_index_as_evo_ape_kitti(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], align: str
) -> None:
    gt = make_gt(n=300)
    gt_file = _write_kitti(tmp_path / 'gt.txt', gt)
    est_file = _write_kitti(tmp_path / 'est.txt', orbslam_like(gt, scale=0.7))
    ref = _evo_ape(
        file_interface.read_kitti_poses_file(gt_file),
        file_interface.read_kitti_poses_file(est_file),
        align=align,
        max_diff=None,
    )
    json_file = tmp_path / f'{align}.json'
    argv = ['ate', str(gt_file), str(est_file), '--format', 'kitti', '--align', align]
    assert cli.main([*argv, '--json', str(json_file)]) == 0
    import json

    data = json.loads(json_file.read_text())['estimates'][0]
    assert data['coverage']['matched'] == ref[1] == len(gt)
    assert data['translation']['rmse'] == pytest.approx(ref[0], abs=1e-9)


def test_kitti_with_times_matches_a_stamped_ground_truth(tmp_path: Path) -> None:
    gt = _mocap()
    est = _camera(gt)
    gt_file = write(tmp_path / 'gt.txt', gt)
    est_file = _write_kitti(tmp_path / 'est_kitti.txt', est)
    times = tmp_path / 'times.txt'
    np.savetxt(times, est.stamps_s, fmt='%.9f')
    tum_file = write(tmp_path / 'est.txt', est)
    ref = _evo_ape(
        file_interface.read_tum_trajectory_file(gt_file),
        file_interface.read_tum_trajectory_file(tum_file),
    )
    t = read_trajectory(est_file, fmt='kitti', times=times)
    ours = _ours(gt_file, t)
    assert ours[1] == ref[1]
    assert ours[0] == pytest.approx(ref[0], abs=1e-7)  # KITTI files hold rotations to 9 digits


@pytest.mark.parametrize(
    ('case', 'message'),
    [
        ('no flag', '--est-format kitti (--format kitti for both files)'),
        ('no times', 'pass --times FILE'),
        ('counts', 'need as many each'),
        ('times count', 'one each'),
    ],
)
def test_kitti_problems_are_one_line_with_the_remedy(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], case: str, message: str
) -> None:
    gt = make_gt(n=300)
    kitti_gt = _write_kitti(tmp_path / 'gt_kitti.txt', gt)
    kitti_est = _write_kitti(tmp_path / 'est_kitti.txt', gt)
    tum_gt = write(tmp_path / 'gt.txt', gt)
    times = tmp_path / 'times.txt'
    np.savetxt(times, gt.stamps_s[:10], fmt='%.9f')
    argv = {
        'no flag': [str(tum_gt), str(kitti_est)],
        'no times': [str(tum_gt), str(kitti_est), '--est-format', 'kitti'],
        'counts': [
            str(kitti_gt),
            str(_write_kitti(tmp_path / 'short.txt', make_gt(n=200))),
            '--format',
            'kitti',
        ],
        'times count': [
            str(tum_gt),
            str(kitti_est),
            '--est-format',
            'kitti',
            '--times',
            str(times),
        ],
    }[case]
    assert cli.main(['ate', *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]


def test_format_png_and_pdf_still_choose_the_figure_format(tmp_path: Path) -> None:
    gt = make_gt(n=300)
    gt_file = write(tmp_path / 'gt.txt', gt)
    est_file = write(tmp_path / 'est.txt', orbslam_like(gt, scale=1.0))
    argv = ['ate', str(gt_file), str(est_file), '--plot', str(tmp_path / 'f'), '--format', 'pdf']
    assert cli.main(argv) == 0
    assert (tmp_path / 'f' / 'axis_errors.pdf').read_bytes()[:4] == b'%PDF'


# --- trajectories inside bags ----------------------------------------------------------


def _stamp(types: Any, stamp_s: float) -> Any:
    ns = round(stamp_s * 1e9)
    return types['builtin_interfaces/msg/Time'](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def _pose_msgs(types: Any, t: Trajectory, i: int) -> tuple[Any, Any, Any]:
    """PoseStamped, Odometry and TransformStamped of pose i of ``t``."""
    header = types['std_msgs/msg/Header'](stamp=_stamp(types, t.stamps_s[i]), frame_id='map')
    p, q = t.xyz[i], t.quat_xyzw[i]
    point = types['geometry_msgs/msg/Point'](x=p[0], y=p[1], z=p[2])
    quat = types['geometry_msgs/msg/Quaternion'](x=q[0], y=q[1], z=q[2], w=q[3])
    pose = types['geometry_msgs/msg/Pose'](position=point, orientation=quat)
    stamped = types['geometry_msgs/msg/PoseStamped'](header=header, pose=pose)
    odom = types['nav_msgs/msg/Odometry'](
        header=header,
        child_frame_id='base',
        pose=types['geometry_msgs/msg/PoseWithCovariance'](pose=pose, covariance=np.zeros(36)),
        twist=types['geometry_msgs/msg/TwistWithCovariance'](
            twist=types['geometry_msgs/msg/Twist'](
                linear=types['geometry_msgs/msg/Vector3'](x=0.0, y=0.0, z=0.0),
                angular=types['geometry_msgs/msg/Vector3'](x=0.0, y=0.0, z=0.0),
            ),
            covariance=np.zeros(36),
        ),
    )
    transform = types['geometry_msgs/msg/TransformStamped'](
        header=header,
        child_frame_id='base',
        transform=types['geometry_msgs/msg/Transform'](
            translation=types['geometry_msgs/msg/Vector3'](x=p[0], y=p[1], z=p[2]), rotation=quat
        ),
    )
    return stamped, odom, transform


POSE_TOPICS = {
    '/gt/pose': 'geometry_msgs/msg/PoseStamped',
    '/gt/odom': 'nav_msgs/msg/Odometry',
    '/gt/transform': 'geometry_msgs/msg/TransformStamped',
}


@pytest.fixture(scope='module')
def pose_bag(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Trajectory]:
    """A ROS2 bag with the same ground truth as PoseStamped, Odometry and TransformStamped."""
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    gt = _mocap(n=600)
    path = tmp_path_factory.mktemp('bags') / 'gt_ros2'
    store = get_typestore(Stores.ROS2_HUMBLE)
    with Writer(path, version=9) as writer:
        conns = {
            topic: writer.add_connection(topic, msgtype, typestore=store)
            for topic, msgtype in POSE_TOPICS.items()
        }
        for i in range(len(gt)):
            log_ns = round(gt.stamps_s[i] * 1e9) + 5_000_000  # received a little later
            for topic, msg in zip(POSE_TOPICS, _pose_msgs(store.types, gt, i), strict=True):
                raw = store.serialize_cdr(msg, POSE_TOPICS[topic])
                writer.write(conns[topic], log_ns, raw)
    return path, gt


@pytest.mark.parametrize('topic', list(POSE_TOPICS))
def test_a_pose_topic_in_a_ros2_bag_equals_evo_ape_bag(
    tmp_path: Path, pose_bag: tuple[Path, Trajectory], topic: str
) -> None:
    from rosbags.rosbag2 import Reader

    bag, gt = pose_bag
    est_file = write(tmp_path / 'est.txt', _camera(gt))
    with Reader(bag) as reader:
        evo_gt = file_interface.read_bag_trajectory(reader, topic)
    ref = _evo_ape(evo_gt, file_interface.read_tum_trajectory_file(est_file))
    ours = _ours(f'{bag}:{topic}', est_file)
    assert ours[1] == ref[1]
    assert ours[0] == pytest.approx(ref[0], abs=1e-12)
    np.testing.assert_array_equal(read_trajectory(f'{bag}:{topic}').stamps_s, evo_gt.timestamps)


def test_a_pose_topic_in_a_ros1_bag_written_by_thermbench_equals_evo(tmp_path: Path) -> None:
    from rosbags.rosbag1 import Reader

    from thermbench.io.bagwrite import BagWriter

    gt = _mocap(n=500)
    bag = tmp_path / 'gt.bag'
    mats = np.tile(np.eye(4), (len(gt), 1, 1))
    mats[:, :3, :3] = Rotation.from_quat(gt.quat_xyzw).as_matrix()
    mats[:, :3, 3] = gt.xyz
    with BagWriter(bag, fmt='ros1') as writer:
        for s, m in zip(gt.stamps_s, mats, strict=True):
            ns = round(s * 1e9)
            writer.write_pose('/vicon/pose', stamp_ns=ns, log_ns=ns, frame_id='world', pose=m)
    est_file = write(tmp_path / 'est.txt', _camera(gt))
    with Reader(bag) as reader:
        evo_gt = file_interface.read_bag_trajectory(reader, '/vicon/pose')
    ref = _evo_ape(evo_gt, file_interface.read_tum_trajectory_file(est_file))
    json_file = tmp_path / 'ate.json'
    assert cli.main(['ate', f'{bag}:/vicon/pose', str(est_file), '--json', str(json_file)]) == 0
    import json

    data = json.loads(json_file.read_text())['estimates'][0]
    assert data['coverage']['matched'] == ref[1]
    assert data['translation']['rmse'] == pytest.approx(ref[0], abs=1e-12)


def _spin(stamps_s: Array) -> tuple[Array, Rotation]:
    """Constant velocity and constant turn rate: what lerp and slerp reproduce exactly."""
    t = stamps_s - 100.0
    xyz = np.c_[0.3 * t, -0.1 * t, 0.05 * t + 1.0]
    return xyz, Rotation.from_rotvec(np.outer(0.2 * t, [0.0, 0.6, 0.8]))


def test_a_tf_chain_is_sampled_as_evos_tf_cache_samples_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from thermbench.io.bagwrite import BagWriter, Transform

    # /tf map -> base at an irregular ~37 Hz, /tf_static base -> camera.
    stamps = 100.0 + np.cumsum(np.r_[0.0, np.random.default_rng(4).uniform(0.02, 0.034, 300)])
    xyz, rot = _spin(stamps)
    t_base_camera = np.eye(4)
    t_base_camera[:3, :3] = Rotation.from_euler('xyz', [0.1, -0.2, 0.3]).as_matrix()
    t_base_camera[:3, 3] = [0.05, 0.0, 0.1]
    bag = tmp_path / 'tf.bag'
    with BagWriter(bag, fmt='ros1') as writer:
        ns0 = round(stamps[0] * 1e9)
        writer.write_transforms(
            '/tf_static',
            stamp_ns=ns0,
            log_ns=ns0,
            transforms=[Transform('base', 'camera', t_base_camera)],
        )
        for s, p, r in zip(stamps, xyz, rot, strict=True):
            m = np.eye(4)
            m[:3, :3], m[:3, 3] = r.as_matrix(), p
            ns = round(s * 1e9)
            writer.write_transforms(
                '/tf', stamp_ns=ns, log_ns=ns, transforms=[Transform('map', 'base', m)]
            )
    traj = read_trajectory(f'{bag}:/tf:map.camera')
    # evo: every 0.1 s from the first /tf stamp up to the last, each looked up in the tree.
    first_ns = round(stamps[0] * 1e9)
    grid = np.arange(first_ns, round(stamps[-1] * 1e9) + 1, 100_000_000) * 1e-9
    np.testing.assert_allclose(traj.stamps_s, grid, rtol=0, atol=1e-9)
    g_xyz, g_rot = _spin(grid)
    expect_xyz = g_rot.apply(t_base_camera[:3, 3]) + g_xyz
    expect_rot = g_rot * Rotation.from_matrix(t_base_camera[:3, :3])
    np.testing.assert_allclose(traj.xyz, expect_xyz, atol=1e-7)
    angle = (Rotation.from_quat(traj.quat_xyzw).inv() * expect_rot).magnitude()
    assert angle.max() < 1e-7
    # ... and evaluated as evo_ape would evaluate that trajectory.
    est = Trajectory(grid + 0.003, expect_xyz + 0.01, expect_rot.as_quat())
    est_file = write(tmp_path / 'est.txt', est)
    evo_gt = PoseTrajectory3D(expect_xyz, expect_rot.as_quat()[:, [3, 0, 1, 2]], grid)
    ref = _evo_ape(evo_gt, file_interface.read_tum_trajectory_file(est_file))
    assert cli.main(['ate', f'{bag}:/tf:map.camera', str(est_file)]) == 0
    row = capsys.readouterr().out.splitlines()[1].split()
    assert int(row[1]) == ref[1]
    assert float(row[7]) == pytest.approx(ref[0], abs=1e-3)


@pytest.mark.parametrize(
    ('topic', 'message'),
    [
        ('/nope', 'has no topic /nope; its pose topics: /gt/odom, /gt/pose, /gt/transform'),
        ('/tf:map.base', 'has no tf topic /tf'),
        ('', 'is a bag: name the topic'),
    ],
)
def test_bag_problems_are_one_line(
    tmp_path: Path,
    pose_bag: tuple[Path, Trajectory],
    capsys: pytest.CaptureFixture[str],
    topic: str,
    message: str,
) -> None:
    bag, gt = pose_bag
    est_file = write(tmp_path / 'est.txt', _camera(gt))
    spec = f'{bag}:{topic}' if topic else str(bag)
    assert cli.main(['ate', spec, str(est_file)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]


def _thermbench(*argv: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, '-m', 'thermbench', *argv], capture_output=True, text=True, check=False
    )


def test_in_a_real_process_a_warning_is_one_line_and_a_refusal_only_its_error(
    tmp_path: Path,
) -> None:
    gt = _mocap()
    stamps = gt.stamps_s.copy()
    stamps[1::7] = stamps[0:-1:7][: len(stamps[1::7])]
    dup = write(tmp_path / 'gt.txt', Trajectory(stamps * 1e9, gt.xyz, gt.quat_xyzw))
    cam = _camera(gt)
    est = write(tmp_path / 'est.txt', cam)
    done = _thermbench('ate', str(dup), str(est))
    assert done.returncode == 0
    err = done.stderr.strip().splitlines()
    assert len(err) == 1 and err[0].startswith('WARNING: ')
    assert 'stamps read as nanoseconds' in err[0] and 'kept, as evo keeps them' in err[0]
    later = write(tmp_path / 'later.txt', Trajectory(cam.stamps_s + 500, cam.xyz, cam.quat_xyzw))
    done = _thermbench('ate', str(dup), str(later))
    assert done.returncode == 2
    err = done.stderr.strip().splitlines()
    assert len(err) == 1 and 'no pose within' in err[0]


def test_the_tum_benchmarks_comment_lines_read_as_tum(tmp_path: Path) -> None:
    gt = _mocap(n=50)
    path = tmp_path / 'groundtruth.txt'
    head = "# ground truth trajectory\n# file: 'rgbd_dataset_freiburg1_xyz.bag', 100 Hz\n"
    head += '# timestamp tx ty tz qx qy qz qw\n'
    rows = [
        ' '.join(f'{v:.4f}' for v in (s, *p, *q))
        for s, p, q in zip(gt.stamps_s, gt.xyz, gt.quat_xyzw, strict=True)
    ]
    path.write_text(head + '\n'.join(rows) + '\n')
    t = read_trajectory(path)
    evo = file_interface.read_tum_trajectory_file(path)
    np.testing.assert_array_equal(t.stamps_s, evo.timestamps)
    np.testing.assert_array_equal(t.xyz, evo.positions_xyz)
