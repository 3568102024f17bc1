"""Thermal refinement: ORB features, brightness stability and speed of every method.

    python benchmarks/refine.py [--duration 4] [--seed 1] [--scenarios dark_circle,bright_line]

Simulates each scenario at 320x256 (MCAP, 30 Hz), drops the FFC's frozen frames with
``NucDetector`` (resetting the refiner after the FFC, as ``convert`` does), refines every
frame and measures, between consecutive frames:

- ``matches``: ORB keypoints (``ORB_create(nfeatures=1000)``) matched with a
  cross-checked Hamming brute-force matcher at distance < 50;
- ``moving``: those of them that moved by more than 0.5 px. The camera always moves in
  these scenarios, so a match that stays put is on the sensor's fixed pattern (column
  stripes, pixel offsets), which a refinement that amplifies noise also amplifies;
- ``keypts``: keypoints per frame;
- ``|dB|``: mean absolute change of the image's mean brightness (grey levels), and its max.

Then the time per frame of each method on a 640x512 frame (median of 50 calls).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from thermbench.sim import SimOptions, simulate
from thermbench.thermal import NucDetector, parse_refiner

METHODS = (
    'minmax',
    'percentile',
    'fixed:20900,21700',
    'temporal',
    'temporal:clip=0',
    'rearrange',
    'clahe',
    'gaussian',
    'bilateral',
    'percentile+bilateral',
    'temporal+clahe',
    'temporal+bilateral',
)


def raw_frames(bag: Path) -> list[tuple[float, np.ndarray]]:
    out = []
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        conns = [c for c in reader.connections if c.topic == '/thermal/image_raw']
        for conn, _, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            frame = np.frombuffer(msg.data.tobytes(), '<u2').reshape(msg.height, msg.width)
            out.append((msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9, frame))
    return out


def measure(frames: list[tuple[float, np.ndarray]], spec: str) -> dict[str, float]:
    refiner = parse_refiner(spec)
    nuc = NucDetector()
    orb = cv2.ORB_create(nfeatures=1000)
    matcher = cv2.BFMatcher(cv2.NORM_HAMMING, crossCheck=True)
    matches, moving, keypts, brightness = [], [], [], []
    prev = None
    for stamp, raw in frames:
        status = nuc.update(raw, stamp)
        if status.frozen:
            continue
        if status.reset:
            refiner.reset()
        image = refiner(raw)
        brightness.append(float(image.mean()))
        kp, desc = orb.detectAndCompute(image, None)
        keypts.append(len(kp))
        if prev is not None and desc is not None and prev[1] is not None:
            good = [m for m in matcher.match(prev[1], desc) if m.distance < 50]
            shift = [
                np.hypot(*np.subtract(prev[0][m.queryIdx].pt, kp[m.trainIdx].pt)) for m in good
            ]
            matches.append(len(good))
            moving.append(sum(s > 0.5 for s in shift))
        elif prev is not None:
            matches.append(0)
            moving.append(0)
        prev = (kp, desc)
    db = np.abs(np.diff(brightness))
    return {
        'matches': float(np.mean(matches)),
        'moving': float(np.mean(moving)),
        'keypts': float(np.mean(keypts)),
        'db': float(np.mean(db)),
        'db_max': float(np.max(db)),
    }


def speed(spec: str, frame: np.ndarray) -> float:
    refiner = parse_refiner(spec)
    refiner(frame)
    times = []
    for _ in range(50):
        start = time.perf_counter()
        refiner(frame)
        times.append(time.perf_counter() - start)
    return 1000 * float(np.median(times))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--duration', type=float, default=4.0)
    parser.add_argument('--seed', type=int, default=1)
    parser.add_argument('--scenarios', default='dark_circle,bright_line')
    args = parser.parse_args()
    scenarios = args.scenarios.split(',')
    results: dict[str, dict[str, dict[str, float]]] = {}
    big = None
    with tempfile.TemporaryDirectory() as tmp:
        for name in scenarios:
            bag = Path(tmp) / f'{name}.mcap'
            options = SimOptions(
                name,
                duration_s=args.duration,
                thermal_size=(320, 256),
                color_size=(64, 48),
                seed=args.seed,
            )
            simulate(bag, options, fmt='mcap')
            frames = raw_frames(bag)
            results[name] = {spec: measure(frames, spec) for spec in METHODS}
        opt = SimOptions('dark_circle', duration_s=0.5, thermal_size=(640, 512), seed=args.seed)
        simulate(Path(tmp) / 'big.mcap', opt, fmt='mcap')
        big = raw_frames(Path(tmp) / 'big.mcap')[5][1]
    head = ['method']
    for name in scenarios:
        head += [f'{name} matches', 'moving', 'keypts', '|dB| mean', 'max']
    head.append('ms/frame 640x512')
    print('| ' + ' | '.join(head) + ' |')
    print('|' + '---|' * len(head))
    for spec in METHODS:
        row = [f'`{spec}`']
        for name in scenarios:
            r = results[name][spec]
            row += [
                f'{r["matches"]:.0f}',
                f'{r["moving"]:.0f}',
                f'{r["keypts"]:.0f}',
                f'{r["db"]:.2f}',
                f'{r["db_max"]:.1f}',
            ]
        row.append(f'{speed(spec, big):.2f}')
        print('| ' + ' | '.join(row) + ' |')
    return 0


if __name__ == '__main__':
    sys.exit(main())
