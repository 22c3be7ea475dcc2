"""Eye-to-hand: the camera fixed in the cell, the points on the gripper.

The truth comes from :class:`~selfcal.sim.fixed_camera.FixedCameraWorld`, whose forward model is written in the
eye-to-hand form (``p_camera = inv(T_base_camera) T_base_flange p_flange``), not through the mirrored session
the solvers use.
"""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from helpers import run_cli
from selfcal import load_result, save_result
from selfcal.errors import DegenerateError, InputError
from selfcal.geometry import invert_transform
from selfcal.io.session_file import load_session, session_to_dict, write_session
from selfcal.result import SetupError
from selfcal.session import Session, Setup, scene_mount_poses
from selfcal.sim.fixed_camera import gripper_world, random_fixed_camera_world
from selfcal.solvers import calibrate
from selfcal.solvers.options import Prior


def _assert_exact(calibration, world, tol=1e-7):
    scale = np.linalg.norm(world.T_base_camera[:3, 3])
    assert np.abs(calibration.K - world.K).max() < tol * world.K[0, 0]
    assert np.abs(calibration.T_base_camera[:3, :3] - world.T_base_camera[:3, :3]).max() < tol
    assert np.abs(calibration.T_base_camera[:3, 3] - world.T_base_camera[:3, 3]).max() < tol * scale
    assert np.abs(calibration.points_flange - world.points_flange).max() < tol * scale


@pytest.mark.parametrize("seed", range(4))
def test_sun2017_and_linear_are_exact_where_the_mirrored_motions_allow_them(seed):
    """sun2017 needs equal depths and the mirrored session's pure rotations: rotations about the base origin."""
    world = random_fixed_camera_world(np.random.default_rng(seed), n_base_rotations=2, n_rotations=2,
                                      depth_spread=0.0)
    session = world.to_session()
    for method in ("sun2017", "linear"):
        calibration = calibrate(session, method)
        assert calibration.setup == Setup.EYE_TO_HAND and calibration.verdict == "good"
        _assert_exact(calibration, world)


@pytest.mark.parametrize("seed", range(4))
def test_refined_is_exact_with_and_without_pure_translations(seed):
    rng = np.random.default_rng(10 + seed)
    world = random_fixed_camera_world(rng, n_points=4, n_rotations=2, depth_spread=0.3)
    _assert_exact(calibrate(world.to_session(), "refined", skew=True), world)
    # no pure translation: the refinement starts from a prior (the global start: test_global_start_of_eye_to_hand)
    turning = random_fixed_camera_world(rng, n_points=4, n_translations=0, n_rotations=3, n_general=8)
    prior = Prior(turning.K * [[1.03], [0.98], [1.0]], turning.T_base_camera @ _nudge())
    _assert_exact(calibrate(turning.to_session(), "refined", skew=True, prior=prior), turning)


def _nudge():
    from scipy.spatial.transform import Rotation

    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec([0.03, -0.02, 0.04]).as_matrix()
    T[:3, 3] = [40.0, -30.0, 60.0]
    return T


def test_linear_refuses_without_translations_in_the_users_words():
    world = random_fixed_camera_world(np.random.default_rng(3), n_translations=0, n_rotations=3, n_general=3)
    with pytest.raises(DegenerateError, match="pure translation is one of the flange.*about the robot base's origin"):
        calibrate(world.to_session(), "linear")


def test_rotations_of_the_flange_about_its_own_origin_are_general_motions_of_the_mirrored_session():
    """sun2017 takes them (its eq. 23), with equal depths; only rotations about the base origin are pure."""
    world = random_fixed_camera_world(np.random.default_rng(4), n_rotations=2, n_base_rotations=2, n_general=0,
                                      depth_spread=0.0)
    calibration = calibrate(world.to_session(), "sun2017")
    _assert_exact(calibration, world)
    kinds = dict(zip(world.names, world.kinds))
    assert {kinds[name] for name in calibration.motion_groups["general"]} == {"rotation"}
    assert {kinds[name] for name in calibration.motion_groups["rotations"]} == {"base-rotation"}


