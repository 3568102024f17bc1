"""Conversion speed and memory: thermbench against a plain sequential loop on the same bag.

    python benchmarks/convert.py [--duration 10] [--resolution 640x512]

Simulates a bag (MCAP, thermal and RGB-D at 30 Hz), then converts it, each in a fresh
child process so peak RSS is that run's alone:

- ``thermbench``: ``convert_bag`` with its defaults (temporal refinement, depth
  registered into the thermal camera, ground truth, PNGs on a thread pool);
- ``plain loop``: what a lab script does with rosbags and cv2: read the thermal and depth
  topics, min-max the thermal frame to 8 bit, write each PNG in turn, write rgb.txt and
  depth.txt. It does less (no registration, no pairing, no ground truth).

Memory flatness is shown by a second thermbench run on a bag twice as long.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

THERMBENCH = r"""
import json, resource, sys, time
from pathlib import Path
from thermbench.convert import convert_bag
start = time.perf_counter()
report = convert_bag(Path(sys.argv[1]), Path(sys.argv[2]))
wall = time.perf_counter() - start
print(json.dumps({'wall': wall, 'frames': report.frames_written, 'read': report.thermal_frames,
                  'rss_mb': resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""

PLAIN = r"""
import json, resource, sys, time
from pathlib import Path
import cv2, numpy as np
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore
bag, out = Path(sys.argv[1]), Path(sys.argv[2])
start = time.perf_counter()
(out / 'rgb').mkdir(parents=True); (out / 'depth').mkdir()
rgb, depth = [], []
with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
    conns = [c for c in reader.connections
             if c.topic in ('/thermal/image_raw', '/camera/aligned_depth_to_color/image_raw')]
    for conn, _, raw in reader.messages(connections=conns):
        msg = reader.deserialize(raw, conn.msgtype)
        t = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        img = np.frombuffer(msg.data, dtype=np.uint16).reshape(msg.height, msg.width)
        if conn.topic == '/thermal/image_raw':
            gray = cv2.normalize(img, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)
            cv2.imwrite(str(out / 'rgb' / f'{t:.6f}.png'), gray)
            rgb.append(t)
        else:
            mm5 = (img.astype(np.uint32) * 5).astype(np.uint16)  # TUM depth factor 5000
            cv2.imwrite(str(out / 'depth' / f'{t:.6f}.png'), mm5)
            depth.append(t)
(out / 'rgb.txt').write_text(''.join(f'{t:.6f} rgb/{t:.6f}.png\n' for t in rgb))
(out / 'depth.txt').write_text(''.join(f'{t:.6f} depth/{t:.6f}.png\n' for t in depth))
wall = time.perf_counter() - start
print(json.dumps({'wall': wall, 'frames': len(rgb), 'read': len(rgb),
                  'rss_mb': resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""


def _run(code: str, bag: Path, out: Path) -> dict[str, float]:
    result = subprocess.run(
        [sys.executable, '-c', code, str(bag), str(out)], capture_output=True, text=True, check=True
    )
    return json.loads(result.stdout.strip().splitlines()[-1])  # type: ignore[no-any-return]


def main() -> None:
    """Print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--duration', type=float, default=10.0)
    parser.add_argument('--resolution', default='640x512')
    parser.add_argument('--scenario', default='bright_line')
    args = parser.parse_args()
    from thermbench.sim import SimOptions, simulate

    width, height = (int(v) for v in args.resolution.split('x'))
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        rows = []
        for duration in (args.duration, 2 * args.duration):
            bag = root / f'bench_{duration:g}.mcap'
            simulate(
                bag,
                SimOptions(args.scenario, duration_s=duration, thermal_size=(width, height)),
                fmt='mcap',
            )
            runs = [('thermbench', THERMBENCH)]
            if duration == args.duration:
                runs.append(('plain loop', PLAIN))
            for name, code in runs:
                r = _run(code, bag, root / f'{name.replace(" ", "_")}_{duration:g}')
                rows.append((name, duration, r))
        print(
            f'{args.scenario}, thermal {args.resolution}, RGB-D {width}x{width * 3 // 4}, '
            f'30 Hz, MCAP (zstd)'
        )
        print(
            f'{"converter":12s} {"bag s":>6s} {"frames":>7s} {"wall s":>7s} {"frames/s":>9s} '
            f'{"peak RSS MB":>11s}'
        )
        for name, duration, r in rows:
            print(
                f'{name:12s} {duration:6.0f} {r["read"]:7.0f} {r["wall"]:7.2f} '
                f'{r["read"] / r["wall"]:9.1f} {r["rss_mb"]:11.0f}'
            )


if __name__ == '__main__':
    main()
