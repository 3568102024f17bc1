"""Thermal-only SLAM on held-out simulated seeds: does ORB-SLAM3 track in one map?

    python benchmarks/thermal_only.py [--runs 5] [--duration 15] [--size 320x256]
                                      [--scenarios dark_circle:700,uav_corridor:701]
                                      [--variants model+model,model+temporal]
                                      [--model FILE|NAME] [--refine-model FILE|NAME]
                                      [--set KEY=VALUE ...] [--keep DIR [--reuse]]

For each scenario (by default ``dark_circle`` seed 700 and ``uav_corridor`` seed 701;
simulated) a bag is written by ``thermbench simulate`` and converted thermal-only, the
depth predicted by the bundled model (or ``--model``), in the variants asked for:

- ``model+model``: ``--depth model --refine model`` (the network's refined image, from
  ``--refine-model`` when given);
- ``model+temporal``: ``--depth model`` with the default classical image (``temporal``);
- ``sensor+temporal``: ``--depth sensor`` with the default image: the same images on the
  simulated sensor depth, to tell the predicted depth's share of an error from the image's.

Each sequence is run ``--runs`` times with ORB-SLAM3 (embedded, RGB-D on the predicted
depth; ``--set`` overrides its settings as ``run-slam --set`` does) and each run measured
against the simulated ground truth: the share of frames tracked, the number of maps, the
share of frames in the largest map, the ATE RMSE of the largest map (aligned alone, SE(3)),
and whether the run is "whole": at least 95 % of the frames tracked in one map. Each
variant and scenario ends with a median row, and the script with a summary table (maps,
largest-map share and ATE per run) and its wall time.

``--keep DIR`` keeps the bags, sequences and runs; with ``--reuse`` a bag or sequence
already in DIR (named by scenario, seed, duration, size and conversion) is used as it is,
so a second pass over other settings does not render and convert again.

The seeds are from the held-out range 700-719, which no training run of the bundled
model used (``thermbench.train`` keeps them out); written here as literal numbers so the
script does not depend on the training package.
"""

from __future__ import annotations

import argparse
import hashlib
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
    'sensor+temporal': ['--depth', 'sensor'],
}
DEFAULT_VARIANTS = ('model+model', 'model+temporal')
#: A run is whole when this share of the frames is tracked in its largest map.
WHOLE = 0.95

Row = dict[str, float | int | None]


def thermbench(*args: str) -> None:
    """Run one thermbench command (quietly); stop the benchmark if it fails."""
    cmd = [sys.executable, '-m', 'thermbench', *args, '-q']
    done = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if done.returncode:
        sys.exit(f'{" ".join(cmd)} failed ({done.returncode}): {done.stderr.strip()}')


