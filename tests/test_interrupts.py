"""Real signals to real ``thermbench`` processes: nothing outlives them, nothing half-done
is published, and the same command run again (without ``--force``) works.

Each test starts ``python -m thermbench ...`` as a user's shell would, waits until the work
is under way (an ORB-SLAM3 child tracking, PNGs being written), sends the signal, then
looks in ``/proc`` for any process still naming the test's folder.
"""

from __future__ import annotations

import json
import os
import signal
import stat
import subprocess
import sys
import time
from contextlib import suppress
from pathlib import Path
from typing import TYPE_CHECKING

import pytest

from thermbench.convert import convert_bag
from thermbench.sim import SimOptions, simulate

if TYPE_CHECKING:
    from collections.abc import Callable, Iterator

pytest.importorskip('pyorbslam3', reason='the orbslam3 extra is part of the test install')
pytestmark = pytest.mark.skipif(not sys.platform.startswith('linux'), reason='/proc, prctl')

EXAMPLE = Path(__file__).parents[1] / 'examples' / 'data'

# A stand-in rgbd_tum that tracks "forever" and starts a helper of its own (as xvfb-run
# starts an X server): both must end with the run.
SLEEPER = f"""#!{sys.executable}
import subprocess, sys, time
from pathlib import Path
helper = subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(120)'])
Path('helper.pid').write_text(str(helper.pid))
print('tracking...', flush=True)
time.sleep(120)
"""


