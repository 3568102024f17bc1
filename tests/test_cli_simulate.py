"""``thermbench simulate``: reproducible bytes, and one clear line for every bad input."""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
from pathlib import Path

import pytest
from disks import tmpfs

from thermbench.cli.main import main

SMALL = ['--duration', '0.5', '--thermal-resolution', '64x48']


def _digest(path: Path) -> str:
    h = hashlib.sha256()
    files = sorted(p for p in path.rglob('*') if p.is_file()) if path.is_dir() else [path]
    for f in files:
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()


@pytest.mark.parametrize(('fmt', 'name'), [('ros1', 'x.bag'), ('ros2', 'x'), ('mcap', 'x.mcap')])
def test_same_seed_same_bytes_other_seed_other_bytes(tmp_path: Path, fmt: str, name: str) -> None:
    digests = []
    for folder, seed in (('a', '4'), ('b', '4'), ('c', '5')):
        (tmp_path / folder).mkdir()
        out = tmp_path / folder / name
        assert (
            main(['simulate', 'dark_circle', str(out), '--format', fmt, '--seed', seed, *SMALL])
            == 0
        )
        digests.append(_digest(out))
    assert digests[0] == digests[1]
    assert digests[0] != digests[2]


def test_help_lists_simulate_and_inspect() -> None:
    out = subprocess.run(
        [sys.executable, '-m', 'thermbench', '--help'], capture_output=True, text=True, check=True
    ).stdout
    assert 'simulate' in out
    assert 'inspect' in out


def test_format_follows_the_suffix_and_a_suffix_is_added(tmp_path: Path) -> None:
    assert main(['simulate', 'bright_line', str(tmp_path / 'a.bag'), *SMALL]) == 0
    assert (tmp_path / 'a.bag').read_bytes()[:13] == b'#ROSBAG V2.0\n'
    assert main(['simulate', 'bright_line', str(tmp_path / 'b'), '--format', 'mcap', *SMALL]) == 0
    assert (tmp_path / 'b.mcap').read_bytes()[:8] == b'\x89MCAP0\r\n'
    assert main(['simulate', 'bright_line', str(tmp_path / 'c'), *SMALL]) == 0
    assert (tmp_path / 'c' / 'metadata.yaml').is_file()
    assert (tmp_path / 'c' / 'c.db3').is_file()


def _fails_cleanly(capsys: pytest.CaptureFixture[str], argv: list[str], needle: str) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert 'Traceback' not in err
    assert needle in err


def test_unknown_scenario_names_the_choices(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    _fails_cleanly(capsys, ['simulate', 'moon_base', str(tmp_path / 'x.bag')], 'bright_line')
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize('resolution', ['0x0', 'abc', '640', '10x10', '-5x20'])
def test_bad_resolution_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], resolution: str
) -> None:
    _fails_cleanly(
        capsys,
        ['simulate', 'bright_line', str(tmp_path / 'x.bag'), f'--thermal-resolution={resolution}'],
        '--thermal-resolution',
    )
    assert not list(tmp_path.iterdir())


def test_existing_out_is_refused_without_force(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / 'x.bag'
    out.write_bytes(b'precious')
    _fails_cleanly(capsys, ['simulate', 'bright_line', str(out), *SMALL], '--force')
    assert out.read_bytes() == b'precious'
    assert main(['simulate', 'bright_line', str(out), *SMALL, '--force']) == 0
    assert out.read_bytes()[:8] == b'#ROSBAG '


def test_unwritable_directory_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    locked = tmp_path / 'locked'
    if os.geteuid() == 0:
        # Root writes through mode bits: a read-only file system stops it.
        with tmpfs(locked, size='1m', read_only=True):
            _fails_cleanly(
                capsys, ['simulate', 'bright_line', str(locked / 'x.bag'), *SMALL], 'writable'
            )
        return
    locked.mkdir()
    locked.chmod(0o500)
    try:
        _fails_cleanly(
            capsys, ['simulate', 'bright_line', str(locked / 'x.bag'), *SMALL], 'writable'
        )
    finally:
        locked.chmod(0o700)


def test_missing_output_directories_are_created(tmp_path: Path) -> None:
    assert main(['simulate', 'bright_line', str(tmp_path / 'a' / 'b' / 'x.bag'), *SMALL]) == 0
    assert (tmp_path / 'a' / 'b' / 'x.bag').is_file()
    assert [p.name for p in (tmp_path / 'a' / 'b').iterdir()] == ['x.bag']


def test_unwritable_location_is_one_line_even_as_root(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # A path below a regular file cannot be created by anyone, root included.
    blocker = tmp_path / 'file'
    blocker.write_text('x')
    _fails_cleanly(
        capsys, ['simulate', 'bright_line', str(blocker / 'x.bag'), *SMALL], str(blocker)
    )


@pytest.mark.parametrize(
    'argv',
    [
        ['--duration', '0'],
        ['--duration', 'nan'],
        ['--rgbd-rate', '-1'],
        ['--format', 'ros1', '--compression', 'zstd'],
    ],
)
def test_bad_numbers_and_combinations_are_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str]
) -> None:
    assert main(['simulate', 'bright_line', str(tmp_path / 'x.bag'), *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and 'Traceback' not in err
    assert not list(tmp_path.iterdir())


def test_interrupted_simulation_leaves_no_bag(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A bag is only renamed into place once complete: Ctrl-C mid-write leaves nothing."""
    from thermbench.sim import record

    calls = {'n': 0}
    original = record.cast

    def interrupt_after_a_few(*args: object, **kwargs: object) -> object:
        calls['n'] += 1
        if calls['n'] > 5:
            raise KeyboardInterrupt
        return original(*args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(record, 'cast', interrupt_after_a_few)
    assert main(['simulate', 'bright_line', str(tmp_path / 'x.mcap'), *SMALL]) == 130
    assert list(tmp_path.iterdir()) == []


def test_street_walk_bag_has_a_cold_sky_without_depth_above_a_measured_street(
    tmp_path: Path,
) -> None:
    import numpy as np
    from bagread import image, read_bag

    out = tmp_path / 'street.bag'
    argv = ['simulate', 'street_walk', str(out), '--duration', '0.5', '--thermal-resolution']
    assert main([*argv, '96x80', '--rgb-resolution', '96x72']) == 0
    rec = read_bag(out)
    thermal = np.stack([image(m).astype(float) for _, m in rec.messages['/thermal/image_raw']])
    depth = np.stack(
        [image(m) for _, m in rec.messages['/camera/aligned_depth_to_color/image_raw']]
    )
    # The sky: over 1500 counts (30 K) colder than the median of every frame, where the
    # coldest surface (bare metal reflecting the sky) is about 15 K below it; and the top
    # row of every depth frame is in good part the sky, without depth.
    assert all(np.mean(f < np.median(f) - 1500) > 0.01 for f in thermal)
    assert all(np.mean(d[0] == 0) > 0.2 for d in depth)
    # Below it the paving, the near facade and the cars are measured, to about 10 m.
    valid = depth[depth > 0]
    assert (depth > 0).mean() > 0.2
    assert valid.max() <= 12_000  # 10 m, plus the stereo error at that range
