"""Simulation speed: thermal frames per second against a reference simulator, in one run.

    python benchmarks/simulate.py [--duration 3] [--resolutions 640x512,320x256]
                                  [--scenarios bright_line,dark_circle,uav_corridor]
                                  [--reference REV] [--repeat 1]

Each row simulates one scenario at one thermal resolution (colour and depth at the same
width, 4:3, both at 30 Hz, mocap at 120 Hz) into a ROS1 bag in a temporary directory, in a
fresh child process so that peak RSS is that run's alone, twice: with this tree's
``thermbench`` (``current``) and with the ``thermbench`` package of git revision ``REV``
(``reference``, exported with ``git archive``; by default the last commit before the
render loop was optimised for issue 19). The two runs of a row alternate and are checked
to write byte-identical bags: the simulator's output is fixed for a seed, so a speed-up
that changes a byte is a version bump, not a speed-up.

Prints, per row, frames/s of each run (wall clock), their ratio, frames per CPU second
(the rendering runs on several threads), peak RSS and the machine's load
(``os.getloadavg``) before each run: on a loaded machine the ratio, taken in one run, means
more than the absolute rates. The target (issue 19) is >= 10 frames/s at 640x512 on a
quiet machine.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tarfile
import tempfile
from io import BytesIO
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
#: The last commit before the render loop was optimised (issue 19, target 4).
REFERENCE = 'a18cd5d'

CHILD = r"""
import hashlib, json, os, resource, sys, time
from pathlib import Path
load = os.getloadavg()[0]
from thermbench.sim import SimOptions, simulate
scenario, width, height, duration, out = sys.argv[1:]
before = resource.getrusage(resource.RUSAGE_SELF)
start = time.perf_counter()
summary = simulate(Path(out), SimOptions(scenario, duration_s=float(duration),
                   thermal_size=(int(width), int(height))), fmt='ros1')
wall = time.perf_counter() - start
use = resource.getrusage(resource.RUSAGE_SELF)
cpu = use.ru_utime + use.ru_stime - before.ru_utime - before.ru_stime
print(json.dumps({'wall': wall, 'cpu': cpu,
                  'frames': summary.counts['/thermal/image_raw'],
                  'rss_mb': use.ru_maxrss / 1024, 'bytes': Path(out).stat().st_size,
                  'sha256': hashlib.sha256(Path(out).read_bytes()).hexdigest(),
                  'load': load}))
"""


def _export(rev: str, into: Path) -> Path:
    """The ``thermbench`` package of git revision ``rev``, unpacked under ``into``."""
    archive = subprocess.run(
        ['git', '-C', str(ROOT), 'archive', '--format=tar', rev, 'thermbench'],
        capture_output=True,
        check=True,
    ).stdout
    with tarfile.open(fileobj=BytesIO(archive)) as tar:
        tar.extractall(into, filter='data')
    return into


def _simulate(path: Path, scenario: str, res: str, duration: float, out: Path) -> dict:
    width, height = res.split('x')
    env = {**os.environ, 'PYTHONPATH': str(path)}
    stdout = subprocess.run(
        [sys.executable, '-c', CHILD, scenario, width, height, str(duration), str(out)],
        capture_output=True,
        text=True,
        check=True,
        env=env,
        cwd=out.parent,
    ).stdout
    result: dict = json.loads(stdout.strip().splitlines()[-1])
    out.unlink()
    return result


def main() -> None:
    """Run the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--duration', type=float, default=3.0)
    parser.add_argument('--resolutions', default='640x512,320x256')
    parser.add_argument('--scenarios', default='bright_line,dark_circle,uav_corridor')
    parser.add_argument('--reference', default=REFERENCE, help='git revision to compare with')
    parser.add_argument('--repeat', type=int, default=1, help='runs of each; the best counts')
    args = parser.parse_args()
    cores = len(os.sched_getaffinity(0)) if hasattr(os, 'sched_getaffinity') else os.cpu_count()
    print(
        f'{args.duration:g} s per run, ROS1 bags; current = this tree, reference = '
        f'{args.reference}; {cores} cores, load '
        f'{" ".join(f"{v:.1f}" for v in os.getloadavg())} (1/5/15 min)'
    )
    print(
        f'{"scenario":14s} {"thermal":>9s} {"frames":>6s} {"current":>8s} {"reference":>9s} '
        f'{"ratio":>6s} {"cur f/CPUs":>10s} {"ref f/CPUs":>10s} {"RSS MB":>7s} '
        f'{"load":>10s} same bytes'
    )
    print(f'{"":30s} {"frames/s":>8s} {"frames/s":>9s}')
    with tempfile.TemporaryDirectory() as tmp:
        reference = _export(args.reference, Path(tmp) / 'reference')
        for scenario in args.scenarios.split(','):
            for res in args.resolutions.split(','):
                runs: dict[str, list[dict]] = {'current': [], 'reference': []}
                for _ in range(args.repeat):
                    for name, path in (('reference', reference), ('current', ROOT)):
                        out = Path(tmp) / f'{name}.bag'
                        runs[name].append(_simulate(path, scenario, res, args.duration, out))
                cur = max(runs['current'], key=lambda r: r['frames'] / r['wall'])
                ref = max(runs['reference'], key=lambda r: r['frames'] / r['wall'])
                same = {r['sha256'] for rs in runs.values() for r in rs}
                fps_cur, fps_ref = cur['frames'] / cur['wall'], ref['frames'] / ref['wall']
                print(
                    f'{scenario:14s} {res:>9s} {cur["frames"]:6d} {fps_cur:8.2f} {fps_ref:9.2f} '
                    f'{fps_cur / fps_ref:5.2f}x {cur["frames"] / cur["cpu"]:10.2f} '
                    f'{ref["frames"] / ref["cpu"]:10.2f} {cur["rss_mb"]:7.0f} '
                    f'{cur["load"]:4.1f}/{ref["load"]:4.1f}  {len(same) == 1}',
                    flush=True,
                )
    print(
        'frames/s: thermal frames per wall second (each comes with an RGB-D frame); '
        'f/CPUs: per CPU second; load: 1-min load before the current/reference run. '
        'Target (issue 19): >= 10 frames/s at 640x512 on a quiet machine, same bytes.'
    )


if __name__ == '__main__':
    main()
