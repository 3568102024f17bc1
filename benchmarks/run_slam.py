"""Time ``thermbench run-slam`` against a bare pyorbslam3 loop over the same frames, in one run.

Run: ``.venv/bin/python benchmarks/run_slam.py [--bag BAG] [--runs N] [--repeat K]``.
Converts ``--bag`` (default: the bundled ``uav_corridor`` example) into a sequence, then,
alternately and best of ``--repeat``:

- ``thermbench run-slam SEQ --runs N`` as a new process (what a user waits);
- the bare loop N times, each a new process: ``import pyorbslam3``, load the same
  vocabulary with the same settings (the session's ``settings.yaml``), track every frame
  of ``associations.txt`` (images read as run-slam's child reads them), save both
  trajectories. It also reports its own CPU time, from which the cores one ORB-SLAM3 run
  keeps busy follow (CPU seconds / wall seconds).

The fixed cost per run is (run-slam's wall - N bare loops' wall) / N: what run-slam adds
to ORB-SLAM3's own work (interpreter and imports of the CLI and of each run's child,
settings and session files, tracking.csv, the counts, run.json). It is split into the
session's part (CLI start, checks, summary: run-slam's wall less its runs' ``wall_s``)
and each run's part (a run's ``wall_s`` less a bare loop).

Then ``--jobs``: 4 runs with ``--jobs 1`` and with ``--jobs 2``; the speed-up is bounded
by min(jobs, cores / cores of one run), and the achieved speed-up is printed as a share of
that bound and of the issue's (cores / 1.62, one run's cores on a quiet machine), with the
involuntary context switches a run suffers in each (what concurrent runs cost each other;
other load adds to both). Every line carries the load average beside it: on a loaded
machine the ratios taken in one run mean more than the seconds.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

_CLI = 'import sys; from thermbench.cli import main as m; sys.exit(m.main(sys.argv[1:]))'
_ROOT = Path(__file__).resolve().parents[1]

#: The bare loop: ORB-SLAM3 and nothing else, as a user of the wheel would write it.
_BARE = r"""
import resource, sys, time
t0 = time.perf_counter()
import cv2
import numpy as np
import pyorbslam3

vocab, settings, seq, out = sys.argv[1:5]
slam = pyorbslam3.Slam(vocab, settings, pyorbslam3.Sensor.RGBD, use_viewer=False)
for line in open(f'{seq}/associations.txt'):
    t, rgb, _, depth = line.split()
    image = cv2.imdecode(np.fromfile(f'{seq}/{rgb}', np.uint8), cv2.IMREAD_UNCHANGED)
    d = cv2.imdecode(np.fromfile(f'{seq}/{depth}', np.uint8), cv2.IMREAD_UNCHANGED)
    slam.track_rgbd(image, d.astype(np.float32), float(t))