def test_the_session_keeps_the_recorded_poses_and_gives_the_mount_in_the_scene_frame():
    world = gripper_world()
    session = world.to_session()
    assert session.setup == Setup.EYE_TO_HAND and session.setup.mount_frame == "base"
    np.testing.assert_allclose(session.T_base_flange, world.T_base_flange, atol=1e-12)
    np.testing.assert_allclose(session.T_scene_mount @ session.T_base_flange, np.broadcast_to(np.eye(4), (21, 4, 4)),
                               atol=1e-12)
    np.testing.assert_allclose(session.T_scene_mount @ world.T_base_camera, world.T_scene_camera, atol=1e-9)
    assert np.array_equal(scene_mount_poses(session.T_base_flange, Setup.EYE_IN_HAND), session.T_base_flange)


def test_robot_noise_is_modelled_on_the_recorded_poses():
    """With stated robot noise the fit corrects the recorded poses; the estimate stays within its errors."""
    world = gripper_world()
    session = world.to_session(rng=np.random.default_rng(2), image_noise_px=0.2, motion_noise_mm=0.1,
                               rotation_noise_deg=0.02)
    calibration = calibrate(session, pixel_noise_px=0.2, robot_noise=(0.1, 0.02), distortion="none")
    assert calibration.verdict == "good", calibration.verdict_reasons
    from helpers import assert_within_standard_errors

    assert_within_standard_errors(calibration, world, 4.0)


def test_session_files_say_the_setup_and_old_files_are_eye_in_hand(tmp_path):
    session = gripper_world().to_session()
    path = tmp_path / "gripper.yaml"
    write_session(session, path)
    assert "setup: eye-to-hand" in path.read_text()
    assert load_session(path).setup == Setup.EYE_TO_HAND
    data = session_to_dict(session)
    del data["setup"]
    plain = tmp_path / "plain.json"
    plain.write_text(json.dumps(data))
    assert load_session(plain).setup == Setup.EYE_IN_HAND
    data["setup"] = "eye-on-base"
    plain.write_text(json.dumps(data))
    code, out, err = run_cli("solve", plain)
    assert code == 2 and "field 'setup' is 'eye-on-base'; use eye-in-hand" in err and "Traceback" not in err
    with pytest.raises(InputError, match="setup is 'fixed'"):
        Session.from_arrays(session.T_base_flange, session.points_px, length_unit="mm", image_size=(1000, 1000),
                            setup="fixed")


def test_results_name_the_transform_by_the_setup(tmp_path):
    world = gripper_world()
    calibration = calibrate(world.to_session(rng=np.random.default_rng(1), image_noise_px=0.3), pixel_noise_px=0.3)
    data = calibration.to_dict()
    assert data["setup"] == "eye-to-hand"
    assert {"T_base_camera", "T_camera_base", "T_base_camera_xyz_quat_xyzw", "points_flange"} <= set(data)
    assert not {"T_flange_camera", "T_camera_flange", "points_base"} & set(data)
    np.testing.assert_allclose(np.array(data["T_camera_base"]) @ np.array(data["T_base_camera"]), np.eye(4),
                               atol=1e-9)
    with pytest.raises(SetupError, match="no T_flange_camera; read T_base_camera"):
        calibration.T_flange_camera
    with pytest.raises(SetupError, match="read points_flange"):
        calibration.points_base
    path = tmp_path / "result.json"
    save_result(calibration, path)
    loaded = load_result(path)
    assert loaded.setup == Setup.EYE_TO_HAND and loaded.to_dict() == data
    opencv = loaded.to_opencv()
    assert opencv.R_cam2gripper is None
    np.testing.assert_array_equal(opencv.R_cam2base, calibration.T_base_camera[:3, :3])
    np.testing.assert_array_equal(opencv.t_cam2base[:, 0], calibration.T_base_camera[:3, 3])
    assert calibration.mount_frame == "base" and calibration.points_frame == "flange"


