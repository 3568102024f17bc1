"""Simulation speed: thermal frames rendered per second of wall time, and peak memory.

    python benchmarks/simulate.py [--duration 3] [--resolutions 640x512,320x256]

Each row simulates one scenario at one thermal resolution (colour and depth at the same
width, 4:3, both at 30 Hz, mocap at 120 Hz) into an MCAP bag in a temporary directory, in
a fresh child process so that peak RSS is that run's alone.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

CHILD = r"""
import json, resource, sys, time
from pathlib import Path
from thermbench.sim import SimOptions, simulate
scenario, width, height, duration, out = sys.argv[1:]
start = time.perf_counter()
summary = simulate(Path(out), SimOptions(scenario, duration_s=float(duration),
                   thermal_size=(int(width), int(height))), fmt='mcap')
wall = time.perf_counter() - start
print(json.dumps({'wall': wall, 'frames': summary.counts['/thermal/image_raw'],
                  'rgbd': summary.counts['/camera/color/image_raw'],
                  'rss_mb': resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                  'bytes': Path(out).stat().st_size}))
"""


def main() -> None:
    """Run the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--duration', type=float, default=3.0)
    parser.add_argument('--resolutions', default='640x512,320x256')
    parser.add_argument('--scenarios', default='bright_line,dark_circle,uav_corridor')
    args = parser.parse_args()
    print(
        f'{"scenario":14s} {"thermal":>9s} {"frames":>6s} {"wall s":>7s} '
        f'{"thermal fps":>11s} {"x realtime":>10s} {"peak RSS MB":>11s} {"MB/s bag":>8s}'
    )
    for scenario in args.scenarios.split(','):
        for res in args.resolutions.split(','):
            width, height = res.split('x')
            with tempfile.TemporaryDirectory() as tmp:
                t0 = time.perf_counter()
                out = subprocess.run(
                    [
                        sys.executable,
                        '-c',
                        CHILD,
                        scenario,
                        width,
                        height,
                        str(args.duration),
                        str(Path(tmp) / 'bench.mcap'),
                    ],
                    capture_output=True,
                    text=True,
                    check=True,
                ).stdout
                del t0
            r = json.loads(out.strip().splitlines()[-1])
            print(
                f'{scenario:14s} {res:>9s} {r["frames"]:6d} {r["wall"]:7.1f} '
                f'{r["frames"] / r["wall"]:11.1f} {args.duration / r["wall"]:10.2f} '
                f'{r["rss_mb"]:11.0f} {r["bytes"] / 1e6 / args.duration:8.1f}'
            )


if __name__ == '__main__':
    main()
