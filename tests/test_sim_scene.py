"""The ray caster: windowed intersection equals a brute-force cast over every pixel."""

from __future__ import annotations

import numpy as np
import pytest

from thermbench.geometry import Intrinsics, look_at
from thermbench.sim.record import SimOptions, build_scenario, camera_pose
from thermbench.sim.scene import Material, Scene, cast


def _brute_force(scene: Scene, t_world_cam: np.ndarray, camera: Intrinsics) -> np.ndarray:
    rays = camera.pixel_rays() @ t_world_cam[:3, :3].T
    origin = t_world_cam[:3, 3]
    best = np.full(rays.shape[:2], np.inf)
    with np.errstate(divide='ignore', invalid='ignore'):
        for q in scene.quads:
            b, c = [k for k in range(3) if k != q.axis]
            t = (q.offset - origin[q.axis]) / rays[..., q.axis]
            pb, pc = origin[b] + t * rays[..., b], origin[c] + t * rays[..., c]
            hit = (
                (t > 1e-3)
                & (t < best)
                & (pb >= q.lo[0])
                & (pb <= q.hi[0])
                & (pc >= q.lo[1])
                & (pc <= q.hi[1])
            )
            best[hit] = t[hit]
    return best


@pytest.mark.parametrize('scenario', ['bright_line', 'dark_circle', 'uav_corridor'])
def test_windowed_cast_equals_brute_force(scenario: str) -> None:
    sc, _ = build_scenario(SimOptions(scenario, thermal_size=(96, 80), seed=2))
    for t in (0.0, 3.3, 8.1):
        pose = camera_pose(sc, t)
        fast = cast(sc.scene, pose, sc.rig.thermal).depth_m
        ref = _brute_force(sc.scene, pose, sc.rig.thermal)
        assert np.isfinite(fast).mean() > 0.99  # indoors: every ray hits something
        np.testing.assert_allclose(fast, ref, rtol=1e-4)


def test_a_box_seen_head_on_has_the_depth_of_its_face() -> None:
    scene = Scene()
    mat = scene.material(Material('m'))
    scene.add_box((-1.0, 2.0, -1.0), (1.0, 3.0, 1.0), mat)
    cam = Intrinsics(40, 30, 30.0, 30.0, 19.5, 14.5)
    hits = cast(scene, look_at((0, 0, 0), (0, 1, 0)), cam)
    assert hits.depth_m[15, 20] == pytest.approx(2.0, abs=1e-5)
    assert hits.material[15, 20] == mat
    assert hits.point[15, 20, 1] == pytest.approx(2.0, abs=1e-5)
