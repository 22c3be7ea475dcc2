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

from concurrent.futures import Executor

import numpy as np
from scipy.spatial.transform import Rotation

from selfcal.geometry import make_transform
from selfcal.lab.montecarlo import LevelResult, TrialResults, errors_of, map_trials, run_trials, world_bound
from selfcal.lab.opencv_board import HAND_EYE_METHODS, NO_DISTORTION, BoardCalibration, calibrate_with_board
from selfcal.motions import Tolerances
from selfcal.noise import RobotNoise
from selfcal.sim.paper import paper_world
from selfcal.sim.render import chessboard_texture
from selfcal.sim.world import World, general_motion, noisy_observations

BOARD = (9, 6, 30.0)
OPENCV_METHODS = tuple(f"opencv-{name}" for name in HAND_EYE_METHODS)
#: Noise of the vs-opencv experiment: image (px), robot position (mm) and orientation (deg).
VS_OPENCV_NOISE = (0.2, 0.05, 0.01)
#: Tolerances wide enough that the noisy records keep their planned roles.
VS_OPENCV_TOLERANCES = Tolerances(orientation_deg=0.1, position_mm=0.5)


def board_world(stations: int, *, seed: int = 5) -> tuple[World, np.ndarray]:
    """The paper's camera before a chessboard, with ``stations`` stations; returns the world and the
    corners in board coordinates ``(54, 3)``."""
    rng = np.random.default_rng(seed + stations)
    base = paper_world()
    T_base_flange_ref = base.T_base_flange[0]
    T_base_camera = T_base_flange_ref @ base.T_flange_camera
    cols, rows, square = BOARD
    _, _, corners_card = chessboard_texture(cols, rows, square)
    board_centre = corners_card.mean(axis=0)
    tilt = Rotation.from_euler("xy", [15, -10], degrees=True).as_matrix()
    T_base_board = T_base_camera @ make_transform(tilt, [0.0, 0.0, 500.0]) @ make_transform(
        np.eye(3), [-board_centre[0], -board_centre[1], 0.0])
    object_points = np.column_stack([corners_card, np.zeros(len(corners_card))])
    points_base = object_points @ T_base_board[:3, :3].T + T_base_board[:3, 3]
    centre = points_base.mean(axis=0)
    poses, kinds = [T_base_flange_ref], ["reference"]
    for direction in ([1.0, 0.3, 0.2], [-0.2, 1.0, 0.4], [0.3, -0.4, 1.0]):
        d = np.array(direction) / np.linalg.norm(direction)
        shift = T_base_camera[:3, :3] @ d * 40.0
        poses.append(make_transform(T_base_flange_ref[:3, :3], T_base_flange_ref[:3, 3] + shift))
        kinds.append("translation")
    for _ in range(stations - 4):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        turn = Rotation.from_rotvec(axis * np.radians(rng.uniform(10, 25))).as_matrix()
        poses.append(general_motion(T_base_camera, base.T_flange_camera, turn, centre, rng.uniform(-30, 30, 3)))
        kinds.append("general")
    world = World(K=base.K, T_flange_camera=base.T_flange_camera, points_base=points_base,
                  T_base_flange=np.array(poses), names=tuple(f"s{i}" for i in range(len(poses))), kinds=tuple(kinds),
                  image_size=base.image_size)
    return world, object_points


def run_vs_opencv_level(stations: int, *, trials: int, methods, rng: np.random.Generator, progress=lambda: None,
                        pool: Executor | None = None):
    """Every method at one station count; see the module docstring."""
    image_noise, position_noise, rotation_noise = VS_OPENCV_NOISE
    world, object_points = board_world(stations)
    points, poses = noisy_observations(world, trials, rng, image_noise_px=image_noise,
                                       motion_noise_mm=position_noise, rotation_noise_deg=rotation_noise)
    robot = RobotNoise(position_noise, rotation_noise)
    result = LevelResult(bound=world_bound(world, image_noise_px=image_noise, robot_noise=robot))
    selfcal = {"sun2017": {}, "linear": {}, "refined": {"skew": True, "pixel_noise_px": image_noise, "robot_noise": robot}}
    chosen = {name: {"tolerances": VS_OPENCV_TOLERANCES, **options} for name, options in selfcal.items()
              if name in methods}
    result.methods.update(run_trials([world], points, poses, methods=chosen, pool=pool))
    wanted_opencv = [m for m in OPENCV_METHODS if m in methods or "opencv" in methods]
    for name in wanted_opencv:
        result.methods[name] = TrialResults()
    tasks = [(points[b], object_points, poses[b], world.image_size) for b in range(trials if wanted_opencv else 0)]
    boards = map_trials(pool, _board_trial, tasks)
    for board in boards:
        for name in wanted_opencv:
            T_flange_camera = board.T_flange_camera[name.removeprefix("opencv-")]
            if T_flange_camera is None:
                result.methods[name].failures += 1
            else:
                result.methods[name].errors.append(errors_of(board.K, T_flange_camera, world))
        progress()
    return result


def _board_trial(task: tuple) -> BoardCalibration:
    """OpenCV's board pipeline on one trial of :func:`run_vs_opencv_level` (a task for the trial pool)."""
    points, object_points, poses, image_size = task
    return calibrate_with_board(points, object_points, poses, image_size, flags=NO_DISTORTION, board_poses_by_pnp=True)
