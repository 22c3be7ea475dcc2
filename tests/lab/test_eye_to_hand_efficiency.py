"""Monte-Carlo: ``refined`` on an eye-to-hand session against the Cramér-Rao bound, as for eye-in-hand
(tests/lab/test_efficiency.py): RMS error within 15 % of the bound for fu, fv, u0, v0, the camera's rotation
angle and position, and the share of trials within one reported standard error 0.60-0.76. With robot noise,
the bound is that of the noise on the recorded poses."""

from __future__ import annotations

import numpy as np
import pytest

from selfcal.lab.montecarlo import QUANTITIES, TrialResults, bound_of, errors_of, world_bound
from selfcal.sim.fixed_camera import gripper_world
from selfcal.solvers import calibrate

TRIALS = 400
EFFICIENCY = ("fu", "fv", "u0", "v0", "rotation_deg", "translation")
COVERAGE = ("fu", "fv", "u0", "v0", "rotation_x_deg", "rotation_y_deg", "rotation_z_deg",
            "translation_x", "translation_y", "translation_z")


@pytest.mark.slow
@pytest.mark.parametrize("robot", [None, (0.3, 0.01)], ids=["image-noise", "image-and-robot-noise"])
def test_eye_to_hand_refined_reaches_the_bound_and_its_standard_errors_are_calibrated(robot):
    world = gripper_world()
    rng = np.random.default_rng(17 if robot else 16)
    noise = 0.5
    results = TrialResults()
    for _ in range(TRIALS):
        session = world.to_session(rng=rng, image_noise_px=noise, motion_noise_mm=robot[0] if robot else 0.0,
                                   rotation_noise_deg=robot[1] if robot else 0.0)
        calibration = calibrate(session, skew=True, distortion="none", robot_noise=robot, pixel_noise_px=noise)
        errors = errors_of(calibration.K, calibration.T_base_camera, world)
        results.errors.append({name: errors[name] for name in QUANTITIES})
        results.std_errors.append(bound_of(calibration.uncertainty))
    bound = world_bound(world, image_noise_px=noise, robot_noise=robot)
    ratios = {name: results.rms(name) / bound[name] for name in EFFICIENCY}
    assert all(0.85 <= r <= 1.15 for r in ratios.values()), ratios
    shares = {name: results.share_within_one_std(name) for name in COVERAGE}
    assert all(0.60 <= s <= 0.76 for s in shares.values()), shares
    if robot:  # the robot's noise matters here, and only its model on the recorded poses is at the bound
        image_only = world_bound(world, image_noise_px=noise)
        assert bound["translation"] > 1.2 * image_only["translation"]
