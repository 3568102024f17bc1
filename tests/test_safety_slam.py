"""``run-slam`` never publishes a run it cannot read, and refuses bad input before it runs.

Every refusal is one line on stderr, exit 2, and leaves no session folder (nor ``--out``
itself when run-slam would have made it): the problem was the input's, not ORB-SLAM3's.
Disks that are full or read-only are real tmpfs mounts (skipped where mounting is not
allowed).
"""

from __future__ import annotations

import os
import shutil
import stat
import subprocess
import sys
from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np
import pytest
from disks import FILLER, fill, remount_read_only, tmpfs

from thermbench.cli.main import main
from thermbench.convert import convert_bag
from thermbench.slam.binary import ENV_BIN

if TYPE_CHECKING:
    from collections.abc import Iterator

pytest.importorskip('pyorbslam3', reason='the orbslam3 extra is part of the test install')

EXAMPLE = Path(__file__).parents[1] / 'examples' / 'data' / 'bright_line.bag'


@pytest.fixture(scope='module')
def sequence(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The bundled bright_line example, converted (160x128, 140 frames)."""
    seq = tmp_path_factory.mktemp('safety') / 'bright_line'
    convert_bag(EXAMPLE, seq)
    return seq


@pytest.fixture
def copy(sequence: Path, tmp_path: Path) -> Path:
    """A copy of the sequence to damage."""
    return Path(shutil.copytree(sequence, tmp_path / 'seq'))


def _refused(capsys: pytest.CaptureFixture[str], argv: list[str], needle: str) -> str:
    assert main(argv) == 2
    captured = capsys.readouterr()
    err = captured.err.strip()
    assert len(err.splitlines()) == 1, err
    assert 'Traceback' not in err and 'WARN' not in err and needle in err, err
    return err


def _stand_in(tmp_path: Path, body: str) -> Path:
    exe = tmp_path / 'bin' / 'rgbd_tum'
    exe.parent.mkdir(exist_ok=True)
    exe.write_text(f'#!{sys.executable}\nfrom pathlib import Path\n{body}\n')
    exe.chmod(exe.stat().st_mode | stat.S_IXUSR)
    return exe


# -- a run is done only when its trajectory parses -----------------------------------------


@pytest.mark.parametrize(
    'trajectory',
    ['this is not a trajectory\n', '1.0 0 0 0 0 0 0\n', '1.0 0 0 0 0 0 0 0\n', '# header only\n'],
    ids=['text', 'seven-columns', 'zero-quaternion', 'no-poses'],
)
def test_a_binary_that_writes_an_unreadable_trajectory_publishes_nothing(
    sequence: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], trajectory: str
) -> None:
    exe = _stand_in(tmp_path, f'Path("CameraTrajectory.txt").write_text({trajectory!r})')
    out = tmp_path / 'runs'
    argv = ['run-slam', str(sequence), '--out', str(out), '--backend', 'binary']
    assert main([*argv, '--orbslam3-bin', str(exe)]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and 'Traceback' not in err, err
    assert 'trajectory' in err.lower()
    (session,) = (out / sequence.name).iterdir()
    assert session.name.endswith('.failed')  # not published, `latest` not moved


def test_a_binary_that_writes_a_good_trajectory_is_published(
    sequence: Path, tmp_path: Path
) -> None:
    exe = _stand_in(
        tmp_path, 'Path("CameraTrajectory.txt").write_text("1.0 0.1 0.2 0.3 0 0 0 1\\n")'
    )
    out = tmp_path / 'runs'
    argv = ['run-slam', str(sequence), '--out', str(out), '--backend', 'binary']
    assert main([*argv, '--orbslam3-bin', str(exe)]) == 0
    assert (out / sequence.name / 'latest' / 'run_01' / 'CameraTrajectory.txt').is_file()


# -- input problems found before ORB-SLAM3 starts: exit 2, no session --------------------


def _bin_options(tmp_path: Path, which: str) -> list[str]:
    noexec = tmp_path / 'noexec'
    noexec.write_text('#!/bin/sh\n')
    binary = ['--backend', 'binary']
    return {
        'missing-bin': [*binary, '--orbslam3-bin', str(tmp_path / 'nowhere' / 'rgbd_tum')],
        'directory-bin': [*binary, '--orbslam3-bin', str(tmp_path)],
        'not-executable-bin': [*binary, '--orbslam3-bin', str(noexec)],
        'no-bin': binary,
        'timeout-0': ['--timeout', '0'],
        'timeout-negative': ['--timeout', '-5'],
    }[which]


@pytest.mark.parametrize(
    ('which', 'needle'),
    [
        ('missing-bin', 'does not exist'),
        ('directory-bin', 'not a file'),
        ('not-executable-bin', 'not executable'),
        ('no-bin', 'no ORB-SLAM3 executable given'),
        ('timeout-0', '--timeout must be more than 0'),
        ('timeout-negative', '--timeout must be more than 0'),
    ],
)
def test_bad_options_are_refused_before_any_session_exists(
    sequence: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    which: str,
    needle: str,
) -> None:
    monkeypatch.delenv(ENV_BIN, raising=False)
    out = tmp_path / 'runs'
    argv = ['run-slam', str(sequence), '--out', str(out), *_bin_options(tmp_path, which)]
    _refused(capsys, argv, needle)
    assert not out.exists()


def _nth(seq: Path, folder: str, n: int) -> Path:
    return sorted((seq / folder).iterdir())[n]


@pytest.mark.parametrize(
    ('damage', 'needle'),
    [
        (lambda s: _nth(s, 'rgb', 70).write_bytes(b'not a png'), 'is not a PNG image'),
        (lambda s: _nth(s, 'depth', 70).unlink(), 'does not exist'),
        (
            lambda s: _nth(s, 'rgb', 70).write_bytes(_nth(s, 'rgb', 70).read_bytes()[:300]),
            'is cut short',
        ),
        (
            lambda s: cv2.imwrite(str(_nth(s, 'rgb', 70)), np.zeros((100, 120), np.uint8)),
            'is 120x100 but the sequence is 160x128',
        ),
        (
            lambda s: cv2.imwrite(str(_nth(s, 'depth', 70)), np.zeros((128, 150), np.uint16)),
            'is 150x128 but the sequence is 160x128',
        ),
    ],
    ids=['garbage-png', 'missing-depth', 'truncated-png', 'smaller-frame', 'smaller-depth'],
)
def test_a_damaged_frame_mid_sequence_is_found_before_orbslam3_runs(
    copy: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], damage: object, needle: str
) -> None:
    damage(copy)  # type: ignore[operator]
    out = tmp_path / 'runs'
    err = _refused(capsys, ['run-slam', str(copy), '--out', str(out)], needle)
    assert 'frame 71 of 140' in err
    assert not out.exists()


@pytest.mark.parametrize(
    ('line', 'needle'),
    [
        ('garbage\n', 'associations.txt:1: expected "t rgb_file t depth_file"'),
        ('x rgb/a.png y depth/a.png\n', 'associations.txt:1: a stamp is not a number'),
        ('1.0 rgb/none.png 1.0 depth/none.png\n', 'rgb/none.png does not exist'),
    ],
    ids=['one-word', 'stamps', 'missing-file'],
)
def test_a_garbage_associations_line_is_one_line_without_an_opencv_warning(
    copy: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], line: str, needle: str
) -> None:
    listing = copy / 'associations.txt'
    listing.write_text(line + listing.read_text())
    _refused(capsys, ['run-slam', str(copy), '--out', str(tmp_path / 'runs')], needle)


def test_an_opencv_yaml_error_names_the_settings_file(
    copy: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (copy / 'orbslam3.yaml').write_text('%YAML:1.0\nCamera1.fx: [1, 2\n')
    _refused(
        capsys,
        ['run-slam', str(copy), '--out', str(tmp_path / 'runs')],
        f'{copy / "orbslam3.yaml"}: not valid OpenCV YAML',
    )


def test_a_settings_file_that_is_not_utf8_is_one_line(
    copy: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    settings = copy / 'orbslam3.yaml'
    settings.write_bytes(settings.read_bytes() + b'# caf\xe9\n')
    _refused(
        capsys,
        ['run-slam', str(copy), '--out', str(tmp_path / 'runs')],
        f'{settings}: cannot read the ORB-SLAM3 settings',
    )


def test_a_sequence_whose_name_is_not_utf8_runs_instead_of_segfaulting(
    sequence: Path, tmp_path: Path
) -> None:
    """cv2.imread segfaults on such a path; thermbench reads the bytes itself."""
    odd = Path(os.fsdecode(bytes(tmp_path) + b'/seq\xff'))
    shutil.copytree(sequence, odd)
    out = tmp_path / 'runs'
    proc = subprocess.run(
        [sys.executable, '-m', 'thermbench', 'run-slam', str(odd), '--out', str(out)],
        capture_output=True,
        check=False,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == b''
    (folder,) = out.iterdir()
    assert (folder / 'latest' / 'run_01' / 'CameraTrajectory.txt').is_file()


# -- outputs: never inside the input, never a traceback on a disk that refuses -----------


@pytest.mark.parametrize('where', ['SEQ', 'SEQ/rgb', '.'], ids=['is', 'inside', 'parent'])
def test_an_out_that_puts_the_session_inside_the_sequence_is_refused(
    copy: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch, where: str
) -> None:
    monkeypatch.chdir(copy.parent)
    before = sorted(p.relative_to(copy) for p in copy.rglob('*'))
    out = where.replace('SEQ', copy.name)
    _refused(capsys, ['run-slam', copy.name, '--out', out], 'could destroy the input')
    assert sorted(p.relative_to(copy) for p in copy.rglob('*')) == before


@pytest.fixture
def small_disk(tmp_path: Path) -> Iterator[Path]:
    with tmpfs(tmp_path / 'disk') as disk:
        yield disk


def test_a_full_disk_is_one_line_and_leaves_nothing(
    sequence: Path, small_disk: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    fill(small_disk)
    _refused(
        capsys,
        ['run-slam', str(sequence), '--out', str(small_disk / 'runs')],
        'No space left on device',
    )
    assert [p.name for p in small_disk.iterdir()] == [FILLER]


def test_a_disk_that_fills_while_orbslam3_writes_is_one_line_and_leaves_nothing(
    sequence: Path, small_disk: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    fill(small_disk, leave=24 * 1024)  # room for the settings, not for the results
    _refused(capsys, ['run-slam', str(sequence), '--out', str(small_disk / 'runs')], 'space')
    assert [p.name for p in small_disk.iterdir()] == [FILLER]


def test_a_read_only_out_is_one_line(
    sequence: Path, small_disk: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    remount_read_only(small_disk)
    _refused(
        capsys,
        ['run-slam', str(sequence), '--out', str(small_disk / 'runs')],
        'Read-only file system',
    )


def test_a_read_only_working_directory_for_the_default_runs_folder_is_one_line(
    sequence: Path,
    small_disk: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    remount_read_only(small_disk)
    monkeypatch.chdir(small_disk)
    _refused(capsys, ['run-slam', str(sequence)], 'Read-only file system')
