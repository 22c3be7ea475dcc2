"""Held-out prediction on the real data sets: the defaults against every fixed setting and OpenCV's board pipeline.

    python scripts/prediction_accuracy.py [--data ../shared/data] [--splits 4]

What a user needs of a hand-eye calibration is that it predicts what the camera sees at poses it was not calibrated
on. For each data set the stations are dealt into ``--splits`` test sets (station ``i`` into test set ``i mod
splits``); each calibrates on the other stations with every setting, locates the test points (board corners,
whatever the calibration was made from) from those stations with the calibration alone, by triangulation, and
predicts them at the test stations from the recorded poses. The table gives the RMS over every test station (px,
one coordinate), its ratio to the best fixed setting with a 90 % interval (the bootstrap over the test stations),
and its ratio to OpenCV's board pipeline (``calibrateCamera`` with k3 fixed at 0, then
``calibrateHandEye``, Park) on the same stations, and, for the defaults, what the choice by cross-validation picked;
then the defaults on every station, with their own cross-validation's error for every candidate.

Data sets: rwhe-kuka3 with 20 board corners as the points (raw pixels); the same images with the board erased
(natural features, the test points the board corners of the original images); visp-eye-in-hand (general motions
only, 54 chessboard corners, each test set one station); rosi-charuco-eye-to-hand (a fixed camera, the board on the
gripper, every ChArUco corner).
"""

from __future__ import annotations

import argparse
import tempfile
from collections import Counter
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np

from selfcal.camera import project
from selfcal.errors import SelfcalError
from scipy.spatial.transform import Rotation

from selfcal.geometry import invert_transform, make_transform
from selfcal.io.pose_files import pair_images_with_poses, read_rowmajor4x4, read_visp_pose
from selfcal.lab.opencv_board import calibrate_with_board
from selfcal.session import Session, Setup
from selfcal.solvers import calibrate
from selfcal.solvers.options import Prior
from selfcal.solvers.engine.triangulation import triangulate_points
from selfcal.vision.boards import BoardSpec, detect_in_files, parse_board
from selfcal.vision.extract import extract

#: Bootstrap draws of the test stations for the intervals of the ratios.
BOOTSTRAP_DRAWS = 4000

#: The settings compared: the defaults and every fixed lens model with exact poses and a stated robot noise.
SETTINGS = {"defaults": {}, **{f"{lens}, {robot}": {"distortion": lens, "robot_noise": None if robot == "exact" else
                                                   (0.5, 0.05)}
                               for lens in ("none", "k1", "k1k2", "k1k2p1p2") for robot in ("exact", "0.5 mm 0.05 deg")}}


def held_out_error(K, distortion, T_mount_camera, poses, points_px, train, test) -> np.ndarray:
    """``(T, 2)`` the sum of the squared residuals (per coordinate) of the test points predicted at each test
    station, and their count; ``poses`` are ``T_scene_mount`` (``T_base_flange`` eye-in-hand, ``T_flange_base``
    eye-to-hand)."""
    located = triangulate_points(K, distortion, poses[train] @ T_mount_camera, points_px[train])
    predicted = project(K, distortion, invert_transform(poses[test] @ T_mount_camera), np.nan_to_num(located))
    error = (predicted - points_px[test])[:, np.all(np.isfinite(located), axis=1)]
    squared = np.sum(error ** 2, axis=2) / 2  # (T, P), NaN where a test point is not seen
    return np.column_stack([np.nansum(squared, axis=1), np.isfinite(squared).sum(axis=1)])


def ratio_interval(numerator: np.ndarray, denominator: np.ndarray, rng: np.random.Generator,
                   draws: int = BOOTSTRAP_DRAWS) -> tuple[float, float]:
    """The 90 % interval of the ratio of two held-out RMS errors (per-station sums and counts ``(T, 2)`` each, the
    same test stations) by the bootstrap over the test stations."""
    pick = rng.integers(len(numerator), size=(draws, len(numerator)))

    def rms(parts):
        return np.sqrt(parts[pick, 0].sum(axis=1) / np.maximum(parts[pick, 1].sum(axis=1), 1))

    ratios = rms(numerator) / rms(denominator)
    return float(np.quantile(ratios, 0.05)), float(np.quantile(ratios, 0.95))


