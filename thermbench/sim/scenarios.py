"""The paper's three recording scenarios, and an outdoor one, as scenes, rigs and motions.

- ``bright_line``: a lit office, the rig carried by hand along a line and back.
- ``dark_circle``: the same kind of room with the lights off, the rig carried in a circle,
  the features clustered on one side of the room.
- ``uav_corridor``: three corridors in a U, two dark and one partly lit, with
  aluminium-foil strips that read cold, hot objects and distinctive structures, flown
  through by a UAV that hovers and jitters.
- ``street_walk`` (beyond the paper): a sunny street walked by hand, with sun-warmed and
  shaded surfaces, parked cars, trees, 30-50 m of street ahead and a cold sky at infinity.

The seed varies the layout (objects move by up to a few decimetres), the textures and the
motion's jitter, so other seeds make training scenes distinct from the recorded ones.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from thermbench.geometry import FloatArray, Intrinsics
from thermbench.sim.names import SCENARIO_NAMES
from thermbench.sim.scene import Lamp, Material, Scene

Motion = Callable[[float], FloatArray]

# Body frame: x forward, y left, z up (REP 103). Optical: x right, y down, z forward.
# Columns: the optical axes in body coordinates.
_R_BODY_OPTICAL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


@dataclass(frozen=True)
class Rig:
    """Cameras and their mounting: ``T_body_thermal`` and ``T_thermal_color`` (4x4)."""

    thermal: Intrinsics
    color: Intrinsics
    t_body_thermal: FloatArray
    t_thermal_color: FloatArray


@dataclass(frozen=True)
class Scenario:
    """One recording scenario.

    Attributes:
        name: The scenario's name.
        scene: What is there to see.
        rig: The cameras.
        motion: ``T_world_body`` at a time (seconds from the start).
        duration_s: A good default length.
        description: One line for ``--help``.
        depth_range_m: How far the depth camera measures (``DepthSensor.max_range_m``):
            indoors its projector reaches about 6 m; outdoors, in daylight, passive stereo
            matches the sunlit texture further.

    """

    name: str
    scene: Scene
    rig: Rig
    motion: Motion
    duration_s: float
    description: str
    depth_range_m: float = 6.0


def _camera(width: int, height: int, hfov_deg: float, rng: np.random.Generator) -> Intrinsics:
    fx = (width / 2) / np.tan(np.radians(hfov_deg) / 2)
    return Intrinsics(
        width=width,
        height=height,
        fx=round(float(fx), 3),
        fy=round(float(fx * (1 + rng.uniform(-0.002, 0.002))), 3),
        cx=round(width / 2 - 0.5 + float(rng.uniform(-0.01, 0.01)) * width, 3),
        cy=round(height / 2 - 0.5 + float(rng.uniform(-0.01, 0.01)) * height, 3),
    )


def make_rig(
    thermal_size: tuple[int, int],
    color_size: tuple[int, int],
    rng: np.random.Generator,
    *,
    tilt_deg: float = 0.0,
) -> Rig:
    """A thermal camera (50 deg HFOV, Boson-like) with an RGB-D camera (69 deg) 4-5 cm away.

    ``tilt_deg`` pitches both cameras down (a UAV's forward camera looks slightly down).
    """
    t_body_thermal = np.eye(4)
    tilt = Rotation.from_euler('y', tilt_deg, degrees=True).as_matrix()
    t_body_thermal[:3, :3] = tilt @ _R_BODY_OPTICAL
    t_body_thermal[:3, 3] = (0.08, 0.0, 0.05)
    t_thermal_color = np.eye(4)
    t_thermal_color[:3, :3] = Rotation.from_euler(
        'xyz', rng.uniform(-1.0, 1.0, 3), degrees=True
    ).as_matrix()
    t_thermal_color[:3, 3] = np.array([0.045, 0.012, -0.004]) + rng.uniform(-0.003, 0.003, 3)
    return Rig(
        thermal=_camera(*thermal_size, 50.0, rng),
        color=_camera(*color_size, 69.0, rng),
        t_body_thermal=t_body_thermal,
        t_thermal_color=t_thermal_color,
    )


class Wobble:
    """Smooth, seeded jitter: a sum of sinusoids per dimension (hand shake, hover)."""

    def __init__(
        self,
        rng: np.random.Generator,
        dims: int,
        amplitude: float,
        freq_hz: tuple[float, float],
        terms: int = 3,
    ) -> None:
        self.freq = rng.uniform(*freq_hz, (dims, terms))
        self.phase = rng.uniform(0, 2 * np.pi, (dims, terms))
        self.amp = amplitude * rng.uniform(0.5, 1.0, (dims, terms)) / np.sqrt(terms)

    def __call__(self, t: float) -> FloatArray:
        """The jitter vector at ``t`` seconds."""
        out: FloatArray = np.sum(self.amp * np.sin(2 * np.pi * self.freq * t + self.phase), axis=1)
        return out


def _pose(position: FloatArray, yaw: float, pitch: float, roll: float) -> FloatArray:
    t = np.eye(4)
    t[:3, :3] = Rotation.from_euler('ZYX', [yaw, pitch, roll]).as_matrix()
    t[:3, 3] = position
    return t


def _jitter(rng: np.random.Generator) -> Callable[..., float]:
    """Layout jitter: a uniform offset in [-s, s] metres (s = 0.15 by default)."""

    def j(s: float = 0.15) -> float:
        return float(rng.uniform(-s, s))

    return j


# -- materials ------------------------------------------------------------------------------


def _office_materials(scene: Scene, *, warm: float = 0.0) -> dict[str, int]:
    m = scene.material
    return {
        'wall': m(
            Material(
                'wall',
                21.5 + warm,
                0.22,
                0.07,
                albedo=0.7,
                albedo_texture=0.25,
                tint=(1.0, 0.97, 0.92),
            )
        ),
        'floor': m(
            Material(
                'floor',
                20.0 + warm,
                0.25,
                0.06,
                0.0,
                albedo=0.35,
                albedo_texture=0.4,
                albedo_scale_m=0.05,
                tint=(0.8, 0.7, 0.6),
                seam_spacing_m=0.5,
                seam_k=-0.4,
                seam_albedo=-0.12,
            )
        ),
        'ceiling': m(
            Material(
                'ceiling',
                23.0 + warm,
                0.2,
                0.1,
                albedo=0.8,
                albedo_texture=0.1,
                seam_spacing_m=0.6,
                seam_k=-0.5,
                seam_albedo=-0.2,
            )
        ),
        'wood': m(
            Material(
                'wood',
                21.0 + warm,
                0.35,
                0.04,
                albedo=0.45,
                albedo_texture=0.5,
                albedo_scale_m=0.03,
                tint=(0.9, 0.65, 0.4),
            )
        ),
        'poster': m(
            Material(
                'poster',
                21.7 + warm,
                0.3,
                0.03,
                albedo=0.6,
                albedo_texture=0.9,
                albedo_scale_m=0.04,
                tint=(0.9, 0.8, 1.0),
            )
        ),
        'monitor': m(Material('monitor', 36.0, 1.2, 0.05, 0.0, albedo=0.08, albedo_texture=0.3)),
        'computer': m(
            Material(
                'computer',
                31.0,
                0.8,
                0.06,
                0.0,
                albedo=0.2,
                albedo_texture=0.3,
                seam_spacing_m=0.1,
                seam_k=1.5,
                seam_albedo=0.1,
            )
        ),
        'radiator': m(
            Material(
                'radiator',
                48.0,
                1.0,
                0.08,
                2.0,
                albedo=0.85,
                albedo_texture=0.05,
                seam_spacing_m=0.06,
                seam_k=-4.0,
                seam_albedo=-0.3,
            )
        ),
        'window': m(
            Material(
                'window',
                12.0,
                0.5,
                0.3,
                0.0,
                emissivity=0.85,
                albedo=0.25,
                albedo_texture=0.2,
                tint=(0.7, 0.8, 1.0),
                depth_valid=False,
            )
        ),
        'person': m(
            Material(
                'person', 33.0, 1.0, 0.1, 0.4, albedo=0.3, albedo_texture=0.5, tint=(0.4, 0.5, 0.8)
            )
        ),
        'lamp': m(Material('lamp', 42.0, 1.5, 0.05, 0.0, albedo=1.0, albedo_texture=0.0)),
        'pipe': m(
            Material('pipe', 55.0, 1.0, 0.1, 0.0, emissivity=0.9, albedo=0.7, albedo_texture=0.1)
        ),
        'shelf': m(
            Material(
                'shelf',
                21.2 + warm,
                0.3,
                0.05,
                albedo=0.5,
                albedo_texture=0.6,
                albedo_scale_m=0.05,
                tint=(0.6, 0.6, 0.65),
                seam_spacing_m=0.35,
                seam_k=0.6,
                seam_albedo=-0.2,
            )
        ),
        'box': m(
            Material(
                'box',
                20.5 + warm,
                0.4,
                0.05,
                albedo=0.5,
                albedo_texture=0.5,
                tint=(0.75, 0.6, 0.45),
                seam_spacing_m=0.3,
                seam_k=-0.3,
                seam_albedo=-0.1,
            )
        ),
        'foil': m(
            Material(
                'foil',
                21.0,
                0.0,
                0.1,
                0.0,
                emissivity=0.06,
                albedo=0.9,
                albedo_texture=0.3,
                albedo_scale_m=0.02,
                depth_valid=False,
            )
        ),
        'door': m(
            Material(
                'door',
                21.0 + warm,
                0.25,
                0.05,
                albedo=0.5,
                albedo_texture=0.4,
                albedo_scale_m=0.02,
                tint=(0.8, 0.6, 0.4),
                seam_spacing_m=0.9,
                seam_k=-0.8,
                seam_albedo=-0.2,
            )
        ),
        'extinguisher': m(
            Material(
                'extinguisher',
                19.0,
                0.2,
                0.05,
                albedo=0.5,
                albedo_texture=0.1,
                tint=(1.0, 0.15, 0.1),
            )
        ),
        'cabinet': m(
            Material(
                'cabinet',
                38.0,
                1.5,
                0.05,
                1.0,
                albedo=0.15,
                albedo_texture=0.2,
                seam_spacing_m=0.08,
                seam_k=3.0,
                seam_albedo=0.2,
            )
        ),
    }


def _wall_decal(
    scene: Scene,
    *,
    axis: int,
    wall: float,
    inward: float,
    lo: tuple[float, float],
    hi: tuple[float, float],
    material: int,
) -> None:
    """A flat thing on a wall (poster, foil strip, window), 1 cm proud of it."""
    scene.add_quad(axis, wall + 0.01 * np.sign(inward), lo, hi, material)


# -- scenarios ------------------------------------------------------------------------------


def _office(scene: Scene, mats: dict[str, int], rng: np.random.Generator, *, lit: bool) -> None:
    """A 6 m x 4.5 m office; the camera side is y < 0, the furnished wall at y = 2."""
    j = _jitter(rng)
    scene.add_box((-3.0, -2.5, 0.0), (3.0, 2.0, 2.8), mats['wall'], open_faces=('-z', '+z'))
    scene.add_quad(2, 0.0, (-3.0, -2.5), (3.0, 2.0), mats['floor'])
    scene.add_quad(2, 2.8, (-3.0, -2.5), (3.0, 2.0), mats['ceiling'])
    dx = j()
    scene.add_box((-1.7 + dx, 0.9, 0.70), (-0.1 + dx, 1.7, 0.75), mats['wood'])
    for leg_x in (-1.65 + dx, -0.2 + dx):
        scene.add_box((leg_x, 0.95, 0.0), (leg_x + 0.05, 1.65, 0.70), mats['wood'])
    scene.add_box((-1.25 + dx, 1.3, 0.76), (-0.55 + dx, 1.36, 1.18), mats['monitor'])
    scene.add_box((-0.75 + dx + j(0.05), 1.0, 0.0), (-0.5 + dx, 1.5, 0.45), mats['computer'])
    rx = j()
    scene.add_box((0.5 + rx, 1.86, 0.15), (1.7 + rx, 1.96, 0.75), mats['radiator'])
    _wall_decal(
        scene,
        axis=1,
        wall=2.0,
        inward=-1,
        lo=(0.4 + rx, 1.0),
        hi=(1.8 + rx, 2.2),
        material=mats['window'],
    )
    for k in range(3):
        x0 = -2.7 + 0.9 * k + j(0.1)
        z0 = 1.3 + j(0.2)
        _wall_decal(
            scene,
            axis=1,
            wall=2.0,
            inward=-1,
            lo=(x0, z0),
            hi=(x0 + 0.6, z0 + 0.8),
            material=mats['poster'],
        )
    sx = j()
    scene.add_box((2.0 + sx, 1.4, 0.0), (2.9, 1.95, 1.9), mats['shelf'])
    for k in range(3):
        scene.add_box(
            (2.05 + sx + 0.25 * k, 1.3, 0.8 + 0.4 * k),
            (2.25 + sx + 0.25 * k, 1.4, 1.05 + 0.4 * k),
            mats['box'],
        )
    px, py = 1.6 + j(0.3), 0.3 + j(0.2)
    scene.add_box((px, py, 0.0), (px + 0.4, py + 0.25, 1.05), mats['person'])
    scene.add_box((px + 0.05, py + 0.02, 1.05), (px + 0.35, py + 0.23, 1.55), mats['person'])
    scene.add_box((px + 0.12, py + 0.05, 1.55), (px + 0.28, py + 0.2, 1.75), mats['person'])
    scene.add_box((-2.9, -0.5 + j(), 0.0), (-2.4, 0.3, 0.8), mats['box'])
    _wall_decal(
        scene, axis=0, wall=-3.0, inward=1, lo=(-1.8, 0.0), hi=(-0.9, 2.1), material=mats['door']
    )
    for lx in (-1.5, 1.5):
        for ly in (-1.0, 1.0):
            scene.add_quad(2, 2.79, (lx - 0.3, ly - 0.3), (lx + 0.3, ly + 0.3), mats['lamp'])
            if lit:
                scene.lamps.append(Lamp((lx, ly, 2.7), 1.2))


def bright_line(
    rng: np.random.Generator, thermal_size: tuple[int, int], color_size: tuple[int, int]
) -> Scenario:
    """The lit office, the rig carried along a 1.4 m line and back, facing the desk wall."""
    scene = Scene(ambient=0.4, reflected_c=16.0)
    _office(scene, _office_materials(scene), rng, lit=True)
    shake_p = Wobble(rng, 3, 0.006, (0.4, 1.8))
    shake_r = Wobble(rng, 3, np.radians(0.6), (0.4, 1.8))
    period = float(rng.uniform(9.0, 11.0))

    def motion(t: float) -> FloatArray:
        phase = 2 * np.pi * t / period
        pos = np.array([0.7 * np.sin(phase), -1.0 + 0.1 * np.sin(2 * phase), 1.35]) + shake_p(t)
        r = shake_r(t)
        yaw = np.pi / 2 - np.radians(10) * np.sin(phase + 0.4) + r[0]
        return _pose(pos, yaw, np.radians(6) + r[1], r[2])

    return Scenario(
        'bright_line',
        scene,
        make_rig(thermal_size, color_size, rng),
        motion,
        20.0,
        'lit office, handheld line back and forth',
    )


def dark_circle(
    rng: np.random.Generator, thermal_size: tuple[int, int], color_size: tuple[int, int]
) -> Scenario:
    """The office with the lights off, the rig carried in a circle of 0.35 m radius."""
    scene = Scene(ambient=0.003, reflected_c=15.0)
    mats = _office_materials(scene, warm=-0.5)
    _office(scene, mats, rng, lit=False)
    # The clutter is on the left half of the far wall: pipes and warm equipment.
    for k in range(2):
        x = -2.3 + 0.35 * k + float(rng.uniform(-0.05, 0.05))
        scene.add_box((x, 1.88, 0.0), (x + 0.06, 1.94, 2.8), mats['pipe'])
    scene.add_box((-2.9, 0.4, 0.0), (-2.2, 1.2, 1.4), mats['cabinet'])
    shake_p = Wobble(rng, 3, 0.006, (0.4, 1.8))
    shake_r = Wobble(rng, 3, np.radians(0.6), (0.4, 1.8))
    period = float(rng.uniform(8.0, 10.0))

    def motion(t: float) -> FloatArray:
        phase = 2 * np.pi * t / period
        pos = np.array([0.35 * np.cos(phase) - 0.5, -0.9 + 0.35 * np.sin(phase), 1.3])
        r = shake_r(t)
        yaw = np.pi / 2 + np.radians(12) * np.sin(phase) + r[0]
        return _pose(pos + shake_p(t), yaw, np.radians(5) + r[1], r[2])

    return Scenario(
        'dark_circle',
        scene,
        make_rig(thermal_size, color_size, rng),
        motion,
        20.0,
        'dark office, handheld circle, features on one side',
    )


def _corridor_path(rng: np.random.Generator) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Dense points, cumulative length and heading of the U-shaped flight (rounded corners)."""
    corners = np.array([[0.3, 0.0], [4.0, 0.0], [4.0, 4.0], [0.3, 4.0]])
    corners[:, 1] += rng.uniform(-0.1, 0.1, 4)
    radius = 0.7
    pts: list[FloatArray] = [corners[0]]
    for k in range(1, len(corners) - 1):
        a, b, c = corners[k - 1], corners[k], corners[k + 1]
        d_in = (b - a) / np.linalg.norm(b - a)
        d_out = (c - b) / np.linalg.norm(c - b)
        start, end = b - d_in * radius, b + d_out * radius
        s = np.linspace(0, 1, 40)[:, None]
        # A quadratic Bezier through the corner: tangent-continuous and easy to sample.
        arc = (1 - s) ** 2 * start + 2 * (1 - s) * s * b + s**2 * end
        pts.extend(list(np.linspace(pts[-1], start, 60)[1:]))
        pts.extend(list(arc[1:]))
    pts.extend(list(np.linspace(pts[-1], corners[-1], 60)[1:]))
    path = np.array(pts)
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    length = np.concatenate([[0.0], np.cumsum(seg)])
    tangent = np.gradient(path, axis=0)
    heading = np.unwrap(np.arctan2(tangent[:, 1], tangent[:, 0]))
    return path, length, heading


def uav_corridor(
    rng: np.random.Generator, thermal_size: tuple[int, int], color_size: tuple[int, int]
) -> Scenario:
    """Three corridors in a U (dark, partly lit, dark) flown through by a UAV."""
    scene = Scene(ambient=0.003, reflected_c=9.0)
    mats = _office_materials(scene)
    h = 2.6
    wall, add = mats['wall'], scene.add_quad
    # Corridor A: x in [-1, 5], y in [-1, 1]; B: x in [3, 5], y in [-1, 5]; C: y in [3, 5].
    for lo, hi in (((-1.0, -1.0), (5.0, 1.0)), ((3.0, 1.0), (5.0, 3.0)), ((-1.0, 3.0), (5.0, 5.0))):
        add(2, 0.0, lo, hi, mats['floor'])
        add(2, h, lo, hi, mats['ceiling'])
    add(1, -1.0, (-1.0, 0.0), (5.0, h), wall)
    add(0, 5.0, (-1.0, 0.0), (5.0, h), wall)
    add(1, 5.0, (-1.0, 0.0), (5.0, h), wall)
    add(0, -1.0, (-1.0, 0.0), (1.0, h), wall)
    add(0, -1.0, (3.0, 0.0), (5.0, h), wall)
    add(1, 1.0, (-1.0, 0.0), (3.0, h), wall)
    add(0, 3.0, (1.0, 0.0), (3.0, h), wall)
    add(1, 3.0, (-1.0, 0.0), (3.0, h), wall)
    j = _jitter(rng)
    # Corridor A (dark): radiator, doors, foil strips, boxes.
    rx = 1.5 + j(0.3)
    scene.add_box((rx, -0.98, 0.15), (rx + 1.0, -0.9, 0.7), mats['radiator'])
    _wall_decal(
        scene,
        axis=1,
        wall=1.0,
        inward=-1,
        lo=(0.2 + j(), 0.0),
        hi=(1.1, 2.1),
        material=mats['door'],
    )
    for x0 in (0.8 + j(), 2.9 + j()):
        _wall_decal(
            scene,
            axis=1,
            wall=-1.0,
            inward=1,
            lo=(x0, 0.6),
            hi=(x0 + 0.2, 2.2),
            material=mats['foil'],
        )
    scene.add_box((3.3 + j(0.1), 0.5, 0.0), (3.8, 0.95, 0.5), mats['box'])
    _wall_decal(
        scene, axis=1, wall=-1.0, inward=1, lo=(-0.6, 1.0), hi=(0.2, 1.8), material=mats['poster']
    )
    # Corridor B (mixed light): server cabinet, extinguisher, foil, lamps (one broken).
    scene.add_box((4.5, 0.6 + j(), 0.0), (4.98, 1.4, 1.9), mats['cabinet'])
    scene.add_box((4.85, 2.3 + j(), 0.3), (4.98, 2.45, 0.85), mats['extinguisher'])
    _wall_decal(
        scene, axis=0, wall=3.0, inward=1, lo=(1.4 + j(), 0.5), hi=(1.6, 2.3), material=mats['foil']
    )
    _wall_decal(
        scene,
        axis=0,
        wall=5.0,
        inward=-1,
        lo=(3.0 + j(), 0.0),
        hi=(3.9, 2.1),
        material=mats['door'],
    )
    for ly, power in ((0.0, 0.9), (2.0, 0.0), (3.8, 1.1)):
        add(2, h - 0.01, (3.7, ly - 0.25), (4.3, ly + 0.25), mats['lamp'])
        if power > 0:
            scene.lamps.append(Lamp((4.0, ly, h - 0.1), power))
    # Corridor C (dark): a hot pipe along the ceiling, shelves, foil, poster.
    scene.add_box((-1.0, 4.7, 2.3), (5.0, 4.8, 2.4), mats['pipe'])
    scene.add_box((1.2 + j(), 4.55, 0.0), (2.4, 4.98, 1.6), mats['shelf'])
    _wall_decal(
        scene, axis=1, wall=3.0, inward=1, lo=(2.2 + j(), 0.4), hi=(2.4, 2.2), material=mats['foil']
    )
    _wall_decal(
        scene,
        axis=1,
        wall=3.0,
        inward=1,
        lo=(0.0 + j(), 1.0),
        hi=(0.8, 1.7),
        material=mats['poster'],
    )
    path, length, heading = _corridor_path(rng)
    hover = Wobble(rng, 3, 0.015, (0.8, 3.0))
    attitude = Wobble(rng, 3, np.radians(1.5), (0.8, 3.0))
    speed, takeoff_s = 0.7, 1.5

    def motion(t: float) -> FloatArray:
        # Hover, then accelerate smoothly to cruise speed along the path.
        tt = max(t - takeoff_s, 0.0)
        s = speed * (tt - 1.0 * (1 - np.exp(-tt / 1.0)))
        s = min(s, float(length[-1]))
        xy = np.array([np.interp(s, length, path[:, 0]), np.interp(s, length, path[:, 1])])
        yaw = float(np.interp(s, length, heading))
        a = attitude(t)
        moving = 1 - np.exp(-tt / 1.0) if s < length[-1] else 0.0
        pos = np.array([xy[0], xy[1], 1.2]) + hover(t)
        return _pose(pos, yaw + a[0], np.radians(3) * moving + a[1], a[2])

    return Scenario(
        'uav_corridor',
        scene,
        make_rig(thermal_size, color_size, rng, tilt_deg=8.0),
        motion,
        20.0,
        'three corridors (dark, mixed, dark), foil and hot objects, UAV flight',
    )


# -- outdoors -------------------------------------------------------------------------------


def _street_materials(scene: Scene) -> dict[str, int]:
    """A sunny afternoon: sunlit surfaces are warm, shaded ones near the air (16 degC)."""
    m = scene.material
    grey = (0.9, 0.9, 0.92)
    return {
        # Sunlit asphalt is the warmest large surface of a street.
        'asphalt': m(
            Material(
                'asphalt',
                38.0,
                0.9,
                0.3,
                0.0,
                albedo=0.14,
                albedo_texture=0.5,
                albedo_scale_m=0.08,
                tint=grey,
            )
        ),
        'ground': m(Material('ground', 30.0, 1.0, 0.5, 0.0, albedo=0.2, tint=(0.7, 0.65, 0.5))),
        'marking': m(Material('marking', 31.0, 0.3, 0.2, 0.0, albedo=0.85, albedo_texture=0.1)),
        'paving_sun': m(
            Material(
                'paving_sun',
                29.0,
                1.0,
                0.12,
                0.0,
                albedo=0.45,
                albedo_texture=0.3,
                albedo_scale_m=0.06,
                tint=(0.85, 0.8, 0.75),
                seam_spacing_m=0.6,
                seam_k=-0.3,
                seam_albedo=-0.12,
            )
        ),
        # The same paving in the shadow of the near buildings: a sharp thermal edge.
        'paving_shade': m(
            Material(
                'paving_shade',
                18.5,
                0.9,
                0.12,
                0.0,
                albedo=0.45,
                albedo_texture=0.3,
                albedo_scale_m=0.06,
                tint=(0.85, 0.8, 0.75),
                seam_spacing_m=0.6,
                seam_k=-0.3,
                seam_albedo=-0.12,
            )
        ),
        'curb': m(Material('curb', 27.0, 0.4, 0.1, 0.0, albedo=0.6, albedo_texture=0.2)),
        'facade_shade': m(
            Material(
                'facade_shade',
                16.5,
                0.5,
                0.15,
                0.15,
                albedo=0.55,
                albedo_texture=0.35,
                albedo_scale_m=0.1,
                tint=(0.95, 0.85, 0.72),
                seam_spacing_m=1.5,
                seam_k=-0.7,
                seam_albedo=-0.1,
            )
        ),
        'brick': m(
            Material(
                'brick',
                17.5,
                0.6,
                0.1,
                0.15,
                albedo=0.4,
                albedo_texture=0.45,
                albedo_scale_m=0.05,
                tint=(0.85, 0.5, 0.38),
                seam_spacing_m=0.5,
                seam_k=0.6,
                seam_albedo=0.15,
            )
        ),
        # The facades across the street face the sun.
        'facade_sun': m(
            Material(
                'facade_sun',
                31.0,
                0.9,
                0.25,
                0.2,
                albedo=0.6,
                albedo_texture=0.3,
                albedo_scale_m=0.15,
                tint=(1.0, 0.95, 0.85),
                seam_spacing_m=3.0,
                seam_k=-1.5,
                seam_albedo=-0.1,
            )
        ),
        # Glass reflects the cold sky: windows read colder than the wall around them.
        'glass': m(
            Material(
                'glass',
                13.0,
                0.3,
                0.4,
                0.0,
                emissivity=0.84,
                albedo=0.18,
                albedo_texture=0.25,
                albedo_scale_m=0.3,
                tint=(0.6, 0.72, 0.85),
                depth_valid=False,
            )
        ),
        # A shop window: the depth camera sees the display behind the glass.
        'shop_window': m(
            Material(
                'shop_window',
                19.0,
                0.5,
                0.2,
                0.0,
                emissivity=0.84,
                albedo=0.3,
                albedo_texture=0.8,
                albedo_scale_m=0.08,
                tint=(0.9, 0.85, 0.7),
                depth_valid=True,
            )
        ),
        'door': m(
            Material(
                'door',
                18.0,
                0.3,
                0.05,
                0.0,
                albedo=0.3,
                albedo_texture=0.4,
                tint=(0.5, 0.35, 0.25),
                seam_spacing_m=0.45,
                seam_k=-0.6,
                seam_albedo=-0.1,
            )
        ),
        'sign': m(
            Material(
                'sign',
                24.0,
                0.6,
                0.05,
                0.0,
                albedo=0.6,
                albedo_texture=0.9,
                albedo_scale_m=0.04,
                tint=(1.0, 0.85, 0.3),
            )
        ),
        'ac_unit': m(
            Material(
                'ac_unit',
                41.0,
                1.5,
                0.05,
                0.0,
                albedo=0.7,
                albedo_texture=0.1,
                seam_spacing_m=0.07,
                seam_k=-3.0,
                seam_albedo=-0.2,
            )
        ),
        'paint_red': m(
            Material('paint_red', 27.0, 0.3, 0.3, 0.5, albedo=0.35, tint=(1.0, 0.2, 0.15))
        ),
        'paint_blue': m(
            Material('paint_blue', 25.0, 0.3, 0.3, 0.5, albedo=0.3, tint=(0.2, 0.3, 0.9))
        ),
        'paint_grey': m(Material('paint_grey', 26.0, 0.3, 0.3, 0.5, albedo=0.55, tint=grey)),
        # Car roofs in the sun, an engine that ran until a few minutes ago, its tyres.
        'car_roof': m(Material('car_roof', 47.0, 1.0, 0.2, 0.0, albedo=0.5, albedo_texture=0.1)),
        'hood_warm': m(Material('hood_warm', 55.0, 2.0, 0.15, 0.0, albedo=0.35)),
        'car_glass': m(
            Material(
                'car_glass',
                12.0,
                0.3,
                0.3,
                0.0,
                emissivity=0.84,
                albedo=0.08,
                albedo_texture=0.2,
                depth_valid=False,
            )
        ),
        'tyre': m(Material('tyre', 24.0, 0.4, 0.05, 0.0, albedo=0.05, albedo_texture=0.3)),
        'tyre_warm': m(
            Material('tyre_warm', 34.0, 0.8, 0.05, 0.0, albedo=0.05, albedo_texture=0.3)
        ),
        # Leaves transpire: a tree is near the air's temperature, and blotchy.
        'foliage': m(
            Material(
                'foliage',
                20.0,
                1.4,
                0.15,
                0.0,
                albedo=0.22,
                albedo_texture=0.8,
                albedo_scale_m=0.07,
                tint=(0.45, 0.8, 0.35),
            )
        ),
        'bark': m(Material('bark', 21.0, 0.5, 0.05, 0.0, albedo=0.25, tint=(0.55, 0.4, 0.3))),
        # Patches on the ground (dark slabs soak up the sun, wet ones evaporate) and posters:
        # irregular corners near the rig, where a regular grid of joints would alias.
        'patch_warm': m(
            Material('patch_warm', 35.0, 0.8, 0.05, 0.0, albedo=0.2, albedo_texture=0.4)
        ),
        'patch_cool': m(
            Material('patch_cool', 14.0, 0.8, 0.05, 0.0, albedo=0.3, albedo_texture=0.4)
        ),
        'poster': m(
            Material(
                'poster',
                23.0,
                1.0,
                0.03,
                0.0,
                albedo=0.6,
                albedo_texture=0.9,
                albedo_scale_m=0.04,
                tint=(0.9, 0.8, 1.0),
            )
        ),
        # Bare metal reflects the cold sky: posts read cold in thermal.
        'metal': m(
            Material('metal', 28.0, 0.2, 0.1, 0.0, emissivity=0.3, albedo=0.6, albedo_texture=0.1)
        ),
    }


def _building(
    scene: Scene,
    mats: dict[str, int],
    rng: np.random.Generator,
    *,
    x: tuple[float, float],
    front_y: float,
    depth: float,
    height: float,
    wall: int,
) -> None:
    """A building whose street facade lies in the plane y = ``front_y`` (windows, a shop).

    ``depth`` is signed: positive builds away from the street towards +y.
    """
    back = front_y + depth
    lo = (x[0], min(front_y, back), 0.0)
    hi = (x[1], max(front_y, back), height)
    away = '+y' if depth > 0 else '-y'
    scene.add_box(lo, hi, wall, open_faces=('-z', '+z', away))
    toward = -float(np.sign(depth))
    width = x[1] - x[0]
    # Ground floor: a shop window and a door, or a plain wall with a door.
    if rng.uniform() < 0.7:
        sx0 = x[0] + 0.5 + float(rng.uniform(0, 0.4))
        sx1 = x[1] - 1.8
        # Panes between mullions (the wall shows through): corners at eye level.
        n_panes = max(round((sx1 - sx0) / 1.4), 1)
        edges = np.linspace(sx0, sx1, n_panes + 1)
        for a, b in itertools.pairwise(edges):
            _wall_decal(
                scene,
                axis=1,
                wall=front_y,
                inward=toward,
                lo=(float(a) + 0.08, 0.4 + float(rng.uniform(0, 0.3))),
                hi=(float(b) - 0.08, 2.6),
                material=mats['shop_window'],
            )
        _wall_decal(
            scene,
            axis=1,
            wall=front_y,
            inward=toward,
            lo=(sx0, 2.8),
            hi=(sx1, 3.4),
            material=mats['sign'],
        )
    _wall_decal(
        scene,
        axis=1,
        wall=front_y,
        inward=toward,
        lo=(x[1] - 1.5, 0.0),
        hi=(x[1] - 0.5, 2.2),
        material=mats['door'],
    )
    # Upper floors: a grid of windows, every 3 m up and about every 2.4 m along.
    n_cols = max(int(width // 2.4), 1)
    pitch = width / n_cols
    for floor_z in np.arange(4.0, height - 1.5, 3.0):
        for k in range(n_cols):
            wx = x[0] + pitch * (k + 0.5)
            _wall_decal(
                scene,
                axis=1,
                wall=front_y,
                inward=toward,
                lo=(wx - 0.6, floor_z),
                hi=(wx + 0.6, floor_z + 1.5),
                material=mats['glass'],
            )
    if rng.uniform() < 0.6:
        ax = x[0] + float(rng.uniform(0.5, width - 1.3))
        az = 4.0 + 3.0 * int(rng.integers(0, max(int((height - 5.5) // 3), 1)))
        y0, y1 = sorted((front_y, front_y + 0.5 * toward))
        scene.add_box((ax, y0, az - 0.9), (ax + 0.8, y1, az - 0.3), mats['ac_unit'])


def _car(
    scene: Scene,
    mats: dict[str, int],
    *,
    x: float,
    y: float,
    paint: str,
    warm: bool,
    facing: float,
) -> None:
    """A parked car, 4.2 m x 1.8 m, its front towards ``facing`` (+1 or -1 along x)."""
    length, width = 4.2, 1.8
    y0, y1 = y - width / 2, y + width / 2
    scene.add_box((x, y0, 0.3), (x + length, y1, 1.0), mats[paint], open_faces=('-z',))
    cab = (x + 0.8, x + 3.0) if facing > 0 else (x + 1.2, x + 3.4)  # the bonnet is longer
    scene.add_box((cab[0], y0 + 0.1, 1.0), (cab[1], y1 - 0.1, 1.45), mats['car_glass'])
    scene.add_quad(2, 1.452, (cab[0] + 0.1, y0 + 0.15), (cab[1] - 0.1, y1 - 0.15), mats['car_roof'])
    front = (x + length - 1.0, x + length) if facing > 0 else (x, x + 1.0)
    if warm:
        scene.add_quad(2, 1.002, (front[0], y0 + 0.05), (front[1], y1 - 0.05), mats['hood_warm'])
    tyre = mats['tyre_warm' if warm else 'tyre']
    for wx in (x + 0.5, x + length - 1.2):
        for wy0, wy1 in ((y0 - 0.02, y0 + 0.25), (y1 - 0.25, y1 + 0.02)):
            scene.add_box((wx, wy0, 0.0), (wx + 0.7, wy1, 0.62), tyre, open_faces=('-z', '+z'))


def _tree(
    scene: Scene, mats: dict[str, int], j: Callable[..., float], *, x: float, y: float
) -> None:
    """A street tree: a trunk and a crown of two boxes."""
    r = 0.13
    top = 3.1 + j(0.3)
    scene.add_box((x - r, y - r, 0.0), (x + r, y + r, top), mats['bark'], open_faces=('-z',))
    c = 1.3 + j(0.2)
    scene.add_box((x - c, y - c, top), (x + c, y + c, top + 2.2 + j(0.4)), mats['foliage'])
    c2 = 0.8 * c
    scene.add_box(
        (x - c2 + j(0.2), y - c2, top + 2.0),
        (x + c2, y + c2 + j(0.2), top + 3.4 + j(0.4)),
        mats['foliage'],
    )


def _scatter(scene: Scene, mats: dict[str, int], rng: np.random.Generator) -> None:
    """Patches on the sidewalks and the road, posters on the near facades."""
    for y_lo, y_hi, z, count in (
        (4.1, 6.9, 0.125, 110),
        (-6.9, -4.1, 0.125, 40),
        (-4.0, 4.0, 0.005, 40),
    ):
        for _ in range(count):
            px, py = rng.uniform(-8.0, 42.0), rng.uniform(y_lo, y_hi)
            sx, sy = rng.uniform(0.15, 0.7, 2)
            mat = mats['patch_warm' if rng.uniform() < 0.5 else 'patch_cool']
            scene.add_quad(
                2,
                z,
                (float(px), float(py)),
                (float(px + sx), float(min(py + sy, y_hi))),
                mat,
            )
    for _ in range(60):
        px, pz = rng.uniform(-8.0, 42.0), rng.uniform(0.3, 2.2)
        sx, sz = rng.uniform(0.3, 0.9, 2)
        # 2 cm proud of the facade line (shop windows are 1 cm proud, setbacks stand back).
        scene.add_quad(
            1, 6.98, (float(px), float(pz)), (float(px + sx), float(pz + sz)), mats['poster']
        )


def street_walk(
    rng: np.random.Generator, thermal_size: tuple[int, int], color_size: tuple[int, int]
) -> Scenario:
    """A sunny street walked by hand along its shaded sidewalk, 30-50 m of it ahead.

    The street runs along +x: the road at |y| < 4, sidewalks to |y| = 7, buildings behind
    them, a crossing street at x = 44-50 and a row of buildings across its far side. Cars
    are parked on both sides, trees stand at the curb. The rig walks at about 1.2 m/s down
    the sidewalk at y = 5.3 looking ahead and towards its own side's shop fronts, so the
    near facade, the paving and the parked cars fall within the depth camera's range
    and the rest of the street, out to 50 m, and the sky do not.
    """
    scene = Scene(ambient=1.0, reflected_c=2.0, sky_c=-22.0, sky_rgb=(0.62, 0.74, 0.95))
    mats = _street_materials(scene)
    j = _jitter(rng)
    add = scene.add_quad
    add(2, -0.02, (-60.0, -60.0), (110.0, 60.0), mats['ground'])
    add(2, 0.0, (-20.0, -4.0), (50.0, 4.0), mats['asphalt'])
    add(2, 0.0, (44.0, -40.0), (50.0, 40.0), mats['asphalt'])
    for x0 in np.arange(-18.0, 44.0, 4.5):
        add(2, 0.004, (x0, -0.07), (x0 + 2.0, 0.07), mats['marking'])
    for k in range(8):  # the zebra crossing at the end of the street
        add(2, 0.004, (42.0, -3.6 + k), (43.5, -3.1 + k), mats['marking'])
    # Sidewalks and curbs; the near side is shaded close to its buildings.
    add(2, 0.12, (-20.0, 4.0), (44.0, 5.6), mats['paving_sun'])
    add(2, 0.12, (-20.0, 5.6), (44.0, 7.0), mats['paving_shade'])
    add(2, 0.12, (-20.0, -7.0), (44.0, -4.0), mats['paving_sun'])
    add(1, 4.0, (-20.0, 0.0), (44.0, 0.12), mats['curb'])
    add(1, -4.0, (-20.0, 0.0), (44.0, 0.12), mats['curb'])
    # Building rows: the near (shaded) side at y = 7, the far (sunlit) side at y = -7.
    walls_near = ('facade_shade', 'brick')
    for side, front_y, depth, walls in (
        (1, 7.0, 12.0, walls_near),
        (-1, -7.0, -12.0, ('facade_sun',)),
    ):
        x = -20.0
        while x < 42.0:
            width = float(rng.uniform(7.0, 13.0))
            x1 = min(x + width, 44.0)
            setback = side * float(rng.choice([0.0, 0.0, 0.4]))
            _building(
                scene,
                mats,
                rng,
                x=(x, x1),
                front_y=front_y + setback,
                depth=depth,
                height=float(rng.uniform(6.0, 12.0)),
                wall=mats[walls[int(rng.integers(len(walls)))]],
            )
            x = x1 + (float(rng.uniform(1.5, 3.0)) if rng.uniform() < 0.35 else 0.0)
    # Across the crossing street: the end of the view, 40-50 m ahead.
    y = -30.0
    while y < 30.0:
        width = float(rng.uniform(8.0, 14.0))
        height = float(rng.uniform(7.0, 12.0))
        scene.add_box(
            (50.0, y, 0.0),
            (62.0, y + width, height),
            mats['facade_sun'],
            open_faces=('-z', '+z', '+x'),
        )
        for floor_z in np.arange(4.0, height - 1.5, 3.0):
            for wy in np.arange(y + 1.2, y + width - 1.0, 2.5):
                add(0, 49.99, (wy, floor_z), (wy + 1.2, floor_z + 1.5), mats['glass'])
        y += width
    _scatter(scene, mats, rng)
    # Parked cars on both sides, one of them just driven (warm engine and tyres).
    paints = ('paint_red', 'paint_blue', 'paint_grey')
    warm_car = int(rng.integers(0, 4))
    for k, x in enumerate(np.arange(-6.0, 40.0, 6.5)):
        if rng.uniform() < 0.8:
            _car(
                scene,
                mats,
                x=float(x) + j(0.8),
                y=3.0 + j(0.1),
                paint=paints[k % 3],
                warm=k == warm_car,
                facing=1.0,
            )
        if rng.uniform() < 0.7:
            _car(
                scene,
                mats,
                x=float(x) + 2.0 + j(0.8),
                y=-3.0 + j(0.1),
                paint=paints[(k + 1) % 3],
                warm=False,
                facing=-1.0,
            )
    # Trees at both curbs, between the cars; posts and bollards on the near sidewalk.
    for x in np.arange(-1.5, 42.0, 12.0):
        _tree(scene, mats, j, x=float(x) + j(0.5), y=4.32)
        _tree(scene, mats, j, x=float(x) + 4.5 + j(0.5), y=-4.32)
    for x in np.arange(2.0, 44.0, 13.0):
        px = float(x) + j(0.3)
        scene.add_box((px, 4.25, 0.12), (px + 0.12, 4.37, 5.5), mats['metal'], open_faces=('-z',))
        scene.add_box((px + 0.12, 4.25, 5.3), (px + 1.0, 4.37, 5.42), mats['metal'])
    for x in np.arange(6.0, 44.0, 7.0):
        bx = float(x) + j(0.3)
        scene.add_box((bx, 4.2, 0.12), (bx + 0.5, 4.3, 1.1), mats['sign'], open_faces=('-z',))

    shake_p = Wobble(rng, 3, 0.008, (0.4, 1.8))
    shake_r = Wobble(rng, 3, np.radians(0.8), (0.4, 1.8))
    speed = float(rng.uniform(0.65, 0.75))
    step_hz = float(rng.uniform(1.7, 1.9))
    pan_period = float(rng.uniform(9.0, 12.0))

    def motion(t: float) -> FloatArray:
        # Walking: steps bob the rig up and down twice a stride and sway it sideways once.
        step = 2 * np.pi * step_hz * t
        pos = np.array(
            [speed * t, 5.3 + 0.02 * np.sin(step / 2), 1.55 + 0.015 * np.sin(step)]
        ) + shake_p(t)
        r = shake_r(t)
        yaw = np.radians(0) + np.radians(10) * np.sin(2 * np.pi * t / pan_period) + r[0]
        return _pose(pos, yaw, np.radians(-1) + r[1], r[2])

    return Scenario(
        'street_walk',
        scene,
        make_rig(thermal_size, color_size, rng),
        motion,
        20.0,
        'sunny street outdoors, cold sky, handheld walk with 30-50 m ahead',
        depth_range_m=10.0,
    )


SCENARIOS: dict[str, Callable[[np.random.Generator, tuple[int, int], tuple[int, int]], Scenario]]
# The names live in ``sim.names`` (light, for the CLI's help); the scenes are here.
SCENARIOS = dict(
    zip(SCENARIO_NAMES, (bright_line, dark_circle, uav_corridor, street_walk), strict=True)
)
