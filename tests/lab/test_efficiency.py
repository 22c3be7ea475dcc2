"""Monte-Carlo: method refined against the Cramér-Rao bound, and the calibration of its standard errors.

Acceptance of the beyond-the-paper issue: on the paper's scene and on a richer one, at 0.1, 0.5 and 1 px,
the RMS error of refined over 500-1000 trials (the issue asks for >= 200) is within 15 % of the bound for fu,
fv, u0, v0, the hand-eye rotation angle and translation; the share of trials within one reported standard error is 0.60-0.76.
"""

from __future__ import annotations

import numpy as np
import pytest

cv2 = pytest.importorskip("cv2", reason="OpenCV is not installed (pip install opencv-python-headless)")
pytestmark = pytest.mark.needs_cv2

from selfcal.lab.montecarlo import simulate_trials, world_bound
from selfcal.sim.scenes import scene_world

#: Trials per level. At 1 px the paper's scene (2 points, 7 degrees of freedom) is in the non-linear regime:
#: the estimator's RMS there is about 1.08 times the bound (measured over 5000 trials) with heavy tails, so
#: 200 trials scatter by +-6 %; 1000 bring the scatter to +-2.5 %.
TRIALS = {"paper": 1000, "rich": 500}
EFFICIENCY = ("fu", "fv", "u0", "v0", "rotation_deg", "translation")
COVERAGE = ("fu", "fv", "u0", "v0", "rotation_x_deg", "rotation_y_deg", "rotation_z_deg",
            "translation_x", "translation_y", "translation_z")


@pytest.mark.slow
@pytest.mark.parametrize("scene", ["paper", "rich"])
@pytest.mark.parametrize("noise", [0.1, 0.5, 1.0])
def test_refined_reaches_the_bound_and_its_standard_errors_are_calibrated(scene, noise):
    world = scene_world(scene)
    results = simulate_trials(world, methods={"refined": {"skew": True, "pixel_noise_px": noise}}, trials=TRIALS[scene],
                         rng=np.random.default_rng(int(noise * 10) + (0 if scene == "paper" else 100)),
                         image_noise_px=noise)["refined"]
    assert results.failures == 0
    bound = world_bound(world, image_noise_px=noise)
    ratios = {name: results.rms(name) / bound[name] for name in EFFICIENCY}
    assert all(0.85 <= r <= 1.15 for r in ratios.values()), ratios
    shares = {name: results.share_within_one_std(name) for name in COVERAGE}
    assert all(0.60 <= s <= 0.76 for s in shares.values()), shares


@pytest.mark.slow
def test_robot_noise_in_the_weighting_and_the_covariance():
    world = scene_world("rich")
    robot = (0.05, 0.01)  # mm, deg
    results = simulate_trials(world, methods={"refined": {"skew": True, "pixel_noise_px": 0.2, "robot_noise": robot}},
                         trials=TRIALS["rich"], rng=np.random.default_rng(7), image_noise_px=0.2,
                         motion_noise_mm=robot[0], rotation_noise_deg=robot[1])["refined"]
    bound = world_bound(world, image_noise_px=0.2, robot_noise=robot)
    image_only = world_bound(world, image_noise_px=0.2)
    assert bound["translation"] > 1.2 * image_only["translation"]  # the robot's noise matters here
    ratios = {name: results.rms(name) / bound[name] for name in EFFICIENCY}
    assert all(0.85 <= r <= 1.15 for r in ratios.values()), ratios
    shares = {name: results.share_within_one_std(name) for name in COVERAGE}
    assert all(0.60 <= s <= 0.76 for s in shares.values()), shares
