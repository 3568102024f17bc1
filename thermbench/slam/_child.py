"""The child process that runs the embedded ORB-SLAM3 (pyorbslam3) on one sequence.

Run as ``python -m thermbench.slam._child JOB.json``. ORB-SLAM3 calls ``exit(-1)`` on a bad
settings file and segfaults on a bad vocabulary or when saving without keyframes, so it
never runs in the user's process; its C++ output goes to this process's stdout/stderr,
which the parent points at ``orbslam3.log``.

Writes into the run directory: ``tracking.csv`` (per frame: stamp, ORB-SLAM3's state,
tracked map points, milliseconds, map id; each row flushed as it is written, for the
parent's progress bar), the trajectories, and ``child.json`` (what
happened). pyorbslam3 exposes no map id (nor the Atlas): the map id is the one the Atlas
last printed into this process's own log (``thermbench.slam.runs.MapLog``), read back
after each frame; ORB-SLAM3 prints it, flushed, inside the call that tracks the frame.
Exit codes: 0 done, 3 tracking never initialised (nothing saved), 2 bad input.

With ``"pace": "realtime"`` in the job, frame i is handed to ORB-SLAM3 no earlier than
its stamp's offset from the first frame after the first was: the upstream examples wait
so between frames, which gives ORB-SLAM3's local mapping time to accept keyframes that an
unpaced feed outruns.

When tracking is lost and the new map ORB-SLAM3 starts never initialises, its savers read
the first keyframe of that empty map and segfault (measured: 5 of 5 runs of bright_line
with ``--refine percentile``). Then the savers are not called; ``CameraTrajectory.txt``
holds the poses ORB-SLAM3 returned while tracking the longest map instead, and
``child.json`` says so (the parent turns it into a warning).
"""

from __future__ import annotations

import csv
import json
import sys
import time
from pathlib import Path
from typing import Any, BinaryIO

import cv2
import numpy as np

from thermbench.io.tum import trajectory_text
from thermbench.slam.backend import CHILD_JSON, NEVER_INITIALISED
from thermbench.slam.frames import list_frames, read_image
from thermbench.slam.runs import (
    CAMERA_TRAJECTORY,
    KEYFRAME_TRAJECTORY,
    LOG,
    TRACKING_COLUMNS,
    TRACKING_CSV,
    MapLog,
    is_tracked,
)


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
    state = ''
    maps = MapLog()
    log = _open_log(run_dir / LOG)
    map_id = maps.feed(_more(log))
    poses: list[tuple[int | None, float, Any]] = []
    realtime = job.get('pace', 'none') == 'realtime'
    first: tuple[float, float] | None = None  # (wall clock, stamp) of the first frame
    with (run_dir / TRACKING_CSV).open('w', newline='') as f:
        out = csv.writer(f)
        out.writerow(TRACKING_COLUMNS)
        for frame in list_frames(Path(job['sequence']), job['mode']):
            stamp, image_path, depth_path = frame.stamp_s, frame.image, frame.depth
            image = read_image(image_path)
            if image is None:
                msg = f'{image_path} is not a readable image'
                raise SystemExit(msg)
            if first is None:
                first = (time.perf_counter(), stamp)
            elif realtime and (wait := first[0] + (stamp - first[1]) - time.perf_counter()) > 0:
                time.sleep(wait)
            t0 = time.perf_counter()
            if depth_path is not None:
                depth_png = read_image(depth_path)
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
            map_id = maps.feed(_more(log))
            initialised |= is_tracked(state, points)
            if state == 'OK' and result.pose_wc is not None:
                poses.append((map_id, stamp, np.asarray(result.pose_wc, np.float64)))
            out.writerow([f'{stamp:.6f}', state, points, f'{ms:.2f}', _cell(map_id)])
            f.flush()  # the parent's progress bar reads the rows as they come
            rows += 1
    fed_s = time.perf_counter() - first[0] if first is not None else None
    slam.shutdown()
    status: dict[str, Any] = {
        'frames': rows,
        'load_s': load_s,
        'fed_s': fed_s,
        'initialised': initialised,
        'pace': 'realtime' if realtime else 'none',
        # The pool OpenCV started with (OPENCV_FOR_THREADS_NUM; run-slam --jobs sets it).
        'opencv_threads': cv2.getNumThreads(),
    }
    if not initialised:
        # Saving without a single keyframe segfaults ORB-SLAM3: say so instead.
        (run_dir / CHILD_JSON).write_text(json.dumps(status))
        return NEVER_INITIALISED
    if state == 'NOT_INITIALIZED' and job['mode'] == 'rgbd':
        # The active map is empty: ORB-SLAM3's savers would segfault (module docstring).
        status['fallback'] = _write_tracking_poses(run_dir / CAMERA_TRAJECTORY, poses)
        (run_dir / CHILD_JSON).write_text(json.dumps(status))
        return 0
    slam.save_keyframe_trajectory_tum(str(run_dir / KEYFRAME_TRAJECTORY))
    if job['mode'] == 'rgbd':
        # ORB-SLAM3 refuses SaveTrajectoryTUM for monocular runs; keyframes only there.
        slam.save_trajectory_tum(str(run_dir / CAMERA_TRAJECTORY))
    (run_dir / CHILD_JSON).write_text(json.dumps(status))
    return 0


def _open_log(path: Path) -> BinaryIO | None:
    """This process's own log (its stdout), to read ORB-SLAM3's map lines back from."""
    try:
        return path.open('rb')
    except OSError:
        return None  # no map ids then; tracking.csv's map column stays empty


def _more(log: BinaryIO | None) -> str:
    return '' if log is None else log.read().decode('utf-8', 'replace')


def _cell(map_id: int | None) -> str:
    return '' if map_id is None else str(map_id)


def _write_tracking_poses(path: Path, poses: list[tuple[int | None, float, Any]]) -> str:
    counts: dict[int, int] = {}
    for m, _, _ in poses:
        counts[m or 0] = counts.get(m or 0, 0) + 1
    best = max(counts, key=lambda m: (counts[m], -m))
    kept = [(t, p) for m, t, p in poses if (m or 0) == best]
    path.write_text(trajectory_text([t for t, _ in kept], [p for _, p in kept], header=False))
    return (
        f'tracking was lost and the map ORB-SLAM3 started after it never initialised, so '
        f'ORB-SLAM3 could not save its trajectory; {path.name} holds the poses it returned '
        f'while tracking (map id {best}, the longest of {len(counts)}, {len(kept)} frames), '
        'not its final, optimised trajectory'
    )


if __name__ == '__main__':
    sys.exit(main(sys.argv[1]))
