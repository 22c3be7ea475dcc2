"""The camera model: intrinsics, the Distortion value, the one projection, and the inverse of the lens model."""

from __future__ import annotations

import numpy as np
import pytest

from selfcal.camera import (Distortion, DistortionModel, Intrinsics, distort_normalized, distortion_jacobian,
                            normalized_to_pixels, pixels_to_normalized, project, undistort_normalized,
                            undistort_pixels)
from selfcal.errors import InputError
from selfcal.geometry import invert_transform
from selfcal.sim.world import World, random_world

K = np.array([[800.0, 0.5, 400.0], [0.0, 620.0, 290.0], [0.0, 0.0, 1.0]])
COEFFICIENTS = np.array([-0.25, 0.08, 1e-3, -2e-3])


def test_intrinsics_round_trip_and_plain_floats():
    intrinsics = Intrinsics.from_K(K)
    assert np.array_equal(intrinsics.K, K)
    assert all(type(v) is float for v in intrinsics.as_dict().values())


def test_distortion_value_names_its_model():
    distortion = Distortion.from_dict({"k1": -0.2, "k2": 0.05})
    assert distortion.model == DistortionModel.K1K2 and distortion.as_dict() == {"k1": -0.2, "k2": 0.05}
    assert np.array_equal(distortion.vector, [-0.2, 0.05, 0.0, 0.0])
    assert Distortion().as_dict() == {} and not np.any(Distortion().vector)
    assert Distortion.from_dict({"k1": 0.1}, "k1k2p1p2").as_dict() == {"k1": 0.1, "k2": 0.0, "p1": 0.0, "p2": 0.0}
    with pytest.raises(InputError, match="unknown distortion model 'k3'"):
        DistortionModel.parse("k3")


def test_pixels_and_normalised_coordinates_are_inverse():
    pixels = np.random.default_rng(0).uniform(0, 800, (50, 2))
    assert np.allclose(normalized_to_pixels(K, pixels_to_normalized(K, pixels)), pixels, atol=1e-10)


def test_distortion_jacobian_matches_finite_differences():
    xy = np.random.default_rng(1).uniform(-0.6, 0.6, (20, 2))
    J = distortion_jacobian(xy, COEFFICIENTS)
    h = 1e-7
    for axis in range(2):
        step = np.zeros(2)
        step[axis] = h
        numeric = (distort_normalized(xy + step, COEFFICIENTS) - distort_normalized(xy - step, COEFFICIENTS)) / (2 * h)
        assert np.allclose(J[..., axis], numeric, atol=1e-7)


def test_undistortion_inverts_distortion_inside_the_fold_and_is_nan_beyond_it():
    xy = np.random.default_rng(2).uniform(-0.7, 0.7, (200, 2))
    assert np.allclose(undistort_normalized(distort_normalized(xy, COEFFICIENTS), COEFFICIENTS), xy, atol=1e-10)
    # Strong barrel distortion folds back: r_d = r (1 - 0.5 r^2) peaks at r = 0.816, r_d = 0.544.
    barrel = np.array([-0.5, 0.0, 0.0, 0.0])
    inside, beyond = undistort_normalized(np.array([[0.5, 0.0], [0.6, 0.0]]), barrel)
    assert np.allclose(distort_normalized(inside, barrel), [0.5, 0.0]) and np.isnan(beyond).all()
    pixels = np.array([[410.0, 300.0], [np.nan, np.nan]])
    assert np.isnan(undistort_pixels(K, COEFFICIENTS, pixels)[1]).all()
    assert np.array_equal(undistort_pixels(K, np.zeros(4), pixels[:1]), pixels[:1])


def test_the_projection_agrees_with_the_simulators_independent_forward_model():
    # World.project is the one deliberate second copy of the projection (the simulator must share no code
    # with what it tests); camera.project is the library's.
    world = random_world(np.random.default_rng(3), n_points=6, n_general=2,
                         distortion={"k1": -0.1, "k2": 0.02, "p1": 5e-4, "p2": -5e-4})
    T_camera_base = invert_transform(world.T_base_flange @ world.T_flange_camera)
    projected = project(world.K, Distortion.from_dict(world.distortion), T_camera_base, world.points_base)
    assert np.allclose(projected, world.project(), atol=1e-9)


def test_points_behind_the_camera_project_to_nan():
    behind = project(K, None, np.eye(4), np.array([[0.0, 0.0, 500.0], [10.0, 0.0, -500.0], [0.0, 0.0, 0.0]]))
    assert np.allclose(behind[0], [400.0, 290.0]) and np.isnan(behind[1:]).all()


def test_world_projection_is_what_the_simulator_writes():
    world = random_world(np.random.default_rng(4), n_points=3)
    assert isinstance(world, World) and np.allclose(world.to_session().points_px, world.project())
