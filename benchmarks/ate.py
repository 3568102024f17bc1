"""Time ``thermbench ate`` against ``evo_ape tum GT EST -a`` on 100k poses, in one run.

Run: ``.venv/bin/python benchmarks/ate.py [--poses N] [--repeat K]``. Writes a smooth
synthetic ground truth and a rotated, shifted, noisy estimate (TUM files) into a temporary
directory, then times, alternately and best of ``--repeat``:

- ``thermbench ate GT EST`` and ``evo_ape tum GT EST -a``, each as a new process (the
  wall a user waits, interpreter start and imports included), with the same alignment
  (se3) and the same largest stamp difference (0.01 s, both tools' default);
- the library call ``thermbench.evaluation.ate()`` in this process, and its reading part
  (``read_trajectory`` of both files) alone.

It prints each time, the reference (evo_ape) of the same run, the ratio, each tool's RMSE
(which must agree to the printed digits) and the load average before and after each
timing: on a loaded machine the ratio taken in one run means more than the seconds.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial.transform import Rotation

from thermbench.evaluation.formats import read_trajectory
from thermbench.evaluation.trajectory import ate

if TYPE_CHECKING:
    from collections.abc import Callable

_CLI = 'import sys; from thermbench.cli import main as m; sys.exit(m.main(sys.argv[1:]))'


def make_files(out: Path, poses: int) -> tuple[Path, Path]:
    """A 100 Hz figure-eight ground truth and an estimate in another frame with noise."""
    rng = np.random.default_rng(0)
    s = np.arange(poses) * 0.01
    xyz = np.c_[3 * np.sin(0.05 * s), 2 * np.sin(0.1 * s), 0.3 * np.sin(0.2 * s)]
    rot = Rotation.from_euler('zyx', np.c_[0.02 * s, 0.1 * np.sin(0.05 * s), 0.05 * np.cos(s)])
    gt = out / 'gt.txt'
    np.savetxt(gt, np.c_[1.7e9 + s, xyz, rot.as_quat()], fmt='%.9f')
    frame = Rotation.from_euler('xyz', [0.1, -0.2, 0.5])
    est_xyz = frame.apply(xyz) + np.array([1.0, 2.0, 3.0]) + rng.normal(0, 0.02, xyz.shape)
    est_rot = frame * rot * Rotation.from_rotvec(rng.normal(0, 0.01, xyz.shape))
    jitter = rng.uniform(-0.003, 0.003, poses)
    est = out / 'est.txt'
    np.savetxt(est, np.c_[1.7e9 + s + jitter, est_xyz, est_rot.as_quat()], fmt='%.9f')
    return gt, est


class Timing:
    """The best wall time of a tool over the rounds, its result and the load beside it."""

    def __init__(self, name: str, fn: Callable[[], str]) -> None:
        self.name, self.fn = name, fn
        self.times: list[float] = []
        self.loads: list[float] = []
        self.result = ''

    def once(self) -> None:
        load = os.getloadavg()[0]
        t0 = time.perf_counter()
        self.result = self.fn()
        self.times.append(time.perf_counter() - t0)
        self.loads.append((load + os.getloadavg()[0]) / 2)

    @property
    def best(self) -> float:
        return min(self.times)

    @property
    def load(self) -> float:
        return self.loads[self.times.index(self.best)]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--poses', type=int, default=100_000)
    parser.add_argument('--repeat', type=int, default=3)
    args = parser.parse_args()
    bindir = Path(sys.executable).parent
    with tempfile.TemporaryDirectory() as tmp:
        gt, est = make_files(Path(tmp), args.poses)
        report = Path(tmp) / 'ate.json'

        def library() -> str:
            return f'{ate(groundtruth=gt, estimate=est).translation.rmse:.6f}'

        def reading() -> str:
            read_trajectory(gt), read_trajectory(est)
            return ''

        def cli() -> str:
            subprocess.run(
                [sys.executable, '-c', _CLI, 'ate', str(gt), str(est), '--max-dt', '0.01',
                 '--json', str(report), '--force', '-q'],
                capture_output=True, text=True, check=True,
            )  # fmt: skip
            (result,) = json.loads(report.read_text())['estimates']
            return f'{result["translation"]["rmse"]:.6f}'

        def evo() -> str:
            out = subprocess.run(
                [str(bindir / 'evo_ape'), 'tum', str(gt), str(est), '-a', '--t_max_diff', '0.01'],
                capture_output=True, text=True, check=True,
            ).stdout  # fmt: skip
            return next(line.split()[1] for line in out.splitlines() if 'rmse' in line)

        reference = Timing('evo_ape tum GT EST -a (new process)', evo)
        rows = [
            Timing('thermbench ate GT EST (new process)', cli),
            Timing('thermbench.evaluation.ate() (in process)', library),
            Timing('  of it: reading both files', reading),
        ]
        for _ in range(args.repeat):  # alternately, so that a change of load hits all
            for timing in (reference, *rows):
                timing.once()
        print(f'{args.poses} poses, best of {args.repeat}, {os.cpu_count()} cores')
        print(f'{"tool":42s} {"time [s]":>8s} {"evo_ape [s]":>11s} {"evo/it":>7s} '
              f'{"rmse [m]":>9s} {"load":>5s}')  # fmt: skip
        for t in (reference, *rows):
            print(
                f'{t.name:42s} {t.best:8.3f} {reference.best:11.3f} '
                f'{reference.best / t.best:6.2f}x {t.result:>9s} {t.load:5.1f}'
            )
    return 0


if __name__ == '__main__':
    sys.exit(main())