@pytest.fixture(scope='module')
def sequence(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The bundled bright_line example, converted (160x128, 140 frames)."""
    seq = tmp_path_factory.mktemp('interrupts') / 'bright_line'
    convert_bag(EXAMPLE / 'bright_line.bag', seq)
    return seq


@pytest.fixture(autouse=True)
def _no_strays(tmp_path: Path) -> Iterator[None]:
    """Whatever a failing test leaves running is ended, so that it cannot spoil the next."""
    yield
    helpers = [int(p.read_text()) for p in tmp_path.rglob('helper.pid')]
    for pid in [*_naming(str(tmp_path)), *helpers]:
        with suppress(ProcessLookupError):
            os.kill(pid, signal.SIGKILL)


def _rerun(args: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    """The same command again, after the interrupt, without --force: it must just work."""
    return subprocess.run(
        [sys.executable, '-m', 'thermbench', *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        check=False,
        timeout=300,
    )


def _start(args: list[str], cwd: Path) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, '-m', 'thermbench', *args],
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _wait_for(what: str, ready: Callable[[], bool], proc: subprocess.Popen[str]) -> None:
    deadline = time.monotonic() + 120
    while not ready():
        if proc.poll() is not None or time.monotonic() > deadline:
            out, err = proc.communicate()
            pytest.fail(f'never saw {what}; exit {proc.returncode}: {out}{err}')
        time.sleep(0.02)


def _alive(pid: int) -> bool:
    """Running, not a zombie nobody reaped (a container's init may not)."""
    try:
        state = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state != 'Z'


def _naming(text: str) -> list[int]:
    """Live processes whose command line mentions ``text`` (children name their session
    folder, thermbench itself does not)."""
    found = []
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            cmdline = (entry / 'cmdline').read_bytes().replace(b'\0', b' ')
        except OSError:
            continue
        if text in cmdline.decode(errors='replace') and _alive(int(entry.name)):
            found.append(int(entry.name))
    return found


def _gone(pids: Callable[[], list[int]]) -> list[int]:
    """What is left of ``pids()`` after a bounded wait for it to end."""
    deadline = time.monotonic() + 10
    while (left := pids()) and time.monotonic() < deadline:
        time.sleep(0.05)
    return left


def _ended(proc: subprocess.Popen[str]) -> tuple[int, str]:
    _, err = proc.communicate(timeout=60)
    return proc.returncode, err


@pytest.mark.parametrize(
    ('signals', 'code', 'said'),
    [
        ([signal.SIGINT], 130, 'interrupted'),
        ([signal.SIGTERM], 143, 'interrupted (SIGTERM)'),
        ([signal.SIGINT, signal.SIGINT], 130, 'interrupted'),
    ],
    ids=['ctrl-c', 'sigterm', 'double-ctrl-c'],
)
def test_an_interrupted_embedded_run_ends_its_orbslam3_children_and_a_rerun_works(
    sequence: Path, tmp_path: Path, signals: list[signal.Signals], code: int, said: str
) -> None:
    out = tmp_path / 'runs'
    argv = ['run-slam', str(sequence), '--out', str(out), '--runs', '2', '--jobs', '2']
    proc = _start(argv, tmp_path)
    session = out / sequence.name
    _wait_for(
        'ORB-SLAM3 tracking',
        lambda: len(list(session.glob('*.partial/run_0*/tracking.csv'))) == 2,
        proc,
    )
    assert len(_naming(str(out / sequence.name))) == 2  # the two children
    for sig in signals:
        proc.send_signal(sig)
        time.sleep(0.1)
    returncode, err = _ended(proc)
    # A second Ctrl-C after the cleanup ends Python by SIGINT, which a shell shows as 130.
    assert returncode in (code, -signals[-1]), err
    assert err.strip() == f'thermbench run-slam: {said}'
    assert _gone(lambda: _naming(str(out / sequence.name))) == []
    # Set aside, not published; no trajectory written after the interrupt.
    (failed,) = session.iterdir()
    assert failed.name.endswith('.failed')
    assert not list(failed.glob('run_*/CameraTrajectory.txt'))
    assert json.loads((failed / 'session.json').read_text())['runs'] == 2  # for ate's k of n
    rerun = _rerun(argv[:4], tmp_path)
    assert rerun.returncode == 0, rerun.stderr
    assert (session / 'latest' / 'run_01' / 'CameraTrajectory.txt').is_file()


def test_sigkill_of_thermbench_takes_its_orbslam3_child_along(
    sequence: Path, tmp_path: Path
) -> None:
    """Nobody can clean up after SIGKILL: the child ends itself (PR_SET_PDEATHSIG)."""
    out = tmp_path / 'runs'
    proc = _start(['run-slam', str(sequence), '--out', str(out)], tmp_path)
    session = out / sequence.name
    _wait_for(
        'ORB-SLAM3 tracking', lambda: any(session.glob('*.partial/run_01/tracking.csv')), proc
    )
    assert _naming(str(out / sequence.name))
    proc.kill()
    proc.wait()
    assert _gone(lambda: _naming(str(out / sequence.name))) == []
    assert not list(session.glob('*/run_01/CameraTrajectory.txt'))


def _sleeper(tmp_path: Path) -> Path:
    exe = tmp_path / 'bin' / 'rgbd_tum'
    exe.parent.mkdir()
    exe.write_text(SLEEPER)
    exe.chmod(exe.stat().st_mode | stat.S_IXUSR)
    return exe


def _binary_run(sequence: Path, tmp_path: Path) -> tuple[Path, subprocess.Popen[str], int]:
    """run-slam with the sleeping stand-in, once it runs: --out, the process, its helper's pid."""
    out = tmp_path / 'runs'
    argv = ['run-slam', str(sequence), '--out', str(out), '--backend', 'binary']
    proc = _start([*argv, '--orbslam3-bin', str(_sleeper(tmp_path))], tmp_path)
    pattern = '*.partial/run_01/helper.pid'
    _wait_for('the stand-in running', lambda: any((out / sequence.name).glob(pattern)), proc)
    return out, proc, int(next((out / sequence.name).glob(pattern)).read_text())


@pytest.mark.parametrize(
    ('sig', 'code'), [(signal.SIGINT, 130), (signal.SIGTERM, 143)], ids=['ctrl-c', 'sigterm']
)
def test_an_interrupted_binary_run_ends_its_whole_process_group(
    sequence: Path, tmp_path: Path, sig: signal.Signals, code: int
) -> None:
    out, proc, pid = _binary_run(sequence, tmp_path)
    proc.send_signal(sig)
    returncode, err = _ended(proc)
    assert returncode == code, err
    assert len(err.strip().splitlines()) == 1 and 'Traceback' not in err
    assert (
        _gone(lambda: [*_naming(str(out / sequence.name)), *([pid] if _alive(pid) else [])]) == []
    )
    assert [p.suffix for p in (out / sequence.name).iterdir()] == ['.failed']


def test_sigkill_of_thermbench_takes_the_binary_along(sequence: Path, tmp_path: Path) -> None:
    out, proc, helper = _binary_run(sequence, tmp_path)
    proc.kill()
    proc.wait()
    # The executable and the helper it started (as xvfb-run starts an X server) both end:
    # the guard that leads their group gets SIGTERM from the kernel and ends the group.
    assert _gone(lambda: _naming(str(out / sequence.name))) == []
    assert _gone(lambda: [helper] if _alive(helper) else []) == []


@pytest.fixture(scope='module')
def boson_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """2 s at 640x512 thermal (a Boson 640), 20 Hz, small colour and depth."""
    bag = tmp_path_factory.mktemp('big') / 'boson640.mcap'
    options = SimOptions(
        'bright_line',
        duration_s=2.0,
        thermal_size=(640, 512),
        color_size=(160, 120),
        thermal_rate_hz=20.0,
        rgbd_rate_hz=20.0,
        seed=1,
    )
    simulate(bag, options, fmt='mcap')
    return bag


def test_sigterm_during_convert_leaves_no_output_and_a_rerun_works(
    boson_bag: Path, tmp_path: Path
) -> None:
    out = tmp_path / 'seq'
    proc = _start(['convert', 'bag', str(boson_bag), str(out)], tmp_path)
    partial = tmp_path / 'seq.partial'
    _wait_for(
        'PNGs being written',
        lambda: partial.is_dir() and len(list((partial / 'rgb').glob('*.png'))) >= 3,
        proc,
    )
    proc.send_signal(signal.SIGTERM)
    returncode, err = _ended(proc)
    assert returncode == 143, err
    assert err.strip() == 'thermbench convert: interrupted (SIGTERM)'
    assert _gone(lambda: _naming(str(boson_bag))) == []
    assert not out.exists()  # nothing published
    rerun = _rerun(['convert', 'bag', str(boson_bag), str(out)], tmp_path)
    assert rerun.returncode == 0, rerun.stderr
    assert (out / 'associations.txt').is_file()
    assert not partial.exists()


def test_sigterm_in_the_slam_stage_of_thermbench_run_ends_orbslam3(tmp_path: Path) -> None:
    """``thermbench run`` (and ``regress``, through the same stage) calls run-slam."""
    pipeline = tmp_path / 'tiny.toml'
    pipeline.write_text(
        f'[pipeline]\nname = "tiny"\ndescription = "tiny"\n\n[input]\nbag = "{EXAMPLE}/'
        'bright_line.bag"\n\n[slam]\nruns = 2\njobs = 2\n'
    )
    out = tmp_path / 'out'
    argv = ['run', str(pipeline), '--out', str(out)]
    proc = _start(argv, tmp_path)
    sessions = out / 'tiny' / 'runs' / 'sequence'
    _wait_for(
        'ORB-SLAM3 tracking', lambda: any(sessions.glob('*.partial/run_0*/tracking.csv')), proc
    )
    proc.send_signal(signal.SIGTERM)
    returncode, err = _ended(proc)
    assert returncode == 143, err
    assert err.strip() == 'thermbench run: interrupted (SIGTERM)'
    assert _gone(lambda: _naming(str(sessions))) == []
    assert [p.suffix for p in sessions.iterdir()] == ['.failed']
    rerun = _rerun(argv, tmp_path)
    assert rerun.returncode == 0, rerun.stderr
    assert (sessions / 'latest' / 'run_02' / 'CameraTrajectory.txt').is_file()
