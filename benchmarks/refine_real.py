"""Thermal refinement on real frames: ORB matches, geometric inliers, stability and speed.

    python benchmarks/refine_real.py [--clips optris,boson] [--min-fast 0] [--no-model]
        [--model NAME_OR_PATH] [--methods temporal,minmax,...]

For every refiner in ``thermbench.thermal.refine`` (defaults), the bundled model's
``refined`` image at the camera's size as convert makes it (``model``, ``model+clahe``:
the network's tone mapping fitted at 160x128 and applied to the full-size frame,
``thermbench.depth.upsample``), the same image enlarged by linear interpolation as it
was before (``model:linear``, ``model:linear+clahe``) and two references, on each real
clip in ``tests/data``:

- ``optris``: 50 consecutive raw frames of a handheld Optris PI450 over a desk, 382x288
  (``tests/data/thermalvis_optris``); the camera moves about 6 px per frame.
- ``boson``: 10 raw frames of a FLIR Boson 320, 320x256, a static low-texture indoor view
  (``tests/data/boson_usb``). The camera does not move, so its matches say how repeatable
  the keypoints are on a near-uniform wall, fixed pattern included, not how well they
  follow motion.

Measured between consecutive frames, in the order recorded, each refiner fresh at the
first frame:

- ``matches``: ORB keypoints with ORB-SLAM3's extractor settings (1000 features, scale
  1.2, 8 levels, FAST 20, edge 19) matched with a cross-checked Hamming brute force at
  distance < 50 (ORB-SLAM3's ``TH_LOW``). ``--min-fast 7`` adds ORB-SLAM3's fallback:
  in every 35-px cell where FAST 20 finds nothing, the corners FAST 7 finds;
- ``inliers``: of those, the fundamental-matrix RANSAC inliers (1 px, 0.99);
- ``|dB|``: mean absolute change of the image's mean brightness (grey levels);
- ``border``: share of the outer 2 rows and columns at 250 or above (mean over frames);
- ``ms``: time per frame of the refiner on that clip (median; the model on CPU).

References: ``minmax`` (per-frame min-max, FLIR's basic AGC) and ``percentile+clahe``
(a 1-99 % stretch then CLAHE clip 2, 8x8 tiles; the same image as ``clahe`` on RAW16).
``temporal:clip=2`` is the default as it was when it had been tuned on the simulator alone.
The last lines give the default's matches over the references'.
"""

from __future__ import annotations

import argparse
import re
import sys
import time
from pathlib import Path

import cv2
import numpy as np

from thermbench.depth.registry import resolve_model
from thermbench.depth.runner import DepthModel, Upsample
from thermbench.thermal import DEFAULT_REFINE, REFINE_METHODS, parse_refiner

DATA = Path(__file__).resolve().parents[1] / 'tests' / 'data'
CLIPS = {
    'optris': (DATA / 'thermalvis_optris' / 'frames_optris_pi450', 'frame*.png'),
    'boson': (DATA / 'boson_usb', 'raw16_*.tiff'),
}
REFERENCES = ('minmax', 'percentile+clahe')
#: ``temporal`` as it was before it was chosen on real frames too (CLAHE clip 2).
FORMER_DEFAULT = 'temporal:clip=2'
#: ORB-SLAM3's grid cell for its FAST fallback, in pixels.
CELL_PX = 35
#: The model's image at the camera's size (guided), and enlarged linearly as before.
MODEL_ROWS = ['model', 'model+clahe', 'model:linear', 'model:linear+clahe']


def load_clip(name: str) -> list[np.ndarray]:
    """The clip's raw uint16 frames in recording order (the number in each file name)."""
    folder, pattern = CLIPS[name]
    paths = sorted(folder.glob(pattern), key=lambda p: int(re.findall(r'\d+', p.name)[-1]))
    return [cv2.imread(str(p), cv2.IMREAD_UNCHANGED) for p in paths]


def methods(frames: list[np.ndarray]) -> list[str]:
    """Every classical method with its defaults (``fixed`` on the clip's 1-99 % range)."""
    stack = np.stack(frames)
    lo, hi = (int(v) for v in np.percentile(stack, (1, 99)))
    specs = [DEFAULT_REFINE, *(m for m in REFINE_METHODS if m not in (DEFAULT_REFINE, 'fixed'))]
    specs.insert(specs.index('percentile') + 1, f'fixed:{lo},{hi}')
    return specs + [s for s in REFERENCES if s not in specs] + [FORMER_DEFAULT]


