"""Record a simulated scenario as a bag: the stream schedule, the render loop, the writer.

Stamps behave like real drivers': every stream starts at its own time, frame periods jitter,
a few frames are lost in transport, and each message is received (bag time) a few
milliseconds after its header stamp. The header stamp of every image is the exact instant
it was rendered, so the mocap poses are exact ground truth for it.

Frames are rendered one at a time in bag-time order, so memory stays flat however long
the recording. The same seed gives the same bytes.
"""

from __future__ import annotations

import logging
from collections import deque
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Generic, Self, TypeVar

import numpy as np

from thermbench.errors import InputError
from thermbench.io.bagformat import BagFormat
from thermbench.io.bagwrite import BagWriter, Transform
from thermbench.io.calibration import DISTORTION_LENGTHS
from thermbench.memory import keep_freed_memory
from thermbench.progress import progress
from thermbench.sim.scenarios import SCENARIOS, Scenario
from thermbench.sim.scene import Hits, cast
from thermbench.sim.sensors import (
    ColorSensor,
    DepthSensor,
    ThermalModel,
    ThermalSensor,
    apparent_temperature,
)

if TYPE_CHECKING:
    from thermbench.geometry import FloatArray

log = logging.getLogger(__name__)

_Frame = TypeVar('_Frame')

#: The recording's first instant (2023-11-14T22:13:20Z): fixed, so seeds alone set the bytes.
BASE_NS = 1_700_000_000_000_000_000

THERMAL_TOPIC = '/thermal/image_raw'
THERMAL_INFO_TOPIC = '/thermal/camera_info'
COLOR_TOPIC = '/camera/color/image_raw'
COLOR_INFO_TOPIC = '/camera/color/camera_info'
DEPTH_TOPIC = '/camera/aligned_depth_to_color/image_raw'
DEPTH_INFO_TOPIC = '/camera/aligned_depth_to_color/camera_info'
MOCAP_TOPIC = '/mocap/pose'
TF_STATIC_TOPIC = '/tf_static'

WORLD_FRAME = 'world'
BODY_FRAME = 'body'
THERMAL_FRAME = 'thermal_optical_frame'
COLOR_FRAME = 'camera_color_optical_frame'


@dataclass(frozen=True)
class SimOptions:
    """What to record.

    Attributes:
        scenario: One of ``SCENARIOS``.
        duration_s: Length of the recording; None takes the scenario's default.
        thermal_size: Thermal resolution (width, height).
        color_size: Colour and depth resolution; None picks the thermal width at 4:3.
        seed: Seeds layout, textures, motion jitter, noise and stamps.
        thermal_rate_hz: Thermal frame rate.
        rgbd_rate_hz: Colour and depth frame rate.
        mocap_rate_hz: Motion-capture rate.
        ffc_interval_s: Seconds between flat-field corrections.
        drop_fraction: Share of image frames lost in transport.
        depth_lens: Lens distortion of the colour and depth camera (the depth is aligned
            to colour: one lens), ``(model, coefficients)`` in ROS terms, e.g.
            ``('rational_polynomial', (k1, k2, p1, p2, k3, k4, k5, k6))`` like an Azure
            Kinect; both images are rendered through it and its camera_info carries it.
            None: an ideal pinhole.

    """

    scenario: str
    duration_s: float | None = None
    thermal_size: tuple[int, int] = (640, 512)
    color_size: tuple[int, int] | None = None
    seed: int = 0
    thermal_rate_hz: float = 30.0
    rgbd_rate_hz: float = 30.0
    mocap_rate_hz: float = 120.0
    ffc_interval_s: float = 60.0
    drop_fraction: float = 0.004
    depth_lens: tuple[str, tuple[float, ...]] | None = None


@dataclass
class SimSummary:
    """What a recording contains (for the CLI and for tests)."""

    path: Path
    scenario: str
    duration_s: float
    counts: dict[str, int] = field(default_factory=dict)
    dropped: dict[str, int] = field(default_factory=dict)
    ffc_s: list[float] = field(default_factory=list)


@dataclass(frozen=True, order=True)
class _Event:
    log_ns: int
    order: int
    stream: str
    stamp_ns: int
    index: int


