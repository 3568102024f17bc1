"""The child process that runs the embedded ORB-SLAM3 (pyorbslam3) on one sequence.

Run as ``python -m thermbench.slam._child JOB.json``. ORB-SLAM3 calls ``exit(-1)`` on a bad
settings file and segfaults on a bad vocabulary or when saving without keyframes, so it
never runs in the user's process; its C++ output goes to this process's stdout/stderr,
which the parent points at ``orbslam3.log``.

Writes into the run directory: ``tracking.csv`` (per frame: stamp, ORB-SLAM3's state,
tracked map points, milliseconds), the trajectories, and ``child.json`` (what happened).
Exit codes: 0 done, 3 tracking never initialised (nothing saved), 2 bad input.
"""

from __future__ import annotations

import csv
import json
import sys
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np

NEVER_INITIALISED = 3


def _frames(job: dict[str, Any]) -> list[tuple[float, Path, Path | None]]:
    seq = Path(job['sequence'])
    frames: list[tuple[float, Path, Path | None]] = []
    if job['mode'] == 'rgbd':
        for line in (seq / 'associations.txt').read_text().splitlines():
            parts = line.split()
            if len(parts) >= 4 and not line.startswith('#'):
                frames.append((float(parts[0]), seq / parts[1], seq / parts[3]))
    else:
        for line in (seq / 'rgb.txt').read_text().splitlines():
            parts = line.split()
            if len(parts) >= 2 and not line.startswith('#'):
                frames.append((float(parts[0]), seq / parts[1], None))
    return frames


def main(job_path: str) -> int:
    """Run the job; see the module docstring for what it writes."""
    job = json.loads(Path(job_path).read_text())
    run_dir = Path(job['run_dir'])
    import pyorbslam3

    sensor = pyorbslam3.Sensor.RGBD if job['mode'] == 'rgbd' else pyorbslam3.Sensor.MONOCULAR
    start = time.perf_counter()
    slam = pyorbslam3.Slam(job['vocabulary'], job['settings'], sensor, use_viewer=False)
    load_s = time.perf_counter() - start
    print(f'[thermbench] ORB-SLAM3 ready in {load_s:.2f} s', flush=True)
    initialised = False
    rows = 0
    with (run_dir / 'tracking.csv').open('w', newline='') as f:
        out = csv.writer(f)
        out.writerow(['stamp', 'state', 'tracked_points', 'ms'])
        for stamp, image_path, depth_path in _frames(job):
            image = cv2.imread(str(image_path), cv2.IMREAD_UNCHANGED)
            if image is None:
                msg = f'{image_path} is not a readable image'
                raise SystemExit(msg)
            t0 = time.perf_counter()
            if depth_path is not None:
                depth_png = cv2.imread(str(depth_path), cv2.IMREAD_UNCHANGED)
                if depth_png is None:
                    msg = f'{depth_path} is not a readable image'
                    raise SystemExit(msg)
                depth = depth_png.astype(np.float32)
                result = slam.track_rgbd(image, depth, stamp)
            else:
                result = slam.track_monocular(image, stamp)
            ms = (time.perf_counter() - t0) * 1000
            points = int(result.num_tracked_points)
            state = str(result.state.name)
            initialised |= state == 'OK' and points > 0
            out.writerow([f'{stamp:.6f}', state, points, f'{ms:.2f}'])
            rows += 1
    slam.shutdown()
    status: dict[str, Any] = {'frames': rows, 'load_s': load_s, 'initialised': initialised}
    if not initialised:
        # Saving without a single keyframe segfaults ORB-SLAM3: say so instead.
        (run_dir / 'child.json').write_text(json.dumps(status))
        return NEVER_INITIALISED
    slam.save_keyframe_trajectory_tum(str(run_dir / 'KeyFrameTrajectory.txt'))
    if job['mode'] == 'rgbd':
        # ORB-SLAM3 refuses SaveTrajectoryTUM for monocular runs; keyframes only there.
        slam.save_trajectory_tum(str(run_dir / 'CameraTrajectory.txt'))
    (run_dir / 'child.json').write_text(json.dumps(status))
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1]))