class Extractor:
    """ORB with ORB-SLAM3's settings; optionally its low-threshold fallback per cell."""

    def __init__(self, min_fast: int = 0) -> None:
        self.orb = cv2.ORB_create(
            nfeatures=1000, scaleFactor=1.2, nlevels=8, edgeThreshold=19, fastThreshold=20
        )
        self.fallback = (
            cv2.ORB_create(
                nfeatures=1000, scaleFactor=1.2, nlevels=8, edgeThreshold=19, fastThreshold=min_fast
            )
            if min_fast
            else None
        )

    def __call__(self, image: np.ndarray) -> tuple[list, np.ndarray | None]:
        if self.fallback is None:
            kp, desc = self.orb.detectAndCompute(image, None)
            return list(kp), desc
        kp = list(self.orb.detect(image, None))
        cells = {(int(k.pt[0]) // CELL_PX, int(k.pt[1]) // CELL_PX) for k in kp}
        kp += [
            k
            for k in self.fallback.detect(image, None)
            if (int(k.pt[0]) // CELL_PX, int(k.pt[1]) // CELL_PX) not in cells
        ]
        kp = sorted(kp, key=lambda k: -k.response)[:1000]
        kp, desc = self.orb.compute(image, kp)
        return list(kp), desc


def pair_stats(images: list[np.ndarray], extract: Extractor) -> dict[str, float]:
    """Mean matches and inliers per consecutive pair, and mean |brightness change|."""
    matcher = cv2.BFMatcher(cv2.NORM_HAMMING, crossCheck=True)
    matches, inliers = [], []
    prev = None
    for image in images:
        kp, desc = extract(image)
        if prev is not None:
            good = []
            if desc is not None and prev[1] is not None:
                good = [m for m in matcher.match(prev[1], desc) if m.distance < 50]
            matches.append(len(good))
            kept = 0
            if len(good) >= 8:
                p1 = np.float32([prev[0][m.queryIdx].pt for m in good])
                p2 = np.float32([kp[m.trainIdx].pt for m in good])
                _, mask = cv2.findFundamentalMat(p1, p2, cv2.FM_RANSAC, 1.0, 0.99)
                kept = int(mask.sum()) if mask is not None else 0
            inliers.append(kept)
        prev = (kp, desc)
    brightness = np.array([float(i.mean()) for i in images])
    rings = [np.concatenate([i[:2].ravel(), i[-2:].ravel(), i[:, :2].ravel(), i[:, -2:].ravel()])
             for i in images]  # fmt: skip
    return {
        'matches': float(np.mean(matches)),
        'inliers': float(np.mean(inliers)),
        'db': float(np.mean(np.abs(np.diff(brightness)))),
        'border': float(np.mean([np.mean(r >= 250) for r in rings])),
    }


def refine_classical(spec: str, frames: list[np.ndarray]) -> tuple[list[np.ndarray], float]:
    """The clip refined by ``spec`` from a fresh refiner, and the median ms per frame."""
    refiner = parse_refiner(spec)
    images, times = [], []
    for raw in frames:
        start = time.perf_counter()
        images.append(refiner(raw))
        times.append(time.perf_counter() - start)
    return images, 1000 * float(np.median(times))


def refine_model(
    after: str | None,
    frames: list[np.ndarray],
    upsample: Upsample = 'guided',
    model_name: str | None = None,
) -> tuple[list[np.ndarray], float]:
    """A model's ``refined`` image (then ``after``), as ``convert`` makes it.

    ``model_name`` is a bundled name or an ``.onnx`` path; None is the bundled default.
    """
    h, w = frames[0].shape
    model = DepthModel(
        resolve_model(model_name), frame_size=(w, h), need_refined=True, refined_upsample=upsample
    )
    post = parse_refiner(after) if after else None
    images, times = [], []
    for raw in frames:
        start = time.perf_counter()
        image = model.step(raw).refined
        assert image is not None  # need_refined checked it has one
        images.append(post(image) if post is not None else image)
        times.append(time.perf_counter() - start)
    return images, 1000 * float(np.median(times))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--clips', default=','.join(CLIPS))
    parser.add_argument('--min-fast', type=int, default=0, help='FAST fallback (0: none)')
    parser.add_argument('--no-model', action='store_true', help='leave out the model rows')
    parser.add_argument('--model', default=None, help='bundled name or .onnx (default: DEFAULT)')
    parser.add_argument(
        '--methods', default='', help='only these classical rows, comma-separated (default: all)'
    )
    args = parser.parse_args()
    extract = Extractor(args.min_fast)
    clips = {name: load_clip(name) for name in args.clips.split(',')}
    rows: dict[str, dict[str, dict[str, float]]] = {}
    for name, frames in clips.items():
        classical = methods(frames)
        if args.methods:
            keep = set(args.methods.split(',')) | {DEFAULT_REFINE, *REFERENCES}
            classical = [m for m in classical if m in keep]
        for spec in classical + ([] if args.no_model else MODEL_ROWS):
            if spec.startswith('model'):
                head, _, after = spec.partition('+')
                upsample: Upsample = 'linear' if head == 'model:linear' else 'guided'
                images, ms = refine_model(after or None, frames, upsample, args.model)
            else:
                images, ms = refine_classical(spec, frames)
            label = 'fixed' if spec.startswith('fixed:') else spec
            rows.setdefault(label, {})[name] = {**pair_stats(images, extract), 'ms': ms}
    head = ['method']
    for name, frames in clips.items():
        h, w = frames[0].shape
        head += [f'{name} ({len(frames)} fr, {w}x{h}) matches', 'inliers', '|dB|', 'border', 'ms']
    print('| ' + ' | '.join(head) + ' |')
    print('|' + '---|' * len(head))
    for label, per_clip in rows.items():
        cells = [f'`{label}`']
        for name in clips:
            r = per_clip[name]
            cells += [f'{r["matches"]:.0f}', f'{r["inliers"]:.0f}', f'{r["db"]:.2f}']
            cells.append(f'{r["border"]:.2f}')
            cells.append(f'{r["ms"]:.1f}')
        print('| ' + ' | '.join(cells) + ' |')
    print()
    for name in clips:
        ours = rows[DEFAULT_REFINE][name]['matches']
        ratios = ', '.join(
            f'{ours / theirs:.2f}x {ref}'
            if (theirs := rows[ref][name]['matches'])
            else f'{ref} has none'
            for ref in REFERENCES
        )
        print(f'{name}: default `{DEFAULT_REFINE}` matches = {ratios}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