def _frame_times(
    rng: np.random.Generator, start_s: float, rate_hz: float, duration_s: float
) -> FloatArray:
    """Capture instants of a free-running camera: a nominal period with small jitter."""
    n = int(np.floor((duration_s - start_s) * rate_hz))
    period = 1.0 / rate_hz
    times = start_s + period * np.arange(max(n, 0)) + rng.normal(0.0, 0.0004, max(n, 0))
    return np.maximum.accumulate(times)


def _drops(rng: np.random.Generator, n: int, fraction: float) -> set[int]:
    count = round(n * fraction)
    if n > 60 and fraction > 0:
        count = max(count, 1)
    return set(
        rng.choice(np.arange(5, max(n, 6)), size=min(count, max(n - 5, 0)), replace=False).tolist()
    )


def _render_calls(events: list[_Event]) -> tuple[dict[int, list[int]], dict[int, list[int]]]:
    """The frames each thermal and each RGB-D event renders, by position in ``events``.

    Sensors are stateful: frames lost in transport are still captured, only never
    published. A thermal event renders the frames since the last one and its own; an
    RGB-D event renders up to its own frame and publishes the latest one rendered.
    """
    thermal: dict[int, list[int]] = {}
    color: dict[int, list[int]] = {}
    next_thermal = next_color = 0
    for n, ev in enumerate(events):
        if ev.stream == 'thermal':
            thermal[n] = [*range(next_thermal, ev.index), ev.index]
            next_thermal = ev.index + 1
        elif ev.stream == 'rgbd':
            color[n] = list(range(next_color, ev.index + 1))
            next_color = max(next_color, ev.index + 1)
    return thermal, color


class _RenderAhead(Generic[_Frame]):
    """One stream's frames rendered on a worker thread, in call order, a few calls ahead.

    A sensor is stateful, so each stream renders its frames in exactly the order the
    recording asks for them, on a thread of its own; the thermal and the colour streams
    (separate sensors, separate random streams) overlap with each other and with the bag
    writer and the depth model (on the calling thread). numpy and OpenCV release the GIL
    in their array loops, which is what makes the overlap pay; the bytes are those of
    rendering one frame after the other.
    """

    def __init__(self, render: Callable[[int], _Frame], calls: list[int], ahead: int = 2) -> None:
        self._render = render
        self._calls = calls
        self._ahead = ahead
        self._next = 0
        self._pending: deque[Future[_Frame]] = deque()
        self._executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix='simulate')

    def __enter__(self) -> Self:
        self._submit()
        return self

    def __exit__(self, *exc: object) -> None:
        self._executor.shutdown(wait=True, cancel_futures=True)

    def _submit(self) -> None:
        while self._next < len(self._calls) and len(self._pending) < self._ahead:
            self._pending.append(self._executor.submit(self._render, self._calls[self._next]))
            self._next += 1

    def take(self) -> _Frame:
        """The next call's frame (waits for it; re-raises what rendering it raised)."""
        future = self._pending.popleft()
        self._submit()
        return future.result()


