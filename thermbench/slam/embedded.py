"""The embedded ORB-SLAM3: the ``pyorbslam3`` wheel (the ``orbslam3`` extra), in a child.

ORB-SLAM3 ends its process on bad input (``exit(-1)``, segfaults), so it runs in a child
Python process (``thermbench.slam._child``) whose stdout and stderr - ORB-SLAM3's own C++
output included, which bypasses ``sys.stdout`` - go to ``orbslam3.log`` at the file
descriptor level. A dead child is a clean error here, with the tail of that log.
"""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
import time

from thermbench.errors import InputError, ThermbenchError
from thermbench.slam.backend import (
    CAMERA_TRAJECTORY,
    KEYFRAME_TRAJECTORY,
    LOG,
    TRACKING_CSV,
    SlamJob,
    SlamResult,
)
from thermbench.slam.process import Children, describe_exit, has_poses, log_tail

INSTALL_HINT = "pip install 'thermbench[orbslam3]'"


def _available() -> bool:
    try:
        return importlib.util.find_spec('pyorbslam3') is not None
    except (ValueError, ImportError):  # blocked or half-installed
        return False


class EmbeddedBackend:
    """ORB-SLAM3 from the pyorbslam3 wheel, run in a child process."""

    name = 'embedded'

    def __init__(self) -> None:
        if not _available():
            msg = f'--backend embedded needs the orbslam3 extra: {INSTALL_HINT}'
            raise InputError(msg)

    def run(self, job: SlamJob) -> SlamResult:
        """Run ORB-SLAM3 on ``job`` in a child process."""
        spec = job.run_dir / 'job.json'
        spec.write_text(
            json.dumps(
                {
                    'sequence': str(job.sequence.resolve()),
                    'settings': str(job.settings.resolve()),
                    'vocabulary': str(job.vocabulary.resolve()),
                    'run_dir': str(job.run_dir.resolve()),
                    'mode': job.mode,
                },
                indent=2,
            )
        )
        log = job.run_dir / LOG
        children = job.children or Children()
        start = time.perf_counter()
        with log.open('wb') as out:
            child = children.spawn(
                [sys.executable, '-m', 'thermbench.slam._child', str(spec)],
                out=out,
                env={**os.environ, 'PYTHONUNBUFFERED': '1'},
            )
            try:
                code = children.wait(child, job.timeout_s)
            except subprocess.TimeoutExpired:
                msg = (
                    f'ORB-SLAM3 did not finish within {job.timeout_s:g} s on {job.sequence}; '
                    f'raise --timeout. Log ({log}): {log_tail(log)}'
                )
                raise ThermbenchError(msg) from None
        wall = time.perf_counter() - start
        trajectory = job.run_dir / CAMERA_TRAJECTORY
        keyframes = job.run_dir / KEYFRAME_TRAJECTORY
        tracking = job.run_dir / TRACKING_CSV
        have = [p if has_poses(p) else None for p in (trajectory, keyframes)]
        result = SlamResult(
            trajectory=have[0],
            keyframes=have[1],
            log=log,
            returncode=code,
            wall_s=wall,
            tracking=tracking if tracking.is_file() else None,
        )
        child_status = job.run_dir / 'child.json'
        if code == 0 and child_status.is_file():
            fallback = json.loads(child_status.read_text()).get('fallback')
            if fallback:
                result.warnings.append(str(fallback))
        if code == 3:
            msg = (
                f'ORB-SLAM3 never initialised on {job.sequence}: no frame was tracked with '
                f'map points (per-frame states in {tracking}); the images may be too '
                'dark or flat, try another --refine, or check depth'
            )
            raise ThermbenchError(msg)
        if job.mode == 'mono' and result.trajectory is None and result.keyframes is not None:
            result.trajectory = result.keyframes
            result.warnings.append('monocular: ORB-SLAM3 saves keyframe poses only')
        if code != 0:
            how = describe_exit(code)
            if result.trajectory is None:
                msg = (
                    f'ORB-SLAM3 stopped ({how}) before writing a trajectory on '
                    f'{job.sequence}. Log ({log}): {log_tail(log)}'
                )
                raise ThermbenchError(msg)
            result.warnings.append(f'ORB-SLAM3 ended with {how} after saving its trajectory')
        elif result.trajectory is None:
            msg = f'ORB-SLAM3 finished but wrote no trajectory on {job.sequence}; see {log}'
            raise ThermbenchError(msg)
        return result
