"""The verdict looks for structure the model lacks: a radial trend (the lens), per-station offsets (the robot)."""

from __future__ import annotations

import json

import numpy as np

from selfcal.sim.world import random_world
from selfcal.solvers import calibrate
from selfcal.solvers.options import Prior
from selfcal.solvers.judge.residual_structure import residual_structure

from helpers import run_cli


def lens_world(seed=3):
    return random_world(np.random.default_rng(seed), n_points=20, n_translations=4, n_general=16,
                        depth_spread=0.3, skew=False, distortion={"k1": -0.04})


def test_an_unmodelled_lens_is_poor_not_good():
    # The issue's second KUKA case in simulation: a k1 left out passes "residuals below 3x the expected
    # noise" (about 0.9 px against 0.5 px) but not the radial-trend test.
    session = lens_world().to_session(rng=np.random.default_rng(4), image_noise_px=0.3)
    without = calibrate(session, "refined", distortion="none", robot_noise=None)
    assert without.fit.noise_estimate_px < 3 * 0.5
    assert without.verdict == "poor"
    assert any("grow with the distance from the principal point" in r for r in without.verdict_reasons)
    chosen = calibrate(session, "refined", robot_noise=None)
    assert str(chosen.distortion.model) != "none" and chosen.verdict == "good", chosen.verdict_reasons
    assert chosen.fit.structure.radial_f < 10


def test_unmodelled_robot_noise_shows_as_per_station_offsets():
    world = random_world(np.random.default_rng(8), n_points=12, n_translations=4, n_general=16, depth_spread=0.3,
                         skew=False)
    session = world.to_session(rng=np.random.default_rng(9), image_noise_px=0.2, motion_noise_mm=0.5,
                               rotation_noise_deg=0.05)
    prior = Prior(world.K, world.T_flange_camera)  # rotation noise leaves no pure translation
    exact = calibrate(session, "refined", distortion="none", robot_noise=None, pixel_noise_px=1.0, prior=prior)
    assert exact.fit.structure.station_f > 4
    assert any("offset at each station" in r and "--robot-noise auto" in r for r in exact.verdict_reasons)
    estimated = calibrate(session, "refined", distortion="none", pixel_noise_px=1.0, prior=prior)
    assert not any("offset at each station" in r for r in estimated.verdict_reasons)


def test_structure_statistics_are_near_one_on_pure_noise():
    rng = np.random.default_rng(0)
    M = 4000
    observed = rng.uniform(0, 1000, (M, 2))
    station = rng.integers(0, 40, M)
    found = residual_structure(rng.normal(0, 0.5, (M, 2)), observed, np.array([500.0, 500.0]), station)
    assert found.radial_f < 5 and found.station_f < 1.5
    assert found.radial_px < 0.1
    trend = (observed - 500) * 1e-3 * (np.linalg.norm(observed - 500, axis=1, keepdims=True) / 700) ** 2
    found = residual_structure(trend + rng.normal(0, 0.5, (M, 2)), observed, np.array([500.0, 500.0]), station)
    assert found.radial_f > 50 and 0.4 < found.radial_px < 1.2


def test_the_json_and_the_text_name_each_automatic_setting(tmp_path):
    from selfcal.io.session_file import write_session

    write_session(lens_world().to_session(rng=np.random.default_rng(4), image_noise_px=0.3), tmp_path / "s.json")
    code, stdout, stderr = run_cli("solve", tmp_path / "s.json", "--json")
    assert code == 0, stderr
    settings = json.loads(stdout)["fit"]["automatic_settings"]
    assert len(settings) == 3
    assert settings[0].startswith("settings chosen by held-out prediction") and "k1 with" in settings[0]
    assert settings[1].startswith("lens models screened by an information criterion")
    assert settings[2].startswith("noise estimated from the data") and "flange position mm" in settings[2]
    code, text, _ = run_cli("solve", tmp_path / "s.json")
    assert all(line in text for line in settings[1:])
    headline, rule = settings[0].split(": of those", 1)
    assert headline in text and "of those" + rule.split(" (")[0] in text
    candidates = json.loads(run_cli("solve", tmp_path / "s.json", "--json")[1])["fit"]["choice"]["candidates"]
    rows = [line for line in text.splitlines() if " +- " in line and " with " in line and "px" not in line]
    assert len(rows) == len(candidates) and sum("(chosen)" in row for row in rows) == 1, rows