slam.shutdown()
slam.save_keyframe_trajectory_tum(f'{out}/KeyFrameTrajectory.txt')
slam.save_trajectory_tum(f'{out}/CameraTrajectory.txt')
u = resource.getrusage(resource.RUSAGE_SELF)
print(u.ru_utime + u.ru_stime, time.perf_counter() - t0)
"""


def _load() -> float:
    return os.getloadavg()[0]


def _children_cpu() -> float:
    u = resource.getrusage(resource.RUSAGE_CHILDREN)
    return u.ru_utime + u.ru_stime


def _children_preempted() -> int:
    return resource.getrusage(resource.RUSAGE_CHILDREN).ru_nivcsw


def run_slam(
    seq: Path, out: Path, runs: int, jobs: int, tree: Path = _ROOT
) -> tuple[float, float, Path, int]:
    """run-slam (of ``tree``) as a new process: (wall s, CPU s of it and its children,
    session, involuntary context switches of it and its children)."""
    env = {**os.environ, 'PYTHONPATH': str(tree)}
    switches = _children_preempted()
    cpu, t0 = _children_cpu(), time.perf_counter()
    subprocess.run(
        [sys.executable, '-c', _CLI, 'run-slam', str(seq), '--runs', str(runs),
         '--jobs', str(jobs), '--out', str(out), '-q'],
        check=True, capture_output=True, env=env,
    )  # fmt: skip
    wall = time.perf_counter() - t0
    session = (out / seq.name / 'latest').resolve()
    return wall, _children_cpu() - cpu, session, _children_preempted() - switches


def bare(vocab: Path, settings: Path, seq: Path, out: Path) -> tuple[float, float]:
    """The bare loop as a new process: (wall s, its own CPU s)."""
    out.mkdir(parents=True, exist_ok=True)
    cpu, t0 = _children_cpu(), time.perf_counter()
    subprocess.run(
        [sys.executable, '-c', _BARE, str(vocab), str(settings), str(seq), str(out)],
        check=True, capture_output=True, text=True,
    )  # fmt: skip
    return time.perf_counter() - t0, _children_cpu() - cpu


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--bag', type=Path, default=_ROOT / 'examples/data/uav_corridor.bag')
    parser.add_argument('--runs', type=int, default=3)
    parser.add_argument('--repeat', type=int, default=2)
    parser.add_argument('--no-jobs', action='store_true', help='skip the --jobs measure')
    parser.add_argument(
        '--before', type=Path, help='another tree (e.g. main) whose run-slam to time alike'
    )
    args = parser.parse_args()
    sys.path.insert(0, str(_ROOT))
    from thermbench.convert import convert_bag
    from thermbench.slam.vocabulary import default_vocabulary

    cores = os.cpu_count() or 1
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        seq = tmp / args.bag.stem
        convert_bag(args.bag, seq)
        frames = sum(1 for _ in (seq / 'associations.txt').open())
        vocab = default_vocabulary()
        # One run first: its settings.yaml is what the bare loop gets too.
        first = run_slam(seq, tmp / 'warm', 1, 1)[2]
        settings = first / 'settings.yaml'
        print(f'{frames} frames of {args.bag.name}, {args.runs} runs, best of {args.repeat}, '
              f'{cores} cores, load {_load():.1f} at the start')  # fmt: skip
        trees = {'run-slam': _ROOT, **({'before': args.before} if args.before else {})}
        rs: dict[str, list[tuple[float, float, Path, float]]] = {name: [] for name in trees}
        bs: list[tuple[float, float, float]] = []
        for k in range(args.repeat):  # alternately, so that a change of load hits both
            load = _load()
            walls = [bare(vocab, settings, seq, tmp / f'bare{k}_{i}') for i in range(args.runs)]
            bs.append((sum(w for w, _ in walls), sum(c for _, c in walls), (load + _load()) / 2))
            for name, tree in trees.items():
                load = _load()
                wall, cpu, session, _ = run_slam(seq, tmp / f'{name}{k}', args.runs, 1, tree)
                rs[name].append((wall, cpu, session, (load + _load()) / 2))
        b_wall, b_cpu, b_load = min(bs, key=lambda b: b[0])
        n = args.runs
        print(f'{"measure":58s} {"value":>8s} {"ref":>8s} {"ratio":>7s} {"load":>5s}')
        print(f'{"N bare loops: wall [s] (ref: their CPU [s])":58s} {b_wall:8.2f} {b_cpu:8.2f} '
              f'{"":7s} {b_load:5.1f}')  # fmt: skip
        for name in trees:
            wall, cpu, session, load = min(rs[name], key=lambda r: r[0])
            cpu = min(r[1] for r in rs[name])
            walls = [json.loads((d / 'run.json').read_text())['wall_s']
                     for d in sorted(session.glob('run_*'))]  # fmt: skip
            session_part, run_part = (wall - sum(walls)) / n, (sum(walls) - b_wall) / n
            rows = [
                (f'{name} --runs N: wall [s] (ref: N bare loops)', wall, b_wall),
                (f'{name} --runs N: CPU [s] (ref: N bare loops)', cpu, b_cpu),
                (f'{name} fixed cost per run, wall [s] (ref: 0.3 s)', (wall - b_wall) / n, 0.3),
                (f'{name} fixed cost per run, CPU [s] (ref: 0.3 s)', (cpu - b_cpu) / n, 0.3),
                ('  of it: the session / N (CLI start, checks), wall [s]', session_part, None),
                ('  of it: each run (child start, files, counts), wall [s]', run_part, None),
            ]
            for label, value, ref in rows:
                tail = f'{ref:8.2f} {value / ref:6.2f}x' if ref else f'{"":8s} {"":7s}'
                print(f'{label:58s} {value:8.3f} {tail} {load:5.1f}')
        one_run_cores = b_cpu / b_wall
        print(f'{"cores one ORB-SLAM3 run keeps busy (bare: CPU/wall)":58s} {one_run_cores:8.2f} '
              f'{"":8s} {"":7s} {b_load:5.1f}')  # fmt: skip
        if args.no_jobs:
            return 0
        j1 = run_slam(seq, tmp / 'j1', 4, 1)
        load1 = _load()
        j2 = run_slam(seq, tmp / 'j2', 4, 2)
        load2 = _load()
        # The cores of one run measured alone on this machine now (a loaded machine gives
        # a run less than it would take): 4 runs with --jobs 1 are its best measure.
        one_run_cores = j1[1] / j1[0]
        bound = min(2.0, cores / one_run_cores)
        speedup = j1[0] / j2[0]
        print(f'{"run-slam --runs 4 --jobs 1: wall [s] (ref: CPU [s])":58s} {j1[0]:8.2f} '
              f'{j1[1]:8.2f} {"":7s} {load1:5.1f}')  # fmt: skip
        print(f'{"  cores one run keeps busy (CPU / wall of --jobs 1)":58s} {one_run_cores:8.2f}')
        print(f'{"run-slam --runs 4 --jobs 2: wall [s] (ref: --jobs 1)":58s} {j2[0]:8.2f} '
              f'{j1[0]:8.2f} {speedup:6.2f}x {load2:5.1f}')  # fmt: skip
        print(f'{"--jobs 2 speed-up (ref: bound min(2, cores / cores of a run))":58s} '
              f'{speedup:8.2f} {bound:8.2f} {speedup / bound:6.0%}  {load2:5.1f}')  # fmt: skip
        # The issue's bound takes one run's cores as measured on a quiet machine (1.62).
        fixed = min(2.0, cores / 1.62)
        print(f'{"--jobs 2 speed-up (ref: issue bound min(2, cores / 1.62))":58s} '
              f'{speedup:8.2f} {fixed:8.2f} {speedup / fixed:6.0%}  {load2:5.1f}')  # fmt: skip
        # Preemptions are what concurrent runs cost each other, whatever else runs beside.
        print(f'{"involuntary context switches a run: --jobs 2 (ref: --jobs 1)":58s} '
              f'{j2[3] / 4:8.0f} {j1[3] / 4:8.0f} {j2[3] / j1[3]:6.2f}x {load2:5.1f}')  # fmt: skip
    return 0


if __name__ == '__main__':
    sys.exit(main())
