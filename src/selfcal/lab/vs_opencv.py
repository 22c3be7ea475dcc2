"""The ``vs-opencv`` experiment: a simulated checkerboard, OpenCV's board pipeline beside selfcal.

The paper's camera and mount look at a 9 x 6 chessboard (30 mm squares) about 500 mm away. A plan of S
stations: the reference, three pure translations and S - 4 general motions (10-25 deg about the board's
centre, plus a shift), drawn once per station count. Each trial records the board corners with Gaussian
image noise and the flange poses with robot noise (:data:`VS_OPENCV_NOISE`), then:

* OpenCV: ``calibrateCamera`` on the board (distortion and tangential terms fixed at zero, as the
  simulated lens has none), ``solvePnP`` per station, ``calibrateHandEye`` with each of its five methods
  (a method that returns the identity, as Tsai does when it finds too few informative motions and only
  logs it, counts as a failure);
* selfcal: ``sun2017`` and ``linear`` on the 54 corners as unknown points (no board geometry), and
  ``refined`` with the robot's noise in its model.
"""

from __future__ import annotations

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from selfcal.lab.opencv_board import HAND_EYE_METHODS
from selfcal.errors import SelfcalError
from selfcal.solvers.batched import noisy_batch
from selfcal.lab.montecarlo import world_bound
from selfcal.geometry import make_transform
from selfcal.sim.paper import paper_world
from selfcal.sim.render import chessboard_texture
from selfcal.sim.world import World
from selfcal.solvers.linear import solve_linear
from selfcal.solvers.refine import solve_refined
from selfcal.solvers.sun2017 import solve_sun2017

BOARD = (9, 6, 30.0)


def board_world(stations: int, *, seed: int = 5) -> tuple[World, np.ndarray]:
    """The paper's camera before a chessboard, with ``stations`` stations; returns the world and the
    corners in board coordinates ``(54, 3)``."""
    rng = np.random.default_rng(seed + stations)
    base = paper_world()
    T0 = base.T_base_flange[0]
    T_base_camera = T0 @ base.T_flange_camera
    cols, rows, square = BOARD
    _, _, corners_card = chessboard_texture(cols, rows, square)
    board_centre = corners_card.mean(axis=0)
    tilt = Rotation.from_euler("xy", [15, -10], degrees=True).as_matrix()
    T_base_board = T_base_camera @ make_transform(tilt, [0.0, 0.0, 500.0]) @ make_transform(
        np.eye(3), [-board_centre[0], -board_centre[1], 0.0])
    object_points = np.column_stack([corners_card, np.zeros(len(corners_card))])
    points_base = object_points @ T_base_board[:3, :3].T + T_base_board[:3, 3]
    centre = points_base.mean(axis=0)
    poses, kinds = [T0], ["reference"]
    for direction in ([1.0, 0.3, 0.2], [-0.2, 1.0, 0.4], [0.3, -0.4, 1.0]):
        d = np.array(direction) / np.linalg.norm(direction)
        poses.append(make_transform(T0[:3, :3], T0[:3, 3] + T_base_camera[:3, :3] @ d * 40.0))
        kinds.append("translation")
    for _ in range(stations - 4):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        turn = Rotation.from_rotvec(axis * np.radians(rng.uniform(10, 25))).as_matrix()
        about = make_transform(turn, centre - turn @ centre)
        shift = make_transform(np.eye(3), rng.uniform(-30, 30, 3))
        poses.append(shift @ about @ T_base_camera @ np.linalg.inv(base.T_flange_camera))
        kinds.append("general")
    world = World(K=base.K, T_flange_camera=base.T_flange_camera, points_base=points_base,
                  T_base_flange=np.array(poses), names=tuple(f"s{i}" for i in range(len(poses))), kinds=tuple(kinds),
                  image_size=base.image_size)
    return world, np.linalg.inv(T_base_board), object_points


