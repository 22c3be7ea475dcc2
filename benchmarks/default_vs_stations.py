"""The default ``refined`` solve against one solve with the settings given, as the stations grow.

    OPENBLAS_NUM_THREADS=1 taskset -c 0 python benchmarks/default_vs_stations.py [--stations 22,44,88]

A simulated session of 20 points (4 pure translations, 2 pure rotations, the rest general motions; a k1k2 lens;
0.3 px image noise, 0.3 mm / 0.03 deg robot noise) at each station count: ``calibrate`` with the right settings
given and no cross-validation (``--distortion k1k2 --robot-noise 0.3,0.03 --pixel-noise 0.3 --no-validate``),
then with the defaults (lens model and robot noise chosen by held-out prediction), one run each, in one process
(scipy.linalg, which the solvers import on first use for systems of more than 80 unknowns, imported before).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import scipy.linalg  # noqa: F401  (imported before the clock starts)

from selfcal.sim.world import random_world
from selfcal.solvers import calibrate


def session_of(stations: int):
    rng = np.random.default_rng(5)
    world = random_world(rng, n_points=20, n_translations=4, n_rotations=2, n_general=stations - 6, depth_spread=0.3,
                         skew=False, distortion={"k1": -0.12, "k2": 0.05})
    return world.to_session(rng=rng, image_noise_px=0.3, motion_noise_mm=0.3, rotation_noise_deg=0.03)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stations", default="22,44,88")
    args = parser.parse_args()
    print("| stations x points | one solve, settings given (s) | default (s) | default / one solve | lens chosen |")
    print("|---|---|---|---|---|")
    for stations in map(int, args.stations.split(",")):
        session = session_of(stations)
        start = time.perf_counter()
        calibrate(session, "refined", distortion="k1k2", robot_noise=(0.3, 0.03), pixel_noise_px=0.3, folds=None)
        one = time.perf_counter() - start
        start = time.perf_counter()
        default = calibrate(session, "refined")
        both = time.perf_counter() - start
        print(f"| {stations} x 20 | {one:.2f} | {both:.2f} | {both / one:.1f} | {default.fit.distortion} |", flush=True)


if __name__ == "__main__":
    main()
