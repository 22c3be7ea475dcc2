"""The default outlier screening of ``refined``: a wrong correspondence is found, named and left out; clean
sessions raise no alarm."""

from __future__ import annotations

import json

import numpy as np
import pytest

from helpers import run_cli
from selfcal.io.session_file import write_session
from selfcal.lab.montecarlo import errors_of
from selfcal.result import WarningKind
from selfcal.session import Session
from selfcal.sim.world import random_world
from selfcal.solvers import calibrate
from selfcal.solvers.refined.outlier_test import critical_value


def draw(seed: int):
    rng = np.random.default_rng(seed)
    n_points, n_stations = int(rng.integers(4, 13)), int(rng.integers(8, 21))
    world = random_world(rng, n_points=n_points, n_translations=3, n_rotations=0, n_general=n_stations - 4,
                         depth_spread=0.3, skew=False)
    session = world.to_session(rng=rng, image_noise_px=0.3, motion_noise_mm=0.1, rotation_noise_deg=0.01)
    return rng, world, session


def with_outlier(session: Session, rng, size_px: float):
    points = session.points_px.copy()
    s, k = int(rng.integers(1, len(session.stations))), int(rng.integers(session.n_points))
    angle = rng.uniform(0, 2 * np.pi)
    points[s, k] += size_px * np.array([np.cos(angle), np.sin(angle)])
    bad = Session.from_arrays(session.T_base_flange, points, length_unit="mm", image_size=session.image_size)
    return bad, (bad.names[s], bad.point_names[k])


def test_the_critical_value_keeps_the_family_wise_false_alarm():
    # P(chi2_2 > c) = exp(-c / 2): the Bonferroni share of 0.5 % over the tests
    for n in (10, 100, 10_000):
        assert np.exp(-critical_value(n) / 2) * n == pytest.approx(0.005)


def test_one_wrong_correspondence_is_found_named_and_left_out():
    rng, world, clean = draw(11)
    bad, culprit = with_outlier(clean, rng, 50.0)
    reference = calibrate(clean)
    calibration = calibrate(bad)
    assert [(o.station, o.point) for o in calibration.fit.outliers] == [culprit]
    assert 40 < calibration.fit.outliers[0].error_px < 60
    messages = [w.message for w in calibration.warnings if w.kind == WarningKind.OUTLIER]
    assert len(messages) == 1 and f"station {culprit[0]!r}, point {culprit[1]!r}" in messages[0]
    assert "left out" in messages[0]
    # computed without it: as good as the clean session
    std = reference.uncertainty.std
    for name in ("fu", "translation_x", "translation_y", "translation_z"):
        clean_error = errors_of(reference.K, reference.T_flange_camera, world)[name]
        error = errors_of(calibration.K, calibration.T_flange_camera, world)[name]
        assert abs(error - clean_error) < std[name], name
    assert calibration.residuals.count == reference.residuals.count - 1


@pytest.mark.parametrize("value_px", [1e5, 1e7, 1e9, -3e4])
def test_a_number_far_outside_the_image_is_left_out_before_it_spoils_the_start(value_px):
    """A typing slip or a detector's sentinel: once this failed the calibration (singular normal matrix)."""
    rng, world, clean = draw(11)
    points = clean.points_px.copy()
    points[2, 1] = [value_px, 300.0]
    bad = Session.from_arrays(clean.T_base_flange, points, length_unit="mm", image_size=clean.image_size)
    calibration, reference = calibrate(bad), calibrate(clean)
    assert calibration.verdict == reference.verdict != "failed", calibration.verdict_reasons
    outliers = calibration.fit.outliers
    assert (outliers[0].station, outliers[0].point) == (bad.names[2], bad.point_names[1])
    assert any("lies far outside the" in w.message and "it is left out" in w.message for w in calibration.warnings)
    for name in ("fu", "translation_x", "translation_y", "translation_z"):
        difference = errors_of(calibration.K, calibration.T_flange_camera, world)[name] - \
            errors_of(reference.K, reference.T_flange_camera, world)[name]
        assert abs(difference) < reference.uncertainty.std[name], name


