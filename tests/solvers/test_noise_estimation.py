"""robot_noise="auto": the image and pose noise estimated from the data (variance components)."""

from __future__ import annotations

import numpy as np
import pytest

from selfcal.result import WarningKind
from selfcal.sim.world import random_world
from selfcal.solvers import calibrate
from selfcal.solvers.options import Prior

from helpers import run_cli


def estimate(seed: int, pixel: float, mm: float, deg: float, n_general: int = 16, **options):
    world = random_world(np.random.default_rng(seed), n_points=15, n_translations=8, n_general=n_general,
                         depth_spread=0.2, skew=False)
    session = world.to_session(rng=np.random.default_rng(seed + 1), image_noise_px=pixel, motion_noise_mm=mm,
                               rotation_noise_deg=deg)
    # a prior start: with rotation noise no recorded translation is pure
    return world, session, calibrate(session, "refined", robot_noise="auto", pixel_noise_px=1.0,
                                     prior=Prior(world.K, world.T_flange_camera), **options)


def relative_errors(trials: int, pixel: float, mm: float, deg: float) -> np.ndarray:
    """The estimates' relative errors, each from a solve without the cross-validation (it comes after the
    estimate and leaves it as it is, test_the_estimate_does_not_depend_on_the_cross_validation, unless the outlier
    screening leaves observations out and solves again)."""
    out = []
    for t in range(trials):
        e = estimate(300 + 10 * t, pixel, mm, deg, folds=None)[2].fit.noise
        out.append([e.pixel_px / pixel - 1, e.position_mm / mm - 1, e.rotation_deg / deg - 1])
    return np.abs(np.array(out))


def test_the_estimate_does_not_depend_on_the_cross_validation():
    assert estimate(300, 0.3, 0.5, 0.05)[2].fit.noise == estimate(300, 0.3, 0.5, 0.05, folds=None)[2].fit.noise


def test_the_noise_of_image_and_robot_is_estimated():
    errors = relative_errors(6, 0.3, 0.5, 0.05)
    assert np.all(np.median(errors, axis=0) < 0.15), errors


@pytest.mark.slow
def test_nine_in_ten_estimates_are_within_a_quarter_of_the_truth():
    # Measured and not yet met: at 1 px image noise, 0.2 mm and 0.1 deg, only 14 % of the position estimates
    # are within 25 % (the position share is small next to the image noise); image 100 %, rotation 99 %.
    errors = relative_errors(100, 0.3, 0.5, 0.05)
    assert np.all(np.mean(errors < 0.25, axis=0) >= 0.9), np.mean(errors < 0.25, axis=0)


def test_the_estimates_come_with_standard_errors_and_in_the_text_report(tmp_path):
    world, session, calibration = estimate(11, 0.3, 0.5, 0.05)
    e = calibration.fit.noise
    assert all(getattr(e, f"{k}_std") > 0 for k in ("pixel_px", "position_mm", "rotation_deg"))
    from selfcal.io.session_file import write_session

    write_session(session, tmp_path / "s.json")
    code, stdout, stderr = run_cli("solve", tmp_path / "s.json", "--robot-noise", "auto",
                                   "--prior-intrinsics", ",".join(str(world.K[i, j]) for i, j in ((0, 0), (1, 1), (0, 2), (1, 2))),
                                   "--prior-mount", "xyz_rotvec:" + ",".join(map(str, _xyz_rotvec(world.T_flange_camera))))
    assert code == 0, stderr
    assert "noise estimated from the data" in stdout and "flange position mm" in stdout


def test_too_few_stations_keep_the_start_value_and_say_so():
    world = random_world(np.random.default_rng(21), n_points=3, n_translations=3, n_general=2, depth_spread=0.2,
                         skew=False)
    session = world.to_session(rng=np.random.default_rng(22), image_noise_px=0.3, motion_noise_mm=0.5,
                               rotation_noise_deg=0.05)
    calibration = calibrate(session, "refined", robot_noise="auto", distortion="none",
                            prior=Prior(world.K, world.T_flange_camera))
    estimates = calibration.fit.noise
    assert (estimates.position_mm, estimates.rotation_deg) == (0.5, 0.05)  # the start values
    assert estimates.position_mm_std is None and estimates.rotation_deg_std is None
    assert estimates.pixel_px_std > 0 and estimates.not_separable == ("position", "rotation")
    assert any(w.kind == WarningKind.NOISE_NOT_ESTIMATED and "position, rotation" in w.message
               for w in calibration.warnings)


def _xyz_rotvec(T):
    from scipy.spatial.transform import Rotation

    return [*T[:3, 3], *Rotation.from_matrix(T[:3, :3]).as_rotvec(degrees=True)]


@pytest.mark.parametrize("value", ["12", "bogus", (1.0,), (0.5, "x"), (-1.0, 0.05)])
def test_a_robot_noise_that_is_not_two_positive_numbers_or_auto_is_refused(value):
    from selfcal.errors import InputError
    from selfcal.solvers.options import RefineOptions

    with pytest.raises(InputError, match="auto or none"):
        RefineOptions(robot_noise=value)


