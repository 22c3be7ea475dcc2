"""Method refined: exact recovery, distortion, robust loss, priors, standard errors and the verdict."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from selfcal.session import Session, Station
from selfcal.sim.world import random_world
from selfcal.solvers import calibrate
from selfcal.solvers.options import Prior

from helpers import assert_exact, draw_world_and_session, relative_errors, solve


@pytest.mark.parametrize("seed", range(30))
def test_exact_on_random_worlds(seed):
    world, session = draw_world_and_session(np.random.default_rng(3000 + seed), hide_points=seed % 2 == 1)
    calibration = solve("refined", session, skew=True)
    assert_exact(calibration, world)
    assert calibration.fit.converged


def test_zero_skew_is_the_default_and_exact_for_a_zero_skew_camera():
    world = random_world(np.random.default_rng(5), n_points=5, n_general=2, skew=False, depth_spread=0.2)
    calibration = solve("refined", world.to_session())
    assert calibration.intrinsics.skew == 0.0
    assert "skew" not in calibration.uncertainty.std
    assert_exact(calibration, world)


@pytest.mark.parametrize("model, distortion", [
    ("k1", {"k1": -0.15}),
    ("k1k2", {"k1": -0.12, "k2": 0.05}),
    ("k1k2p1p2", {"k1": 0.08, "k2": -0.02, "p1": 1e-3, "p2": -5e-4}),
])
def test_distortion_is_recovered(model, distortion):
    world = random_world(np.random.default_rng(9), n_points=12, n_translations=5, n_general=5,
                         depth_spread=0.2, skew=False, distortion=distortion)
    calibration = solve("refined", world.to_session(), distortion=model)
    assert_exact(calibration, world)
    for name, value in distortion.items():
        assert abs(getattr(calibration.distortion, name) - value) < 1e-8


def test_robot_noise_model_is_exact_without_noise():
    world = random_world(np.random.default_rng(6), n_points=6, n_general=3, skew=False)
    calibration = solve("refined", world.to_session(), robot_noise=(0.05, 0.01))
    assert_exact(calibration, world)


def test_robot_noise_with_a_station_that_sees_no_point():
    world = random_world(np.random.default_rng(6), n_points=6, n_general=3, skew=False)
    session = world.to_session()
    stations = list(session.stations)
    stations[2] = Station(stations[2].name, stations[2].T_base_flange, np.full_like(stations[2].points_px, np.nan))
    blind = Session(tuple(stations), session.reference, session.length_unit, session.image_size)
    calibration = solve("refined", blind, robot_noise=(0.05, 0.01),
                        prior=Prior(world.K, world.T_flange_camera))  # linear needs the translation seen
    assert_exact(calibration, world)


def test_many_points_seen_once_are_counted_not_all_listed():
    world = random_world(np.random.default_rng(6), n_points=20, n_general=3, skew=False)
    session = world.to_session()
    points = session.points_px.copy()
    points[1:, 6:] = np.nan  # 14 points seen at the reference only
    once = Session.from_arrays(session.T_base_flange, points, length_unit=session.length_unit,
                               image_size=session.image_size)
    calibration = solve("refined", once, robot_noise=None)
    linear, refined = [w.message for w in calibration.warnings if w.kind == "unused-points"]
    named = "14 point(s) (6, 7, 8, 9, 10, 11, 12, 13, 14, 15 and 4 more) are "
    assert linear.startswith(named + "not seen at the reference") and refined.startswith(named + "seen at fewer")


def test_a_prior_with_distortion_starts_from_it():
    distortion = {"k1": -0.35, "k2": 0.12}
    world = random_world(np.random.default_rng(9), n_points=12, n_translations=5, n_general=5,
                         depth_spread=0.2, skew=False, distortion=distortion)
    from selfcal.camera import Distortion
    from selfcal.motions import MotionPlan
    from selfcal.solvers.refined.fit import find_start

    prior = Prior(world.K * [[1.02], [0.99], [1]], world.T_flange_camera, Distortion.from_dict(distortion))
    session = world.to_session()
    start = find_start(session, MotionPlan.of(session), prior)
    assert start.report.kind == "prior" and start.distortion == prior.distortion
    np.testing.assert_array_equal(start.K, prior.K)
    calibration = solve("refined", session, distortion="k1k2", prior=prior, robot_noise=None)
    assert_exact(calibration, world)
    # The fit starts where the prior says, its distortion included: from the exact camera it stops at once (2
    # evaluations; 12-13 from the same prior without its distortion). Iteration counts against a linear start do
    # not show it: on exact data they are the rounding's, 13 or 21.
    at_the_truth = Prior(world.K, world.T_flange_camera, Distortion.from_dict(distortion))
    assert solve("refined", session, distortion="k1k2", prior=at_the_truth, robot_noise=None).fit.iterations <= 3


def test_robust_loss_resists_an_outlier_and_lists_it():
    world = random_world(np.random.default_rng(11), n_points=8, n_translations=5, n_general=4, skew=False)
    rng = np.random.default_rng(0)
    session = world.to_session(rng=rng, image_noise_px=0.3)
    stations = list(session.stations)
    points = stations[7].points_px.copy()
    points[3] += [25.0, -18.0]  # a mismatched feature
    stations[7] = Station(stations[7].name, stations[7].T_base_flange, points)
    corrupted = Session(tuple(stations), session.reference, "mm", session.image_size)
    exact_poses = {"pixel_noise_px": 0.3, "robot_noise": None}
    plain = solve("refined", corrupted, **exact_poses)
    robust = solve("refined", corrupted, loss="huber", loss_scale_px=1.0, **exact_poses)
    clean = solve("refined", session, **exact_poses)
    assert robust.downweighted[0].station == stations[7].name and robust.downweighted[0].point == "3"
    assert robust.downweighted[0].weight < 0.1
    assert plain.downweighted == ()  # the linear loss screens instead: the observation is left out
    assert [(o.station, o.point) for o in plain.fit.outliers] == [(stations[7].name, "3")]
    assert abs(plain.intrinsics.fu - clean.intrinsics.fu) < 0.5 * clean.uncertainty.std["fu"]
    assert abs(robust.intrinsics.fu - clean.intrinsics.fu) < 3 * clean.uncertainty.std["fu"]


def general_only_world(seed=4):
    return random_world(np.random.default_rng(seed), n_points=10, n_translations=0, n_rotations=0,
                        n_general=8, skew=False, depth_spread=0.3)


def test_prior_start_without_translations():
    world = general_only_world()
    session = world.to_session()
    K = world.K.copy()
    K[0, 0] *= 1.04
    K[1, 1] *= 0.97
    K[:2, 2] += [15, -10]
    T = world.T_flange_camera.copy()
    T[:3, :3] = T[:3, :3] @ Rotation.from_rotvec([2.0, -3.0, 1.5], degrees=True).as_matrix()
    T[:3, 3] += [8.0, -5.0, 6.0]
    calibration = solve("refined", session, prior=Prior(K=K, T_mount_camera=T))
    assert_exact(calibration, world)
    assert calibration.motion_groups["general"] == tuple(world.names[1:])
    assert calibration.fit.start.kind == "prior"


def test_standard_errors_are_consistent_with_the_covariance():
    world = random_world(np.random.default_rng(12), n_points=6, n_general=3, skew=False)
    calibration = solve("refined", world.to_session(rng=np.random.default_rng(1), image_noise_px=0.5))
    u = calibration.uncertainty
    assert np.allclose(u.covariance, u.covariance.T)
    assert np.all(np.linalg.eigvalsh(u.covariance) > 0)
    assert np.allclose(list(u.std.values()), np.sqrt(np.diag(u.covariance)))
    assert u.names == ("fu", "fv", "u0", "v0", "rotation_x_deg", "rotation_y_deg", "rotation_z_deg",
                       "translation_x", "translation_y", "translation_z")
    # The residual-based noise estimate is near the injected 0.5 px.
    assert 0.35 < calibration.fit.noise_estimate_px < 0.65


def test_verdict_good_poor_and_failed():
    world = random_world(np.random.default_rng(13), n_points=10, n_translations=5, n_general=4, skew=False)
    rng = np.random.default_rng(2)
    good = calibrate(world.to_session(rng=rng, image_noise_px=0.2), pixel_noise_px=0.2)
    assert good.verdict == "good", good.verdict_reasons
    # The same data judged against a much lower expected noise: residuals far above it.
    poor = calibrate(world.to_session(rng=rng, image_noise_px=0.2), pixel_noise_px=0.05)
    assert poor.verdict == "poor" and "times the expected noise" in poor.verdict_reasons[0]
    # Points swapped at the general motions (the linear start still works): no camera fits the data.
    session = world.to_session(rng=rng, image_noise_px=0.2)
    stations = [Station(s.name, s.T_base_flange, s.points_px[::-1].copy() if kind == "general" else s.points_px)
                for s, kind in zip(session.stations, world.kinds)]
    swapped = Session(tuple(stations), session.reference, "mm", session.image_size)
    assert calibrate(swapped, pixel_noise_px=0.2).verdict == "failed"
    failed = calibrate(swapped, pixel_noise_px=0.2, robot_noise=None)
    assert failed.verdict == "failed"
    assert any("do not fit the model" in reason for reason in failed.verdict_reasons)


def test_paper_scene_at_one_pixel_is_flagged_not_trusted():
    from selfcal.sim.paper import paper_world
    world = paper_world()
    calibration = calibrate(world.to_session(rng=np.random.default_rng(0), image_noise_px=1.0), pixel_noise_px=1.0,
                            skew=True)
    assert calibration.verdict in ("poor", "failed")
    assert any("standard error" in reason for reason in calibration.verdict_reasons)


def test_refinement_improves_on_the_linear_start():
    world = random_world(np.random.default_rng(14), n_points=8, n_translations=6, n_general=4, skew=False,
                         depth_spread=0.2)
    rng = np.random.default_rng(3)
    linear_err, refined_err = [], []
    for _ in range(10):
        session = world.to_session(rng=rng, image_noise_px=0.5)
        linear_err.append(relative_errors(calibrate(session, "linear"), world))
        refined_err.append(relative_errors(calibrate(session, "refined"), world))
    assert np.mean(refined_err, axis=0)[0] < np.mean(linear_err, axis=0)[0]


def test_a_robust_loss_that_weighs_down_much_of_the_data_is_not_good():
    """--loss cauchy once said good at 42.9 px RMS: the share it weighs down is a reason of the verdict."""
    from selfcal.sim.scenes import rich_world

    session = rich_world().to_session(rng=np.random.default_rng(0), image_noise_px=0.3)
    rng = np.random.default_rng(1)
    points = session.points_px.copy()
    wrong = rng.random(points.shape[:2]) < 0.3
    points[wrong] += rng.normal(0, 60, (int(wrong.sum()), 2))
    spoiled = Session.from_arrays(session.T_base_flange, points, length_unit="mm", image_size=session.image_size)
    options = dict(loss="cauchy", loss_scale_px=1.0, pixel_noise_px=0.3, folds=None)
    calibration = calibrate(spoiled, **options)
    assert calibration.verdict != "good"
    assert any(r.startswith("the robust loss weighs down") for r in calibration.verdict_reasons)
    clean = calibrate(session, **options)
    assert not any(r.startswith("the robust loss weighs down") for r in clean.verdict_reasons)
