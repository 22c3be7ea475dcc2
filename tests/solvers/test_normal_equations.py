"""The block normal equations (points eliminated) agree with the dense ones built from the full Jacobian."""

from __future__ import annotations

import numpy as np
import pytest

from selfcal.camera import Distortion
from selfcal.geometry import exp_so3
from selfcal.sim.world import random_world
from selfcal.solvers.engine.model import ModelSpec, Observations, ReprojectionModel
from selfcal.solvers.engine.normal_equations import NUMPY_SOLVE_MAX, DenseNormal, reprojection_normal, spd_solve


def model_and_x(spec, seed=4):
    rng = np.random.default_rng(seed)
    world = random_world(rng, n_points=7, n_general=3, depth_spread=0.3)
    session = world.to_session(rng=rng, image_noise_px=0.5)
    observations = Observations.from_points(session.points_px, session.T_base_flange)
    R0 = world.T_flange_camera[:3, :3] @ exp_so3(np.array([0.03, -0.02, 0.05]))
    model = ReprojectionModel(spec, observations, R0)
    x = model.pack(world.K, Distortion.from_dict({"k1": -0.1, "k2": 0.02, "p1": 1e-3, "p2": -1e-3}),
                   world.T_flange_camera, world.points_base + rng.normal(0, 1, world.points_base.shape),
                   rng.normal(0, 0.002, (len(session.stations), 6)))
    return model, x, rng


SPECS = [ModelSpec(), ModelSpec(skew=True, distortion="k1k2p1p2", pixel_noise_px=0.3,
                                robot_noise=(0.05, np.radians(0.01)))]


@pytest.mark.parametrize("spec", SPECS, ids=["plain", "distortion-and-robot-noise"])
def test_block_and_dense_systems_give_the_same_steps(spec):
    model, x, rng = model_and_x(spec)
    r = model.residuals(x)
    weights = rng.uniform(0.2, 1.0, r.size)
    block = reprojection_normal(model, x, weights)
    dense = DenseNormal(np.sqrt(weights)[:, None] * model.jacobian(x), np.sqrt(weights) * r)
    assert np.allclose(block.scale, dense.scale, rtol=1e-12)
    assert np.allclose(block.gradient, dense.gradient, rtol=1e-9, atol=1e-12)
    for damping in (1e-3, 1.0):
        step = block.solve(damping)
        assert np.allclose(step, dense.solve(damping), rtol=1e-7, atol=1e-10)
        assert np.isclose(block.quadratic(step), dense.quadratic(step), rtol=1e-9)


@pytest.mark.parametrize("spec", SPECS, ids=["plain", "distortion-and-robot-noise"])
def test_the_reduced_system_gives_the_dense_covariance(spec):
    model, x, _ = model_and_x(spec)
    J = model.jacobian(x)
    camera = model.camera_side()
    expected = np.linalg.inv(J.T @ J)[np.ix_(camera, camera)]
    covariance, condition = reprojection_normal(model, x).camera_covariance()
    assert np.allclose(covariance, expected, rtol=1e-6, atol=1e-12 * np.abs(expected).max())
    assert np.isfinite(condition) and condition > 1


def test_a_point_seen_once_makes_the_covariance_undetermined():
    model, x, _ = model_and_x(ModelSpec())
    keep = ~((model.obs.point == 0) & (model.obs.station > 0))
    obs = Observations(model.obs.station[keep], model.obs.point[keep], model.obs.uv[keep], model.obs.T_base_flange,
                       model.obs.n_points)
    lonely = ReprojectionModel(model.spec, obs, model.R_mount_camera0)
    covariance, condition = reprojection_normal(lonely, x).camera_covariance()
    assert np.isnan(covariance).all() and condition == np.inf


@pytest.mark.parametrize("n", [3, NUMPY_SOLVE_MAX, NUMPY_SOLVE_MAX + 1, 200])
def test_spd_solve_agrees_with_scipy_and_refuses_what_is_not_positive_definite(n):
    from scipy.linalg import cho_factor, cho_solve

    rng = np.random.default_rng(n)
    J = rng.normal(size=(2 * n, n))
    A, b = J.T @ J, rng.normal(size=(n, 2))
    np.testing.assert_allclose(spd_solve(A, b), cho_solve(cho_factor(A), b), rtol=1e-9, atol=1e-12)
    indefinite = A.copy()
    indefinite[0, 0] = -1.0  # a negative diagonal entry: not positive definite
    with pytest.raises(np.linalg.LinAlgError):
        spd_solve(indefinite, b)
    broken = A.copy()
    broken[1, 1] = np.nan
    with pytest.raises(ValueError):
        spd_solve(broken, b)
