"""Thermal-only SLAM on held-out simulated seeds: does ORB-SLAM3 track in one map?

    python benchmarks/thermal_only.py [--runs 5] [--duration 15] [--size 320x256]
                                      [--keep DIR] [--model FILE|NAME]

For each scenario (``dark_circle`` seed 700, ``uav_corridor`` seed 701; simulated) a bag
is written by ``thermbench simulate`` and converted thermal-only, the depth predicted by
the bundled model (or ``--model``), in two variants:

- ``model+model``: ``--depth model --refine model`` (the network's refined image);
- ``model+temporal``: ``--depth model`` with the default classical image (``temporal``).

Each sequence is run ``--runs`` times with ORB-SLAM3 (embedded, RGB-D on the predicted
depth) and each run measured against the simulated ground truth: the share of frames
tracked, the number of maps, the share of frames in the largest map, the ATE RMSE of the
largest map (aligned alone, SE(3)), and whether the run is "whole": at least 95 % of the
frames tracked in one map. The table ends with the median of each column per variant and
scenario, and the script's wall time.

The seeds are from the held-out range 700-719, which no training run of the bundled
model used (``thermbench.train`` keeps them out); written here as literal numbers so the
script does not depend on the training package.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from thermbench.errors import InputError
from thermbench.evaluation.trajectory import ate
from thermbench.slam.run import run_slam

#: Scenario -> held-out seed (the range 700-719 is kept out of training).
SCENARIOS = {'dark_circle': 700, 'uav_corridor': 701}
VARIANTS = {
    'model+model': ['--depth', 'model', '--refine', 'model'],
    'model+temporal': ['--depth', 'model'],
}
#: A run is whole when this share of the frames is tracked in its largest map.
WHOLE = 0.95


def thermbench(*args: str) -> None:
    """Run one thermbench command (quietly); stop the benchmark if it fails."""
    cmd = [sys.executable, '-m', 'thermbench', *args, '-q']
    done = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if done.returncode:
        sys.exit(f'{" ".join(cmd)} failed ({done.returncode}): {done.stderr.strip()}')


def measure(sequence: Path, runs: int, out_root: Path) -> list[dict[str, float | int | None]]:
    """Run ORB-SLAM3 ``runs`` times on ``sequence``; one row of numbers per run."""
    report = run_slam(sequence, out_root=out_root, runs=runs, timeout_s=900)
    rows: list[dict[str, float | int | None]] = []
    for run in report.runs:
        tracked = run.tracking.ok_fraction if run.tracking else 0.0
        row: dict[str, float | int | None] = {
            'tracked': tracked,
            'maps': run.tracking.maps if run.tracking else 0,
            'largest': None,
            'ate': None,
        }
        if run.ok:
            try:
                result = ate(groundtruth=sequence, estimate=Path(run.run_dir), map='largest')
            except InputError as err:  # too few poses to align: the run counts as failed
                print(f'  {run.run_dir}: no ATE ({err})', file=sys.stderr)
            else:
                row['largest'] = result.map_share if result.map_share is not None else tracked
                row['ate'] = result.translation.rmse
                row['maps'] = result.maps or row['maps']
        rows.append(row)
    return rows


def cell(value: float | int | None, fmt: str) -> str:
    """A table cell: ``-`` for no value."""
    return '-' if value is None else format(value, fmt)


def median(values: list[float | int | None]) -> float | None:
    """The median of the values there are (None: none)."""
    present = [float(v) for v in values if v is not None]
    return statistics.median(present) if present else None


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--runs', type=int, default=5)
    parser.add_argument('--duration', type=float, default=15.0, help='seconds simulated')
    parser.add_argument('--size', default='320x256', help='thermal resolution WxH')
    parser.add_argument('--model', default=None, help='model for --depth/--refine model')
    parser.add_argument('--keep', type=Path, default=None, help='keep bags, sequences, runs')
    args = parser.parse_args()
    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        work = args.keep or Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        model = ['--model', args.model] if args.model else []
        print('| variant | scenario (seed) | run | tracked | maps | largest map | ATE m | whole |')
        print('|---|---|---|---|---|---|---|---|')
        for scenario, seed in SCENARIOS.items():
            bag = work / f'{scenario}_{seed}.bag'
            thermbench(
                'simulate', scenario, str(bag), '--duration', f'{args.duration:g}',
                '--thermal-resolution', args.size, '--seed', str(seed), '--force',
            )  # fmt: skip
            for variant, flags in VARIANTS.items():
                sequence = work / f'{scenario}_{seed}_{variant.replace("+", "_")}'
                thermbench('convert', 'bag', str(bag), str(sequence), *flags, *model, '--force')
                rows = measure(sequence, args.runs, work / 'runs')
                label = f'{scenario} ({seed})'
                for i, r in enumerate(rows, 1):
                    largest = r['largest']
                    whole = largest is not None and float(largest) >= WHOLE
                    print(
                        f'| {variant} | {label} | {i} | {cell(r["tracked"], ".3f")} | '
                        f'{cell(r["maps"], "d")} | {cell(largest, ".3f")} | '
                        f'{cell(r["ate"], ".3f")} | {"yes" if whole else "no"} |'
                    )
                wholes = sum(
                    r['largest'] is not None and float(r['largest']) >= WHOLE for r in rows
                )
                med = {
                    k: median([r[k] for r in rows]) for k in ('tracked', 'maps', 'largest', 'ate')
                }
                print(
                    f'| {variant} | {label} | median | {cell(med["tracked"], ".3f")} | '
                    f'{cell(med["maps"], "g")} | {cell(med["largest"], ".3f")} | '
                    f'{cell(med["ate"], ".3f")} | {wholes}/{len(rows)} |',
                    flush=True,
                )
    print(f'\nwall time {time.perf_counter() - start:.0f} s')
    return 0


if __name__ == '__main__':
    sys.exit(main())
