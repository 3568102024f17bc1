"""Depth registration speed and accuracy: RGB-D depth re-projected into the thermal camera.

    python benchmarks/depth_register.py [--repeat 10]

For each resolution pair, renders the simulator's exact (ray-cast) depth for the colour
and the thermal camera of ``bright_line`` at the same instant, registers the colour depth
into the thermal camera and prints the time per frame, the median relative error against
the thermal camera's own depth and the share of thermal pixels that received depth.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from thermbench.depth import register_depth
from thermbench.sim.record import SimOptions, build_scenario, camera_pose
from thermbench.sim.scene import cast

PAIRS = [((160, 128), (128, 96)), ((320, 256), (320, 240)), ((640, 512), (640, 480))]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--repeat', type=int, default=10)
    args = parser.parse_args()
    print(f'{"thermal":>9} {"depth":>9} {"ms/frame":>9} {"med rel err":>12} {"filled":>7}')
    for thermal_size, color_size in PAIRS:
        sc, _ = build_scenario(
            SimOptions('bright_line', thermal_size=thermal_size, color_size=color_size, seed=1)
        )
        rig = sc.rig
        src = cast(sc.scene, camera_pose(sc, 4.0, camera='color'), rig.color).depth_m
        src = np.where(np.isfinite(src), src, 0).astype(np.float32)
        gt = cast(sc.scene, camera_pose(sc, 4.0), rig.thermal).depth_m
        kwargs = {
            'source': rig.color,
            'target': rig.thermal,
            't_target_source': rig.t_thermal_color,
        }
        reg = register_depth(src, **kwargs)  # warms the ray cache
        start = time.perf_counter()
        for _ in range(args.repeat):
            register_depth(src, **kwargs)
        ms = (time.perf_counter() - start) / args.repeat * 1000
        both = (reg > 0) & np.isfinite(gt)
        err = float(np.median(np.abs(reg[both] - gt[both]) / gt[both]))
        print(
            f'{"x".join(map(str, thermal_size)):>9} {"x".join(map(str, color_size)):>9} '
            f'{ms:9.1f} {err:12.2e} {(reg > 0).mean():7.1%}'
        )


if __name__ == '__main__':
    main()
