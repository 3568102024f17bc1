"""Time ``thermbench ate`` (library and CLI) against ``evo_ape tum GT EST -a`` on 100k poses.

Run: ``.venv/bin/python benchmarks/ate.py [--poses N]``. Writes a smooth synthetic ground
truth and a rotated, shifted, noisy estimate (TUM files) into a temporary directory, times
each tool (best of ``--repeat``) and prints a table with each tool's RMSE, which must agree.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from thermbench.evaluation.trajectory import ate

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


def best_of(repeat: int, fn: object) -> tuple[float, str]:
    times, result = [], ''
    for _ in range(repeat):
        t0 = time.perf_counter()
        result = fn()  # type: ignore[operator]
        times.append(time.perf_counter() - t0)
    return min(times), result


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--poses', type=int, default=100_000)
    parser.add_argument('--repeat', type=int, default=3)
    args = parser.parse_args()
    bindir = Path(sys.executable).parent
    with tempfile.TemporaryDirectory() as tmp:
        gt, est = make_files(Path(tmp), args.poses)

        def library() -> str:
            return f'{ate(groundtruth=gt, estimate=est).translation.rmse:.6f}'

        def cli() -> str:
            out = subprocess.run(
                [sys.executable, '-c', _CLI, 'ate', str(gt), str(est)],
                capture_output=True, text=True, check=True,
            ).stdout  # fmt: skip
            return out.splitlines()[1].split()[7]

        def evo() -> str:
            out = subprocess.run(
                [str(bindir / 'evo_ape'), 'tum', str(gt), str(est), '-a', '--t_max_diff', '0.02'],
                capture_output=True, text=True, check=True,
            ).stdout  # fmt: skip
            return next(line.split()[1] for line in out.splitlines() if 'rmse' in line)

        rows = [
            ('thermbench.evaluation.ate() (library)', library),
            ('thermbench ate GT EST (CLI, new process)', cli),
            ('evo_ape tum GT EST -a (translation only)', evo),
        ]
        print(f'{args.poses} poses, best of {args.repeat}')
        print(f'{"tool":44s} {"time [s]":>9s} {"rmse [m]":>10s}')
        for name, fn in rows:
            seconds, rmse = best_of(args.repeat, fn)
            print(f'{name:44s} {seconds:9.2f} {rmse:>10s}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
