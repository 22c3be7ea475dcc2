"""Eye-to-hand on rendered images: selfcal on marks on the gripper against OpenCV on a board on the gripper.

:func:`compare_with_opencv` renders one eye-to-hand world twice from the same flange poses: with ring marks on
a textured gripper plate (for selfcal: ``extract --setup eye-to-hand`` with the circle detector, then
``refined``), and with a chessboard on the gripper where the marks were (for OpenCV: ``calibrateCamera``, then
``calibrateHandEye`` with the inverted poses, OpenCV's eye-to-hand convention). Both in front of the same
static wall. ``scripts/eye_to_hand_accuracy.py`` repeats it over seeds for docs/accuracy.md.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from selfcal.geometry import rotation_difference_deg
from selfcal.lab.opencv_board import NO_DISTORTION, calibrate_with_board
from selfcal.result import Calibration
from selfcal.sim.fixed_camera import FixedCameraWorld
from selfcal.sim.render import Renderer, background_texture, board_on_points, render_world
from selfcal.solvers import calibrate
from selfcal.vision.extract import extract

#: The board OpenCV is given: inner corners and square (mm), about the size of the marks' spread.
BOARD = (9, 6, 25.0)


@dataclass(frozen=True)
class HandEyeErrors:
    """Errors of one estimate against the truth: focal length (px), camera position (mm) and rotation (deg)."""

    fu_px: float
    translation_mm: float
    rotation_deg: float

    @classmethod
    def of(cls, K: np.ndarray, T_base_camera: np.ndarray, world: FixedCameraWorld) -> HandEyeErrors:
        return cls(float(abs(K[0, 0] - world.K[0, 0])),
                   float(np.linalg.norm(T_base_camera[:3, 3] - world.T_base_camera[:3, 3])),
                   rotation_difference_deg(T_base_camera[:3, :3], world.T_base_camera[:3, :3]))


@dataclass(frozen=True)
class Comparison:
    """selfcal's calibration and errors, and OpenCV's errors by hand-eye method (None where it failed)."""

    selfcal: Calibration
    selfcal_errors: HandEyeErrors
    opencv: dict[str, HandEyeErrors | None]
    opencv_T_base_camera: dict[str, np.ndarray | None]
    board_stations: int


def board_corners(world: FixedCameraWorld, rng: np.random.Generator, *, blur_px: float = 0.7,
                  noise: float = 1.0, supersample: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """Render the board on the gripper at every station and find its corners with OpenCV.

    Returns
    -------
    corners_px : numpy.ndarray, shape (S, C, 2)
        NaN at a station where ``findChessboardCorners`` fails.
    board_points : numpy.ndarray, shape (C, 3)
        The corners on the board (its own frame, millimetres), in OpenCV's order.
    """
    cols, rows, square = BOARD
    card, _ = board_on_points(world, cols, rows, square)
    renderer = Renderer(world.K, world.image_size, distortion=world.distortion, supersample=supersample)
    wall = background_texture(world.image_size[::-1], rng)
    corners = np.full((len(world.names), cols * rows, 2), np.nan)
    for s, T_scene_camera in enumerate(world.T_scene_camera):
        image = renderer.render([card], T_scene_camera, blur_px=blur_px, noise=noise, rng=rng,
                                background=wall)
        found, c = cv2.findChessboardCorners(image, (cols, rows))
        if found:
            criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-4)
            corners[s] = cv2.cornerSubPix(image, c, (5, 5), (-1, -1), criteria).reshape(-1, 2)
    grid = np.mgrid[0:rows, 0:cols].reshape(2, -1).T[:, ::-1] * square
    return corners, np.column_stack([grid, np.zeros(len(grid))])


def compare_with_opencv(world: FixedCameraWorld, folder: Path, *, seed: int, pixel_noise_px: float = 0.2,
                        blur_px: float = 0.7, noise: float = 1.0, supersample: int = 3) -> Comparison:
    """Render both targets, calibrate with both pipelines, and measure both against the truth.

    The board corners are ordered as OpenCV finds them; a board found upside down at some station would
    show as a large OpenCV error (the board is asymmetric, 9 x 6, so it is not).
    """
    rng = np.random.default_rng(seed)
    paths = render_world(world, folder, feature="rings", blur_px=blur_px, noise=noise, rng=rng,
                         supersample=supersample)
    poses = world.T_base_flange
    extraction = extract(paths, poses, length_unit="mm", detector="circles", session_dir=folder,
                         pixel_noise_px=pixel_noise_px, setup="eye-to-hand")
    calibration = calibrate(extraction.session, pixel_noise_px=pixel_noise_px)
    corners, board_points = board_corners(world, rng, blur_px=blur_px, noise=noise, supersample=supersample)
    board = calibrate_with_board(corners, board_points, poses, world.image_size, flags=NO_DISTORTION,
                                 eye_to_hand=True)
    opencv = {name: None if T is None else HandEyeErrors.of(board.K, T, world)
              for name, T in board.T_flange_camera.items()}
    return Comparison(calibration, HandEyeErrors.of(calibration.K, calibration.T_base_camera, world), opencv,
                      dict(board.T_flange_camera), len(board.stations))
