"""Triangulation from known camera poses: exact without noise, NaN where a point cannot be placed."""

from __future__ import annotations

import numpy as np

from selfcal.sim.world import random_world
from selfcal.solvers.engine.triangulation import triangulate_points


def test_exact_for_noise_free_points_with_distortion():
    distortion = {"k1": -0.15, "k2": 0.03, "p1": 1e-3, "p2": -5e-4}
    world = random_world(np.random.default_rng(8), n_points=7, n_general=3, depth_spread=0.3, distortion=distortion)
    T_base_camera = world.T_base_flange @ world.T_flange_camera
    points = triangulate_points(world.K, np.array(list(distortion.values())), T_base_camera, world.project())
    assert np.allclose(points, world.points_base, atol=1e-6 * np.abs(world.points_base).max())


def test_points_seen_once_or_from_one_place_are_not_placed():
    world = random_world(np.random.default_rng(9), n_points=3)
    pixels = world.project()
    pixels[1:, 0] = np.nan  # point 0: seen at the reference only
    T_base_camera = world.T_base_flange @ world.T_flange_camera
    points = triangulate_points(world.K, np.zeros(4), T_base_camera, pixels)
    assert np.isnan(points[0]).all() and np.all(np.isfinite(points[1:]))
    same_place = np.repeat(T_base_camera[:1], len(T_base_camera), axis=0)  # no baseline at all
    assert np.isnan(triangulate_points(world.K, np.zeros(4), same_place, np.repeat(pixels[:1], len(pixels), 0))).all()
