"""The global search's batched screening pre-fit (selfcal.solvers.refined.global_screen) against the
one-at-a-time Levenberg-Marquardt it replaces, on the same candidates."""

from __future__ import annotations

import numpy as np
import pytest

from selfcal.camera import Distortion
from selfcal.geometry import invert_transform, make_transform
from selfcal.noise import Loss
from selfcal.session import Setup, scene_mount_poses
from selfcal.sim.fixed_camera import random_fixed_camera_world
from selfcal.sim.world import random_world
from selfcal.solvers.engine.model import ModelSpec, Observations, ReprojectionModel
from selfcal.solvers.engine.robust import fit_reprojection
from selfcal.solvers.engine.triangulation import triangulate_points
from selfcal.solvers.refined.global_screen import screen_prefits
from selfcal.solvers.refined.global_start import _plausible, axis_aligned_rotations


#: More than the screening's 8: the near start converges (the ftol rule) and the far ones' damping grows and falls.
ITERATIONS = 15


def _candidates(session, world, rng):
    """Starts near and far: the truth a little off (it converges within the iterations, without noise), 8 of the 24
    axis-aligned mounts at two focal lengths, offsets of up to 50 mm."""
    width, height = session.image_size
    near = world.T_mount_camera.copy()
    near[:3, 3] += 2.0
    starts = [(world.K * [[1.01], [0.99], [1]], near)]
    for f in (0.6 * width, 1.4 * width):
        K = np.array([[f, 0.0, width / 2], [0.0, f * 1.02, height / 2], [0.0, 0.0, 1.0]])
        for R in axis_aligned_rotations()[::3]:
            starts.append((K, make_transform(R, rng.uniform(-50, 50, 3))))
    return starts


@pytest.mark.parametrize("setup", [Setup.EYE_IN_HAND, Setup.EYE_TO_HAND])
def test_the_batched_screen_takes_the_steps_of_the_one_at_a_time_solver(setup):
    rng = np.random.default_rng(3)
    if setup == Setup.EYE_IN_HAND:
        world = random_world(rng, n_points=6, n_translations=0, n_rotations=0, n_general=9, skew=False)
    else:
        world = random_fixed_camera_world(rng, n_points=6, n_translations=0, n_general=9)
    session = world.to_session(rng=rng, image_noise_px=1.0)
    observations = Observations.from_points(session.points_px, session.T_base_flange)
    T_scene_mount = scene_mount_poses(session.T_base_flange, setup)
    expected, batch = [], []
    for K, T in _candidates(session, world, rng):
        points = triangulate_points(K, np.zeros(4), T_scene_mount @ T, session.points_px)
        if not np.all(np.isfinite(points)):
            continue
        model = ReprojectionModel(ModelSpec(pixel_noise_px=1.0, setup=setup), observations, T[:3, :3])
        with np.errstate(all="ignore"):
            fit = fit_reprojection(model, model.pack(K, Distortion(), T, points), Loss.LINEAR, 1.0, ftol=1e-10,
                                   max_iterations=ITERATIONS)
        expected.append((np.sqrt(2 * fit.cost / len(fit.fun)), model.K(fit.x), model.T_mount_camera(fit.x)))
        batch.append((K, T, points))
    assert len(batch) >= 10
    rms, K, T = screen_prefits(invert_transform(T_scene_mount), observations, np.array([k for k, _, _ in batch]),
                               np.array([t for _, t, _ in batch]), np.array([p for _, _, p in batch]), ITERATIONS)
    compared = 0
    for b, (rms_one, K_one, T_one) in enumerate(expected):
        if not np.isfinite(rms_one) or not _plausible(K_one, *session.image_size):
            continue  # a start that ran away to a camera the search throws out follows its rounding
        compared += 1
        np.testing.assert_allclose(rms[b], rms_one, rtol=1e-6, atol=1e-9)  # exact data: 1e-11 px, rounding
        np.testing.assert_allclose(K[b], K_one, rtol=1e-6)
        np.testing.assert_allclose(T[b, :3, :3], T_one[:3, :3], atol=1e-6)
        np.testing.assert_allclose(T[b, :3, 3], T_one[:3, 3], rtol=1e-6, atol=1e-6)
    assert compared >= 5, compared