def test_clean_sessions_raise_no_alarm_and_outliers_reach_the_json(tmp_path):
    for seed in range(20, 30):
        assert calibrate(draw(seed)[2]).fit.outliers == ()
    rng, _, clean = draw(12)
    bad, culprit = with_outlier(clean, rng, 100.0)
    write_session(bad, tmp_path / "bad.yaml")
    code, out, err = run_cli("solve", tmp_path / "bad.yaml", "--json")
    assert code in (0, 1), err
    result = json.loads(out)
    assert [(o["station"], o["point"]) for o in result["fit"]["outliers"]] == [culprit]
    assert any("a wrong correspondence?" in w for w in result["warnings"])


def test_a_robust_loss_names_instead_of_leaving_out():
    rng, _, clean = draw(13)
    bad, culprit = with_outlier(clean, rng, 50.0)
    calibration = calibrate(bad, loss="cauchy", loss_scale_px=1.0)
    assert calibration.fit.outliers == ()
    assert (calibration.downweighted[0].station, calibration.downweighted[0].point) == culprit


@pytest.mark.slow
def test_a_50_px_outlier_is_found_in_95_percent_with_at_most_2_percent_false_alarms():
    """Issue 14's acceptance, over 100 random sessions (scripts/outlier_detection.py has the full table)."""
    found = false_alarms = 0
    for trial in range(100):
        rng, _, clean = draw(7000 + trial)
        false_alarms += bool(calibrate(clean).fit.outliers)
        bad, culprit = with_outlier(clean, rng, 50.0)
        found += culprit in {(o.station, o.point) for o in calibrate(bad).fit.outliers}
    assert found >= 95 and false_alarms <= 2, (found, false_alarms)


def test_a_session_that_cannot_lose_its_suspect_keeps_it_and_says_so():
    """Two points per station, 1 px noise: trial 116 of the planner's Monte Carlo has a false alarm at a pure
    translation; leaving it out leaves that station one point and the fit falls apart, so the round is undone."""
    from selfcal.motions import MotionPlan
    from selfcal.planning import Bounds, Guesses, Target, make_plan
    from selfcal.sim.paper import K_PAPER, POINTS_CAMERA_MM, REFERENCE_T_BASE_FLANGE, paper_world
    from selfcal.sim.world import World, noisy_observations
    from selfcal.solvers.engine.model import ModelSpec
    from selfcal.solvers.options import RefineOptions
    from selfcal.solvers.refined.pipeline import solve_refined

    guesses = Guesses(K=K_PAPER, image_size=(1000, 1000), T_mount_camera=paper_world().T_flange_camera,
                      points_camera=np.array(POINTS_CAMERA_MM), T_base_flange_reference=REFERENCE_T_BASE_FLANGE)
    plan = make_plan(guesses, Bounds(max_translation_mm=40, max_rotation_deg=30), ModelSpec(pixel_noise_px=1.0),
                     Target.parse("rot=0.05deg,t=1mm,fu=0.2%,fv=0.2%,u0=2px,v0=2px", 800.0), stations=12)
    poses = plan.design.T_scene_mount
    world = World(K=guesses.K, T_flange_camera=guesses.T_mount_camera, points_base=guesses.points_scene,
                  T_base_flange=poses, names=tuple(f"s{i}" for i in range(len(poses))), kinds=plan.design.kinds)
    points, recorded = noisy_observations(world, 200, np.random.default_rng(21), image_noise_px=1.0)
    session = world.session_of(points[116], recorded[116])
    options = RefineOptions(distortion="none", robot_noise=None)
    plain = solve_refined(session, MotionPlan.of(session), options, screened=False)
    assert plain.fit.suspects  # the false alarm
    screened = solve_refined(session, MotionPlan.of(session), options)
    assert screened.fit.outliers == () and screened.K[0, 0] == plain.K[0, 0]
    assert any("leaving them out leaves too little" in w.message for w in screened.warnings)
