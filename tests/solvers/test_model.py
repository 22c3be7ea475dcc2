"""The reprojection model: analytic Jacobian against finite differences, and the Cramér-Rao bound
against a Fisher information computed by finite differences of the simulator's own forward model."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from helpers import central_differences, fisher_by_finite_differences
from selfcal.camera import Distortion
from selfcal.session import Setup, scene_mount_poses
from selfcal.sim.paper import paper_world
from selfcal.sim.world import random_world
from selfcal.geometry import exp_so3, left_jacobian
from selfcal.solvers.engine.model import Fixed, ModelSpec, Observations, ReprojectionModel
from selfcal.solvers.engine.uncertainty import cramer_rao_bound


@pytest.mark.parametrize("spec", [
    ModelSpec(),
    ModelSpec(skew=True, distortion="k1"),
    ModelSpec(skew=True, distortion="k1k2p1p2", pixel_noise_px=0.3, robot_noise=(0.05, np.radians(0.01))),
    ModelSpec(distortion="k1", pixel_noise_px=0.3, robot_noise=(0.05, np.radians(0.01)), setup=Setup.EYE_TO_HAND),
    ModelSpec(skew=True, distortion="k1k2", free_lens=False, robot_noise=(0.05, np.radians(0.01))),
    ModelSpec(distortion="k1", free_lens=False, free_mount=False),
], ids=["plain", "skew-k1", "full-with-robot-noise", "eye-to-hand-with-robot-noise", "lens-fixed", "lens-and-mount-fixed"])
def test_analytic_jacobian_matches_finite_differences(spec):
    rng = np.random.default_rng(4)
    world = random_world(rng, n_points=5, n_general=3, depth_spread=0.3)
    session = world.to_session()
    observations = Observations.from_points(session.points_px, session.T_base_flange)
    R0 = world.T_flange_camera[:3, :3] @ exp_so3(np.array([0.03, -0.02, 0.05]))
    lens = Distortion.from_dict({"k1": -0.12, "k2": 0.03, "p1": 1e-3, "p2": -2e-3})
    model = ReprojectionModel(spec, observations, R0, Fixed(world.K, lens, world.T_flange_camera))
    x = model.pack(world.K, lens, world.T_flange_camera,
                   world.points_base + rng.normal(0, 1, world.points_base.shape),
                   rng.normal(0, 0.003, (len(session.stations), 6)))
    analytic = model.jacobian(x)
    numeric = central_differences(model.residuals, x)
    scale = np.abs(numeric).max(axis=0) + 1e-9
    assert np.max(np.abs(analytic - numeric).max(axis=0) / scale) < 1e-5
    assert model.n_calibration == len(spec.calibration_names)


def test_what_the_model_keeps_of_the_last_x_follows_every_change_of_it():
    # The model keeps its forward pass at the last x (the solver takes the Jacobian where it has just taken the
    # residuals); a caller that changes its x in place, or asks again with another array, gets fresh numbers.
    world = random_world(np.random.default_rng(4), n_points=5, n_general=3, depth_spread=0.3)
    session = world.to_session()
    spec = ModelSpec(distortion="k1", robot_noise=(0.05, np.radians(0.01)))
    model = ReprojectionModel(spec, Observations.from_points(session.points_px, session.T_base_flange),
                              world.T_flange_camera[:3, :3])
    x = model.pack(world.K, Distortion(), world.T_flange_camera, world.points_base,
                   np.random.default_rng(5).normal(0, 0.003, (len(session.stations), 6)))
    x0 = x.copy()

    def fresh(x):
        return ReprojectionModel(spec, model.obs, model.R_mount_camera0).residuals(x)

    first = model.residuals(x)
    x[model.s_poses] += 0.01
    x[model.s_points] += 1.0
    np.testing.assert_array_equal(model.residuals(x0), first)
    np.testing.assert_array_equal(model.residuals(x), fresh(x))
    model.residuals(x0)
    np.testing.assert_array_equal(model.jacobian(x0),
                                  ReprojectionModel(spec, model.obs, model.R_mount_camera0).jacobian(x0))
    projected = model.project(x0)
    projected += 1.0  # a caller's own array
    np.testing.assert_array_equal(model.residuals(x0), first)


def test_left_jacobian():
    phi = np.array([0.4, -0.9, 0.3])
    d = np.array([1e-7, -2e-7, 1.5e-7])
    expected = Rotation.from_rotvec(phi + d) * Rotation.from_rotvec(phi).inv()
    assert np.allclose(expected.as_rotvec(), left_jacobian(phi) @ d, rtol=1e-5, atol=1e-13)


@pytest.mark.parametrize("scene", ["paper", "random"])
def test_cramer_rao_bound_matches_independent_finite_differences(scene):
    world = paper_world() if scene == "paper" else random_world(np.random.default_rng(21), n_points=6,
                                                                n_general=3, depth_spread=0.2)
    sigma = 0.7
    bound = cramer_rao_bound(world.K, world.T_flange_camera, world.points_base, world.T_base_flange,
                             pixel_noise_px=sigma, skew=True)
    reference = fisher_by_finite_differences(world, sigma, skew=True)
    to_report = np.ones(11)
    to_report[5:8] = np.degrees(1)
    reference = reference * np.outer(to_report, to_report)
    assert np.allclose(np.sqrt(np.diag(bound.covariance)), np.sqrt(np.diag(reference)), rtol=0.01)
    assert bound.names[:5] == ("fu", "fv", "skew", "u0", "v0")


def test_cramer_rao_bound_of_the_paper_scene_is_far_above_the_papers_table():
    # GUIDE.md section 1: at 1 px the bound on fu is about 90 px, the paper's Table III says 0.03 px.
    world = paper_world()
    bound = cramer_rao_bound(world.K, world.T_flange_camera, world.points_base, world.T_base_flange,
                             pixel_noise_px=1.0, skew=True)
    assert 80 < bound.std["fu"] < 100
    assert 2.0 < bound.std["rotation_y_deg"] < 3.0


def test_bound_scales_with_noise_and_robot_noise_adds():
    world = paper_world()
    args = (world.K, world.T_flange_camera, world.points_base, world.T_base_flange)
    low = cramer_rao_bound(*args, pixel_noise_px=0.1)
    high = cramer_rao_bound(*args, pixel_noise_px=1.0)
    assert np.isclose(high.std["fu"], 10 * low.std["fu"], rtol=1e-9)
    noisy_robot = cramer_rao_bound(*args, pixel_noise_px=0.1, robot_noise=(0.1, np.radians(0.02)))
    assert noisy_robot.std["fu"] > low.std["fu"] and noisy_robot.translation_std > low.translation_std


def test_singular_geometry_gives_an_undetermined_bound():
    world = paper_world()
    poses = world.T_base_flange[:4]  # translations only: the hand-eye translation is not observable
    bound = cramer_rao_bound(world.K, world.T_flange_camera, world.points_base, poses, pixel_noise_px=1.0)
    assert not np.isfinite(bound.condition)
    assert np.all(np.isnan(bound.covariance))


def test_one_model_for_both_setups_at_zero_corrections():
    """An eye-to-hand session whose recorded poses are the inverses of an eye-in-hand one's sees the same camera
    (``scene_mount_poses``): at zero pose corrections the two models give the same residuals; the setup changes
    only how the corrections are parametrised (on the recorded poses)."""
    rng = np.random.default_rng(7)
    world = random_world(rng, n_points=4, n_general=3)
    session = world.to_session()
    spec = ModelSpec(robot_noise=(0.05, np.radians(0.01)))
    residuals = []
    for setup in Setup:
        observations = Observations.from_points(session.points_px, scene_mount_poses(session.T_base_flange, setup))
        model = ReprojectionModel(replace(spec, setup=setup), observations, world.T_flange_camera[:3, :3])
        values = model.pack(world.K, Distortion(), world.T_flange_camera, world.points_base,
                            np.zeros((len(session.stations), 6)))
        residuals.append(model.residuals(values))
    np.testing.assert_allclose(residuals[1], residuals[0], atol=1e-9)
