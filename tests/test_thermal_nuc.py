"""NUC / FFC detection: frozen frames found and counted, offset jumps measured, no false alarms."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from bagread import image, read_bag

from thermbench.errors import InputError
from thermbench.sim import SimOptions, simulate
from thermbench.sim.sensors import ThermalModel, ThermalSensor
from thermbench.thermal import NucDetector, NucEvent, median_difference

RATE_HZ = 30.0


def _stream(
    model: ThermalModel, duration_s: float, *, seed: int = 5, size: tuple[int, int] = (64, 48)
) -> tuple[ThermalSensor, list[tuple[float, np.ndarray]]]:
    """Frames of a ThermalSensor looking at a textured wall the camera pans across."""
    width, height = size
    rng = np.random.default_rng(seed)
    wall = cv2.GaussianBlur(rng.standard_normal((height, 4 * width)).astype(np.float32), (0, 0), 3)
    wall = 21.0 + 2.0 * wall / wall.std()  # ~100 counts, like the real Boson room
    sensor = ThermalSensor(width, height, model, rng, duration_s)
    frames = []
    for i, t in enumerate(np.arange(0.05, duration_s, 1 / RATE_HZ)):
        x = i % (3 * width)  # one pixel per frame
        frames.append((float(t), sensor.capture(float(t), wall[:, x : x + width].copy())))
    return sensor, frames


def _run(frames: list[tuple[float, np.ndarray]], **options: float) -> NucDetector:
    nuc = NucDetector(**options)  # type: ignore[arg-type]
    for stamp, frame in frames:
        nuc.update(frame, stamp)
    nuc.finish()
    return nuc


def _repeats(frames: list[tuple[float, np.ndarray]]) -> list[int]:
    return [i for i in range(1, len(frames)) if np.array_equal(frames[i][1], frames[i - 1][1])]


@pytest.fixture(scope='module')
def sim_bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[Path, list[float]]]:
    """3 s of bright_line and dark_circle at 160x128, each with the simulator's FFC."""
    root = tmp_path_factory.mktemp('nuc')
    out = {}
    for name, seed in (('bright_line', 2), ('dark_circle', 4)):
        bag = root / f'{name}.mcap'
        options = SimOptions(
            name, duration_s=3.0, thermal_size=(160, 128), color_size=(64, 48), seed=seed
        )
        summary = simulate(bag, options, fmt='mcap')
        out[name] = (bag, summary.ffc_s)
    return out


def _bag_frames(bag: Path) -> list[tuple[float, np.ndarray]]:
    return [
        (msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9, image(msg))
        for _, msg in read_bag(bag).messages['/thermal/image_raw']
    ]


@pytest.mark.parametrize('scenario', ['bright_line', 'dark_circle'])
def test_the_ffc_in_a_simulated_bag_is_one_event_with_its_frozen_frames_and_jump(
    sim_bags: dict[str, tuple[Path, list[float]]], scenario: str
) -> None:
    bag, ffc_s = sim_bags[scenario]
    frames = _bag_frames(bag)
    assert len(ffc_s) == 1  # the first FFC comes at 0.45 * duration
    t0 = frames[0][0] - frames[0][0] % 1.0  # the recording's start (a whole second)
    nuc = NucDetector()
    statuses = [nuc.update(frame, stamp) for stamp, frame in frames]
    assert nuc.finish() is None
    assert len(nuc.events) == 1
    event = nuc.events[0]
    repeats = _repeats(frames)
    assert event.frozen_frames == len(repeats)
    assert event.frozen_frames == pytest.approx(0.3 * RATE_HZ, abs=2)  # the 0.3 s freeze
    assert [i for i, s in enumerate(statuses) if s.frozen] == repeats
    assert event.start_s - t0 == pytest.approx(ffc_s[0], abs=1.5 / RATE_HZ)
    assert event.end_s - event.start_s == pytest.approx(0.3, abs=2 / RATE_HZ)
    # The event is reported on the first live frame after the freeze, and only there.
    resumed = [i for i, s in enumerate(statuses) if s.reset]
    assert resumed == [repeats[-1] + 1]
    assert statuses[resumed[0]].event == event
    assert event.jump_counts is not None
    assert event.noise_counts is not None
    assert abs(event.jump_counts) > 5 * event.noise_counts


def test_a_stream_without_ffc_has_no_event_and_no_frozen_frame() -> None:
    # SimOptions cannot switch FFC off (the first comes at 0.45 * duration); the sensor can.
    sensor, frames = _stream(ThermalModel(ffc_first_s=1000.0, ffc_interval_s=1000.0), 4.0)
    assert sensor.ffc_times_s == []
    nuc = NucDetector()
    assert not any(nuc.update(frame, stamp).frozen for stamp, frame in frames)
    assert nuc.finish() is None
    assert nuc.events == []


def test_several_ffcs_are_each_found_at_their_time() -> None:
    sensor, frames = _stream(ThermalModel(ffc_interval_s=2.0, ffc_first_s=1.5), 7.0)
    events = _run(frames).events
    assert len(events) == len(sensor.ffc_times_s) == 3
    for event, t in zip(events, sensor.ffc_times_s, strict=True):
        assert event.start_s == pytest.approx(t, abs=1.5 / RATE_HZ)
        assert 7 <= event.frozen_frames <= 10


