"""The ray caster: windowed intersection equals a brute-force cast over every pixel."""

from __future__ import annotations

import numpy as np
import pytest

from thermbench.geometry import Intrinsics, look_at
from thermbench.sim.record import SimOptions, build_scenario, camera_pose
from thermbench.sim.scene import Material, Scene, cast
from thermbench.sim.sensors import DepthSensor, albedo_rgb, apparent_temperature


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


# -- outdoors: street_walk -------------------------------------------------------------------


@pytest.fixture(scope='module')
def street() -> tuple[object, list[np.ndarray]]:
    sc, _ = build_scenario(SimOptions('street_walk', thermal_size=(96, 80), seed=0))
    return sc, [camera_pose(sc, t) for t in (0.0, 4.0, 8.0, 12.0)]


def test_street_cast_equals_brute_force_and_misses_are_the_sky(street: tuple) -> None:
    sc, poses = street
    for pose in poses[::2]:
        fast = cast(sc.scene, pose, sc.rig.thermal).depth_m
        ref = _brute_force(sc.scene, pose, sc.rig.thermal)
        np.testing.assert_array_equal(np.isfinite(fast), np.isfinite(ref))
        ok = np.isfinite(fast)
        np.testing.assert_allclose(fast[ok], ref[ok], rtol=1e-4)


def test_street_reaches_30_to_50_m_ahead_and_shows_a_sky_at_infinity(street: tuple) -> None:
    sc, poses = street
    sky_seen = 0
    for pose in poses:
        hits = cast(sc.scene, pose, sc.rig.thermal)
        far = hits.depth_m[np.isfinite(hits.depth_m)]
        assert 30.0 <= far.max() <= 80.0  # the end of the street, not the horizon
        sky = hits.material < 0
        sky_seen += int(sky.any())
        assert not np.isfinite(hits.depth_m[sky]).any()
        # The sky is above the horizon: every miss looks up.
        rays = (pose[:3, :3] @ sc.rig.thermal.pixel_rays()[sky].T).T
        assert np.all(rays[:, 2] > 0)
    assert sky_seen >= 3


def test_street_has_a_ground_plane_under_the_rig(street: tuple) -> None:
    sc, poses = street
    for pose in poses:
        hits = cast(sc.scene, pose, sc.rig.thermal)
        bottom = hits.point[-5:][hits.axis[-5:] == 2]
        assert len(bottom) > 0.6 * 5 * hits.point.shape[1]  # the lowest rows: mostly ground
        assert np.all(bottom[:, 2] <= 0.13)  # road, sidewalk (12 cm curb) or patches on them
        assert pose[2, 3] > 1.3  # a handheld rig at chest height


def test_street_sky_is_the_coldest_thing_and_sunlit_surfaces_are_warm(street: tuple) -> None:
    sc, poses = street
    hits = cast(sc.scene, poses[0], sc.rig.thermal)
    temp = apparent_temperature(sc.scene, hits)
    sky = hits.material < 0
    assert sc.scene.sky_c is not None and sc.scene.sky_c < -10
    np.testing.assert_allclose(temp[sky], sc.scene.sky_c)
    assert temp[~sky].min() > sc.scene.sky_c + 15  # colder than anything on the ground
    assert np.percentile(temp[~sky], 95) > 30  # sun-warmed asphalt, roofs, facades


def test_street_depth_sensor_returns_nothing_for_the_sky_and_far_street(street: tuple) -> None:
    sc, poses = street
    rng = np.random.default_rng(0)
    for pose in poses:
        hits = cast(sc.scene, pose, sc.rig.color)
        mm = DepthSensor(rng, fx=sc.rig.color.fx, max_range_m=sc.depth_range_m).capture(
            sc.scene, hits
        )
        assert np.all(mm[hits.material < 0] == 0)
        assert np.all(mm[hits.depth_m > sc.depth_range_m] == 0)
        assert (mm > 0).mean() > 0.2  # the near facade, paving and cars have depth
        assert (hits.depth_m > 2 * sc.depth_range_m).any()  # and much of the view has none


def test_the_sky_fields_default_to_what_indoor_scenes_saw() -> None:
    scene = Scene(reflected_c=7.0)
    scene.material(Material('m'))
    cam = Intrinsics(8, 6, 5.0, 5.0, 3.5, 2.5)
    hits = cast(scene, look_at((0, 0, 0), (0, 1, 0)), cam)  # nothing to hit
    assert np.all(apparent_temperature(scene, hits) == np.float32(7.0))
    assert np.all(albedo_rgb(scene, hits) == 0)
    scene.sky_c, scene.sky_rgb = -20.0, (0.5, 0.6, 0.9)
    assert np.all(apparent_temperature(scene, hits) == np.float32(-20.0))
    np.testing.assert_allclose(albedo_rgb(scene, hits), np.broadcast_to((0.5, 0.6, 0.9), (6, 8, 3)))
