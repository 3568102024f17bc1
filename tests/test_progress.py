"""Progress shows on a terminal only, on stderr; a pipe or a log gets none; --quiet silences.

The commands run as a user runs them, in a subprocess whose stderr is a pseudo-terminal
(``os.openpty``, 120 columns) or a pipe. Bars are tqdm's: a drawn bar has ``frame/s`` in
it and is redrawn with a carriage return.
"""

from __future__ import annotations

import fcntl
import os
import struct
import subprocess
import sys
import termios
from pathlib import Path

import pytest

from thermbench.convert import convert_bag
from thermbench.slam.runs import TRACKING_COLUMNS
from thermbench.slam.watch import BarRows, RunWatch

ROOT = Path(__file__).parents[1]
BAG = ROOT / 'examples' / 'data' / 'bright_line.bag'


def _env() -> dict[str, str]:
    return {
        **os.environ,
        'PYTHONPATH': os.pathsep.join([str(ROOT), os.environ.get('PYTHONPATH', '')]),
    }


def _thermbench(args: list[str], cwd: Path, *, tty: bool) -> tuple[int, str, str]:
    """Exit code, stdout and stderr of ``thermbench ARGS``, stderr on a terminal if ``tty``."""
    argv = [sys.executable, '-m', 'thermbench', *args]
    if not tty:
        proc = subprocess.run(
            argv, cwd=cwd, env=_env(), capture_output=True, text=True, timeout=300, check=False
        )
        return proc.returncode, proc.stdout, proc.stderr
    master, slave = os.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack('HHHH', 30, 120, 0, 0))
    with subprocess.Popen(
        argv, cwd=cwd, env=_env(), stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=slave
    ) as proc:
        os.close(slave)
        err = b''
        while True:
            try:
                chunk = os.read(master, 65536)
            except OSError:  # EIO: the child closed the terminal
                break
            if not chunk:
                break
            err += chunk
        os.close(master)
        out = proc.stdout.read() if proc.stdout else b''
        code = proc.wait(timeout=300)
    return code, out.decode(), err.decode('utf-8', 'replace')


def test_convert_draws_a_bar_of_thermal_frames_on_a_terminal_only(tmp_path: Path) -> None:
    code, out, err = _thermbench(
        ['convert', 'bag', str(BAG), 'seq', '--end', '2'], tmp_path, tty=True
    )
    assert code == 0, err
    assert 'convert bright_line.bag' in err and 'frame/s' in err and '\r' in err
    assert '/293 ' in err  # the bag's thermal frames, not thermal plus depth messages
    assert 'wrote seq' in out and 'frame/s' not in out  # results stay on stdout, bar-free

    code, out, err = _thermbench(
        ['convert', 'bag', str(BAG), 'piped', '--end', '2'], tmp_path, tty=False
    )
    assert code == 0, err
    assert err == ''
    assert 'wrote piped' in out


def test_quiet_silences_the_bar_before_or_after_the_command(tmp_path: Path) -> None:
    for n, argv in enumerate(
        (
            ['--quiet', 'convert', 'bag', str(BAG), 'a', '--end', '1'],
            ['convert', 'bag', str(BAG), 'b', '--end', '1', '-q'],
        )
    ):
        code, _, err = _thermbench(argv, tmp_path, tty=True)
        assert code == 0, (n, err)
        assert 'frame/s' not in err and '\r' not in err.replace('\r\n', '\n'), (n, err)


def test_verbose_after_the_command_turns_logging_on(tmp_path: Path) -> None:
    quiet = _thermbench(['convert', 'bag', str(BAG), 'a', '--end', '1'], tmp_path, tty=False)
    loud = _thermbench(['convert', 'bag', str(BAG), 'b', '--end', '1', '-v'], tmp_path, tty=False)
    assert quiet[0] == loud[0] == 0
    assert 'INFO:' not in quiet[2] and 'INFO:' in loud[2]


@pytest.mark.slow
def test_run_slam_shows_a_live_bar_per_run_and_a_line_as_each_ends(tmp_path: Path) -> None:
    seq = tmp_path / 'bright_line'
    convert_bag(BAG, seq)
    code, out, err = _thermbench(
        ['run-slam', str(seq), '--runs', '2', '--out', 'runs'], tmp_path, tty=True
    )
    assert code == 0, err
    # Bars count frames out of the sequence's 140 and show ORB-SLAM3's state as it goes.
    assert 'run 1/2:' in err and 'run 2/2:' in err and '/140 [' in err and 'tracked]' in err
    assert 'run 1/2: done, ' in err and 'run 2/2: done, ' in err
    assert 'frame/s' not in out and out.count('frames tracked') == 2

    code, out, err = _thermbench(['run-slam', str(seq), '--out', 'piped'], tmp_path, tty=False)
    assert code == 0, err
    assert err == '' and 'run 1: ' in out


def test_a_run_watch_reads_rows_as_they_arrive_and_waits_for_half_written_ones(
    tmp_path: Path,
) -> None:
    csv = tmp_path / 'tracking.csv'
    watch = RunWatch(csv, total=4, desc='run 1/1', rows=BarRows())
    assert watch._read() == 0  # nothing written yet
    csv.write_text(','.join(TRACKING_COLUMNS) + '\n1.0,NOT_INITIALIZED,0,3.0\n1.1,OK,2')
    assert watch._read() == 1 and watch.state == 'NOT_INITIALIZED' and watch.tracked == 0
    with csv.open('a') as f:
        f.write('00,2.0\n1.2,OK,0,2.0\n')  # the half row completed; OK without points
    assert watch._read() == 2
    assert (watch.frames, watch.tracked, watch.state) == (3, 1, 'OK')


def test_bar_rows_hand_out_the_lowest_free_row() -> None:
    rows = BarRows()
    assert [rows.take(), rows.take(), rows.take()] == [0, 1, 2]
    rows.give_back(1)
    assert rows.take() == 1


@pytest.mark.slow
def test_run_pipeline_shows_stages_and_live_bars_on_a_terminal_and_nothing_on_a_pipe(
    tmp_path: Path,
) -> None:
    argv = ['run', str(ROOT / 'pipelines' / 'demo.toml'), '--set', 'slam.runs=1', '--out', 'out']
    code, out, err = _thermbench(argv, tmp_path, tty=True)
    assert code == 0, err
    # convert's bar, then one ORB-SLAM3 bar, redrawn in place, between the stage lines.
    assert 'demo: stage convert ...' in err and 'convert bright_line.bag' in err
    assert 'demo: stage slam ...' in err and 'run 1/1:' in err and '/140 [' in err
    assert 'frame/s' in err and '\r' in err
    assert 'frame/s' not in out and 'report.md' in out

    # The second run replaces the first's report (--force) and reuses its sequence.
    code, out, err = _thermbench([*argv, '--force'], tmp_path, tty=False)
    assert code == 0, err
    assert err == ''
    assert 'sequence reused' in out and 'frame/s' not in out