def evaluate(name: str, session: Session, test_points: np.ndarray, corners: np.ndarray, board: BoardSpec,
             splits: int) -> None:
    S = len(session.stations)
    poses = session.T_scene_mount
    eye_to_hand = session.setup == Setup.EYE_TO_HAND
    squares = {key: [] for key in (*SETTINGS, "OpenCV board pipeline")}
    chosen = Counter()
    for split in range(splits):
        test = np.arange(S) % splits == split
        train = ~test
        kept = tuple(s for s, out in zip(session.stations, test) if not out)
        reference = session.reference if session.reference in [s.name for s in kept] else kept[0].name
        training = replace(session, stations=kept, reference=reference, written=None)
        for key, options in SETTINGS.items():
            try:
                calibration = calibrate(training, "refined", **options)
            except SelfcalError as error:
                print(f"  {name} split {split} {key}: {error}")
                continue
            if key == "defaults" and calibration.fit.choice is not None:
                chosen[calibration.fit.choice.candidates[calibration.fit.choice.chosen].describe()] += 1
            squares[key].append(held_out_error(calibration.K, calibration.distortion.vector,
                                               calibration.T_mount_camera, poses, test_points, train, test))
        board_result = calibrate_with_board(corners[train], board.object_points(), session.T_base_flange[train],
                                            session.image_size, flags=cv2.CALIB_FIX_K3, eye_to_hand=eye_to_hand)
        squares["OpenCV board pipeline"].append(held_out_error(
            board_result.K, board_result.distortion[:4], board_result.T_flange_camera["park"], poses, test_points,
            train, test))
    parts = {key: np.concatenate(v) for key, v in squares.items() if len(v) == splits}  # (test stations, 2)
    rms = {key: float(np.sqrt(p[:, 0].sum() / p[:, 1].sum())) for key, p in parts.items()}
    opencv = rms["OpenCV board pipeline"]
    best_key = min((key for key in rms if key not in ("defaults", "OpenCV board pipeline")), key=rms.get)
    best = rms[best_key]
    rng = np.random.default_rng(0)
    print(f"\n### {name}: {S} stations, {session.n_points} calibration points, {test_points.shape[1]} test points, "
          f"{splits} test sets\n")
    print("| setting | held-out RMS (px) | over OpenCV's | over the best fixed setting (90 % interval) |")
    print("|---|---|---|---|")
    for key, value in rms.items():
        low, high = ratio_interval(parts[key], parts[best_key], rng)
        interval = "" if key == best_key else f" ({low:.2f}-{high:.2f})"
        print(f"| {key} | {value:.3g} | {value / opencv:.2f} | {value / best:.2f}{interval} |")
    print(f"\nThe defaults chose: {', '.join(f'{k} ({n} of {splits})' for k, n in chosen.items()) or '-'}.")
    whole = calibrate(session).fit.choice
    if whole is not None:
        best = min(whole.candidates, key=lambda c: c.rms_px)
        print(f"\nThe defaults on all {S} stations, their own cross-validation (5 folds by station, the session's "
              "points): every candidate\n")
        print("| candidate | held-out RMS (px) | standard error | |")
        print("|---|---|---|---|")
        for i, c in enumerate(whole.candidates):
            mark = "chosen" if i == whole.chosen else "best" if c is best else ""
            print(f"| {c.describe()} | {c.rms_px:.3g} | {c.rms_px_std:.2g} | {mark} |")