def test_the_text_report_names_the_fixed_cameras_pose(tmp_path):
    path = tmp_path / "gripper.yaml"
    write_session(gripper_world().to_session(rng=np.random.default_rng(1), image_noise_px=0.3), path)
    code, out, err = run_cli("solve", path, "--pixel-noise", "0.3")
    assert code == 0, err
    assert "the fixed camera's pose in the robot base frame, T_base_camera (p_base = T_base_camera @ p_camera)" in out
    assert "translation (mm, base axes)" in out and "paper's pm" not in out


def test_the_plausibility_checks_follow_the_setup():
    """A fixed camera 1-2 m from the base is normal (the eye-in-hand limit is 2 m from the flange); poses in
    millimetres declared as metres put it kilometres away."""
    world = random_fixed_camera_world(np.random.default_rng(5), n_rotations=2)
    session = world.to_session(rng=np.random.default_rng(0), image_noise_px=0.3)
    shift = np.eye(4)
    shift[:3, 3] = [3000.0, 0.0, 0.0]  # the same cell, its base 3 m farther away
    far = replace(world, T_base_camera=shift @ world.T_base_camera, T_base_flange=shift @ world.T_base_flange)
    good = calibrate(far.to_session(rng=np.random.default_rng(0), image_noise_px=0.1), pixel_noise_px=0.1)
    assert np.linalg.norm(good.T_base_camera[:3, 3]) > 3000 and good.verdict == "good", good.verdict_reasons
    assert not any("implausible" in reason for reason in good.verdict_reasons)
    as_metres = Session.from_arrays(session.T_base_flange, session.points_px, length_unit="m", image_size=(1000, 1000),
                                    setup="eye-to-hand")
    judged = calibrate(as_metres, pixel_noise_px=0.3)
    assert judged.verdict == "failed"
    assert any("from the robot's base, implausible for a camera in a robot cell" in r and "millimetres declared as "
               "metres" in r for r in judged.verdict_reasons), judged.verdict_reasons
    assert any("from the flange, implausible for marks on the gripper" in r for r in judged.verdict_reasons)


def test_simulate_eye_to_hand_brings_its_own_scene(tmp_path):
    code, _, err = run_cli("simulate", "--setup", "eye-to-hand", "--scene", "rich", "--out", tmp_path / "x.yaml")
    assert code == 2 and "--setup eye-to-hand simulates its own scene" in err
    code, out, err = run_cli("simulate", "--setup", "eye-to-hand", "--out", tmp_path / "gripper.yaml")
    assert code == 0 and "21 stations, 8 points" in out
    truth = json.loads((tmp_path / "gripper.truth.json").read_text())
    assert truth["setup"] == "eye-to-hand" and "T_base_camera" in truth and "points_flange" in truth
    assert load_session(tmp_path / "gripper.yaml").setup == Setup.EYE_TO_HAND


def test_prior_mount_from_an_eye_to_hand_result_is_its_T_base_camera(tmp_path):
    world = random_fixed_camera_world(np.random.default_rng(6), n_points=4, n_translations=0, n_rotations=3,
                                      n_general=8)
    session_path, result_path = tmp_path / "turning.yaml", tmp_path / "result.json"
    write_session(world.to_session(), session_path)
    # a result file of another eye-to-hand calibration, its T_base_camera near this camera's
    save_result(replace(calibrate(gripper_world().to_session()), T_mount_camera=world.T_base_camera @ _nudge()),
                result_path)
    fu, fv, u0, v0 = (world.K[0, 0] * 1.02, world.K[1, 1] * 0.99, world.K[0, 2], world.K[1, 2])
    code, out, err = run_cli("solve", session_path, "--skew", "free", "--json", "--prior-intrinsics",
                             f"{fu},{fv},{u0},{v0}", "--prior-mount", result_path)
    assert code == 0, err
    T = np.array(json.loads(out)["T_base_camera"])
    np.testing.assert_allclose(T[:3, 3], world.T_base_camera[:3, 3], atol=1e-6)
    assert np.allclose(invert_transform(T) @ world.T_base_camera, np.eye(4), atol=1e-8)


