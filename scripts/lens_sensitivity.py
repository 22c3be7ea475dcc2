"""How often the lens-sensitivity warning names a lens choice that moved the calibration, and how often it cries wolf.

    python scripts/lens_sensitivity.py [--trials 40]

Random worlds (20 points, three pure translations and general motions) observed at 0.5 px with a lens of
k1 = -0.173, k2 = 0.025 (the rendered stand-in where held-out prediction kept k1 and the principal point moved
2.7 px), and the same worlds with k1 only. Each is calibrated with every default. A trial is *moved* when the
chosen lens model lacks a coefficient of the truth and the principal point or the hand-eye rotation lies more than
two standard errors from the truth; the warning should come with those, and rarely otherwise.
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from selfcal.geometry import rotation_difference_deg
from selfcal.result import WarningKind
from selfcal.sim.world import random_world
from selfcal.solvers import calibrate

LENSES = {"k1 -0.173, k2 0.025": {"k1": -0.173, "k2": 0.025}, "k1 -0.173": {"k1": -0.173}}


def trial(seed: int, distortion: dict) -> tuple[bool, bool, bool]:
    """(the chosen model lacks a true coefficient, the calibration moved beyond 2 standard errors, warned)."""
    rng = np.random.default_rng(seed)
    world = dataclasses.replace(random_world(rng, n_points=20, n_translations=3), distortion=distortion)
    calibration = calibrate(world.to_session(rng=rng, image_noise_px=0.5), "refined", pixel_noise_px=0.5)
    std = calibration.uncertainty.std
    errors = [abs(calibration.intrinsics.u0 - world.K[0, 2]) / std["u0"],
              abs(calibration.intrinsics.v0 - world.K[1, 2]) / std["v0"],
              rotation_difference_deg(calibration.T_mount_camera[:3, :3], world.T_flange_camera[:3, :3])
              / calibration.uncertainty.rotation_std_deg]
    lacking = not set(distortion) <= set(calibration.distortion.model.names)
    warned = any(w.kind == WarningKind.LENS for w in calibration.warnings)
    return lacking, max(errors) > 2.0, warned


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=40)
    args = parser.parse_args()
    print("| truth | trials | chosen model lacks a coefficient | of those, moved > 2 SE | warned when moved | "
          "warned otherwise |\n|---|---|---|---|---|---|")
    for name, distortion in LENSES.items():
        rows = [trial(seed, distortion) for seed in range(args.trials)]
        lacking = [r for r in rows if r[0]]
        moved = [r for r in lacking if r[1]]
        others = [r for r in rows if not (r[0] and r[1])]
        print(f"| {name} | {len(rows)} | {len(lacking)} | {len(moved)} | {sum(r[2] for r in moved)} of {len(moved)} | "
              f"{sum(r[2] for r in others)} of {len(others)} |")


if __name__ == "__main__":
    main()
