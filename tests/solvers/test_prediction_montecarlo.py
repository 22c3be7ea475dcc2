"""Monte Carlo of issue 26: the automatic robot-noise choice predicts new poses about as well as the best candidate
(the oracle, judged on the truth), and the drift check flags a bumped camera and leaves a still one alone.

The worlds: a known lens (``--distortion none`` given), 14 calibration stations and 14 test stations (new poses)
of one random world, the recorded poses exact, with random noise (0.2 mm, 0.02 deg), or with a smooth systematic
error (a function of the pose, the same at the calibration and the test stations). A calibration's true prediction
error is the RMS over the test stations of its points projected through it from the recorded test poses, against
the true image points (noise-free, from the true poses).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from selfcal import calibrate
from selfcal.camera import project
from selfcal.geometry import invert_transform, make_transform
from selfcal.noise import RobotNoise
from selfcal.session import Session
from selfcal.solvers.options import Prior
from selfcal.sim.world import random_world
from selfcal.solvers.refined.drift import check_drift

TRIALS = 100
STATIONS = 14


def _systematic(T: np.ndarray) -> np.ndarray:
    """A smooth pose error, a function of the pose: 0.3 mm and 0.03 deg at most."""
    t = T[:, :3, 3] / 150.0
    shift = 0.3 * np.stack([np.sin(t[:, 0] + t[:, 1]), np.cos(t[:, 1] - t[:, 2]), np.sin(t[:, 2])], axis=1)
    turn = np.radians(0.03) * np.stack([np.cos(t[:, 2]), np.sin(t[:, 0]), np.sin(t[:, 1] + t[:, 2])], axis=1)
    return make_transform(T[:, :3, :3] @ Rotation.from_rotvec(turn).as_matrix(), T[:, :3, 3] + shift)


def _recorded(T: np.ndarray, kind: str, rng: np.random.Generator) -> np.ndarray:
    if kind == "exact":
        return T.copy()
    if kind == "systematic":
        return _systematic(T)
    turn = Rotation.from_rotvec(rng.normal(0, np.radians(0.02), (len(T), 3))).as_matrix()
    return make_transform(T[:, :3, :3] @ turn, T[:, :3, 3] + rng.normal(0, 0.2, (len(T), 3)))


def _prediction_error(calibration, world, test: slice, recorded: np.ndarray) -> float:
    truth = world.project()[test]
    predicted = project(calibration.K, calibration.distortion,
                        invert_transform(recorded[test] @ calibration.T_mount_camera), np.nan_to_num(calibration.points_base))
    error = (predicted - truth)[:, np.all(np.isfinite(calibration.points_base), axis=1)]
    return float(np.sqrt(np.nanmean(error ** 2)))


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["exact", "random", "systematic"])
def test_the_robot_noise_chosen_predicts_within_five_percent_of_the_oracle(kind):
    rng = np.random.default_rng({"exact": 30, "random": 31, "systematic": 32}[kind])
    near = 0
    for _ in range(TRIALS):
        world = random_world(rng, n_points=8, n_translations=4, n_rotations=2, n_general=2 * STATIONS - 7,
                             depth_spread=0.3, skew=False)
        recorded = _recorded(world.T_base_flange, kind, rng)
        calibration_part, test = slice(0, STATIONS), slice(STATIONS, None)
        points = world.project() + rng.normal(0, 0.3, world.project().shape)
        names = list(world.names)
        session = Session.from_arrays(recorded[calibration_part], points[calibration_part], length_unit="mm",
                                      image_size=world.image_size, names=names[:STATIONS])
        chosen = calibrate(session, distortion="none", pixel_noise_px=0.3)
        estimate = chosen.fit.noise
        # the oracle's candidates, started where the choice ended (the same optimum, without another search)
        fixed = dict(distortion="none", pixel_noise_px=estimate.pixel_px, folds=None,
                     prior=Prior(chosen.K, chosen.T_mount_camera))
        candidates = [calibrate(session, robot_noise=None, **fixed),
                      calibrate(session, robot_noise=RobotNoise(estimate.position_mm, estimate.rotation_deg), **fixed)]
        errors = [_prediction_error(c, world, test, recorded) for c in candidates]
        near += _prediction_error(chosen, world, test, recorded) <= 1.05 * min(errors)
    assert near >= 0.9 * TRIALS, near


@pytest.mark.slow
def test_the_drift_check_flags_a_bump_and_leaves_a_still_camera_alone():
    rng = np.random.default_rng(40)
    world = random_world(rng, n_points=16, n_translations=4, n_rotations=2, n_general=23, depth_spread=0.3,
                         skew=False)
    stored = calibrate(world.to_session(rng=rng, image_noise_px=0.2), pixel_noise_px=0.2)
    bump = make_transform(Rotation.from_rotvec([0.0, 0.3, 0.0], degrees=True).as_matrix(), np.array([0.0, 0.0, 1.0]))
    bumped = replace(world, T_flange_camera=world.T_flange_camera @ bump)
    flagged = {"still": 0, "bumped": 0}
    for _ in range(TRIALS):
        for name, w in (("still", world), ("bumped", bumped)):
            flagged[name] += not check_drift(stored, w.to_session(rng=rng, image_noise_px=0.2),
                                             pixel_noise_px=0.2).predicts
    assert flagged["bumped"] >= 0.95 * TRIALS and flagged["still"] <= 0.05 * TRIALS, flagged
