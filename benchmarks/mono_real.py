"""Monocular ORB-SLAM3 on the real Optris clip: does each refined image initialise and track?

    python benchmarks/mono_real.py [--runs 3] [--refine model,model:linear,temporal]
                                   [--loops 1] [--keep DIR]

The 50 raw frames of ``tests/data/thermalvis_optris`` (a handheld Optris PI450 over a
desk, 382x288, about 12.8 fps) are written as a real ROS1 bag (``thermbench.io.bagwrite``,
``/optris/thermal_image``, 16UC1, one frame per 78 ms), converted with ``thermbench
convert bag --depth none --intrinsics optris_pi450_ntu_eee_irlab.yml --refine SPEC`` for
each refinement, and run ``--runs`` times with ``thermbench run-slam --mode mono``. The
clip has no ground truth: the table gives, per run, the share of frames tracked, the
frame where tracking started (ORB-SLAM3's monocular initialisation) and the maps.
``fixed`` alone is ``fixed:LO,HI`` on the clip's 1-99 % range, as in ``refine_real.py``
(a spec with a comma cannot be given in the comma-separated ``--refine``).

``model`` is the bundled T-RefNet's refined image as convert makes it now (its tone
mapping fitted at 160x128 and applied at the camera's size, ``thermbench.depth.upsample``);
``model:linear`` is the same network's image enlarged by interpolation, as convert made
it before, written by this script through the runner with ``refined_upsample='linear'``
into a copy of the ``model`` sequence. ``--loops 2`` plays the clip forth and back (100
frames) for a longer test of tracking.
"""

from __future__ import annotations

import argparse
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np

from thermbench.depth.registry import resolve_model
from thermbench.depth.runner import DepthModel
from thermbench.errors import SlamError
from thermbench.io.bagwrite import BagWriter
from thermbench.slam.run import run_slam

DATA = Path(__file__).resolve().parents[1] / 'tests' / 'data' / 'thermalvis_optris'
TOPIC = '/optris/thermal_image'
PERIOD_NS = 78_000_000
START_NS = 1_500_000_000 * 10**9


def frames(loops: int) -> list[np.ndarray]:
    """The clip's raw frames in recording order; ``loops`` 2: then backwards again."""
    folder = DATA / 'frames_optris_pi450'
    paths = sorted(folder.glob('frame*.png'), key=lambda p: int(re.findall(r'\d+', p.name)[-1]))
    clip = [cv2.imread(str(p), cv2.IMREAD_UNCHANGED) for p in paths]
    out = list(clip)
    for i in range(1, loops):
        out += clip[::-1] if i % 2 else clip
    return out


def write_bag(path: Path, raw: list[np.ndarray]) -> None:
    """The frames as a ROS1 bag: one 16UC1 image per 78 ms."""
    with BagWriter(path, fmt='ros1', force=True) as bag:
        for i, image in enumerate(raw):
            t = START_NS + i * PERIOD_NS
            bag.write_image(
                TOPIC, stamp_ns=t, log_ns=t, frame_id='optris', image=image, encoding='16UC1'
            )


def fixed_range(raw: list[np.ndarray]) -> str:
    """``fixed`` on the clip's 1-99 % range of raw counts."""
    lo, hi = (int(v) for v in np.percentile(np.stack(raw), (1, 99)))
    return f'fixed:{lo},{hi}'


def convert(bag: Path, out: Path, refine: str) -> None:
    """``thermbench convert bag`` thermal-only with the clip's calibration."""
    calib = DATA / 'calib' / 'optris_pi450_ntu_eee_irlab.yml'
    cmd = [sys.executable, '-m', 'thermbench', 'convert', 'bag', str(bag), str(out)]
    cmd += ['--depth', 'none', '--intrinsics', str(calib), '--refine', refine, '--force', '-q']
    done = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if done.returncode:
        sys.exit(f'{" ".join(cmd)} failed: {done.stderr.strip()}')


def rewrite_linear(sequence: Path, raw: list[np.ndarray]) -> None:
    """Replace a ``model`` sequence's images by the network's image enlarged linearly."""
    h, w = raw[0].shape
    model = DepthModel(
        resolve_model(None), frame_size=(w, h), need_refined=True, refined_upsample='linear'
    )
    names = [line.split()[1] for line in (sequence / 'rgb.txt').read_text().splitlines()
             if line and not line.startswith('#')]  # fmt: skip
    if len(names) != len(raw):
        sys.exit(f'{sequence}: {len(names)} images for {len(raw)} frames')
    for name, image in zip(names, raw, strict=True):
        refined = model.step(image).refined
        assert refined is not None  # need_refined checked the output exists
        cv2.imwrite(str(sequence / name), refined)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--runs', type=int, default=3)
    parser.add_argument('--refine', default='model,model:linear,temporal')
    parser.add_argument('--loops', type=int, default=1)
    parser.add_argument('--keep', type=Path, default=None)
    args = parser.parse_args()
    raw = frames(args.loops)
    print(f'| refine | run | tracked | initialised at frame | maps |  ({len(raw)} frames)')
    print('|---|---|---|---|---|')
    with tempfile.TemporaryDirectory() as tmp:
        work = args.keep or Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        bag = work / 'optris.bag'
        write_bag(bag, raw)
        for spec in args.refine.split(','):
            sequence = work / f'optris_{spec.replace(":", "_").replace("+", "_")}'
            if spec == 'model:linear':
                convert(bag, sequence, 'model')
                rewrite_linear(sequence, raw)
            else:
                convert(bag, sequence, fixed_range(raw) if spec == 'fixed' else spec)
            try:
                report = run_slam(sequence, out_root=work / 'runs', runs=args.runs, mode='mono')
            except SlamError:  # every run failed: here, never initialised
                print(f'| {spec} | all {args.runs} | 0.00 | never | 0 |', flush=True)
                continue
            tracked = []
            for run in report.runs:
                t = run.tracking
                tracked.append(t.ok_fraction if t else 0.0)
                start = t.initialised_at if t and t.initialised_at else '-'
                print(f'| {spec} | {run.index} | {tracked[-1]:.2f} | {start} | '
                      f'{t.maps if t else 0} |', flush=True)  # fmt: skip
            print(f'| {spec} | median | {statistics.median(tracked):.2f} | | |', flush=True)
        if args.keep is None:
            shutil.rmtree(work / 'runs', ignore_errors=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
