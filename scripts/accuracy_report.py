"""Regenerate the tables of docs/accuracy.md.

    python scripts/accuracy_report.py [--trials 500] [--data ../shared/data] > accuracy-tables.md

Monte-Carlo part: the paper's scene and the rich scene at 0.1, 0.5 and 1 px, methods sun2017, linear and
refined, RMS error against the Cramér-Rao bound and the share of trials within one reported standard
error. Real-data part (when the shared data are present): rwhe-kuka3 against OpenCV's board pipeline,
rwhe-cs-synthetic3 against the known truth beside OpenCV's board pipeline, visp-eye-in-hand from a prior.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from selfcal.lab.opencv_board import calibrate_with_board
from selfcal.camera import undistort_pixels
from selfcal.errors import SelfcalError
from selfcal.lab.montecarlo import simulate_trials, world_bound
from selfcal.vision.extract import extract
from selfcal.vision.boards import BoardSpec, detect_in_files
from selfcal.geometry import pose_to_transform, rotation_difference_deg
from selfcal.io.pose_files import read_rowmajor4x4, read_visp_pose
from selfcal.session import Session, Station
from selfcal.sim.scenes import scene_world
from selfcal.solvers import calibrate
from selfcal.solvers.options import Prior

QUANTITIES = ("fu", "fv", "u0", "v0", "rotation_deg", "translation")
SCALARS = ("fu", "fv", "u0", "v0", "rotation_x_deg", "rotation_y_deg", "rotation_z_deg",
           "translation_x", "translation_y", "translation_z")


def monte_carlo(trials: int) -> None:
    print("## Monte-Carlo against the Cramér-Rao bound\n")
    print(f"{trials} trials per level; RMS error, and in brackets RMS / bound. Rotation: angle (deg); "
          "translation: length of the error vector (mm). Refined with skew free.\n")
    for scene in ("paper", "rich"):
        world = scene_world(scene)
        print(f"### Scene `{scene}`\n")
        print("| noise (px) | method | " + " | ".join(QUANTITIES) + " |")
        print("|---|---|" + "---|" * len(QUANTITIES))
        coverage_rows = []
        for noise in (0.1, 0.5, 1.0):
            bound = world_bound(world, image_noise_px=noise)
            methods = {"sun2017": {}, "linear": {}, "refined": {"skew": True, "pixel_noise_px": noise}}
            results = simulate_trials(world, methods=methods, trials=trials, rng=np.random.default_rng(int(noise * 10)),
                                 image_noise_px=noise)
            print(f"| {noise} | bound | " + " | ".join(f"{bound[q]:.3g}" for q in QUANTITIES) + " |")
            for name, result in results.items():
                cells = [f"{result.rms(q):.3g} ({result.rms(q) / bound[q]:.2f})" for q in QUANTITIES]
                print(f"| {noise} | {name} | " + " | ".join(cells) + " |")
            coverage_rows.append((noise, [results["refined"].share_within_one_std(q) for q in SCALARS]))
        print("\nShare of refined's trials whose error lies within one reported standard error "
              "(0.683 for a perfect Gaussian):\n")
        print("| noise (px) | " + " | ".join(SCALARS) + " |")
        print("|---|" + "---|" * len(SCALARS))
        for noise, shares in coverage_rows:
            print(f"| {noise} | " + " | ".join(f"{s:.2f}" for s in shares) + " |")
        print()


def _session(corners, poses, names, stations, ids, size):
    built = tuple(Station(names[i - 1], poses[i - 1], corners[i - 1][list(ids)].copy()) for i in stations)
    return Session(built, built[0].name, "mm", size, point_names=tuple(map(str, ids)))


def _extracted(folder: Path, pattern: str, poses, numbers, detector: str, points):
    """images -> extract, as the tests do (the first image is the reference)."""
    images = [folder / pattern.format(i) for i in numbers]
    return extract(images, poses[[i - 1 for i in numbers]], length_unit="mm", detector=detector, points=points,
                   session_dir=folder).session


def _row(label, method, options, session, reference, fu_reference=None, **kwargs):
    try:
        calibration = calibrate(session, method, **options, **kwargs)
    except SelfcalError as error:
        print(f"| {label} | {method} {options or ''} | refused: {error} | | | |")
        return
    rotation = rotation_difference_deg(calibration.T_flange_camera[:3, :3], reference[:3, :3])
    translation = np.linalg.norm(calibration.T_flange_camera[:3, 3] - reference[:3, 3])
    fu = f"{100 * (calibration.intrinsics.fu / fu_reference - 1):+.2f} %" if fu_reference else \
        f"{calibration.intrinsics.fu:.1f}"
    text = ", ".join(f"{k}={v}" for k, v in {**options, **kwargs}.items() if k != "prior") or "(no flags)"
    print(f"| {label} | {method} {text} | {rotation:.3f} | {translation:.2f} | {fu} | {calibration.verdict} |")


def kuka3(folder: Path) -> None:
    poses = read_rowmajor4x4(folder / "RobotPosesVec.txt")
    poses[:, :3, 3] *= 1000.0
    board = BoardSpec("charuco", 12, 9, 60.0, "DICT_5X5_1000", 45.0)
    corners = detect_in_files([folder / f"{i:02d}.png" for i in range(1, 30)], board)
    reference = calibrate_with_board(corners, board.object_points(), poses, (1928, 1208))
    park = reference.T_flange_camera["park"]
    undistorted = np.array([undistort_pixels(reference.K, reference.distortion[:4], c) for c in corners])
    names = [f"{i:02d}" for i in range(1, 30)]
    print("## rwhe-kuka3 (real KUKA arm) against OpenCV's board pipeline (Park)\n")
    print(f"OpenCV reference: fu = {reference.K[0, 0]:.1f} px, k1 = {reference.distortion[0]:.3f}, "
          f"calibrateCamera RMS {reference.rms_px:.3f} px; the five hand-eye methods spread over "
          + f"{max(rotation_difference_deg(T[:3, :3], park[:3, :3]) for T in reference.T_flange_camera.values()):.2f} deg, "
          + f"{max(np.linalg.norm(T[:3, 3] - park[:3, 3]) for T in reference.T_flange_camera.values()):.1f} mm.\n")
    print("Points: board corners 0 and 87 only (the board's geometry is not used). 'undistorted': the points "
          "undistorted with the board calibration's distortion.\n")
    print("| data | method | rotation error (deg) | translation error (mm) | fu vs reference | verdict |")
    print("|---|---|---|---|---|---|")
    protocol = (11, 24, 25, 5, 12, 13)
    everything = (11, *[i for i in range(1, 30) if i != 11])
    charuco = "charuco:12x9:60:DICT_5X5_1000"
    raw_protocol = _extracted(folder, "{:02d}.png", poses, protocol, charuco, "0,87")
    for label, session in (("6 images, raw", raw_protocol),
                           ("6 images, undistorted", _session(undistorted, poses, names, protocol, (0, 87),
                                                              (1928, 1208)))):
        for method in ("sun2017", "linear"):
            _row(label, method, {}, session, park, reference.K[0, 0], pixel_noise_px=0.2)
        _row(label, "refined", {}, session, park, reference.K[0, 0])
        _row(label, "refined", {"robot_noise": None}, session, park, reference.K[0, 0], pixel_noise_px=0.2)
    hand_picked = {"distortion": "k1k2", "robot_noise": (0.5, 0.05)}
    session = _extracted(folder, "{:02d}.png", poses, everything, charuco, "0,87")
    for method in ("sun2017", "linear"):
        _row("29 images, raw", method, {}, session, park, reference.K[0, 0], pixel_noise_px=0.2)
    _row("29 images, raw", "refined", {}, session, park, reference.K[0, 0])
    for options in ({"distortion": "k1k2", "robot_noise": None}, {"distortion": "k1", "robot_noise": (0.5, 0.05)},
                    hand_picked):
        _row("29 images, raw", "refined", options, session, park, reference.K[0, 0], pixel_noise_px=0.2)
    many = _extracted(folder, "{:02d}.png", poses, everything, charuco, "auto:24")
    _row("29 images, 24 corners, raw", "refined", {}, many, park, reference.K[0, 0])
    _row("29 images, 24 corners, raw", "refined", hand_picked, many, park, reference.K[0, 0], pixel_noise_px=0.2)
    session = _session(undistorted, poses, names, everything, (0, 87), (1928, 1208))
    for options in ({"robot_noise": None}, {"robot_noise": (0.5, 0.05)}):
        _row("29 images, undistorted", "refined", options, session, park, reference.K[0, 0], pixel_noise_px=0.2)
    _row("29 images, undistorted", "refined", {}, session, park, reference.K[0, 0])
    print()


def cs_synthetic3(folder: Path) -> None:
    poses = read_rowmajor4x4(folder / "RobotPosesVec.txt")
    poses[:, :3, 3] *= 1000.0
    every = _extracted(folder, "im_{:02d}.png", poses, range(1, 31), "chessboard:9x6", None)
    reference = calibrate_with_board(every.points_px, BoardSpec("chessboard", 9, 6, 200.0).object_points(),
                                     every.T_base_flange, (1920, 1080))
    truth = np.diag([1.0, -1.0, -1.0, 1.0])
    print("## rwhe-cs-synthetic3 (rendered) against the true hand-eye transform\n")
    print("| data | method | rotation error (deg) | translation error (mm) | fu (px) | verdict |")
    print("|---|---|---|---|---|---|")
    for name, T in reference.T_flange_camera.items():
        print(f"| 30 images, 54 board corners and the board's geometry | OpenCV calibrateCamera + "
              f"calibrateHandEye {name} | {rotation_difference_deg(T[:3, :3], truth[:3, :3]):.3f} | "
              f"{np.linalg.norm(T[:3, 3]):.2f} | {reference.K[0, 0]:.1f} | - |")
    session = _extracted(folder, "im_{:02d}.png", poses, range(1, 31), "chessboard:9x6", "0,53")
    for label, session in (("30 images, corners 0 and 53 only", session),
                           ("6 images (1; 5, 13, 14; 2, 3), corners 0 and 53",
                            _extracted(folder, "im_{:02d}.png", poses, (1, 5, 13, 14, 2, 3), "chessboard:9x6", "0,53"))):
        for method in ("sun2017", "linear"):
            _row(label, method, {}, session, truth, pixel_noise_px=0.1)
        _row(label, "refined", {}, session, truth)
        _row(label, "refined", {"robot_noise": None}, session, truth, pixel_noise_px=0.1)
    print()


def visp(folder: Path) -> None:
    poses = np.array([read_visp_pose(folder / f"franka_pose_rPe_{i}.yaml") for i in range(1, 9)])
    poses[:, :3, 3] *= 1000.0
    published = pose_to_transform([57.7148, -33.9261, -42.2745, 0.00178253, 0.00917657, 1.58178], "xyz_rotvec",
                                  degrees=False)
    K = np.array([[607.59, 0, 323.46], [0, 607.57, 243.26], [0, 0, 1]])
    rough = published.copy()
    rough[:3, :3] = rough[:3, :3] @ Rotation.from_rotvec([3, -2, 4], degrees=True).as_matrix()
    rough[:3, 3] += [10, -8, 12]
    K_rough = K * [[1.05, 1, 1], [1, 0.95, 1], [1, 1, 1]] + [[0, 0, 15], [0, 0, -10], [0, 0, 0]]
    images = [folder / f"franka_image-{i}.png" for i in range(1, 9)]
    corners = extract(images, poses, length_unit="mm", detector="chessboard:9x6", session_dir=folder,
                      prior=Prior(K_rough, rough)).session.points_px
    print("## visp-eye-in-hand (Franka, general motions only) from a rough prior, against ViSP's published eMc\n")
    print("Prior: ViSP's intrinsics with fu +5 %, fv -5 %, principal point (+15, -10) px; ViSP's eMc turned by "
          "(3, -2, 4) deg and shifted by (10, -8, 12) mm.\n")
    print("| points | method | rotation error (deg) | translation error (mm) | fu (px) | verdict |")
    print("|---|---|---|---|---|---|")
    for label, ids in (("all 54 corners", list(range(54))), ("corners 0, 8, 45, 53", [0, 8, 45, 53])):
        stations = tuple(Station(f"p{i + 1}", poses[i], corners[i][ids]) for i in range(8))
        session = Session(stations, "p1", "mm", (640, 480))
        for options in ({"robot_noise": None}, {"robot_noise": (0.5, 0.05)}):
            _row(label, "refined", options, session, published, prior=Prior(K_rough, rough), pixel_noise_px=0.2)
        _row(label, "refined", {}, session, published, prior=Prior(K_rough, rough))
    print()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=500)
    parser.add_argument("--data", type=Path, default=Path(__file__).resolve().parents[2] / "shared" / "data")
    args = parser.parse_args()
    monte_carlo(args.trials)
    if (args.data / "rwhe-kuka3").is_dir():
        kuka3(args.data / "rwhe-kuka3")
    if (args.data / "rwhe-cs-synthetic3").is_dir():
        cs_synthetic3(args.data / "rwhe-cs-synthetic3")
    if (args.data / "visp-eye-in-hand").is_dir():
        visp(args.data / "visp-eye-in-hand")


if __name__ == "__main__":
    main()
