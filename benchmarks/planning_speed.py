"""What planning costs: ``selfcal plan`` designs of 6 to 30 stations for 2, 8 and 20 guessed points.

    taskset -c 0 python benchmarks/planning_speed.py [--repeat 3]

The paper's camera and mount, Table II's motion sizes as the bounds (40 mm, 30 deg), a 20 px margin; the
points spread over the image at depths of 450-550 mm (the paper's two for 2). Times the whole planning
(candidates, feasibility under the 57 wrong-guess scenarios, exchange and local search) of the free design,
and of the sun2017 protocol for two points; medians over ``--repeat`` runs.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from selfcal.planning.candidates import Bounds
from selfcal.planning.guesses import Guesses
from selfcal.planning.information import DEFAULT_TARGET, Target
from selfcal.planning.planned import make_plan
from selfcal.sim.paper import K_PAPER, POINTS_CAMERA_MM, REFERENCE_T_BASE_FLANGE, paper_world
from selfcal.solvers.engine.model import ModelSpec


def guesses_with(n_points: int) -> Guesses:
    if n_points == 2:
        points = np.array(POINTS_CAMERA_MM)
    else:
        rng = np.random.default_rng(n_points)
        pixels = np.column_stack([rng.uniform(200, 800, n_points), rng.uniform(200, 800, n_points)])
        rays = np.column_stack([(pixels[:, 0] - 400) / 800, (pixels[:, 1] - 280) / 600, np.ones(n_points)])
        points = rays * rng.uniform(450, 550, (n_points, 1))
    return Guesses(K=K_PAPER, image_size=(1000, 1000), T_mount_camera=paper_world().T_flange_camera,
                   points_camera=points, T_base_flange_reference=REFERENCE_T_BASE_FLANGE)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    bounds = Bounds(max_translation_mm=40.0, max_rotation_deg=30.0, margin_px=20.0)
    target = Target.parse(DEFAULT_TARGET, 800.0)
    spec = ModelSpec(pixel_noise_px=1.0)
    print("| design | points | stations | seconds (median) | predicted fu px, t mm at 1 px |")
    print("|---|---|---|---|---|")
    cases = [("sun2017", 2, 6)] + [("free", n, s) for n in (2, 8, 20) for s in (6, 12, 30)]
    for protocol, n_points, stations in cases:
        guesses = guesses_with(n_points)
        times = []
        for _ in range(args.repeat):
            start = time.perf_counter()
            plan = make_plan(guesses, bounds, ModelSpec(skew=True, pixel_noise_px=1.0) if protocol == "sun2017"
                             else spec, target, protocol=protocol, stations=stations)
            times.append(time.perf_counter() - start)
        std = plan.design.std
        print(f"| {protocol} | {n_points} | {stations} | {np.median(times):.2f} | {std['fu']:.3g}, "
              f"{std['translation']:.3g} |")


if __name__ == "__main__":
    main()