COVERED = ("fu", "fv", "u0", "v0", "rotation_x_deg", "rotation_y_deg", "rotation_z_deg", "translation_x",
           "translation_y", "translation_z")


@pytest.mark.slow
def test_standard_errors_stay_calibrated_and_the_accuracy_is_that_of_the_true_noise():
    # The default settings (noise estimated, lens model chosen), 100 trials: each parameter
    # within one reported standard error in 60-76 % of them (68 % for a calibrated Gaussian error), and the
    # hand-eye RMS errors within 10 % of those with the true noise and lens model given.
    from selfcal.lab.montecarlo import errors_of

    inside, errors_auto, errors_true = [], [], []
    for t in range(100):
        world, session, calibration = estimate(500 + 10 * t, 0.3, 0.5, 0.05)
        errors, std = errors_of(calibration.K, calibration.T_flange_camera, world), calibration.uncertainty.std
        inside.append([abs(errors[name]) < std[name] for name in COVERED])
        given = calibrate(session, "refined", robot_noise=(0.5, 0.05), pixel_noise_px=0.3, distortion="none",
                          prior=Prior(world.K, world.T_flange_camera))
        truth = errors_of(given.K, given.T_flange_camera, world)
        errors_auto.append([errors["rotation_deg"], errors["translation"]])
        errors_true.append([truth["rotation_deg"], truth["translation"]])
    share = np.mean(inside, axis=0)
    assert np.all((0.6 <= share) & (share <= 0.76)), dict(zip(COVERED, share))
    rms = lambda e: np.sqrt(np.mean(np.square(e), axis=0))  # noqa: E731
    assert np.all(rms(errors_auto) <= 1.1 * rms(errors_true)), (rms(errors_auto), rms(errors_true))


def test_stated_robot_noise_far_from_the_data_makes_the_verdict_poor():
    world, session, _ = estimate(41, 0.3, 0.5, 0.05)
    prior = Prior(world.K, world.T_flange_camera)
    stated = calibrate(session, "refined", robot_noise=(0.05, 0.005), pixel_noise_px=0.3, distortion="none",
                       prior=prior)
    assert stated.verdict == "poor"
    assert any("times the stated robot noise" in reason and "--robot-noise auto" in reason
               for reason in stated.verdict_reasons)
    estimated = calibrate(session, "refined", pixel_noise_px=0.3, distortion="none", prior=prior)
    assert not any("robot noise" in reason for reason in estimated.verdict_reasons)


def test_standard_errors_with_stated_robot_noise_scale_only_the_image_share():
    # The image noise is 0.1 px but 1 px is expected: scaling the whole covariance by the residuals would
    # shrink the robot's share of the variance too (the 1.26 mm reported against a 7.3 mm bound).
    # Scaling the image share alone never reports less than the bound; one step at the wrong weights
    # overestimates the image noise (0.18 px), so the intrinsics' errors come out 1.6x the bound.
    world, session, _ = estimate(51, 0.1, 0.5, 0.05)
    prior = Prior(world.K, world.T_flange_camera)
    fitted = calibrate(session, "refined", robot_noise=(0.5, 0.05), pixel_noise_px=1.0, distortion="none",
                       prior=prior)
    from selfcal.solvers.engine.uncertainty import cramer_rao_bound

    bound = cramer_rao_bound(world.K, world.T_flange_camera, world.points_base, session.T_base_flange,
                             pixel_noise_px=0.1, skew=False, robot_noise=(0.5, np.radians(0.05)))
    for name in COVERED:
        assert 0.9 < fitted.uncertainty.std[name] / bound.std[name] < 2.0, name


def test_an_estimate_past_what_a_noise_can_be_is_held_there_and_fails_the_verdict(monkeypatch):
    # Poses read wrongly (radians as degrees) can drive the estimated robot noise past 180 degrees; the estimate
    # stays at the largest stated noise, and the result is failed, not an input error about a noise never given.
    from selfcal.noise import MAX_ROBOT_NOISE_DEG, MAX_ROBOT_NOISE_MM
    from selfcal.solvers.refined import noise as estimation

    real = estimation.linearised_factors

    def inflated(*args, **kwargs):
        factors, fixed, step = real(*args, **kwargs)
        return np.array([1.0, 1e16, 1e16]), fixed, step

    monkeypatch.setattr(estimation, "linearised_factors", inflated)
    calibration = estimate(300, 0.3, 0.5, 0.05, folds=None)[2]
    noise = calibration.fit.noise
    assert (noise.position_mm, noise.rotation_deg) == (MAX_ROBOT_NOISE_MM, MAX_ROBOT_NOISE_DEG)
    assert noise.position_mm_std is None and noise.rotation_deg_std is None  # bounds, not estimates
    assert calibration.verdict == "failed"
    assert any("the poses are read wrongly" in reason for reason in calibration.verdict_reasons)
