"""Plan diagnostics: the paper's 'degenerate' cases, near-degenerate plans and motions too small."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from selfcal.result import WarningKind
from selfcal.sim.paper import paper_world
from selfcal.sim.world import World
from selfcal.solvers import calibrate
from selfcal.solvers.engine.uncertainty import cramer_rao_bound


def paper_with_translations(camera_directions, scale=40.0):
    """The paper's scene with translations given as camera-frame directions of the flange's motion."""
    world = paper_world()
    T_base_flange_ref = world.T_base_flange[0]
    R_base_camera = (T_base_flange_ref @ world.T_flange_camera)[:3, :3]
    poses = [T_base_flange_ref]
    for d in camera_directions:
        T = T_base_flange_ref.copy()
        T[:3, 3] += R_base_camera @ (scale * np.asarray(d, float) / np.linalg.norm(d))
        poses.append(T)
    poses += list(world.T_base_flange[4:])
    names = ("ref", *[f"t{i + 1}" for i in range(len(camera_directions))], "r4", "r5")
    return World(K=world.K, T_flange_camera=world.T_flange_camera, points_base=world.points_base,
                 T_base_flange=np.array(poses), names=names, kinds=("?",) * len(poses), image_size=world.image_size)


def test_translation_along_a_camera_axis_is_reported_not_refused():
    world = paper_with_translations([[0, 0, 1], [1, 2, 1], [-2, 1, 2]])
    calibration = calibrate(world.to_session(), "linear", pixel_noise_px=0.5)
    warning = next(w for w in calibration.warnings if "t1" in w.message and "axes" in w.message)
    assert warning.kind == WarningKind.PLAN
    assert "t1 along z (within " in warning.message and "predicted (Cramér-Rao, 0.5 px): fu +-" in warning.message
    assert abs(calibration.intrinsics.fu - 800) < 1e-8  # and it is not degenerate


def test_two_translations_parallel_to_a_camera_plane():
    world = paper_with_translations([[1, 2, 0], [2, -1, 0.02], [-2, 1, 2]])
    calibration = calibrate(world.to_session(), "sun2017", pixel_noise_px=0.5)
    assert any("t1, t2 parallel to xy" in w.message for w in calibration.warnings)
    assert abs(calibration.intrinsics.u0 - 400) < 1e-8


def test_paper_degenerate_cases_are_not_singular_for_the_bound():
    for directions in ([[0, 0, 1], [1, 2, 1], [-2, 1, 2]], [[1, 2, 0], [2, -1, 0], [-2, 1, 2]],
                       [[1, 0, 0], [0, 1, 0], [0, 0, 1]]):
        world = paper_with_translations(directions)
        bound = cramer_rao_bound(world.K, world.T_flange_camera, world.points_base, world.T_base_flange,
                                 pixel_noise_px=1.0)
        assert np.isfinite(bound.condition) and bound.std["fu"] < 100


def test_nearly_coplanar_translations_are_warned_of():
    world = paper_with_translations([[1, 0, 0], [0, 1, 0], [1, 1, 0.05]])
    calibration = calibrate(world.to_session(), "linear")
    assert any("nearly coplanar" in w.message for w in calibration.warnings)


def test_small_motions_are_warned_of():
    world = paper_with_translations([[1, 2, 1], [2, -1, 1], [-2, 1, 2]], scale=3.0)  # mm: the flange moves (over 2 mm), the points barely
    calibration = calibrate(world.to_session(), "linear", pixel_noise_px=0.5)
    small = [w for w in calibration.warnings if "moves the points by at most" in w.message]
    assert {w.message.split()[1] for w in small} == {"t1", "t2", "t3"}


@pytest.mark.parametrize("method", ["sun2017", "linear"])
def test_a_linear_estimate_far_from_the_maximum_likelihood_one_is_poor(method):
    """sun2017 on the shipped example once said good with fu 14 px off and no standard errors."""
    from selfcal.io.session_file import load_session

    session = load_session(Path(__file__).resolve().parents[2] / "examples" / "cell.yaml")
    calibration = calibrate(session, method, pixel_noise_px=0.3, folds=None)
    assert calibration.verdict == "poor" and calibration.uncertainty is None
    reason, = calibration.verdict_reasons
    assert reason.startswith(f"the {method} estimate lies") and "use --method refined" in reason
    exact = calibrate(paper_world().to_session(), method, folds=None)  # the paper's scene, noise-free: no bias
    assert exact.verdict == "good", exact.verdict_reasons


def test_a_linear_estimate_of_weak_motions_names_them_not_only_wrong_data():
    """The paper's scene at 0.5 px: its motions determine fu to about 45 px, so the linear estimate leaves residuals
    ten times the noise while a least-squares fit of the same data is at the noise. The reason names the weak
    motions and the fitting method first."""
    session = paper_world().to_session(rng=np.random.default_rng(1), image_noise_px=0.5)
    linear = calibrate(session, "sun2017", pixel_noise_px=0.5)
    reason = next(r for r in linear.verdict_reasons if "times the expected noise" in r)
    assert linear.verdict.value == "failed"
    assert "the linear equations amplify the image noise" in reason and "--method refined" in reason
    refined = calibrate(session, "refined", pixel_noise_px=0.5, robot_noise=None, distortion="none")
    assert refined.residuals.rms_px < 1.0
    assert not any("times the expected noise" in r for r in refined.verdict_reasons)
