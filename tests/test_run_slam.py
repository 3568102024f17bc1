"""``thermbench run-slam`` with the real ORB-SLAM3 (the pyorbslam3 wheel).

The accuracy tests run each simulated scenario through convert (sensor depth, default
refinement) and ORB-SLAM3 three times and judge the median with evo's APE, as a user
would. ORB-SLAM3 always runs in a child process: nothing here can kill pytest.
"""

from __future__ import annotations

import copy
import json
import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
from evo.core import metrics, sync
from evo.tools import file_interface

from thermbench.cli.main import main
from thermbench.convert import ConvertOptions, convert_bag
from thermbench.evaluation.trajectory import read_tum
from thermbench.sim import SimOptions, simulate
from thermbench.slam.run import run_slam

pytest.importorskip('pyorbslam3', reason='the orbslam3 extra is part of the test install')

# The dark scenarios may be 0.20 m off, the lit one 0.10 m (the bars).
BARS = {'bright_line': 0.10, 'dark_circle': 0.20, 'uav_corridor': 0.20}


def ape_rmse(groundtruth: Path, estimate: Path) -> float:
    """evo's APE (translation, SE(3) Umeyama alignment), RMSE in metres."""
    gt = file_interface.read_tum_trajectory_file(str(groundtruth))
    est = file_interface.read_tum_trajectory_file(str(estimate))
    gt, est = sync.associate_trajectories(gt, est, max_diff=0.02)
    est = copy.deepcopy(est)
    est.align(gt, correct_scale=False)
    ape = metrics.APE(metrics.PoseRelation.translation_part)
    ape.process_data((gt, est))
    return float(ape.get_statistic(metrics.StatisticsType.rmse))


