"""The paper's equations, written once over a batch axis: each equation holds at the truth, the batch
agrees with the per-session methods, and singular systems are refused."""

from __future__ import annotations

import numpy as np
import pytest

from helpers import solve
from selfcal.errors import DegenerateError
from selfcal.geometry import invert_transform
from selfcal.motions import MotionPlan
from selfcal.sim.paper import paper_world
from selfcal.sim.scenes import rich_world
from selfcal.sim.world import random_world
from selfcal.solvers.linear.paper_equations import (batch_inputs, decompose_projection, lstsq_batch,
                                             mount_translation_system, solve_linear_batch, solve_sun2017_batch,
                                             solve_system, translation_system)


def truth_of(world):
    T_camera_flange = invert_transform(world.T_flange_camera)
    return T_camera_flange[:3, :3], T_camera_flange[:3, 3]


@pytest.mark.parametrize("scene", ["paper", "rich"])
def test_batched_solvers_match_the_per_session_solvers(scene):
    world = paper_world() if scene == "paper" else rich_world()
    rng = np.random.default_rng(0)
    sessions = [world.to_session(rng=rng, image_noise_px=0.5, motion_noise_mm=0.05) for _ in range(20)]
    plans = [MotionPlan.of(s) for s in sessions]
    inputs = batch_inputs(plans, np.stack([s.points_px for s in sessions]))
    K, T = solve_sun2017_batch(*inputs)
    K_lin, T_lin = solve_linear_batch(*inputs, image_size=world.image_size)
    for i, session in enumerate(sessions):
        paper = solve("sun2017", session)
        linear = solve("linear", session)
        assert np.allclose(K[i], paper.K, rtol=1e-8, atol=1e-8)
        assert np.allclose(T[i], paper.T_flange_camera, rtol=1e-8, atol=1e-8)
        assert np.allclose(K_lin[i], linear.K, rtol=1e-8, atol=1e-8)
        assert np.allclose(T_lin[i], linear.T_flange_camera, rtol=1e-8, atol=1e-8)


@pytest.mark.parametrize("seed", range(5))
def test_translation_equations_hold_at_the_truth(seed):
    world = random_world(np.random.default_rng(seed), n_points=4, n_translations=4, depth_spread=0.3)
    session = world.to_session()
    plan = MotionPlan.of(session)
    R_camera_flange, _ = truth_of(world)
    depths = world.points_camera()[0, :, 2]
    M_prime = world.K @ R_camera_flange / depths[0]
    b, points_ref, points_t, *_ = batch_inputs([plan], session.points_px[None])
    A, rhs = translation_system(b, points_ref, points_t, depth_ratios=True)
    x = np.concatenate([M_prime.ravel(), depths[1:] / depths[0]])
    assert np.allclose(A[0] @ x, rhs[0], atol=1e-9 * np.abs(rhs).max())
    # Without depth ratios the equations hold only where the depths are equal (the paper's assumption).
    A, rhs = translation_system(b, points_ref, points_t)
    assert not np.allclose(A[0] @ M_prime.ravel(), rhs[0], atol=1e-6 * np.abs(rhs).max())


def test_decomposition_recovers_the_camera_the_rotation_and_the_depth():
    world = paper_world()
    R_camera_flange, _ = truth_of(world)
    z01, K, R = decompose_projection(world.K @ R_camera_flange / 512.0)
    assert np.isclose(z01, 512.0) and np.allclose(K, world.K) and np.allclose(R, R_camera_flange)
    with pytest.raises(DegenerateError, match="no depth"):
        decompose_projection(np.zeros((3, 3)))
    with pytest.raises(DegenerateError, match="negative focal length"):
        decompose_projection(np.diag([-800.0, 600.0, 1.0]) @ R_camera_flange)


def test_mount_equations_hold_at_the_truth():
    world = random_world(np.random.default_rng(3), n_points=5, n_rotations=1, n_general=2, depth_spread=0.3)
    session = world.to_session()
    R_camera_flange, pm = truth_of(world)
    _, points_ref, _, motions_R, motions_b, points_r = batch_inputs([MotionPlan.of(session)],
                                                                    session.points_px[None])
    depths = world.points_camera()[0, :, 2]
    A, rhs, _ = mount_translation_system(world.K[None], R_camera_flange[None], motions_R, motions_b, points_ref,
                                         points_r, depths[None])
    assert np.allclose(np.einsum("bjnik,k->bjni", A, pm), rhs, atol=1e-9 * np.abs(rhs).max())


def test_batched_least_squares_matches_numpy_and_singular_systems_are_refused():
    rng = np.random.default_rng(1)
    A, rhs = rng.normal(size=(4, 30, 5)) * [1, 1e3, 1e-3, 1, 10], rng.normal(size=(4, 30))
    expected = [np.linalg.lstsq(a, r, rcond=None)[0] for a, r in zip(A, rhs)]
    assert np.allclose(lstsq_batch(A, rhs), expected, rtol=1e-10)
    assert np.allclose(solve_system(A[0], rhs[0], what="x"), expected[0], rtol=1e-10)
    singular = A[0].copy()
    singular[:, 4] = 2 * singular[:, 3]
    with pytest.raises(DegenerateError, match="singular"):
        solve_system(singular, rhs[0], what="x")
    with pytest.raises(DegenerateError, match="4 equations for 5 unknowns"):
        solve_system(A[0, :4], rhs[0, :4], what="x")
    with pytest.raises(DegenerateError, match="appears in no equation"):
        solve_system(A[0] * [1, 1, 1, 1, 0], rhs[0], what="x")
