"""Eye-to-hand accuracy: Monte-Carlo against the Cramér-Rao bound, and rendered images against OpenCV.

    python scripts/eye_to_hand_accuracy.py [--trials 400] [--renders 5]

The scene is ``selfcal simulate --setup eye-to-hand``'s (:func:`selfcal.sim.fixed_camera.gripper_world`: a fixed
camera about 1.2 m from eight marks on a gripper; 21 stations: 8 pure translations, 3 rotations of the flange
about its origin, 9 turns). Part 1: ``refined`` (skew free, no distortion) on ``--trials`` noisy sessions at
0.5 px, without and with robot noise (0.3 mm, 0.01 deg on the recorded poses), its RMS error over the bound.
Part 2: ``--renders`` renderings (different image noise) of the marks, for selfcal (extract --setup eye-to-hand,
circles, then refined with every default), and of a 9 x 6 chessboard of 25 mm squares where the marks are, for
OpenCV (calibrateCamera without distortion, then calibrateHandEye with the inverted poses); errors against the
truth.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from selfcal.lab.eye_to_hand import compare_with_opencv
from selfcal.lab.montecarlo import TrialResults, bound_of, errors_of, world_bound
from selfcal.sim.fixed_camera import gripper_world
from selfcal.solvers import calibrate

SHOWN = ("fu", "fv", "u0", "v0", "rotation_deg", "translation")


def monte_carlo(trials: int, robot: tuple[float, float] | None) -> None:
    world = gripper_world()
    rng = np.random.default_rng(16 if robot is None else 17)
    results = TrialResults()
    for _ in range(trials):
        session = world.to_session(rng=rng, image_noise_px=0.5, motion_noise_mm=robot[0] if robot else 0.0,
                                   rotation_noise_deg=robot[1] if robot else 0.0)
        calibration = calibrate(session, skew=True, distortion="none", robot_noise=robot, pixel_noise_px=0.5)
        results.errors.append(errors_of(calibration.K, calibration.T_base_camera, world))
        results.std_errors.append(bound_of(calibration.uncertainty))
    bound = world_bound(world, image_noise_px=0.5, robot_noise=robot)
    label = "image noise 0.5 px" + ("" if robot is None else f", robot noise {robot[0]} mm, {robot[1]} deg")
    print(f"| {label} | " + " | ".join(f"{results.rms(n) / bound[n]:.3f}" for n in SHOWN) + " | "
          + f"{np.mean([results.share_within_one_std(n) for n in ('fu', 'translation_x', 'rotation_x_deg')]):.2f} |")


def rendered(renders: int) -> None:
    world = gripper_world()
    rows = []
    for seed in range(renders):
        with tempfile.TemporaryDirectory() as folder:
            comparison = compare_with_opencv(world, Path(folder), seed=seed)
        rows.append((comparison.selfcal_errors, comparison.opencv, comparison.selfcal.uncertainty))
    print("| pipeline | fu error (px) | camera position error (mm) | camera rotation error (deg) |")
    print("|---|---|---|---|")

    def line(name, errors):
        print(f"| {name} | {np.mean([e.fu_px for e in errors]):.3g} | {np.mean([e.translation_mm for e in errors]):.3g} | "
              f"{np.mean([e.rotation_deg for e in errors]):.3g} |")

    line("selfcal, 8 marks (refined)", [r[0] for r in rows])
    for method in rows[0][1]:
        line(f"OpenCV board + calibrateHandEye ({method})", [r[1][method] for r in rows if r[1][method] is not None])
    print(f"\nselfcal's reported standard errors (mean): position {np.mean([r[2].translation_std for r in rows]):.3g} mm, "
          f"rotation {np.mean([r[2].rotation_std_deg for r in rows]):.3g} deg")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=400)
    parser.add_argument("--renders", type=int, default=5)
    args = parser.parse_args()
    start = time.time()
    print("| noise | " + " | ".join(f"{n} RMS / bound" for n in SHOWN) + " | within 1 SE |")
    print("|---|" + "---|" * (len(SHOWN) + 1))
    for robot in (None, (0.3, 0.01)):
        monte_carlo(args.trials, robot)
    print()
    rendered(args.renders)
    print(f"\n({time.time() - start:.0f} s)")


if __name__ == "__main__":
    main()
