"""Property-based tests of the methods: any session that loads gives a finite calibration or a
:class:`SelfcalError`, never another exception, a hang or a NaN in a result."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from selfcal.errors import SelfcalError
from selfcal.geometry import make_transform
from selfcal.session import Session
from selfcal.sim.world import random_world
from selfcal.solvers import calibrate

FUZZ = settings(max_examples=60, deadline=None)


def finite_result(calibration) -> bool:
    values = [*calibration.intrinsics.as_dict().values(), *calibration.T_flange_camera.ravel(),
              *calibration.distortion.vector]
    if calibration.uncertainty is not None and np.isfinite(calibration.uncertainty.condition):
        values += list(calibration.uncertainty.std.values())
    return bool(np.all(np.isfinite(values))) and calibration.verdict is not None


@FUZZ
@given(seed=st.integers(0, 2**32 - 1), method=st.sampled_from(["sun2017", "linear", "refined"]),
       hide=st.floats(0, 0.4), garble=st.floats(0, 1), scale=st.sampled_from([1.0, 1.0, 1.0, 1e-3, 1e3]),
       loss=st.sampled_from(["linear", "huber", "cauchy"]))
def test_perturbed_worlds_calibrate_or_are_refused(seed, method, hide, garble, scale, loss):
    rng = np.random.default_rng(seed)
    world = random_world(rng, n_points=int(rng.integers(2, 6)), n_translations=int(rng.integers(2, 7)),
                         n_rotations=int(rng.integers(0, 3)), n_general=int(rng.integers(1, 4)),
                         depth_spread=0.3)
    points = world.project() + rng.normal(0, 0.5, (len(world.names), len(world.points_base), 2))
    points[rng.random(points.shape[:2]) < hide] = np.nan
    wrong = rng.random(points.shape[:2]) < 0.2 * garble  # wrong correspondences, far off
    points[wrong] = rng.uniform(-2000, 3000, (int(wrong.sum()), 2))
    poses = world.T_base_flange.copy()
    poses[:, :3, 3] *= scale  # lengths in another unit than the session says
    session = Session.from_arrays(poses, points, length_unit="mm", image_size=world.image_size)
    options = {"loss": loss} if method == "refined" else {}
    try:
        calibration = calibrate(session, method, **options)
    except SelfcalError:
        return
    assert finite_result(calibration)


@FUZZ
@given(data=st.data())
def test_arbitrary_poses_and_points_calibrate_or_are_refused(data):
    stations = data.draw(st.integers(1, 8))
    n_points = data.draw(st.integers(1, 4))
    finite = st.floats(-1e4, 1e4, allow_nan=False)
    poses = []
    for _ in range(stations):
        rotvec = np.array(data.draw(st.lists(st.floats(-3.2, 3.2), min_size=3, max_size=3)))
        R = Rotation.from_rotvec(rotvec).as_matrix()
        poses.append(make_transform(R, data.draw(st.lists(finite, min_size=3, max_size=3))))
    points = np.array(data.draw(st.lists(st.lists(st.one_of(st.none(), st.tuples(finite, finite)),
                                                  min_size=n_points, max_size=n_points),
                                         min_size=stations, max_size=stations)), dtype=object)
    points = np.array([[p if p is not None else (np.nan, np.nan) for p in row] for row in points], dtype=float)
    session = Session.from_arrays(np.array(poses), points, length_unit="mm", image_size=(1000, 1000))
    for method in ("sun2017", "linear", "refined"):
        try:
            calibration = calibrate(session, method)
        except SelfcalError:
            continue
        assert finite_result(calibration)