def build_scenario(options: SimOptions) -> tuple[Scenario, np.random.SeedSequence]:
    """The scenario for ``options`` and the seed sequence its random streams come from.

    Raises:
        InputError: Unknown scenario.

    """
    if options.scenario not in SCENARIOS:
        msg = f'unknown scenario {options.scenario!r}; choose one of {", ".join(SCENARIOS)}'
        raise InputError(msg)
    seeds = np.random.SeedSequence([options.seed, 0x7E4B])
    layout = np.random.default_rng(seeds.spawn(1)[0])
    width, height = options.thermal_size
    color = options.color_size or (width, width * 3 // 4)
    scenario = SCENARIOS[options.scenario](layout, (width, height), color)
    scenario.scene.seed = options.seed
    if options.depth_lens is not None:
        scenario = _with_depth_lens(scenario, *options.depth_lens)
    return scenario, seeds


def _with_depth_lens(scenario: Scenario, model: str, coeffs: tuple[float, ...]) -> Scenario:
    """``scenario`` with its colour/depth camera behind a lens of ``model``.

    Raises:
        InputError: An unknown model or the wrong number of coefficients.

    """
    n = DISTORTION_LENGTHS.get(model)
    if n is None or len(coeffs) != n:
        known = ', '.join(f'{m} ({k} coefficients)' for m, k in DISTORTION_LENGTHS.items())
        msg = f'depth_lens {model!r} with {len(coeffs)} coefficients: choose {known}'
        raise InputError(msg)
    lens = replace(
        scenario.rig.color, distortion_model=model, distortion=tuple(float(c) for c in coeffs)
    )
    return replace(scenario, rig=replace(scenario.rig, color=lens))


def _check_replaceable(out: Path, fmt: BagFormat) -> None:
    """Refuse ``--force`` onto a directory that is not a ROS2 bag.

    ``force`` removes ``out`` whole. A file under the bag's name is the user's explicit
    choice; a directory may be a folder of their recordings, so only a ROS2 bag directory
    (``metadata.yaml`` beside its storage files, no subfolders) is replaced.

    Raises:
        InputError: ``out`` is a directory and not such a bag, or ``fmt`` is a one-file
            format and ``out`` a directory.

    """
    if out.is_symlink() or not out.is_dir():
        return  # nothing there, a file, or a link (removing a link keeps what it points to)
    is_bag = (
        fmt == 'ros2'
        and (out / 'metadata.yaml').is_file()
        and not any(p.is_dir() for p in out.iterdir())
    )
    if not is_bag:
        msg = (
            f'OUT {out} is a directory that is not a ROS2 bag; --force replaces a bag, never '
            'a folder (it may hold your recordings): choose another OUT'
        )
        raise InputError(msg)


def simulate(
    out: Path,
    options: SimOptions,
    *,
    fmt: BagFormat,
    force: bool = False,
    compression: str | None = None,
) -> SimSummary:
    """Render ``options.scenario`` and write it to ``out`` as a bag of ``fmt``.

    Returns:
        What was written.

    Raises:
        InputError: Unknown scenario, bad option, or ``out`` exists without ``force``.

    ``compression`` is the bag's chunk compression (see ``BagWriter``).

    """
    keep_freed_memory()  # frame-sized buffers reused, not mapped afresh every frame
    if force:
        _check_replaceable(Path(out), fmt)
    scenario, seeds = build_scenario(options)
    duration = options.duration_s if options.duration_s is not None else scenario.duration_s
    if not duration > 0:
        msg = f'duration must be positive, got {duration}'
        raise InputError(msg)
    _, r_sched, r_therm, r_color, r_depth = (np.random.default_rng(s) for s in seeds.spawn(5))
    rig = scenario.rig

    thermal_t = _frame_times(
        r_sched, float(r_sched.uniform(0.05, 0.2)), options.thermal_rate_hz, duration
    )
    color_t = _frame_times(
        r_sched, float(r_sched.uniform(0.1, 0.3)), options.rgbd_rate_hz, duration
    )
    mocap_t = np.arange(0.0, duration, 1.0 / options.mocap_rate_hz)
    thermal_drop = _drops(r_sched, len(thermal_t), options.drop_fraction)
    color_drop = _drops(r_sched, len(color_t), options.drop_fraction)

    def ns(t: float) -> int:
        return BASE_NS + round(t * 1e9)

    events: list[_Event] = [_Event(ns(0.0), 0, 'tf', ns(0.0), 0)]
    for i, t in enumerate(mocap_t):
        lat = 0.002 + abs(r_sched.normal(0, 0.0005))
        events.append(_Event(ns(t + lat), 1, 'mocap', ns(t), i))
    for i, t in enumerate(thermal_t):
        lat = 0.008 + abs(r_sched.normal(0, 0.002))
        if i not in thermal_drop:
            events.append(_Event(ns(t + lat), 2, 'thermal', ns(t), i))
    for i, t in enumerate(color_t):
        lat = 0.015 + abs(r_sched.normal(0, 0.003))
        if i not in color_drop:
            events.append(_Event(ns(t + lat), 3, 'rgbd', ns(t), i))
    events.sort()

    model = ThermalModel(ffc_interval_s=options.ffc_interval_s)
    thermal = ThermalSensor(rig.thermal.width, rig.thermal.height, model, r_therm, duration)
    color = ColorSensor(r_color)
    depth = DepthSensor(r_depth, fx=rig.color.fx, max_range_m=scenario.depth_range_m)
    t_body_color = rig.t_body_thermal @ rig.t_thermal_color

    summary = SimSummary(
        path=out,
        scenario=scenario.name,
        duration_s=duration,
        ffc_s=[float(t) for t in thermal.ffc_times_s],
    )
    summary.dropped = {
        THERMAL_TOPIC: len(thermal_drop),
        COLOR_TOPIC: len(color_drop),
        DEPTH_TOPIC: len(color_drop),
    }
    counts = dict.fromkeys((THERMAL_TOPIC, COLOR_TOPIC, DEPTH_TOPIC, MOCAP_TOPIC), 0)
    thermal_calls, color_calls = _render_calls(events)

    def thermal_frame(i: int) -> np.ndarray:
        t = float(thermal_t[i])
        temp = apparent_temperature(
            scenario.scene,
            cast(scenario.scene, scenario.motion(t) @ rig.t_body_thermal, rig.thermal),
        )
        return thermal.capture(t, temp)

    def color_frame(i: int) -> tuple[np.ndarray, Hits]:
        t = float(color_t[i])
        hits = cast(scenario.scene, scenario.motion(t) @ t_body_color, rig.color)
        return color.capture(scenario.scene, hits), hits

    with (
        BagWriter(out, fmt=fmt, force=force, compression=compression) as bag,
        _RenderAhead(thermal_frame, [i for calls in thermal_calls.values() for i in calls]) as th,
        _RenderAhead(color_frame, [i for calls in color_calls.values() for i in calls]) as rgbd,
    ):
        for n, ev in enumerate(progress(events, desc=f'simulate {scenario.name}')):
            if ev.stream == 'tf':
                bag.write_transforms(
                    TF_STATIC_TOPIC,
                    stamp_ns=ev.stamp_ns,
                    log_ns=ev.log_ns,
                    transforms=[
                        Transform(BODY_FRAME, THERMAL_FRAME, rig.t_body_thermal),
                        Transform(THERMAL_FRAME, COLOR_FRAME, rig.t_thermal_color),
                    ],
                )
            elif ev.stream == 'mocap':
                bag.write_pose(
                    MOCAP_TOPIC,
                    stamp_ns=ev.stamp_ns,
                    log_ns=ev.log_ns,
                    frame_id=WORLD_FRAME,
                    pose=scenario.motion(float(mocap_t[ev.index])),
                )
                counts[MOCAP_TOPIC] += 1
            elif ev.stream == 'thermal':
                for _ in thermal_calls[n]:  # frames lost in transport, then this one
                    frame = th.take()
                bag.write_image(
                    THERMAL_TOPIC,
                    stamp_ns=ev.stamp_ns,
                    log_ns=ev.log_ns,
                    frame_id=THERMAL_FRAME,
                    image=frame,
                    encoding='mono16',
                )
                bag.write_camera_info(
                    THERMAL_INFO_TOPIC,
                    stamp_ns=ev.stamp_ns,
                    log_ns=ev.log_ns + 1000,
                    frame_id=THERMAL_FRAME,
                    intrinsics=rig.thermal,
                )
                counts[THERMAL_TOPIC] += 1
            else:
                for _ in color_calls[n]:
                    # The depth model is the lightest: it runs here, between bag writes.
                    rgb, hits = rgbd.take()
                    dep = depth.capture(scenario.scene, hits)
                for topic, info, image, enc, off in (
                    (COLOR_TOPIC, COLOR_INFO_TOPIC, rgb, 'rgb8', 0),
                    (DEPTH_TOPIC, DEPTH_INFO_TOPIC, dep, '16UC1', 2000),
                ):
                    bag.write_image(
                        topic,
                        stamp_ns=ev.stamp_ns,
                        log_ns=ev.log_ns + off,
                        frame_id=COLOR_FRAME,
                        image=image,
                        encoding=enc,
                    )
                    bag.write_camera_info(
                        info,
                        stamp_ns=ev.stamp_ns,
                        log_ns=ev.log_ns + off + 1000,
                        frame_id=COLOR_FRAME,
                        intrinsics=rig.color,
                    )
                    counts[topic] += 1
    summary.counts = counts
    log.info('wrote %s: %s', out, counts)
    return summary


def camera_pose(scenario: Scenario, t_s: float, *, camera: str = 'thermal') -> FloatArray:
    """Ground-truth ``T_world_camera`` of the thermal or colour optical frame at ``t_s``."""
    t_body = scenario.rig.t_body_thermal
    if camera == 'color':
        t_body = t_body @ scenario.rig.t_thermal_color
    return scenario.motion(t_s) @ t_body


__all__ = [
    'BASE_NS',
    'SimOptions',
    'SimSummary',
    'build_scenario',
    'camera_pose',
    'simulate',
]
