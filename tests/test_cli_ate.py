"""``thermbench ate``: the table, sessions, output files, figures and one-line errors."""

from __future__ import annotations

import json
from typing import TYPE_CHECKING

import numpy as np
import pytest

from thermbench.cli import main as cli
from thermbench.evaluation.trajectory import Trajectory

if TYPE_CHECKING:
    from pathlib import Path

from test_evaluation_trajectory import make_gt, orbslam_like, write

PNG_MAGIC = b'\x89PNG\r\n\x1a\n'


def run(argv: list[str]) -> int:
    return cli.main(argv)


@pytest.fixture
def files(tmp_path: Path) -> tuple[Path, list[Path]]:
    gt = make_gt(n=300)
    gt_file = write(tmp_path / 'groundtruth.txt', gt)
    session = tmp_path / 'runs' / 'seq' / '20260101-000000'
    ests = []
    for i in range(3):
        run_dir = session / f'run_{i + 1:02d}'
        run_dir.mkdir(parents=True)
        ests.append(write(run_dir / 'CameraTrajectory.txt', orbslam_like(gt, seed=i, scale=1.0)))
    return gt_file, ests


def test_table_lists_every_estimate(
    files: tuple[Path, list[Path]], capsys: pytest.CaptureFixture[str]
) -> None:
    gt, ests = files
    assert run(['ate', str(gt), str(ests[0]), str(ests[1]), '--label', 'a', '--label', 'b']) == 0
    out = capsys.readouterr().out
    assert out.splitlines()[0].split()[:3] == ['estimate', 'poses', 'cover']
    assert out.splitlines()[1].startswith('a ') and out.splitlines()[2].startswith('b ')


def test_session_gives_each_run_and_median_and_spread(
    files: tuple[Path, list[Path]], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    gt, ests = files
    session = ests[0].parent.parent
    out_json = tmp_path / 'ate.json'
    assert run(['ate', str(gt), str(session), '--json', str(out_json)]) == 0
    out = capsys.readouterr().out
    assert 'run_03' in out and 'median' in out and 'min..max' in out
    data = json.loads(out_json.read_text())
    assert len(data['estimates']) == 3
    rmse = [e['translation']['rmse'] for e in data['estimates']]
    assert data['sessions'][0]['summary']['rmse']['median'] == pytest.approx(np.median(rmse))


def test_csv_has_one_row_per_pose_and_outputs_are_not_overwritten(
    files: tuple[Path, list[Path]], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    gt, ests = files
    csv = tmp_path / 'errors.csv'
    assert run(['ate', str(gt), str(ests[0]), '--csv', str(csv)]) == 0
    lines = csv.read_text().splitlines()
    assert lines[0] == 'label,stamp,ex,ey,ez,e' and len(lines) == 301
    capsys.readouterr()
    assert run(['ate', str(gt), str(ests[0]), '--csv', str(csv)]) == 2
    assert 'pass --force' in capsys.readouterr().err
    assert run(['ate', str(gt), str(ests[0]), '--csv', str(csv), '--force']) == 0


@pytest.mark.parametrize('count', [1, 3])
def test_figures_are_written_for_one_and_three_estimates(
    files: tuple[Path, list[Path]], tmp_path: Path, count: int
) -> None:
    gt, ests = files
    out = tmp_path / f'figs{count}'
    assert run(['ate', str(gt), *map(str, ests[:count]), '--plot', str(out)]) == 0
    pngs = sorted(out.glob('*.png'))
    assert [p.stem for p in pngs] == ['axis_errors', 'trajectory_3d', 'trajectory_top', 'xyz']
    for p in pngs:
        data = p.read_bytes()
        assert data[:8] == PNG_MAGIC and len(data) > 20_000


def test_pdf_format(files: tuple[Path, list[Path]], tmp_path: Path) -> None:
    gt, ests = files
    assert (
        run(['ate', str(gt), str(ests[0]), '--plot', str(tmp_path / 'f'), '--format', 'pdf']) == 0
    )
    assert (tmp_path / 'f' / 'axis_errors.pdf').read_bytes()[:4] == b'%PDF'


def _write_text(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    ('case', 'message'),
    [
        ('columns', 'expected 8 columns'),
        ('nan', 'NaN'),
        ('csv8', 'quaternion order'),
        ('kitti', '--est-format kitti'),
        ('overlap', 'no pose within'),
        ('few', 'needs at least 3'),
        ('missing', 'no such estimate'),
        ('labels', '--label'),
    ],
)
def test_bad_input_exits_2_with_one_line(
    files: tuple[Path, list[Path]],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    case: str,
    message: str,
) -> None:
    gt, ests = files
    est = str(ests[0])
    extra: list[str] = []
    if case == 'columns':
        est = str(_write_text(tmp_path / 'e.txt', '1 2 3\n'))
    elif case == 'nan':
        est = str(_write_text(tmp_path / 'e.txt', '1 0 0 nan 0 0 0 1\n'))
    elif case == 'csv8':
        est = str(_write_text(tmp_path / 'e.csv', '1,0,0,0,0,0,0,1\n2,0,0,0,0,0,0,1\n'))
    elif case == 'kitti':
        est = str(_write_text(tmp_path / 'e.txt', '1 0 0 0 0 1 0 0 0 0 1 0\n'))
    elif case == 'overlap':
        est = str(_write_text(tmp_path / 'e.txt', '5 0 0 0 0 0 0 1\n6 1 0 0 0 0 0 1\n'))
    elif case == 'few':
        g = make_gt(n=300)
        est = str(write(tmp_path / 'e.txt', Trajectory(g.stamps_s[:2], g.xyz[:2], g.quat_xyzw[:2])))
    elif case == 'missing':
        est = str(tmp_path / 'nope.txt')
    elif case == 'labels':
        extra = ['--label', 'a', '--label', 'b']
    assert run(['ate', str(gt), est, *extra]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert message in err[0]
