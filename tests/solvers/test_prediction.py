"""Prediction is the judge: the cross-validation by station, the choice of the automatic settings by it, the
drift check of a stored calibration, and the gross pose mistakes named."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
import yaml
from scipy.spatial.transform import Rotation

from helpers import run_cli
from selfcal import calibrate
from selfcal.errors import DegenerateError
from selfcal.io.session_file import load_session, write_session
from selfcal.motions import MotionPlan
from selfcal.noise import NoiseModel
from selfcal.session import Session, Setup
from selfcal.sim.scenes import rich_world
from selfcal.sim.world import random_world
from selfcal.solvers.engine.model import ModelSpec
from selfcal.solvers.refined.crossval import cross_validate, folds_of, held_out
from selfcal.solvers.refined.drift import check_drift
from selfcal.solvers.refined.fit import find_start, fit


def world_of(seed: int, stations: int = 16, points: int = 10, **changes):
    return random_world(np.random.default_rng(seed), n_points=points, n_translations=4, n_rotations=2,
                        n_general=stations - 7, depth_spread=0.3, skew=False, **changes)


def test_a_fold_is_the_calibration_of_the_other_stations_alone():
    """The warm fold fit lands where a cold calibration of the training stations lands, and predicts the same."""
    world = world_of(1)
    session = world.to_session(rng=np.random.default_rng(2), image_noise_px=0.3)
    noise = NoiseModel(0.3)
    spec = ModelSpec.of(noise, "mm")
    full = fit(session, find_start(session, MotionPlan.of(session), None), spec, noise)
    prediction = cross_validate(full, session)
    fold = folds_of(len(session.stations))
    held = fold == 2
    training = replace(session, stations=tuple(s for s, out in zip(session.stations, held) if not out), written=None)
    alone = calibrate(training, distortion="none", robot_noise=None, pixel_noise_px=0.3)
    rows = np.flatnonzero(held[full.model.obs.station])
    points = np.full((session.n_points, 3), np.nan)
    points[np.all(np.isfinite(alone.points_scene), axis=1)] = alone.points_scene[np.all(np.isfinite(alone.points_scene), axis=1)]
    direct = held_out(alone.K, alone.distortion, alone.T_mount_camera, points, full.model.obs, rows, session.setup)
    for name in (session.names[s] for s in np.flatnonzero(held)):
        squared = np.sum(direct.residual_px[session.names.index(name) == full.model.obs.station[direct.rows]] ** 2, axis=1)
        assert prediction.per_station[name] == pytest.approx(np.sqrt(squared.mean() / 2), rel=1e-3), name


def test_held_out_stations_are_predicted_at_about_the_noise_and_worse_than_they_fit():
    world = world_of(3, stations=20, points=12)
    session = world.to_session(rng=np.random.default_rng(4), image_noise_px=0.3)
    calibration = calibrate(session, pixel_noise_px=0.3)
    prediction = calibration.prediction
    assert calibration.residuals.rms_px < prediction.rms_px < 0.36
    assert 0 < prediction.rms_px_std < 0.05 and prediction.predicted == calibration.residuals.count
    assert set(prediction.per_station) == set(session.names) and prediction.folds == 5
    assert 0 < prediction.distance_mm < 2
    for method in ("sun2017", "linear"):  # the linear methods predict too, the reference never held out
        linear = calibrate(session, method, pixel_noise_px=0.3).prediction
        assert linear.rms_px > prediction.rms_px and session.reference not in linear.per_station


def test_exact_poses_and_the_true_lens_are_chosen_when_they_predict_best():
    world = world_of(5, stations=18, points=12, distortion={"k1": -0.15})
    session = world.to_session(rng=np.random.default_rng(6), image_noise_px=0.3)
    calibration = calibrate(session, pixel_noise_px=0.3)
    choice = calibration.fit.choice
    chosen = choice.candidates[choice.chosen]
    # exact poses: the robot noise the data determine is at its floor (1 % of the start: 0.005 mm, 0.0005 deg)
    robot = chosen.robot_noise
    assert chosen.distortion == "k1" and (robot is None or robot.position_mm < 0.02 and robot.rotation_deg < 0.002)
    assert calibration.distortion.model == "k1" and calibration.fit.robot_noise == robot
    assert {str(c.distortion) for c in choice.candidates} >= {"none", "k1"}
    assert any(c.robot_noise is not None and c.estimated for c in choice.candidates)
    best = min(c.rms_px for c in choice.candidates)
    assert chosen.rms_px <= best + min(c.rms_px_std for c in choice.candidates if c.rms_px == best)
    assert calibration.verdict == "good", calibration.verdict_reasons


def test_the_choice_and_the_prediction_are_in_the_json_the_text_and_validate(tmp_path):
    session = tmp_path / "rich.yaml"
    write_session(rich_world().to_session(rng=np.random.default_rng(1), image_noise_px=0.3), session)
    code, out, err = run_cli("solve", session, "--json", "--pixel-noise", "0.3")
    assert code == 0, err
    result = json.loads(out)
    assert result["prediction"]["folds"] == 5 and result["prediction"]["rms_px"] > 0
    assert result["fit"]["choice"]["candidates"] and "held-out prediction" in result["fit"]["automatic_settings"][0]
    code, text, _ = run_cli("solve", session, "--pixel-noise", "0.3")
    assert "expected error at a new pose: " in text
    code, out, err = run_cli("validate", session, "--pixel-noise", "0.3", "--folds", "4", "--json")
    assert code == 0, err
    validation = json.loads(out)
    assert validation["format"] == "selfcal-validation/1" and validation["prediction"]["folds"] == 4
    code, text, err = run_cli("validate", session, "--method", "linear")
    assert code == 0 and "by station (px, worst first)" in text and "by point (px)" in text, err


def _bumped(world, degrees: float, mm: float):
    bump = np.eye(4)
    bump[:3, :3] = Rotation.from_rotvec([degrees, 0.0, 0.0], degrees=True).as_matrix()
    bump[:3, 3] = [mm, 0.0, 0.0]
    return replace(world, T_flange_camera=world.T_flange_camera @ bump)


def test_a_stored_calibration_still_predicts_a_still_camera_and_names_a_moved_one(tmp_path):
    world = world_of(7, stations=30, points=16)
    stored = calibrate(world.to_session(rng=np.random.default_rng(8), image_noise_px=0.2), pixel_noise_px=0.2)
    still = check_drift(stored, world.to_session(rng=np.random.default_rng(9), image_noise_px=0.2), pixel_noise_px=0.2)
    assert still.predicts and not still.moved and still.p_value > 0.01
    moved = check_drift(stored, _bumped(world, 0.3, 1.0).to_session(rng=np.random.default_rng(9), image_noise_px=0.2),
                        pixel_noise_px=0.2)
    assert moved.moved and not moved.predicts
    assert moved.rotation_deg == pytest.approx(0.3, abs=4 * moved.rotation_deg_std)
    assert moved.translation_mm == pytest.approx(1.0, abs=4 * moved.translation_mm_std)
    from selfcal.io.result_file import save_result

    save_result(stored, tmp_path / "stored.json")
    for name, w, exit_code, words in (("still", world, 0, "did not move"), ("moved", _bumped(world, 0.3, 1.0), 1,
                                                                              "the camera moved on its mount by")):
        path = tmp_path / f"{name}.yaml"
        write_session(w.to_session(rng=np.random.default_rng(10), image_noise_px=0.2), path)
        code, text, err = run_cli("validate", "--calibration", tmp_path / "stored.json", path, "--pixel-noise", "0.2")
        assert code == exit_code and words in text, text + err
    code, _, err = run_cli("validate", "--calibration", tmp_path / "stored.json", path, "--distortion", "k1")
    assert code == 2 and "--distortion: a stored calibration is checked with its own settings" in err


def test_a_refocused_lens_is_no_longer_valid_though_the_camera_did_not_move(tmp_path):
    world = world_of(11, stations=30, points=16)
    stored = calibrate(world.to_session(rng=np.random.default_rng(12), image_noise_px=0.2), pixel_noise_px=0.2)
    K = world.K.copy()
    K[:2, :2] *= 1.01  # focus: fu and fv 1 % longer
    refocused = check_drift(stored, replace(world, K=K).to_session(rng=np.random.default_rng(13), image_noise_px=0.2),
                            pixel_noise_px=0.2)
    assert refocused.lens_changed and not refocused.predicts
    assert refocused.focal_change == pytest.approx(0.01, abs=0.002)
    still = check_drift(stored, world.to_session(rng=np.random.default_rng(14), image_noise_px=0.2), pixel_noise_px=0.2)
    assert not still.lens_changed and still.predicts
    from selfcal.io.result_file import save_result

    save_result(stored, tmp_path / "stored.json")
    write_session(replace(world, K=K).to_session(rng=np.random.default_rng(13), image_noise_px=0.2), tmp_path / "s.yaml")
    code, text, err = run_cli("validate", "--calibration", tmp_path / "stored.json", tmp_path / "s.yaml",
                              "--pixel-noise", "0.2")
    assert code == 1 and "the lens or the camera changed" in text and "no longer valid" in text, text + err


def test_validate_refuses_what_it_cannot_check(tmp_path):
    session = rich_world().to_session(rng=np.random.default_rng(3), image_noise_px=0.3)
    few = replace(session, stations=tuple(s for s in session.stations if s.name in ("ref", "t1", "g1", "g2")),
                  written=None)
    write_session(few, tmp_path / "few.yaml")
    code, _, err = run_cli("validate", tmp_path / "few.yaml", "--folds", "2")
    assert code == 2 and "too few stations to predict held-out ones" in err, err
    code, out, err = run_cli("solve", tmp_path / "few.yaml", "--folds", "2")
    assert code == 0 and "expected error at a new pose" not in out, err
    code, _, err = run_cli("validate", tmp_path / "few.yaml", "--no-validate")
    assert code == 2 and "--no-validate: validate is the cross-validation" in err
    write_session(session, tmp_path / "rich.yaml")
    code, out, err = run_cli("solve", tmp_path / "rich.yaml", "--no-validate", "--json")
    assert code == 0 and json.loads(out)["prediction"] is None and json.loads(out)["fit"]["choice"] is None, err
    from selfcal.io.result_file import save_result

    save_result(calibrate(session, pixel_noise_px=0.3), tmp_path / "stored.json")
    fixed = replace(session, setup=Setup.EYE_TO_HAND, written=None)
    write_session(fixed, tmp_path / "fixed.yaml")
    code, _, err = run_cli("validate", "--calibration", tmp_path / "stored.json", tmp_path / "fixed.yaml")
    assert code == 2 and "the calibration is eye-in-hand, the session eye-to-hand" in err, err
    failed = json.loads((tmp_path / "stored.json").read_text())
    failed["verdict"], failed["verdict_reasons"] = "failed", ["the image residuals are 16 times the expected noise"]
    (tmp_path / "failed.json").write_text(json.dumps(failed))
    code, _, err = run_cli("validate", "--calibration", tmp_path / "failed.json", tmp_path / "rich.yaml")
    assert code == 2 and "the stored calibration's verdict is failed (the image residuals" in err, err


def test_a_wrong_quaternion_order_fails_and_the_right_one_is_named(tmp_path):
    session = rich_world().to_session(rng=np.random.default_rng(1), image_noise_px=0.3)
    write_session(session, tmp_path / "ok.yaml", pose_convention="xyz_quat_xyzw")
    data = yaml.safe_load((tmp_path / "ok.yaml").read_text())
    data["pose_convention"] = "xyz_quat_wxyz"
    (tmp_path / "bad.yaml").write_text(yaml.safe_dump(data))
    calibration = calibrate(load_session(tmp_path / "bad.yaml"), pixel_noise_px=0.3)
    assert calibration.verdict == "failed"
    assert any("far beyond any robot's" in r for r in calibration.verdict_reasons)
    assert any(r.startswith("the poses fit") and "read as xyz_quat_xyzw: set pose_convention: xyz_quat_xyzw" in r
               for r in calibration.verdict_reasons), calibration.verdict_reasons


@pytest.mark.parametrize("mistake, named", [
    ("inverse", "as T_flange_base, the inverse of T_base_flange: set pose_convention: xyz_quat_wxyz:inverse"),
    ("radians", "with the angles in deg: set units.angle: deg"),
    ("euler", "as xyz_euler_xyz: set pose_convention: xyz_euler_xyz"),
])
def test_the_common_mistakes_in_reading_poses_are_named(tmp_path, mistake, named):
    from selfcal.geometry import invert_transform

    session = rich_world().to_session(rng=np.random.default_rng(2), image_noise_px=0.3)
    if mistake == "inverse":
        session = Session.from_arrays(invert_transform(session.T_base_flange), session.points_px, length_unit="mm",
                                      image_size=session.image_size, names=session.names)
        path = tmp_path / "s.yaml"
        write_session(session, path)
    else:
        path = tmp_path / "s.yaml"
        write_session(session, path, pose_convention="xyz_euler_xyz", angle_unit="deg")
        data = yaml.safe_load(path.read_text())
        if mistake == "radians":
            data["units"]["angle"] = "rad"
        else:
            data["pose_convention"] = "xyz_euler_XYZ"
        path.write_text(yaml.safe_dump(data))
    try:
        calibration = calibrate(load_session(path), pixel_noise_px=0.3)
    except DegenerateError as error:  # refused, the reading named beside the refusal
        assert named in str(error)
        return
    assert calibration.verdict == "failed"
    assert any(named in r for r in calibration.verdict_reasons), calibration.verdict_reasons


@pytest.mark.parametrize("method", ["sun2017", "linear", "refined"])
def test_translations_only_or_rotations_only_are_told_so_first(method):
    world = rich_world()
    session = world.to_session()
    kinds = dict(zip(world.names, world.kinds))
    translations = [s for s in session.stations if kinds[s.name] in ("reference", "translation")]
    only = replace(session, stations=tuple(translations), written=None)
    with pytest.raises(DegenerateError, match="no station turns the flange.*add stations that rotate the flange"):
        calibrate(only, method)
    T = session.T_base_flange.copy()
    T[:, :3, 3] = T[0, :3, 3]  # every station at the reference's flange origin: rotations about it alone
    rotations = Session.from_arrays(T, session.points_px, length_unit="mm", image_size=session.image_size)
    with pytest.raises(DegenerateError, match="the flange moves by at most 0 mm.*else add stations that move the flange"):
        calibrate(rotations, method)