@pytest.mark.parametrize("seed", [0, 5])
def test_global_start_of_eye_to_hand_reaches_the_optimum_a_start_at_the_truth_reaches(seed):
    """Without pure translations and without a prior: the global start's candidates include the fixed camera
    resected from the marks (selfcal.solvers.refined.fixed_camera_start); the fit it starts is the one the truth starts."""
    rng = np.random.default_rng(seed)
    world = random_fixed_camera_world(rng, n_translations=0, n_rotations=4, n_general=16, n_points=8,
                                      turn_deg=(20, 40), max_tries=1000)
    session = world.to_session(rng=rng, image_noise_px=0.3)
    found = calibrate(session, pixel_noise_px=0.3)
    assert found.fit.start.kind == "global" and not found.fit.start.ambiguous
    truth_started = calibrate(session, pixel_noise_px=0.3, prior=Prior(world.K, world.T_base_camera))
    np.testing.assert_allclose(found.T_base_camera, truth_started.T_base_camera, atol=1e-6)
    np.testing.assert_allclose(found.K, truth_started.K, atol=1e-6)


# nine stations are too few for the lifted problem alone: the alternating refinement from marks at the flange origin
# gives a rougher start, within the global start's reach (it once gave none, and a real 12-station cell failed)
@pytest.mark.parametrize("n_general, distance_share, max_deg", [(12, 0.15, 10), (5, 0.4, 25)])
def test_the_affine_resection_places_the_fixed_camera_near_the_truth(n_general, distance_share, max_deg):
    from scipy.spatial.transform import Rotation

    from selfcal.solvers.refined.fixed_camera_start import fixed_camera_candidates

    for seed in range(6):
        rng = np.random.default_rng(seed)
        world = random_fixed_camera_world(rng, n_translations=0, n_rotations=3, n_general=n_general, n_points=4)
        session = world.to_session(rng=rng, image_noise_px=0.3)
        (_, T), = fixed_camera_candidates(session.T_base_flange, session.points_px, [world.K])
        distance = np.linalg.norm(world.T_base_camera[:3, 3] - world.T_base_flange[0, :3, 3])
        assert np.linalg.norm(T[:3, 3] - world.T_base_camera[:3, 3]) < distance_share * distance
        angle = Rotation.from_matrix(T[:3, :3].T @ world.T_base_camera[:3, :3]).magnitude()
        assert np.degrees(angle) < max_deg


def test_plan_check_predicts_an_eye_to_hand_sessions_bound(tmp_path):
    """``selfcal plan --check`` of an eye-to-hand session, the guesses at the truth, prints the Cramér-Rao bound of
    the world (the marks in the camera frame at the reference station, --mount-guess T_base_camera)."""
    from selfcal.lab.montecarlo import world_bound

    world = gripper_world()
    path = tmp_path / "gripper.yaml"
    write_session(world.to_session(), path)
    bound = world_bound(world, image_noise_px=0.5, skew=False)
    for guesses, rel in (([], 2e-2), (_guess_options(world)[:6], 5e-3)):  # from its own calibration, or the truth
        code, out, err = run_cli("plan", "--check", path, *guesses)
        assert code == 0, err
        printed = {line.split()[0]: float(line.split("+-")[1].split()[0]) for line in out.splitlines() if "+-" in line}
        for name in ("fu", "fv", "u0", "v0", "rotation_deg", "translation"):
            assert printed[name] == pytest.approx(bound[name], rel=rel), name
        assert "the motion that would help most" in out
    unobserved = Session.from_arrays(world.T_base_flange, np.full((len(world.T_base_flange), 4, 2), np.nan),
                                     length_unit="mm", image_size=world.image_size, setup=Setup.EYE_TO_HAND)
    write_session(unobserved, path)
    code, _, err = run_cli("plan", "--check", path)
    assert code == 2 and "give the guesses as options (--intrinsics-guess, --mount-guess (T_base_camera)" in err