@pytest.fixture(scope='module')
def scenario_sequences(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """10 s of every scenario at 320x256, converted with the defaults."""
    root = tmp_path_factory.mktemp('slam')
    out = {}
    for scenario in BARS:
        bag = root / f'{scenario}.mcap'
        simulate(
            bag, SimOptions(scenario, duration_s=10.0, thermal_size=(320, 256), seed=21), fmt='mcap'
        )
        out[scenario] = root / scenario
        convert_bag(bag, out[scenario])
    return out


@pytest.mark.slow
@pytest.mark.parametrize('scenario', list(BARS))
def test_embedded_orbslam3_tracks_and_stays_near_ground_truth(
    scenario_sequences: dict[str, Path], tmp_path: Path, scenario: str
) -> None:
    seq = scenario_sequences[scenario]
    session = run_slam(seq, out_root=tmp_path / 'runs', runs=3, jobs=2)
    assert len(session.succeeded) == 3
    ok = [r.tracking.ok_fraction for r in session.runs if r.tracking]
    errors = [
        ape_rmse(seq / 'groundtruth.txt', Path(r.run_dir) / 'CameraTrajectory.txt')
        for r in session.runs
    ]
    print(
        f'{scenario}: tracked {[f"{x:.0%}" for x in ok]}, ATE RMSE '
        f'{[f"{e:.3f}" for e in errors]} m, median {np.median(errors):.3f} m'
    )
    assert np.median(ok) >= 0.90
    assert np.median(errors) <= BARS[scenario]


@pytest.mark.slow
def test_minmax_refinement_is_reported_whatever_it_gives(
    scenario_sequences: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Honesty over flattery: the same scenario with minmax, numbers printed, no crash."""
    bag = scenario_sequences['dark_circle'].with_suffix('.mcap')
    seq = tmp_path / 'minmax'
    convert_bag(bag, seq, ConvertOptions(refine='minmax'))
    code = main(
        ['run-slam', str(seq), '--runs', '3', '--jobs', '2', '--out', str(tmp_path / 'runs')]
    )
    out, err = capsys.readouterr()
    # Captured, not shown: a passing suite prints no error text (a failure shows it).
    print(f'dark_circle --refine minmax: exit {code}\n{out}{err}')
    assert code in (0, 1)  # tracked or cleanly "never initialised", never a crash
    if code == 0:
        latest = tmp_path / 'runs' / 'minmax' / 'latest'
        errors = [
            ape_rmse(seq / 'groundtruth.txt', p / 'CameraTrajectory.txt')
            for p in sorted(latest.glob('run_*'))
            if (p / 'CameraTrajectory.txt').exists()
        ]
        print(f'dark_circle --refine minmax ATE RMSE: {[f"{e:.3f}" for e in errors]} m')


# -- the run directory ---------------------------------------------------------------------


@pytest.fixture(scope='module')
def small_sequence(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The bundled bright_line example, converted (160x128 thermal, 140 frames)."""
    seq = tmp_path_factory.mktemp('small') / 'bright_line'
    convert_bag(Path(__file__).parents[1] / 'examples' / 'data' / 'bright_line.bag', seq)
    return seq


def test_run_directory_holds_trajectories_tracking_settings_log_and_counts(
    small_sequence: Path, tmp_path: Path
) -> None:
    out = tmp_path / 'runs'
    assert (
        main(
            [
                'run-slam',
                str(small_sequence),
                '--runs',
                '2',
                '--jobs',
                '2',
                '--out',
                str(out),
                '--set',
                'ORBextractor.nFeatures=1200',
            ]
        )
        == 0
    )
    latest = out / 'bright_line' / 'latest'
    assert latest.is_symlink() and latest.resolve().parent == out / 'bright_line'
    assert 'ORBextractor.nFeatures: 1200' in (latest / 'settings.yaml').read_text()
    summary = json.loads((latest / 'summary.json').read_text())
    assert summary['succeeded'] == 2 and summary['ok_fraction_min'] > 0.9
    for run in ('run_01', 'run_02'):
        d = latest / run
        for name in (
            'CameraTrajectory.txt',
            'KeyFrameTrajectory.txt',
            'tracking.csv',
            'orbslam3.log',
            'run.json',
        ):
            assert (d / name).is_file(), name
        meta = json.loads((d / 'run.json').read_text())
        assert meta['backend'] == 'embedded' and 'pyorbslam3' in meta['versions']
        assert meta['tracking']['frames'] == 140
        rows = (d / 'tracking.csv').read_text().splitlines()
        assert rows[0] == 'stamp,state,tracked_points,ms,map,keyframe'
        assert {r.split(',')[4] for r in rows[1:]} == {'0'}  # one map, ORB-SLAM3's first
        assert (meta['maps'], meta['resets']) == (1, 0)
        assert sum(r.endswith(',1') for r in rows[1:]) == meta['tracking']['keyframes'] > 2
        assert 'ORB-SLAM' in (d / 'orbslam3.log').read_text()  # C++ output captured
    assert (
        ape_rmse(small_sequence / 'groundtruth.txt', latest / 'run_01' / 'CameraTrajectory.txt')
        < 0.3
    )


def test_concurrent_runs_get_one_opencv_thread_each_unless_the_user_chose(
    small_sequence: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # What OpenCV starts with in a fresh process of this environment, without the variable.
    monkeypatch.delenv('OPENCV_FOR_THREADS_NUM', raising=False)
    default = int(
        subprocess.run(
            [sys.executable, '-c', 'import cv2; print(cv2.getNumThreads())'],
            capture_output=True,
            text=True,
            check=True,
        ).stdout
    )
    if default == 1:
        pytest.skip('OpenCV starts one thread here anyway (one core)')

    def pools(name: str, runs: int, jobs: int) -> list[int]:
        session = run_slam(small_sequence, out_root=tmp_path / name, runs=runs, jobs=jobs)
        assert len(session.succeeded) == runs
        return [
            json.loads((Path(r.run_dir) / 'child.json').read_text())['opencv_threads']
            for r in session.runs
        ]

    assert pools('two_at_once', runs=2, jobs=2) == [1, 1]
    assert pools('alone', runs=1, jobs=1) == [default]
    monkeypatch.setenv('OPENCV_FOR_THREADS_NUM', '3')
    assert pools('users_choice', runs=2, jobs=2) == [3, 3]


# -- bad input: one line, the right exit code, pytest never killed -------------------------


def _fails(capsys: pytest.CaptureFixture[str], argv: list[str], code: int, needle: str) -> None:
    assert main(argv) == code
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert 'Traceback' not in err and needle in err, err


def test_a_directory_that_is_not_a_sequence(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    _fails(capsys, ['run-slam', str(tmp_path)], 2, 'not a TUM RGB-D sequence')
    _fails(capsys, ['run-slam', str(tmp_path / 'nope')], 2, 'not a directory')


def test_settings_of_another_image_size(
    small_sequence: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    _fails(
        capsys,
        ['run-slam', str(small_sequence), '--out', str(tmp_path), '--set', 'Camera.width=640'],
        2,
        'Camera.width',
    )


def test_an_integer_where_orbslam3_wants_a_real(
    small_sequence: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text = (small_sequence / 'orbslam3.yaml').read_text()
    bad = tmp_path / 'bad.yaml'
    lines = [
        ('Camera1.fx: 450' if line.startswith('Camera1.fx:') else line)
        for line in text.splitlines()
    ]
    bad.write_text('\n'.join(lines) + '\n')
    _fails(
        capsys,
        ['run-slam', str(small_sequence), '--out', str(tmp_path), '--settings', str(bad)],
        2,
        'Camera1.fx',
    )


def test_missing_and_malformed_vocabularies(
    small_sequence: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    _fails(
        capsys,
        [
            'run-slam',
            str(small_sequence),
            '--out',
            str(tmp_path),
            '--vocab',
            str(tmp_path / 'none.txt'),
        ],
        2,
        'none.txt',
    )
    junk = tmp_path / 'junk.txt'
    junk.write_text('10 4 0 0\n0 0 1 2 3\n')
    _fails(
        capsys,
        ['run-slam', str(small_sequence), '--out', str(tmp_path), '--vocab', str(junk)],
        2,
        'junk.txt',
    )


def test_embedded_backend_without_the_extra_says_how_to_install(
    small_sequence: Path, tmp_path: Path
) -> None:
    code = (
        'import sys; sys.modules["pyorbslam3"] = None\n'
        'from thermbench.cli.main import main\n'
        f'sys.exit(main(["run-slam", {str(small_sequence)!r}, "--out", {str(tmp_path)!r}]))\n'
    )
    proc = subprocess.run(
        [sys.executable, '-c', code], capture_output=True, text=True, check=False, timeout=120
    )
    assert proc.returncode == 2
    assert "pip install 'thermbench[orbslam3]'" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


def test_a_sequence_that_never_initialises_is_an_error_not_a_segfault(
    small_sequence: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    flat = tmp_path / 'flat'
    (flat / 'rgb').mkdir(parents=True)
    (flat / 'depth').mkdir()
    lines = []
    for i in range(15):
        t = f'{1000 + i / 30:.6f}'
        cv2.imwrite(str(flat / 'rgb' / f'{t}.png'), np.full((128, 160), 90, np.uint8))
        cv2.imwrite(str(flat / 'depth' / f'{t}.png'), np.full((128, 160), 10000, np.uint16))
        lines.append(f'{t} rgb/{t}.png {t} depth/{t}.png')
    (flat / 'associations.txt').write_text('\n'.join(lines) + '\n')
    (flat / 'rgb.txt').write_text('# rgb\n')
    (flat / 'orbslam3.yaml').write_text((small_sequence / 'orbslam3.yaml').read_text())
    _fails(capsys, ['run-slam', str(flat), '--out', str(tmp_path / 'runs')], 1, 'never initialised')
    failed = list((tmp_path / 'runs' / 'flat').glob('*.failed'))
    assert len(failed) == 1 and (failed[0] / 'run_01' / 'tracking.csv').is_file()
    assert not (tmp_path / 'runs' / 'flat' / 'latest').exists()


def test_a_dying_orbslam3_child_is_a_clean_error_with_its_log(
    small_sequence: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The child dies mid-sequence (a PNG whose header and end pass the pre-check but whose
    pixel data is garbage): exit 1, the log's tail."""
    broken = tmp_path / 'broken'
    shutil.copytree(small_sequence, broken)
    victim = sorted((broken / 'rgb').iterdir())[40]
    data = victim.read_bytes()
    victim.write_bytes(data[:33] + bytes(len(data) - 45) + data[-12:])
    _fails(
        capsys,
        ['run-slam', str(broken), '--out', str(tmp_path / 'runs')],
        1,
        'before writing a trajectory',
    )
    failed = next((tmp_path / 'runs' / 'broken').glob('*.failed'))
    rows = (failed / 'run_01' / 'tracking.csv').read_text().splitlines()
    assert len(rows) == 1 + 40  # it tracked up to the broken frame


@pytest.mark.slow
def test_monocular_mode_runs_and_keeps_keyframe_poses(
    scenario_sequences: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code = main(
        [
            'run-slam',
            str(scenario_sequences['bright_line']),
            '--mode',
            'mono',
            '--out',
            str(tmp_path / 'runs'),
        ]
    )
    out = capsys.readouterr().out
    assert code in (0, 1)  # monocular thermal may not initialise; it must not crash
    if code == 0:
        run_dir = tmp_path / 'runs' / 'bright_line' / 'latest' / 'run_01'
        assert (run_dir / 'KeyFrameTrajectory.txt').is_file()
        assert not (run_dir / 'CameraTrajectory.txt').exists()  # ORB-SLAM3 refuses it in mono
        assert 'keyframe poses only' in out


def test_a_run_whose_last_map_never_initialises_keeps_its_tracked_poses(
    small_sequence: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Flat frames after frame 70: tracking is lost, the new map never starts, and
    ORB-SLAM3's savers would segfault; the run keeps the poses it tracked, with a warning."""
    lost = tmp_path / 'lost'
    shutil.copytree(small_sequence, lost)
    for image in sorted((lost / 'rgb').iterdir())[70:]:
        cv2.imwrite(str(image), np.full((128, 160), 90, np.uint8))
    assert main(['run-slam', str(lost), '--out', str(tmp_path / 'runs')]) == 0
    printed = capsys.readouterr().out
    assert 'could not save its trajectory' in printed
    run = tmp_path / 'runs' / 'lost' / 'latest' / 'run_01'
    assert 'could not save its trajectory' in (run / 'run.json').read_text()
    rmse = ape_rmse(lost / 'groundtruth.txt', run / 'CameraTrajectory.txt')
    poses = read_tum(run / 'CameraTrajectory.txt')
    assert 30 <= len(poses.stamps_s) <= 70
    assert poses.stamps_s[-1] < float(sorted((lost / 'rgb').iterdir())[70].stem)
    assert rmse < 0.3