def kuka3(data: Path, splits: int) -> None:
    folder = data / "rwhe-kuka3"
    poses = read_rowmajor4x4(folder / "RobotPosesVec.txt")
    poses[:, :3, 3] *= 1000.0
    images = [folder / f"{i:02d}.png" for i in range(1, 30)]
    board = BoardSpec("charuco", 12, 9, 60.0, "DICT_5X5_1000", 45.0)
    corners = detect_in_files(images, board)
    with tempfile.TemporaryDirectory() as scratch:
        session = extract(images, poses, length_unit="mm", detector="charuco:12x9:60:DICT_5X5_1000",
                          points="auto:20", reference="11", session_dir=Path(scratch)).session
        order = [images.index(folder / Path(s.image).name) if s.image else i for i, s in enumerate(session.stations)]
    ids = [int(p) for p in session.point_names]
    evaluate("rwhe-kuka3, 20 board corners", session, corners[order][:, ids], corners[order], board, splits)
    room = data / "rwhe-kuka3-noboard"
    with tempfile.TemporaryDirectory() as scratch:
        natural = extract([room / f"{i:02d}.png" for i in range(1, 30)], poses, length_unit="mm", detector="features",
                          reference="11", session_dir=Path(scratch)).session
    evaluate("rwhe-kuka3-noboard, natural features (test: 20 board corners)", natural, corners[order][:, ids],
             corners[order], board, splits)


def visp(data: Path) -> None:
    """Eight stations: each test set one station (seven to calibrate on). The chessboard is numbered through a rough
    prior (within 5 deg and 15 mm), as the tests do; the calibrations themselves start from no prior."""
    folder = data / "visp-eye-in-hand"
    poses = np.array([read_visp_pose(folder / f"franka_pose_rPe_{i}.yaml") for i in range(1, 9)])
    poses[:, :3, 3] *= 1000.0
    images = [folder / f"franka_image-{i}.png" for i in range(1, 9)]
    rough = make_transform(Rotation.from_rotvec([4.09, 1.34, 94.58], degrees=True).as_matrix(), [67.7, -41.9, -30.3])
    prior = Prior(np.array([[638.0, 0, 334], [0, 577, 233], [0, 0, 1]]), rough)
    with tempfile.TemporaryDirectory() as scratch:
        session = extract(images, poses, length_unit="mm", detector="chessboard:9x6", prior=prior,
                          session_dir=Path(scratch)).session
    corners = session.points_px
    evaluate("visp-eye-in-hand, 54 chessboard corners", session, corners, corners, BoardSpec("chessboard", 9, 6, 23.6),
             len(images))


def rosi(data: Path, splits: int) -> None:
    """A real eye-to-hand cell (ROS-Industrial's ChArUco set, in its own layout): a fixed camera, the board on an ABB
    gripper; every board corner a calibration point."""
    folder = data / "rosi-charuco-eye-to-hand"
    images, poses, _, _ = pair_images_with_poses(str(folder / "images"), str(folder / "poses" / "*.yaml"),
                                                 "yaml:xyz_quat_xyzw")
    poses[:, :3, 3] *= 1000.0
    detector = "charuco:5x7:36.195:DICT_6X6_250:18.256"
    board = parse_board(detector)
    with tempfile.TemporaryDirectory() as scratch:
        session = extract(images, poses, length_unit="mm", detector=detector,
                          setup="eye-to-hand", session_dir=Path(scratch)).session
    ids = [int(p) for p in session.point_names]
    corners = np.full((len(session.stations), board.n_corners, 2), np.nan)
    corners[:, ids] = session.points_px
    evaluate("rosi-charuco-eye-to-hand, every ChArUco corner (eye-to-hand)", session, session.points_px, corners,
             board, splits)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", type=Path, default=Path(__file__).resolve().parents[2] / "shared" / "data")
    parser.add_argument("--splits", type=int, default=4)
    args = parser.parse_args()
    kuka3(args.data, args.splits)
    visp(args.data)
    rosi(args.data, args.splits)


if __name__ == "__main__":
    main()
