"""What the global search's pre-screen (candidates whose camera looks away from the points skipped) saves.

    taskset -c 0 python benchmarks/global_start_screen.py [--thresholds none,0.5,0.25,0.1]

Ten random worlds of general motions only (6-30 stations, 2-20 points, 0.5 px): the time of the global search
(:func:`selfcal.solvers.refined.global_start.global_start`) over all ten at each share of the observations that
must triangulate in front of a candidate's camera (``SCREEN_IN_FRONT``; none: every candidate pre-fitted), and the
mount error each search ends with (the same at every threshold when the screen throws away no winner).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import selfcal.solvers.refined.global_start as search
from selfcal.geometry import rotation_difference_deg
from selfcal.sim.world import random_world

SIZES = ((6, 2), (10, 8), (30, 20), (8, 4), (12, 6)) * 2


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--thresholds", default="none,0.5,0.25,0.1")
    args = parser.parse_args()
    print("| pre-screen | search, 10 worlds (s) | mount errors after the search (deg) |\n|---|---|---|")
    for text in args.thresholds.split(","):
        search.SCREEN_IN_FRONT = 0.0 if text == "none" else float(text)
        total, errors = 0.0, []
        for seed, (stations, points) in enumerate(SIZES):
            world = random_world(np.random.default_rng(100 + seed), n_points=points, n_translations=0,
                                 n_rotations=0, n_general=stations)
            session = world.to_session(rng=np.random.default_rng(1), image_noise_px=0.5)
            start = time.perf_counter()
            found = search.global_start(session)
            total += time.perf_counter() - start
            errors.append(rotation_difference_deg(found.T_mount_camera[:3, :3], world.T_flange_camera[:3, :3]))
        print(f"| {text} | {total:.1f} | {', '.join(f'{e:.2g}' for e in errors)} |")


if __name__ == "__main__":
    main()
