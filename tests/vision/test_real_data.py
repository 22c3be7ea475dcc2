"""Real and rendered data (../shared/data): images -> extract -> solve, against board-based references.

rwhe-kuka3: a real KUKA arm; the reference is OpenCV's board pipeline on the same images, computed here.
rwhe-cs-synthetic3: rendered images with a known hand-eye transform (diag(1, -1, -1), zero translation).
rosi-charuco-eye-to-hand: a real ABB cell, a fixed camera and a ChArUco board on the gripper, in its tool's layout.
visp-eye-in-hand: a Franka arm with general motions only, started from a prior.
Board corners serve as the "arbitrary" points; the board's geometry is never given to selfcal.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner
from scipy.spatial.transform import Rotation

cv2 = pytest.importorskip("cv2", reason="OpenCV is not installed (pip install opencv-python-headless)")
pytestmark = pytest.mark.needs_cv2

from selfcal.lab.opencv_board import calibrate_with_board
from selfcal.camera import undistort_pixels
from selfcal.cli import cli
from selfcal.vision.extract import extract
from selfcal.vision.boards import BoardSpec, detect_in_files
from selfcal.geometry import pose_to_transform, rotation_difference_deg
from selfcal.io.pose_files import read_rowmajor4x4, read_visp_pose
from selfcal.session import Session, Station
from selfcal.solvers import calibrate
from selfcal.solvers.options import Prior

from helpers import DATA_DIR, run_cli


def hand_eye_error(calibration, T_reference):
    return (rotation_difference_deg(calibration.T_flange_camera[:3, :3], T_reference[:3, :3]),
            float(np.linalg.norm(calibration.T_flange_camera[:3, 3] - T_reference[:3, 3])))


def in_millimetres(session: Session) -> Session:
    stations = []
    for station in session.stations:
        T = station.T_base_flange.copy()
        T[:3, 3] *= 1000.0
        stations.append(Station(station.name, T, station.points_px))
    return Session(tuple(stations), session.reference, "mm", session.image_size, session.point_names)


def folder_or_skip(name):
    folder = DATA_DIR / name
    if not folder.is_dir():
        pytest.skip(f"shared data not found at {folder}")
    return folder


def extract_stations(folder, pattern, poses_mm, numbers, detector, points, tmp_path):
    """images -> extract for the given images (1-based; the first is the reference)."""
    images = [folder / pattern.format(i) for i in numbers]
    return extract(images, poses_mm[[i - 1 for i in numbers]], length_unit="mm", detector=detector, points=points,
                   session_dir=tmp_path).session


@pytest.fixture(scope="module")
def kuka3():
    folder = folder_or_skip("rwhe-kuka3")
    poses = read_rowmajor4x4(folder / "RobotPosesVec.txt")
    poses[:, :3, 3] *= 1000.0
    board = BoardSpec("charuco", 12, 9, 60.0, "DICT_5X5_1000", 45.0)
    corners = detect_in_files([folder / f"{i:02d}.png" for i in range(1, 30)], board)
    reference = calibrate_with_board(corners, board.object_points(), poses, (1928, 1208))
    return folder, poses, corners, reference


KUKA_CHARUCO = "charuco:12x9:60:DICT_5X5_1000"
KUKA_POINTS = "0,87"  # the two extreme corners of the board's diagonal
KUKA_PROTOCOL = (11, 24, 25, 5, 12, 13)  # reference 11; translations 24, 25, 5; rotations 12, 13
KUKA_ALL = (11, *[i for i in range(1, 30) if i != 11])


def test_kuka3_board_reference_is_sane(kuka3):
    _, _, _, reference = kuka3
    assert reference.rms_px < 0.5 and len(reference.stations) == 29
    park = reference.T_flange_camera["park"]
    for T in reference.T_flange_camera.values():  # the five OpenCV methods agree to ~0.3 deg, ~5 mm
        assert rotation_difference_deg(T[:3, :3], park[:3, :3]) < 0.5
        assert np.linalg.norm(T[:3, 3] - park[:3, 3]) < 6.0


def test_kuka3_extract_and_solve_on_the_command_line(kuka3, tmp_path):
    folder, _, _, reference = kuka3
    out = tmp_path / "kuka3.json"
    runner = CliRunner()
    done = runner.invoke(cli, ["extract", "--images", str(folder / "*.png"), "--poses", str(folder / "RobotPosesVec.txt"),
                               "--pose-format", "rowmajor4x4", "--units", "m", "--detector", KUKA_CHARUCO,
                               "--points", KUKA_POINTS, "--reference", "11", "--overlays", str(tmp_path / "ov"),
                               "--out", str(out)])
    assert done.exit_code == 0, done.output
    assert "58 of 58 observations" in done.output
    assert len(list((tmp_path / "ov").glob("*.png"))) == 29
    solved = runner.invoke(cli, ["solve", str(out), "--json", "--distortion", "k1k2", "--robot-noise", "0.5,0.05",
                                 "--pixel-noise", "0.2"])
    assert solved.exit_code == 0, solved.output
    result = json.loads(solved.stdout)
    assert result["units"]["length"] == "m" and result["stations"]["reference"] == "11"
    T = np.array(result["T_flange_camera"])
    park = reference.T_flange_camera["park"]
    assert rotation_difference_deg(T[:3, :3], park[:3, :3]) < 0.2
    assert np.linalg.norm(T[:3, 3] * 1000 - park[:3, 3]) < 8.0


def test_kuka3_protocol_six_images(kuka3, tmp_path):
    folder, poses, _, reference = kuka3
    park = reference.T_flange_camera["park"]
    session = extract_stations(folder, "{:02d}.png", poses, KUKA_PROTOCOL, KUKA_CHARUCO, KUKA_POINTS, tmp_path)
    motions = calibrate(session, "sun2017").motion_groups
    assert motions["translations"] == ("24", "25", "05") and motions["rotations"] == ("12", "13")
    paper = hand_eye_error(calibrate(session, "sun2017"), park)
    calibration = calibrate(session, "refined", pixel_noise_px=0.2)
    # Six stations cannot separate the robot's noise from the image's: the stated default is assumed.
    assert any(w.kind == "noise-not-estimated" and "0.5" in w.message for w in calibration.warnings)
    refined = hand_eye_error(calibration, park)
    assert refined[0] < paper[0] and refined[1] < paper[1]
    assert refined[0] < 0.5 and refined[1] < 25.0


def test_kuka3_without_its_board_natural_features(kuka3, tmp_path):
    # The room only (the board erased): extract with natural features, then solve, no other flags (the lens
    # model is chosen from the data).
    folder = folder_or_skip("rwhe-kuka3-noboard")
    _, _, _, reference = kuka3
    out = tmp_path / "room.json"
    code, stdout, stderr = run_cli("extract", "--images", folder / "*.png", "--poses", folder / "RobotPosesVec.txt",
                                   "--pose-format", "rowmajor4x4", "--units", "m", "--detector", "features",
                                   "--out", out)
    assert code == 0, stderr
    assert "29 stations, 200 points" in stdout
    code, stdout, stderr = run_cli("solve", out, "--json")
    assert code == 0, stderr
    result = json.loads(stdout)
    # the lens model the information criterion prefers is k1k2; k1 predicts held-out stations as well
    assert result["fit"]["lens"]["chosen"] == "k1k2" and result["fit"]["distortion"] in ("k1", "k1k2")
    assert result["fit"]["choice"]["candidates"] and result["prediction"]["rms_px"] < 1.5
    T = np.array(result["T_flange_camera"])
    park = reference.T_flange_camera["park"]
    assert rotation_difference_deg(T[:3, :3], park[:3, :3]) < 0.5
    assert np.linalg.norm(T[:3, 3] * 1000 - park[:3, 3]) < 8.0
    # fu 2056.4 +- 0.7 px against the board's 2067.7: the room's points lie 2-9 m away, the board at 1.3 m
    assert abs(result["intrinsics"]["fu"] / reference.K[0, 0] - 1) < 0.01
    # per-station offsets are there (F ~ 100), but modelling the robot's noise predicts no better: a note, not poor
    assert result["verdict"] == "good" and "residual-structure" in result["warning_kinds"]


@pytest.mark.parametrize("points", [KUKA_POINTS, "auto:24"], ids=["two-corners", "24-corners"])
def test_kuka3_all_images_with_no_flags_predict_at_least_as_well_as_the_best_flags(kuka3, tmp_path, points):
    # No flags: the lens model and the robot noise chosen by held-out prediction. Hand-picked flags: the best
    # found by hand against the board (k1k2, 0.5 mm / 0.05 deg, 0.2 px). The board is a reference, not the
    # truth: OpenCV's five methods disagree among themselves by up to 0.5 deg / 6 mm (the sanity test above).
    folder, poses, _, reference = kuka3
    park = reference.T_flange_camera["park"]
    session = extract_stations(folder, "{:02d}.png", poses, KUKA_ALL, KUKA_CHARUCO, points, tmp_path)
    flags = calibrate(session, "refined", distortion="k1k2", robot_noise=(0.5, 0.05), pixel_noise_px=0.2)
    calibration = calibrate(session)
    assert calibration.prediction.rms_px <= flags.prediction.rms_px + flags.prediction.rms_px_std
    rotation, translation = hand_eye_error(calibration, park)
    assert rotation < 0.5 and translation < 8.0
    assert abs(calibration.intrinsics.fu / reference.K[0, 0] - 1) < 0.005
    assert calibration.fit.noise.rotation_deg < 0.1
    assert str(calibration.distortion.model) in ("k1", "k1k2")
    # two corners carry k1 alone (-0.082), which takes over some of the board pipeline's k2
    assert abs(calibration.distortion.k1 - reference.distortion[0]) < 0.04
    # 24 corners: exact poses and k1 predict best (1.64 +- 0.12 px, the flags 1.79), and say honestly that the
    # pose errors left in the residuals leave the hand-eye translation's standard error at 5 mm (poor, not failed)
    assert calibration.verdict != "failed" and flags.verdict != "failed", (calibration.verdict_reasons,
                                                                          flags.verdict_reasons)
    assert points != KUKA_POINTS or calibration.verdict == "good"


def test_kuka3_without_pure_translations_no_prior_no_flags(kuka3, tmp_path):
    # The 12 stations that share the reference's orientation left out: rotations, general motions and one
    # translation (18), too few for the linear start. The global search starts the refinement.
    folder, poses, _, reference = kuka3
    park = reference.T_flange_camera["park"]
    numbers = (11, 12, 13, 14, *range(15, 24), 26, 27, 28, 29)
    session = extract_stations(folder, "{:02d}.png", poses, numbers, KUKA_CHARUCO, "auto:20", tmp_path)
    calibration = calibrate(session)
    assert calibration.motion_groups["translations"] == ("18",)
    assert calibration.fit.start.kind == "global" and not calibration.fit.start.ambiguous
    flags = calibrate(session, "refined", distortion="k1k2", robot_noise=(0.5, 0.05), pixel_noise_px=0.2)
    assert calibration.prediction.rms_px <= flags.prediction.rms_px + flags.prediction.rms_px_std
    # Exact poses predict best here, and without translations they leave the hand-eye translation loose (a standard
    # error of 7 mm: poor) and the rotation 0.72 deg from the board's (the flags, 0.11 deg, predict 13 % worse).
    rotation, translation = hand_eye_error(calibration, park)
    assert rotation < 1.0 and translation < 5.0
    assert abs(calibration.intrinsics.fu / reference.K[0, 0] - 1) < 0.005
    assert calibration.verdict != "failed"


def test_kuka3_room_without_pure_translations_no_prior_no_flags(kuka3, tmp_path):
    # The hardest case of the target-free promise: no board, no pure translations, no prior, no flags.
    folder = folder_or_skip("rwhe-kuka3-noboard")
    _, poses, _, reference = kuka3
    numbers = (11, 12, 13, 14, *range(15, 24), 26, 27, 28, 29)
    session = extract_stations(folder, "{:02d}.png", poses, numbers, "features", None, tmp_path)
    calibration = calibrate(session)
    assert calibration.fit.start.kind == "global" and not calibration.fit.start.ambiguous
    rotation, translation = hand_eye_error(calibration, reference.T_flange_camera["park"])
    # Without pure translations the hand-eye translation here depends on which tracks the matching finds: over
    # seven seeds of FLANN's trees it lands 1.0-21 mm from the board's (held-out prediction 1.3-2.7 px, the
    # best prediction the closest), one seed fails (and says so), while its standard error says 2-3 mm; this
    # seed: 21 mm, 2.0 px.
    assert rotation < 0.3 and translation < 25.0
    assert calibration.prediction.rms_px < 3.0
    assert abs(calibration.intrinsics.fu / reference.K[0, 0] - 1) < 0.005
    assert calibration.verdict == "good"


def test_kuka3_undistorted_points_without_robot_noise_are_flagged(kuka3):
    # Without the robot's pose noise in the model the residuals (about 1.4 px) are far above the corners'
    # noise, and the verdict says so.
    _, poses, corners, reference = kuka3
    undistorted = np.array([undistort_pixels(reference.K, reference.distortion[:4], c) for c in corners])
    stations = tuple(Station(f"{i:02d}", poses[i - 1], undistorted[i - 1][[0, 87]]) for i in KUKA_ALL)
    calibration = calibrate(Session(stations, "11", "mm", (1928, 1208)), "refined", pixel_noise_px=0.2,
                            robot_noise=None)
    assert calibration.verdict == "poor"
    assert any("--robot-noise" in reason for reason in calibration.verdict_reasons)


CS_TRUTH = np.diag([1.0, -1.0, -1.0, 1.0])


def test_cs_synthetic3_target_free_beats_the_board(tmp_path):
    folder = folder_or_skip("rwhe-cs-synthetic3")
    poses = read_rowmajor4x4(folder / "RobotPosesVec.txt")
    poses[:, :3, 3] *= 1000.0
    every = extract_stations(folder, "im_{:02d}.png", poses, range(1, 31), "chessboard:9x6", None, tmp_path)
    reference = calibrate_with_board(every.points_px, BoardSpec("chessboard", 9, 6, 200.0).object_points(),
                                     every.T_base_flange, (1920, 1080))
    session = extract_stations(folder, "im_{:02d}.png", poses, range(1, 31), "chessboard:9x6", "0,53", tmp_path)
    calibration = calibrate(session, "refined", pixel_noise_px=0.1)
    rotation, translation = hand_eye_error(calibration, CS_TRUTH)
    assert rotation < 0.2 and translation < 5.0
    board_errors = [(rotation_difference_deg(T[:3, :3], CS_TRUTH[:3, :3]), float(np.linalg.norm(T[:3, 3])))
                    for T in reference.T_flange_camera.values()]
    assert rotation <= min(e[0] for e in board_errors)
    assert translation <= min(e[1] for e in board_errors)
    assert calibration.verdict == "good"


VISP_K = np.array([[607.59, 0, 323.46], [0, 607.57, 243.26], [0, 0, 1]])  # franka_camera.xml
VISP_EMC = (57.7148, -33.9261, -42.2745, 0.00178253, 0.00917657, 1.58178)  # published eMc, mm and theta-u


def test_kuka3_images_paired_with_each_others_poses_are_named(kuka3, tmp_path):
    """Two pose lines swapped (images 13 and 23, which the robot turned otherwise): extract names both, and
    only them, before any calibration."""
    folder, poses, _, _ = kuka3
    swapped = poses.copy()
    swapped[[12, 22]] = poses[[22, 12]]
    images = [folder / f"{i:02d}.png" for i in range(1, 30)]
    notes = extract(images, swapped, length_unit="mm", detector=KUKA_CHARUCO, points=KUKA_POINTS,
                    session_dir=tmp_path).notes
    assert notes[0].startswith("2 of 29 images turn otherwise than their poses: 13.png"), notes
    assert "23.png" in notes[0]
    assert not any("turn otherwise" in note for note in
                   extract(images, poses, length_unit="mm", detector=KUKA_CHARUCO, points=KUKA_POINTS,
                           session_dir=tmp_path).notes)


def test_visp_general_motions_from_a_rough_prior(tmp_path):
    folder = folder_or_skip("visp-eye-in-hand")
    out = tmp_path / "visp.yaml"
    published = pose_to_transform(VISP_EMC, "xyz_rotvec", degrees=False)
    rough = published.copy()
    rough[:3, :3] = rough[:3, :3] @ Rotation.from_rotvec([3, -2, 4], degrees=True).as_matrix()
    rough[:3, 3] += [10, -8, 12]
    K_rough = VISP_K * [[1.05, 1, 1], [1, 0.95, 1], [1, 1, 1]] + [[0, 0, 15], [0, 0, -10], [0, 0, 0]]
    rough_m = rough.copy()
    rough_m[:3, 3] /= 1000.0
    mount = "matrix:" + ",".join(f"{v:.9g}" for v in rough_m.ravel())
    done = CliRunner().invoke(cli, ["extract", "--images", str(folder / "franka_image-*.png"),
                                    "--poses", str(folder / "franka_pose_rPe_*.yaml"), "--pose-format", "visp_yaml",
                                    "--detector", "chessboard:9x6", "--prior-intrinsics",
                                    ",".join(f"{v:.6g}" for v in (K_rough[0, 0], K_rough[1, 1], K_rough[0, 2],
                                                                  K_rough[1, 2])),
                                    "--prior-mount", mount, "--out", str(out)])
    assert done.exit_code == 0, done.output
    from selfcal.io.session_file import load_session

    session = load_session(out)
    assert session.length_unit == "m" and session.n_points == 54
    poses = np.array([read_visp_pose(folder / f"franka_pose_rPe_{i}.yaml") for i in range(1, 9)])
    assert np.allclose(session.T_base_flange, poses)
    session = in_millimetres(session)
    prior = Prior(K_rough, rough)
    # The poses are inconsistent at ~0.5 deg: without a robot-noise model the verdict is failed.
    assert calibrate(session, "refined", prior=prior, pixel_noise_px=0.2, robot_noise=None).verdict == "failed"
    calibration = calibrate(session, "refined", prior=prior, pixel_noise_px=0.2, robot_noise=(0.5, 0.05))
    assert calibration.motion_groups["general"] == tuple(s.name for s in session.stations[1:])
    # No prior, no flags: the global search finds the same calibration (the prior only numbered the corners).
    found = calibrate(session)
    assert found.fit.start.kind == "global"
    assert abs(found.intrinsics.fu / VISP_K[0, 0] - 1) < 0.01
    assert rotation_difference_deg(found.T_flange_camera[:3, :3], published[:3, :3]) < 0.5
    assert abs(calibration.intrinsics.fu / VISP_K[0, 0] - 1) < 0.01
    assert np.allclose([calibration.intrinsics.u0, calibration.intrinsics.v0], VISP_K[:2, 2], atol=5.0)
    assert rotation_difference_deg(calibration.T_flange_camera[:3, :3], published[:3, :3]) < 0.5
    # The target-free reconstruction finds 26.9 mm squares, not the documented 23.6 mm; with that size the
    # board pipeline agrees with the target-free translation (see docs/accuracy.md).
    grid = calibration.points_base.reshape(6, 9, 3)
    square = np.linalg.norm(np.diff(grid, axis=1), axis=2).mean()
    assert 25.5 < square < 28.5
    board = calibrate_with_board(session.points_px, BoardSpec("chessboard", 9, 6, square).object_points(),
                                 session.T_base_flange, (640, 480))
    assert np.linalg.norm(board.T_flange_camera["park"][:3, 3] - calibration.T_flange_camera[:3, 3]) < 5.0


def test_rosi_eye_to_hand_in_its_own_layout_with_no_other_flags(tmp_path):
    """ROS-Industrial's ChArUco eye-to-hand set as its tool leaves it on disk (cal_data.yaml pairing images with
    per-image pose files): extract and solve with no other flags. selfcal lands 0.47 deg / 3.2 mm from OpenCV's
    board pipeline here, whose held-out prediction is 2.2 times worse (docs/accuracy.md)."""
    folder = folder_or_skip("rosi-charuco-eye-to-hand")
    out = tmp_path / "rosi.yaml"
    code, stdout, stderr = run_cli("extract", "--pairs", folder / "cal_data.yaml", "--pose-format", "yaml:xyz_quat_xyzw",
                                   "--units", "m", "--setup", "eye-to-hand", "--detector",
                                   "charuco:5x7:36.195:DICT_6X6_250:18.256", "--out", out)
    assert code == 0, stderr
    assert "16 images paired with their poses by the list" in stdout
    code, stdout, stderr = run_cli("solve", out, "--json")
    assert code == 0, stderr
    result = json.loads(stdout)
    assert result["verdict"] == "good" and result["prediction"]["rms_px"] < 1.2
    from selfcal.io.session_file import load_session

    session = load_session(out)
    board = BoardSpec("charuco", 5, 7, 0.036195, "DICT_6X6_250", 0.018256)
    corners = np.full((len(session.stations), board.n_corners, 2), np.nan)
    corners[:, [int(p) for p in session.point_names]] = session.points_px
    park = calibrate_with_board(corners, board.object_points(), session.T_base_flange, session.image_size,
                                eye_to_hand=True).T_flange_camera["park"]  # T_base_camera, eye-to-hand
    T = np.array(result["T_base_camera"])
    assert rotation_difference_deg(T[:3, :3], park[:3, :3]) < 0.8
    assert np.linalg.norm(T[:3, 3] - park[:3, 3]) * 1000 < 6.0
