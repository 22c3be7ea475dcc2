"""What the global start costs: sessions without pure translations, no prior.

    taskset -c 0 python benchmarks/global_start.py [--repeat 3]

Random worlds of general motions only (no pure translations or rotations; random mounts and focal lengths),
noise-free and at 0.5 px with 0.2 mm / 0.02 deg robot noise: the time of the global search alone
(:func:`selfcal.solvers.refined.global_start.global_start`) and of the whole default ``calibrate``, the search's
pre-fit mount error and the calibration's. Medians over ``--repeat`` runs.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from selfcal.geometry import rotation_difference_deg
from selfcal.sim.world import random_world
from selfcal.solvers import calibrate
from selfcal.solvers.refined.global_start import global_start

SIZES = ((6, 2), (10, 8), (30, 20))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    print("| stations | points | noise | global search s | calibrate s | mount error: pre-fit, calibration (deg) |")
    print("|---|---|---|---|---|---|")
    for stations, points in SIZES:
        world = random_world(np.random.default_rng(stations), n_points=points, n_translations=0, n_rotations=0,
                             n_general=stations - 1, skew=False, depth_spread=0.3)
        for label, noise in (("none", {}), ("0.5 px, 0.2 mm, 0.02 deg",
                                            {"image_noise_px": 0.5, "motion_noise_mm": 0.2, "rotation_noise_deg": 0.02})):
            session = world.to_session(rng=np.random.default_rng(1), **noise)
            search, whole = [], []
            for _ in range(args.repeat):
                start = time.perf_counter()
                found = global_start(session)
                search.append(time.perf_counter() - start)
                start = time.perf_counter()
                calibration = calibrate(session)
                whole.append(time.perf_counter() - start)
            errors = [rotation_difference_deg(T[:3, :3], world.T_flange_camera[:3, :3])
                      for T in (found.T_mount_camera, calibration.T_mount_camera)]
            print(f"| {stations} | {points} | {label} | {np.median(search):.2f} | {np.median(whole):.2f} | "
                  f"{errors[0]:.2g}, {errors[1]:.2g} ({calibration.verdict}) |")


if __name__ == "__main__":
    main()
