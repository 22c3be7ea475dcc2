"""refined without pure translations and without priors: the global multi-start (selfcal.solvers.refined.global_start)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from selfcal.errors import DegenerateError
from selfcal.session import Session, Station
from selfcal.sim.world import random_world
from selfcal.solvers import calibrate
from selfcal.solvers.refined.global_start import axis_aligned_rotations, global_start

from helpers import assert_exact, assert_within_standard_errors


def general_world(seed: int, n_points: int, n_general: int):
    return random_world(np.random.default_rng(seed), n_points=n_points, n_translations=0, n_rotations=0,
                        n_general=n_general, skew=False, depth_spread=0.3)


def test_the_24_axis_aligned_mounts():
    R = axis_aligned_rotations()
    assert R.shape == (24, 3, 3) and np.allclose(np.linalg.det(R), 1)
    assert len({tuple(np.round(r.ravel())) for r in R}) == 24


@pytest.mark.parametrize("seed, n_points, n_general", [(0, 2, 9), (1, 5, 6), (2, 10, 12), (3, 20, 20), (4, 8, 29)])
def test_general_motions_only_noise_free_are_found_exactly(seed, n_points, n_general):
    world = general_world(seed, n_points, n_general)
    calibration = calibrate(world.to_session(), "refined")
    assert calibration.motion_groups["translations"] == () and calibration.fit.start.kind == "global"
    assert_exact(calibration, world, tol=1e-7)
    assert not calibration.fit.start.ambiguous


@pytest.mark.parametrize("seed", range(4))
def test_general_motions_only_with_noise_are_found_within_three_standard_errors(seed):
    world = general_world(20 + seed, 12, 20)
    session = world.to_session(rng=np.random.default_rng(seed), image_noise_px=0.5, motion_noise_mm=0.2,
                               rotation_noise_deg=0.02)
    calibration = calibrate(session, "refined", distortion="none")
    assert calibration.verdict == "good", calibration.verdict_reasons
    assert_within_standard_errors(calibration, world, 3.0)


def test_the_text_report_says_how_it_started(tmp_path):
    from selfcal.io.session_file import write_session
    from helpers import run_cli

    write_session(general_world(5, 10, 12).to_session(), tmp_path / "s.json")
    code, stdout, stderr = run_cli("solve", tmp_path / "s.json")
    assert code == 0, stderr
    assert "started by a global search" in stdout and "96 starts" in stdout


@pytest.mark.parametrize("seed", range(6))
def test_a_small_noisy_session_is_right_or_not_good(seed):
    # Two points, six stations, 0.5 px: the search may land in a wrong optimum; then it must not say good.
    world = general_world(60 + seed, 2, 5)
    calibration = calibrate(world.to_session(rng=np.random.default_rng(seed), image_noise_px=0.5), "refined",
                            distortion="none", robot_noise=None)
    wrong = Rotation.from_matrix(calibration.T_flange_camera[:3, :3].T @ world.T_flange_camera[:3, :3]).magnitude()
    assert np.degrees(wrong) < 5 or calibration.verdict != "good"


def test_one_point_cannot_start():
    world = general_world(7, 2, 6)
    session = world.to_session()
    stations = tuple(Station(s.name, s.T_base_flange, s.points_px[:1]) for s in session.stations)
    with pytest.raises(DegenerateError):
        global_start(Session(stations, session.reference, "mm", session.image_size))


def random_general_world(seed: int):
    rng = np.random.default_rng(seed)
    return general_world(seed, int(rng.integers(2, 21)), int(rng.integers(5, 30)))


@pytest.mark.slow
def test_found_in_random_general_worlds():
    # 100 random worlds of general motions only (6-30 stations, 2-20 points, random mounts and focal lengths):
    # noise-free, found and exact in >= 99 %; at 0.5 px and 0.2 mm / 0.02 deg, within 3 standard errors in
    # >= 95 %.
    exact = within = 0
    for seed in range(100):
        world = random_general_world(1000 + seed)
        try:
            assert_exact(calibrate(world.to_session(), "refined", distortion="none"), world, tol=1e-6)
            exact += 1
        except (AssertionError, DegenerateError):
            pass
        noisy = world.to_session(rng=np.random.default_rng(seed), image_noise_px=0.5, motion_noise_mm=0.2,
                                 rotation_noise_deg=0.02)
        try:
            assert_within_standard_errors(calibrate(noisy, "refined", distortion="none"), world, 3.0)
            within += 1
        except (AssertionError, DegenerateError):
            pass
    assert exact >= 99 and within >= 95, (exact, within)
