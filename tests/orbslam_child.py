"""Running the real ORB-SLAM3 (the pyorbslam3 wheel) in a child process, for the tests.

A bad settings file or vocabulary makes ORB-SLAM3 ``exit(-1)`` or segfault, which would
take pytest down with it; in a child process it is an exit code to assert on.
"""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest

from thermbench.geometry import Intrinsics
from thermbench.sim.record import SimOptions, build_scenario, camera_pose
from thermbench.sim.scene import cast
from thermbench.sim.sensors import ThermalModel, ThermalSensor, apparent_temperature

needs_orbslam3 = pytest.mark.skipif(
    importlib.util.find_spec('pyorbslam3') is None, reason='pyorbslam3 is not installed'
)

CHILD = r"""
import json, sys, time
import numpy as np
import pyorbslam3

vocab, settings, frames, out = sys.argv[1:5]
data = np.load(frames)
start = time.perf_counter()
slam = pyorbslam3.Slam(vocab, settings, pyorbslam3.Sensor.RGBD, use_viewer=False)
load_s = time.perf_counter() - start
states = []
for stamp, image, depth in zip(data['stamps'], data['images'], data['depths']):
    result = slam.track_rgbd(image, depth, float(stamp))
    states.append([result.state.name, int(result.num_tracked_points)])
slam.shutdown()
with open(out, 'w') as f:
    json.dump({'load_s': load_s, 'states': states}, f)
"""


@dataclass
class Frames:
    """Refined 8-bit thermal frames with depth in the thermal camera, and that camera."""

    camera: Intrinsics
    stamps: list[float] = field(default_factory=list)
    images: list[np.ndarray] = field(default_factory=list)
    depths_m: list[np.ndarray] = field(default_factory=list)


def thermal_frames(
    size: tuple[int, int] = (320, 256), n: int = 2, *, t0: float = 0.5, dt: float = 1 / 30
) -> Frames:
    """Simulated ``bright_line`` thermal frames, stretched to 8 bit, with exact depth."""
    sc, _ = build_scenario(SimOptions('bright_line', thermal_size=size, seed=0))
    sensor = ThermalSensor(size[0], size[1], ThermalModel(), np.random.default_rng(1), 60.0)
    frames = Frames(sc.rig.thermal)
    clahe = cv2.createCLAHE(clipLimit=2.0, tileGridSize=(8, 8))
    for i in range(n):
        t = t0 + i * dt
        hits = cast(sc.scene, camera_pose(sc, t), sc.rig.thermal)
        raw = sensor.capture(t, apparent_temperature(sc.scene, hits)).astype(np.float32)
        # A percentile stretch and CLAHE: raw thermal gives ORB nothing to find.
        lo, hi = np.percentile(raw, [1, 99])
        image = np.clip((raw - lo) / max(hi - lo, 1.0) * 255, 0, 255).astype(np.uint8)
        frames.stamps.append(t)
        frames.images.append(clahe.apply(image))
        depth = np.where(np.isfinite(hits.depth_m), hits.depth_m, 0.0).astype(np.float32)
        frames.depths_m.append(depth)
    return frames


@dataclass
class ChildResult:
    """How the child ended, what it printed, and what it reported."""

    returncode: int
    output: str
    report: dict[str, Any] | None


def run_orbslam3(
    vocab: Path, settings: Path, frames: Frames, work: Path, *, depth_factor: float = 5000.0
) -> ChildResult:
    """Start ORB-SLAM3 (RGB-D, no viewer) in a child, track ``frames``, shut down."""
    work.mkdir(parents=True, exist_ok=True)
    data = work / 'frames.npz'
    np.savez(
        data,
        stamps=np.asarray(frames.stamps),
        images=np.stack(frames.images),
        depths=np.stack(frames.depths_m) * np.float32(depth_factor),
    )
    out = work / 'report.json'
    out.unlink(missing_ok=True)
    proc = subprocess.run(
        [sys.executable, '-c', CHILD, str(vocab), str(settings), str(data), str(out)],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
        cwd=work,
    )
    report = json.loads(out.read_text()) if out.exists() else None
    return ChildResult(proc.returncode, proc.stdout + proc.stderr, report)
