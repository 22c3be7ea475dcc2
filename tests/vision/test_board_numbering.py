"""A chessboard's numbering fixed by the robot's rotations, whatever the roll, eye-in-hand and eye-to-hand, on
projected corners (the rendered path is in test_extract.py)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

pytest.importorskip("cv2", reason="OpenCV is not installed (pip install opencv-python-headless)")
pytestmark = pytest.mark.needs_cv2

from selfcal.geometry import invert_transform, make_transform
from selfcal.session import Setup
from selfcal.vision.board_numbering import board_turns, check_pairing, number_by_rotations
from selfcal.vision.boards import BoardSpec, chessboard_orders
from selfcal.vision.tracking import TrackingInput

K = np.array([[800.0, 0, 500], [0, 800, 400], [0, 0, 1]])
SIZE = (1000, 800)
T_FLANGE_CAMERA = make_transform(Rotation.from_euler("xyz", [10, -20, 95], degrees=True).as_matrix(), [40, -15, 90])
T_FLANGE_BOARD = make_transform(Rotation.from_euler("xyz", [-5, 170, 30], degrees=True).as_matrix(), [20, 60, 110])
T_BASE_FIXED = make_transform(Rotation.from_euler("xyz", [175, 5, -40], degrees=True).as_matrix(), [700, -200, 1300])


def rolled_views(setup: Setup, board: BoardSpec, rolls_deg, seed: int = 0):
    """Flange poses ``(S, 4, 4)`` at which the camera sees ``board`` rolled by ``rolls_deg`` about its optical
    axis (the first 0) and tilted by up to 20 degrees, no two with the same flange rotation, and the true corner
    pixels ``(S, C, 2)`` with 0.1 px of noise."""
    rng = np.random.default_rng(seed)
    grid = board.object_points()
    centre = grid.mean(axis=0)
    poses, pixels = [], []
    for roll in rolls_deg:
        tilt = Rotation.from_euler("xy", rng.uniform(-20, 20, 2), degrees=True)
        R = (Rotation.from_euler("z", roll, degrees=True) * tilt).as_matrix()
        T_camera_board = make_transform(R, [0.0, 0.0, 500.0] + rng.uniform(-30, 30, 3) - R @ centre)
        if setup == Setup.EYE_IN_HAND:  # the board stands in the base frame, at the identity
            poses.append(invert_transform(T_camera_board) @ invert_transform(T_FLANGE_CAMERA))
        else:  # the board rides on the flange, the camera stands at T_BASE_FIXED
            poses.append(T_BASE_FIXED @ T_camera_board @ invert_transform(T_FLANGE_BOARD))
        seen = grid @ T_camera_board[:3, :3].T + T_camera_board[:3, 3]
        uv = seen @ K.T
        pixels.append(uv[:, :2] / uv[:, 2:] + rng.normal(0, 0.1, (len(grid), 2)))
    return np.array(poses), np.array(pixels)


def inputs_of(T_base_flange: np.ndarray, setup: Setup) -> TrackingInput:
    gray = np.zeros(SIZE[::-1], np.uint8)
    names = tuple(f"s{i}" for i in range(len(T_base_flange)))
    return TrackingInput((gray,) * len(names), T_base_flange, 0, names, tuple(Path(f"{n}.png") for n in names),
                         "mm", 0.2, setup)


@pytest.mark.parametrize("setup, board, rolls", [
    (Setup.EYE_IN_HAND, BoardSpec("chessboard", 9, 11, 20.0), [0, 20, 150, -160, 100, -95, 175]),
    (Setup.EYE_TO_HAND, BoardSpec("chessboard", 9, 11, 20.0), [0, -30, 170, 120, -140, 60]),
    (Setup.EYE_IN_HAND, BoardSpec("chessboard", 6, 6, 25.0), [0, 90, 180, -90, 45, -135]),
])
def test_every_view_is_numbered_like_the_reference_whatever_the_roll(setup, board, rolls):
    poses, truth = rolled_views(setup, board, rolls)
    orders = chessboard_orders(board.cols, board.rows)
    rng = np.random.default_rng(1)
    detected = np.array([view[orders[rng.integers(len(orders))]] if s else view for s, view in enumerate(truth)])
    assert not np.array_equal(detected, truth)
    inputs = inputs_of(poses, setup)
    numbered, checked = number_by_rotations(detected, board_turns(detected, inputs, board), 0, board)
    assert checked
    np.testing.assert_array_equal(numbered, truth)


def test_poses_that_do_not_fit_the_views_change_nothing():
    board = BoardSpec("chessboard", 9, 11, 20.0)
    _, truth = rolled_views(Setup.EYE_IN_HAND, board, [0, 20, 150, -160, 100])
    poses = make_transform(Rotation.random(5, random_state=2).as_matrix(), np.zeros((5, 3)))
    detected = truth.copy()
    detected[2] = truth[2][::-1]
    inputs = inputs_of(poses, Setup.EYE_IN_HAND)
    numbered, checked = number_by_rotations(detected, board_turns(detected, inputs, board), 0, board)
    assert not checked
    np.testing.assert_array_equal(numbered, detected)


@pytest.mark.parametrize("setup", [Setup.EYE_IN_HAND, Setup.EYE_TO_HAND])
def test_images_paired_with_the_wrong_poses_are_named(setup):
    board = BoardSpec("chessboard", 9, 11, 20.0)
    poses, truth = rolled_views(setup, board, [0, 20, 150, -160, 100, -95, 175, 60])
    inputs = inputs_of(poses, setup)
    assert check_pairing(truth, inputs, board) == []
    swapped = poses.copy()
    swapped[[2, 5]] = poses[[5, 2]]
    [note] = check_pairing(truth, inputs_of(swapped, setup), board)
    assert note.startswith("2 of 8 images turn otherwise than their poses: s2.png") and "s5.png" in note, note
    assert "pair with the right poses" in note