def _guess_options(world):
    """The planner's guess options at the truth of an eye-to-hand world: intrinsics, T_base_camera, the marks in
    the camera frame at the reference station, and the reference flange pose."""
    from selfcal.geometry import transform_to_pose

    def pose(T):
        return "xyz_rotvec:" + ",".join(f"{v:.12g}" for v in transform_to_pose(T, "xyz_rotvec", degrees=True))

    marks = np.column_stack([world.points_flange, np.ones(len(world.points_flange))])
    points_camera = (invert_transform(world.T_base_camera) @ world.T_base_flange[0] @ marks.T).T[:, :3]
    return ["--intrinsics-guess", ",".join(f"{v:.12g}" for v in world.K[[0, 1, 0, 1], [0, 1, 2, 2]]),
            "--mount-guess", pose(world.T_base_camera),
            "--points-camera", ";".join(",".join(f"{v:.12g}" for v in p) for p in points_camera),
            "--reference-pose", pose(world.T_base_flange[0])]


def test_an_eye_to_hand_plan_keeps_the_marks_in_view_within_the_flanges_bounds_and_predicts_the_fit(tmp_path):
    from helpers import assert_near_truth
    from selfcal.geometry import rotation_angle_deg
    from selfcal.lab.montecarlo import world_bound
    from selfcal.planning.plan_file import load_plan
    from selfcal.sim.scenes import world_of_session

    world, plan = gripper_world(), tmp_path / "plan.yaml"
    options = [*_guess_options(world), "--image-size", "1000,1000", "--max-translation", "300", "--max-rotation", "30"]
    code, _, err = run_cli("plan", "--setup", "eye-to-hand", *options, "--protocol", "sun2017", "--out", plan)
    assert code == 2 and "rotations of the flange about the robot base's origin" in err
    code, out, err = run_cli("plan", "--setup", "eye-to-hand", *options, "--stations", "12", "--out", plan)
    assert code == 0, err
    planned = load_plan(plan)
    assert planned.session.setup == Setup.EYE_TO_HAND and "T_base_camera" in planned.plan["guesses"]
    guesses = planned.guesses()
    truth = world_of_session(planned.session, guesses.K, guesses.T_mount_camera, guesses.points_scene)  # the truth
    T = truth.T_base_flange
    assert np.linalg.norm(T[:, :3, 3] - T[0, :3, 3], axis=1).max() <= 300 * (1 + 1e-9)
    assert np.max(rotation_angle_deg(np.swapaxes(T[:, :3, :3], 1, 2) @ T[0, :3, :3])) <= 30 * (1 + 1e-9)
    uv = truth.project()
    assert uv.min() >= 19.5 and uv.max() <= 1000 - 20.5 and np.all(truth.points_camera()[..., 2] > 0)
    bound = world_bound(truth, image_noise_px=0.5, skew=False)
    predicted = planned.plan["predicted_std"]
    for name in ("fu", "rotation_deg", "translation"):
        assert predicted[name] == pytest.approx(bound[name], rel=1e-6), name
    session = tmp_path / "planned.yaml"
    assert run_cli("simulate", "--plan", plan, "--image-noise", "0.5", "--seed", "1", "--out", session)[0] == 0
    code, out, err = run_cli("solve", session, "--json", "--pixel-noise", "0.5", "--robot-noise", "none")
    assert code == 0, err
    result = json.loads(out)
    assert result["setup"] == "eye-to-hand" and result["verdict"] == "good"
    scaled = predicted["fu"] * result["fit"]["noise_estimate_px"] / 0.5  # the fit scales by the noise it sees
    assert result["std_errors"]["fu"] == pytest.approx(scaled, rel=0.02)
    assert_near_truth(result, tmp_path / "planned.truth.json")
    code, out, err = run_cli("plan", "--check", plan)
    assert code == 0 and f"fu             +-{predicted['fu']:.3g} px" in out, err
    code, _, err = run_cli("plan", "--check", plan, "--setup", "eye-to-hand")
    assert code == 2 and "with --check the setup is the session's" in err