def opencv_pipeline(corners_px: np.ndarray, object_points: np.ndarray, T_base_flange: np.ndarray,
                    image_size) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """``calibrateCamera`` (no distortion) + ``solvePnP`` + ``calibrateHandEye`` (all five methods)."""
    image_points = [c.astype(np.float32).reshape(-1, 1, 2) for c in corners_px]
    board_points = [object_points.astype(np.float32).reshape(-1, 1, 3)] * len(corners_px)
    flags = (cv2.CALIB_FIX_K1 | cv2.CALIB_FIX_K2 | cv2.CALIB_FIX_K3 | cv2.CALIB_ZERO_TANGENT_DIST)
    _, K, _, _, _ = cv2.calibrateCamera(board_points, image_points, tuple(image_size), None, None, flags=flags)
    R_target2cam, t_target2cam = [], []
    for image, board in zip(image_points, board_points):
        _, rvec, tvec = cv2.solvePnP(board, image, K, np.zeros(5))
        R_target2cam.append(cv2.Rodrigues(rvec)[0])
        t_target2cam.append(tvec)
    results = {}
    level = cv2.utils.logging.getLogLevel()
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)
    try:
        for name, method in HAND_EYE_METHODS.items():
            R, t = cv2.calibrateHandEye([T[:3, :3] for T in T_base_flange], [T[:3, 3:4] for T in T_base_flange],
                                        R_target2cam, t_target2cam, method=method)
            # On "not enough informative motions" OpenCV only logs, and returns the identity.
            failed = np.array_equal(R, np.eye(3)) and not np.any(t)
            results[f"opencv-{name}"] = None if failed else make_transform(R, np.ravel(t))
    finally:
        cv2.utils.logging.setLogLevel(level)
    return K, results


def run_vs_opencv_level(stations: int, *, trials: int, methods, rng: np.random.Generator, progress=lambda: None):
    """Every method at one station count; see the module docstring."""
    from selfcal.lab.montecarlo import errors_of
    from selfcal.lab.series import OPENCV_METHODS, VS_OPENCV_NOISE, LevelResult, _sessions

    image_noise, position_noise, rotation_noise = VS_OPENCV_NOISE
    world, _, object_points = board_world(stations)
    points, poses = noisy_batch(world, trials, rng, image_noise_px=image_noise, motion_noise_mm=position_noise,
                                rotation_noise_deg=rotation_noise)
    result = LevelResult()
    result.bound = world_bound(world, image_noise_px=image_noise,
                               robot_noise=(position_noise, np.radians(rotation_noise)))
    selfcal = {"sun2017": lambda s: solve_sun2017(s, orientation_tol_deg=0.1, position_tol_mm=0.5),
               "linear": lambda s: solve_linear(s, orientation_tol_deg=0.1, position_tol_mm=0.5),
               "refined": lambda s: solve_refined(s, skew="free", pixel_noise_px=image_noise,
                                                  robot_noise=(position_noise, rotation_noise),
                                                  orientation_tol_deg=0.1, position_tol_mm=0.5)}
    wanted_opencv = [m for m in OPENCV_METHODS if m in methods or "opencv" in methods]
    for name in [*[m for m in selfcal if m in methods], *wanted_opencv]:
        result.errors[name], result.failures[name] = [], 0
    for b, session in enumerate(_sessions(world, points, poses)):
        for name, solve in selfcal.items():
            if name not in methods:
                continue
            try:
                calibration = solve(session)
            except SelfcalError:
                result.failures[name] += 1
                continue
            result.errors[name].append(errors_of(calibration.K, calibration.T_flange_camera, world))
        if wanted_opencv:
            K, hand_eye = opencv_pipeline(points[b], object_points, poses[b], world.image_size)
            for name in wanted_opencv:
                if hand_eye[name] is None:
                    result.failures[name] += 1
                else:
                    result.errors[name].append(errors_of(K, hand_eye[name], world))
        progress()
    return result