def measure(sequence: Path, runs: int, out_root: Path, overrides: list[str]) -> list[Row]:
    """Run ORB-SLAM3 ``runs`` times on ``sequence``; one row of numbers per run."""
    report = run_slam(sequence, out_root=out_root, runs=runs, timeout_s=900, overrides=overrides)
    rows: list[Row] = []
    for run in report.runs:
        tracked = run.tracking.ok_fraction if run.tracking else 0.0
        row: Row = {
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


def is_whole(row: Row) -> bool:
    """At least ``WHOLE`` of the frames tracked in the largest map."""
    return row['largest'] is not None and float(row['largest']) >= WHOLE


def scenarios(text: str) -> list[tuple[str, int]]:
    """``NAME[:SEED],...`` -> [(name, seed)]; a name alone takes its held-out seed above.

    One scenario may come with several seeds (``uav_corridor:701,uav_corridor:702``); the
    same pair twice is refused.
    """
    picked: list[tuple[str, int]] = []
    for item in filter(None, (part.strip() for part in text.split(','))):
        name, _, seed = item.partition(':')
        if not seed and name not in SCENARIOS:
            raise argparse.ArgumentTypeError(f'{name}: give its seed, as {name}:702')
        try:
            pair = (name, int(seed) if seed else SCENARIOS[name])
        except ValueError:
            raise argparse.ArgumentTypeError(f'{item}: the seed must be an integer') from None
        if pair in picked:
            raise argparse.ArgumentTypeError(f'{name}:{pair[1]} is given twice')
        picked.append(pair)
    return picked


def variants(text: str) -> list[str]:
    """A comma-separated list of ``VARIANTS`` names."""
    names = [part.strip() for part in text.split(',') if part.strip()]
    if unknown := [n for n in names if n not in VARIANTS]:
        raise argparse.ArgumentTypeError(f'unknown {unknown}; known: {", ".join(VARIANTS)}')
    return names


def summary(results: list[tuple[str, str, list[Row]]]) -> None:
    """One line per variant and scenario: every run's numbers, then the medians."""
    print(
        '\n| variant | scenario (seed) | tracked (median) | maps per run | largest map share '
        'per run | ATE per run (m) → median | whole (>= 95 % in one map) |'
    )
    print('|---|---|---|---|---|---|---|')
    for variant, label, rows in results:
        maps = ' '.join(cell(r['maps'], 'd') for r in rows)
        shares = ' '.join(cell(r['largest'], '.3f') for r in rows)
        ates = ' '.join(cell(r['ate'], '.3f') for r in rows)
        wholes = sum(is_whole(r) for r in rows)
        print(
            f'| {variant} | {label} | {cell(median([r["tracked"] for r in rows]), ".3f")} | '
            f'{maps} | {shares} | {ates} → {cell(median([r["ate"] for r in rows]), ".3f")} | '
            f'{wholes}/{len(rows)} |'
        )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--runs', type=int, default=5)
    parser.add_argument('--duration', type=float, default=15.0, help='seconds simulated')
    parser.add_argument('--size', default='320x256', help='thermal resolution WxH')
    parser.add_argument(
        '--scenarios',
        type=scenarios,
        default=list(SCENARIOS.items()),
        help='NAME[:SEED],... (default dark_circle:700,uav_corridor:701)',
    )
    parser.add_argument(
        '--variants',
        type=variants,
        default=list(DEFAULT_VARIANTS),
        help=f'comma-separated, of {", ".join(VARIANTS)} (default the first two)',
    )
    parser.add_argument('--model', default=None, help='model for --depth/--refine model')
    parser.add_argument('--refine-model', default=None, help='model for --refine model alone')
    parser.add_argument(
        '--set',
        dest='overrides',
        action='append',
        default=[],
        metavar='KEY=VALUE',
        help='ORB-SLAM3 setting override (repeatable)',
    )
    parser.add_argument('--keep', type=Path, default=None, help='keep bags, sequences, runs')
    parser.add_argument(
        '--reuse', action='store_true', help='with --keep: use bags and sequences already there'
    )
    args = parser.parse_args()
    if args.reuse and args.keep is None:
        parser.error('--reuse needs --keep DIR')
    start = time.perf_counter()
    results: list[tuple[str, str, list[Row]]] = []
    with tempfile.TemporaryDirectory() as tmp:
        work = args.keep or Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        model = ['--model', args.model] if args.model else []
        refine_model = ['--refine-model', args.refine_model] if args.refine_model else []
        print('| variant | scenario (seed) | run | tracked | maps | largest map | ATE m | whole |')
        print('|---|---|---|---|---|---|---|---|')
        for scenario, seed in args.scenarios:
            base = f'{scenario}_{seed}_{args.duration:g}s_{args.size}'
            bag = work / f'{base}.bag'
            if not (args.reuse and bag.exists()):
                thermbench(
                    'simulate', scenario, str(bag), '--duration', f'{args.duration:g}',
                    '--thermal-resolution', args.size, '--seed', str(seed), '--force',
                )  # fmt: skip
            for variant in args.variants:
                flags = list(VARIANTS[variant])
                if 'model' in flags:
                    flags += model
                if variant == 'model+model':
                    flags += refine_model
                # The sequence's name says how it was converted, so --reuse cannot mix them up.
                tag = hashlib.sha256(' '.join(flags).encode()).hexdigest()[:8]
                sequence = work / f'{base}_{variant.replace("+", "_")}_{tag}'
                if not (args.reuse and (sequence / 'thermbench.json').exists()):
                    thermbench('convert', 'bag', str(bag), str(sequence), *flags, '--force')
                rows = measure(sequence, args.runs, work / 'runs', args.overrides)
                label = f'{scenario} ({seed})'
                for i, r in enumerate(rows, 1):
                    print(
                        f'| {variant} | {label} | {i} | {cell(r["tracked"], ".3f")} | '
                        f'{cell(r["maps"], "d")} | {cell(r["largest"], ".3f")} | '
                        f'{cell(r["ate"], ".3f")} | {"yes" if is_whole(r) else "no"} |'
                    )
                med = {
                    k: median([r[k] for r in rows]) for k in ('tracked', 'maps', 'largest', 'ate')
                }
                print(
                    f'| {variant} | {label} | median | {cell(med["tracked"], ".3f")} | '
                    f'{cell(med["maps"], "g")} | {cell(med["largest"], ".3f")} | '
                    f'{cell(med["ate"], ".3f")} | {sum(map(is_whole, rows))}/{len(rows)} |',
                    flush=True,
                )
                results.append((variant, label, rows))
    summary(results)
    flags_used = ' '.join([*model, *refine_model, *(f'--set {o}' for o in args.overrides)])
    print(f'\n{args.runs} runs, {args.duration:g} s at {args.size}; {flags_used or "defaults"}')
    print(f'wall time {time.perf_counter() - start:.0f} s')
    return 0


if __name__ == '__main__':
    sys.exit(main())
