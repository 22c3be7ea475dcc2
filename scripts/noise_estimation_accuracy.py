"""How well ``--robot-noise auto`` estimates the image and robot noise, over a grid of noise levels.

    python scripts/noise_estimation_accuracy.py [--trials 100] [--stations 25]

Random worlds (15 points, a third of the stations pure translations, the rest general motions, depth spread
0.2, no skew and no lens distortion), observed with the stated noise; ``refined`` started from the true
calibration (rotation noise leaves no translation pure), lens model given (``none``). For each level: the
share of trials whose estimate is within 25 % of the truth, per group, and the median relative error.
"""

from __future__ import annotations

import argparse

import numpy as np

from selfcal.sim.world import random_world
from selfcal.solvers import calibrate
from selfcal.solvers.options import Prior

#: (image px, position mm, rotation deg)
LEVELS = ((0.1, 0.1, 0.01), (0.3, 0.5, 0.05), (0.3, 2.0, 0.2), (1.0, 2.0, 0.2), (1.0, 0.5, 0.05),
          (1.0, 0.2, 0.1), (0.1, 2.0, 0.01))
KEYS = ("pixel_px", "position_mm", "rotation_deg")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=100)
    parser.add_argument("--stations", type=int, default=25)
    args = parser.parse_args()
    n_translations = args.stations // 3
    print(f"{args.trials} trials per level, {args.stations} stations, 15 points\n")
    print("| image px | position mm | rotation deg | within 25 %: image, position, rotation | median error |")
    print("|---|---|---|---|---|")
    for level in LEVELS:
        errors = []
        for t in range(args.trials):
            rng = np.random.default_rng(1000 + t)
            world = random_world(rng, n_points=15, n_translations=n_translations,
                                 n_general=args.stations - n_translations - 1, depth_spread=0.2, skew=False)
            session = world.to_session(rng=rng, image_noise_px=level[0], motion_noise_mm=level[1],
                                       rotation_noise_deg=level[2])
            estimates = calibrate(session, "refined", distortion="none", pixel_noise_px=0.5,
                                  prior=Prior(world.K, world.T_flange_camera)).fit.noise
            errors.append([getattr(estimates, k) / truth - 1 for k, truth in zip(KEYS, level)])
        errors = np.abs(np.array(errors))
        within = ", ".join(f"{100 * s:.0f} %" for s in np.mean(errors < 0.25, axis=0))
        median = ", ".join(f"{100 * m:.0f} %" for m in np.median(errors, axis=0))
        print(f"| {level[0]} | {level[1]} | {level[2]} | {within} | {median} |")


if __name__ == "__main__":
    main()
