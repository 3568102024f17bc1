"""The thermal sensor model shows the effects that make real RAW16 hard, each pinned here."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from bagread import image, read_bag

from thermbench.sim import SimOptions, simulate
from thermbench.sim.record import build_scenario, camera_pose
from thermbench.sim.scene import cast
from thermbench.sim.sensors import ThermalModel, ThermalSensor, apparent_temperature


def _sensor(duration_s: float = 120.0, **model: float) -> ThermalSensor:
    return ThermalSensor(64, 48, ThermalModel(**model), np.random.default_rng(5), duration_s)


def _uniform(temp_c: float = 21.0) -> np.ndarray:
    return np.full((48, 64), temp_c, dtype=np.float32)


def test_raw_level_drifts_as_the_camera_warms_between_ffcs() -> None:
    sensor = _sensor(ffc_interval_s=1000.0)
    means = [sensor.capture(t, _uniform()).mean() for t in np.arange(0.0, 40.0, 1 / 30)]
    early, late = np.mean(means[:30]), np.mean(means[-30:])
    assert late - early > 50  # tens of counts over 40 s, against 2.6 counts of noise


def test_ffc_freezes_the_stream_then_removes_the_drift_in_one_jump() -> None:
    sensor = _sensor(ffc_interval_s=20.0, ffc_first_s=20.0)
    times = np.arange(0.0, 21.0, 1 / 30)
    frames = [sensor.capture(float(t), _uniform()) for t in times]
    frozen = [i for i in range(1, len(frames)) if np.array_equal(frames[i], frames[i - 1])]
    assert len(frozen) == pytest.approx(0.3 * 30, abs=1.5)  # the shutter closes ~0.3 s
    assert all(20.0 <= times[i] < 20.35 for i in frozen)
    before = frames[frozen[0] - 1].astype(float).mean()
    after = frames[frozen[-1] + 1].astype(float).mean()
    drift = before - frames[0].astype(float).mean()
    assert drift > 20
    assert after - before == pytest.approx(-drift, abs=20)  # back near the level after FFC


def test_ffc_interval_is_configurable_and_the_first_comes_early() -> None:
    assert _sensor(duration_s=10.0).ffc_times_s == [pytest.approx(4.5)]
    assert _sensor(duration_s=300.0).ffc_times_s == [60.0, 120.0, 180.0, 240.0]
    assert _sensor(duration_s=7.0, ffc_interval_s=2.0).ffc_times_s == [2.0, 4.0, 6.0]


def test_noise_and_fixed_pattern_are_of_boson_size(boson_dir: Path) -> None:
    real = np.stack(
        [cv2.imread(str(boson_dir / f'raw16_{i}.tiff'), cv2.IMREAD_UNCHANGED) for i in range(10)]
    ).astype(float)
    real_noise = np.std(np.diff(real, axis=0), axis=0).mean() / np.sqrt(2)
    sensor = ThermalSensor(320, 256, ThermalModel(), np.random.default_rng(1), 100.0)
    sim = np.stack(
        [
            sensor.capture(t, np.full((256, 320), 21.0, np.float32))
            for t in np.arange(0, 10 / 30, 1 / 30)
        ]
    ).astype(float)
    sim_noise = np.std(np.diff(sim, axis=0), axis=0).mean() / np.sqrt(2)
    assert sim_noise == pytest.approx(real_noise, rel=0.4)
    col = sim.mean(axis=(0, 1))
    stripes = np.std(col - cv2.GaussianBlur(col[None], (0, 0), 5)[0])
    assert 1.5 < stripes < 6  # real Boson 320: ~3 counts
    assert abs(sim.mean() - real.mean()) < 1500


@pytest.fixture(scope='module')
def corridor_frame() -> tuple[np.ndarray, np.ndarray, list[str]]:
    """A raw frame of the UAV corridor and the material name under each pixel."""
    scenario, _ = build_scenario(SimOptions('uav_corridor', thermal_size=(320, 256), seed=0))
    cam = scenario.rig.thermal
    best = None
    # Find a view with both foil and a hot object in it.
    for t in np.arange(0.0, 18.0, 0.5):
        hits = cast(scenario.scene, camera_pose(scenario, float(t)), cam)
        names = [m.name for m in scenario.scene.materials]
        present = {names[i] for i in np.unique(hits.material) if i >= 0}
        if {'foil', 'wall'} <= present and present & {'radiator', 'pipe', 'cabinet'}:
            best = hits
            break
    assert best is not None
    sensor = ThermalSensor(cam.width, cam.height, ThermalModel(), np.random.default_rng(0), 30.0)
    raw = sensor.capture(1.0, apparent_temperature(scenario.scene, best)).astype(float)
    return raw, best.material, [m.name for m in scenario.scene.materials]


def _median_counts(frame: tuple[np.ndarray, np.ndarray, list[str]], names: set[str]) -> float:
    raw, material, all_names = frame
    ids = [i for i, n in enumerate(all_names) if n in names]
    mask = np.isin(material, ids)
    mask = cv2.erode(mask.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    assert mask.sum() > 20
    return float(np.median(raw[mask]))


def test_foil_reads_colder_than_the_wall_behind_it(
    corridor_frame: tuple[np.ndarray, np.ndarray, list[str]],
) -> None:
    wall = _median_counts(corridor_frame, {'wall'})
    foil = _median_counts(corridor_frame, {'foil'})
    assert foil < wall - 200  # several kelvin colder at 50 counts/K


def test_hot_objects_read_hotter_than_the_wall(
    corridor_frame: tuple[np.ndarray, np.ndarray, list[str]],
) -> None:
    wall = _median_counts(corridor_frame, {'wall'})
    hot = _median_counts(corridor_frame, {'radiator', 'pipe', 'cabinet'})
    assert hot > wall + 400


def _orb_matches(frames: list[np.ndarray]) -> float:
    orb = cv2.ORB_create(nfeatures=1000, fastThreshold=10)
    matcher = cv2.BFMatcher(cv2.NORM_HAMMING, crossCheck=True)
    counts = []
    prev = None
    for img in frames:
        _, desc = orb.detectAndCompute(img, None)
        if prev is not None and desc is not None:
            counts.append(len([m for m in matcher.match(prev, desc) if m.distance < 40]))
        prev = desc
    return float(np.mean(counts))


def test_minmax_to_8_bit_gives_worse_orb_features_than_a_good_refinement(
    tmp_path: Path,
) -> None:
    bag = tmp_path / 'dark.mcap'
    simulate(
        bag,
        SimOptions(
            'dark_circle', duration_s=1.5, thermal_size=(320, 256), color_size=(64, 48), seed=1
        ),
        fmt='mcap',
    )
    raws = [
        image(m).astype(np.float32) for _, m in read_bag(bag).messages['/thermal/image_raw'][::3]
    ]
    minmax = [cv2.normalize(r, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8) for r in raws]
    clahe = cv2.createCLAHE(clipLimit=3.0, tileGridSize=(8, 8))
    good = []
    for r in raws:
        lo, hi = np.percentile(r, [1, 99])
        good.append(clahe.apply(np.clip((r - lo) / (hi - lo) * 255, 0, 255).astype(np.uint8)))
    assert _orb_matches(good) > 1.5 * _orb_matches(minmax)