def test_the_jump_is_the_level_change_the_ffc_made() -> None:
    # The camera warms fast (a cold start), so a lot of drift has built up by the FFC.
    model = ThermalModel(ffc_first_s=3.0, ffc_interval_s=100.0, warmup_k=30.0, warmup_tau_s=20.0)
    _, frames = _stream(model, 4.0)
    nuc = _run(frames)
    (event,) = nuc.events
    repeats = _repeats(frames)
    before = frames[repeats[0] - 1][1].astype(float)
    after = frames[repeats[-1] + 1][1].astype(float)
    # The scene moved by ~10 px meanwhile; the level change is what the median keeps.
    assert event.jump_counts is not None
    assert event.jump_counts < -20  # the drift removed
    assert event.jump_counts == pytest.approx(np.median(after - before), abs=1.0)
    assert event.jump_sigma is not None
    assert event.jump_sigma > 10


def test_a_hot_object_entering_is_no_jump_but_a_true_level_jump_is_when_asked() -> None:
    _, frames = _stream(ThermalModel(ffc_first_s=1000.0, ffc_interval_s=1000.0), 3.0)
    hot = []
    for i, (stamp, frame) in enumerate(frames):
        seen = frame.copy()
        if i >= 45:  # a hot object covering a tenth of the view from 1.5 s on
            seen[:, :7] += 2000
        hot.append((stamp, seen))
    assert _run(hot, jump_sigma=8).events == []
    shifted = [(s, f + np.uint16(60) if i >= 45 else f) for i, (s, f) in enumerate(frames)]
    assert _run(shifted).events == []  # jump detection without a freeze is opt-in
    events = _run(shifted, jump_sigma=8).events
    assert len(events) == 1
    assert events[0].frozen_frames == 0
    assert events[0].start_s == frames[45][0]
    assert events[0].jump_counts == pytest.approx(60, abs=3)


def test_a_single_repeated_frame_is_frozen_but_no_ffc() -> None:
    _, frames = _stream(ThermalModel(ffc_first_s=1000.0, ffc_interval_s=1000.0), 1.0)
    frames.insert(11, (frames[10][0] + 0.5 / RATE_HZ, frames[10][1].copy()))
    nuc = NucDetector()
    frozen = [i for i, (stamp, frame) in enumerate(frames) if nuc.update(frame, stamp).frozen]
    assert frozen == [11]
    assert nuc.events == []


def test_a_nearly_identical_frame_counts_as_frozen_within_the_tolerance() -> None:
    _, frames = _stream(ThermalModel(ffc_first_s=1000.0, ffc_interval_s=1000.0), 0.5)
    nuc = NucDetector()
    for stamp, frame in frames[:5]:
        nuc.update(frame, stamp)
    almost = frames[4][1].copy()
    almost[0, :100] += 1  # a few pixels off by one count: mean |diff| << 0.1
    assert nuc.update(almost, frames[5][0]).frozen
    assert not nuc.update(frames[6][1], frames[6][0]).frozen


def test_a_stream_ending_frozen_closes_with_an_event_without_jump() -> None:
    sensor, frames = _stream(ThermalModel(ffc_first_s=1.0, ffc_interval_s=100.0), 1.2)
    nuc = NucDetector()
    for stamp, frame in frames:
        nuc.update(frame, stamp)
    event = nuc.finish()
    assert event is not None
    assert event.jump_counts is None
    assert event.jump_sigma is None
    assert event.start_s == pytest.approx(sensor.ffc_times_s[0], abs=1.5 / RATE_HZ)
    assert nuc.events == [event]
    assert nuc.finish() is None


def test_reset_forgets_the_previous_stream() -> None:
    _, frames = _stream(ThermalModel(ffc_first_s=1.0, ffc_interval_s=100.0), 2.0)
    nuc = _run(frames)
    assert len(nuc.events) == 1
    nuc.reset()
    assert nuc.events == []
    assert nuc.noise_counts() is None
    # A frame equal to the last one of the old stream is the first of a new one, not frozen.
    assert not nuc.update(frames[-1][1], 0.0).frozen


def test_events_are_plain_data_for_thermbench_json() -> None:
    event = NucEvent(start_s=1.5, end_s=1.8, frozen_frames=9, jump_counts=-12.5, noise_counts=0.5)
    assert event.to_dict() == {
        'start_s': 1.5,
        'end_s': 1.8,
        'frozen_frames': 9,
        'jump_counts': -12.5,
        'noise_counts': 0.5,
    }
    assert event.jump_sigma == 25.0


def test_median_difference_resolves_a_fraction_of_a_count() -> None:
    rng = np.random.default_rng(0)
    a = rng.normal(21000, 100, (128, 160)).round().astype(np.uint16)
    assert median_difference(a, a - np.uint16(7)) == pytest.approx(7.0, abs=1e-9)
    noisy = (a + rng.normal(0.3, 2.6, a.shape)).round().astype(np.uint16)
    assert median_difference(noisy, a) == pytest.approx(0.3, abs=0.05)
    assert median_difference(a, noisy) == pytest.approx(-0.3, abs=0.05)


def test_frames_that_are_not_2d_integer_images_are_refused() -> None:
    nuc = NucDetector()
    with pytest.raises(InputError, match='float32'):
        nuc.update(np.zeros((4, 4), np.float32), 0.0)
    with pytest.raises(InputError, match='2-D'):
        nuc.update(np.zeros((4, 4, 3), np.uint16), 0.0)
    with pytest.raises(InputError, match='noise window'):
        NucDetector(noise_window=2)
