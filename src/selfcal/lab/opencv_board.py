"""OpenCV's board-based pipeline: ``calibrateCamera``, then ``calibrateHandEye`` on the board poses.

This is what selfcal's users run today, and the reference that real-data tests compare against. Its
result is converted to selfcal's names at this edge: OpenCV's ``R_gripper2base, t_gripper2base`` is our
``T_base_flange``, ``R_target2cam, t_target2cam`` is ``T_camera_board``, and the returned
``R_cam2gripper, t_cam2gripper`` is ``T_flange_camera``. Eye-to-hand (the board on the gripper, the camera
fixed), as OpenCV documents it: the inverted poses ``R_base2gripper, t_base2gripper`` go in the place of
``R_gripper2base, t_gripper2base`` and the result is ``R_cam2base, t_cam2base`` = ``T_base_camera``.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from selfcal.errors import DegenerateError
from selfcal.geometry import invert_transform, make_transform

HAND_EYE_METHODS = {
    "tsai": cv2.CALIB_HAND_EYE_TSAI,
    "park": cv2.CALIB_HAND_EYE_PARK,
    "horaud": cv2.CALIB_HAND_EYE_HORAUD,
    "andreff": cv2.CALIB_HAND_EYE_ANDREFF,
    "daniilidis": cv2.CALIB_HAND_EYE_DANIILIDIS,
}

#: ``calibrateCamera`` flags for a lens without distortion (every coefficient fixed at zero).
NO_DISTORTION = cv2.CALIB_FIX_K1 | cv2.CALIB_FIX_K2 | cv2.CALIB_FIX_K3 | cv2.CALIB_ZERO_TANGENT_DIST


@dataclass(frozen=True)
class BoardCalibration:
    """Result of the board pipeline.

    Attributes
    ----------
    K : numpy.ndarray, shape (3, 3)
    distortion : numpy.ndarray
        OpenCV's distortion coefficients ``[k1, k2, p1, p2, k3]``.
    rms_px : float
        ``calibrateCamera``'s RMS reprojection error.
    T_camera_board : numpy.ndarray, shape (S, 4, 4)
        Board pose at each used station.
    T_flange_camera : dict of str to numpy.ndarray or None
        Hand-eye result of each OpenCV method (None where it failed); ``T_base_camera`` with ``eye_to_hand``.
    stations : list of int
        Indices of the stations used (those where the board was found).
    """

    K: np.ndarray
    distortion: np.ndarray
    rms_px: float
    T_camera_board: np.ndarray
    T_flange_camera: dict[str, np.ndarray]
    stations: list[int]


def calibrate_with_board(corners_px: np.ndarray, object_points: np.ndarray, T_base_flange: np.ndarray,
                         image_size: tuple[int, int], *, min_corners: int = 6, flags: int = 0,
                         board_poses_by_pnp: bool = False, eye_to_hand: bool = False) -> BoardCalibration:
    """Run OpenCV's board pipeline: ``calibrateCamera``, then ``calibrateHandEye`` with each of its methods.

    Parameters
    ----------
    corners_px : numpy.ndarray, shape (S, C, 2)
        Board corners by id at each station, NaN where not found.
    object_points : numpy.ndarray, shape (C, 3)
        Corner positions on the board.
    T_base_flange : numpy.ndarray, shape (S, 4, 4)
    image_size : tuple of int
        ``(width, height)``.
    min_corners : int
        Stations with fewer corners are left out.
    flags : int
        ``calibrateCamera`` flags (e.g. :data:`NO_DISTORTION`).
    board_poses_by_pnp : bool
        Take the board poses from ``solvePnP`` with the calibrated camera (as a user with a calibrated
        camera does) instead of ``calibrateCamera``'s own extrinsics.
    eye_to_hand : bool
        The camera is fixed and the board is on the gripper: ``calibrateHandEye`` gets the inverted poses and
        returns ``T_base_camera``.

    Returns
    -------
    BoardCalibration
        A hand-eye method that returns the identity (OpenCV's Tsai does when it finds too few informative
        motions, and only logs it) gives None.
    """
    stations = [s for s in range(len(corners_px)) if np.all(np.isfinite(corners_px[s]), axis=1).sum() >= min_corners]
    if len(stations) < 3:
        raise DegenerateError(f"the board is found at {len(stations)} stations; OpenCV's pipeline needs three")
    image_points, board_points = [], []
    for s in stations:
        seen = np.all(np.isfinite(corners_px[s]), axis=1)
        image_points.append(corners_px[s, seen].astype(np.float32).reshape(-1, 1, 2))
        board_points.append(object_points[seen].astype(np.float32).reshape(-1, 1, 3))
    rms, K, distortion, rvecs, tvecs = cv2.calibrateCamera(board_points, image_points, tuple(image_size), None,
                                                           None, flags=flags)
    if board_poses_by_pnp:
        rvecs, tvecs = zip(*(cv2.solvePnP(board, image, K, distortion)[1:]
                             for board, image in zip(board_points, image_points)))
    T_camera_board = np.array([make_transform(cv2.Rodrigues(r)[0], np.ravel(t)) for r, t in zip(rvecs, tvecs)])
    # OpenCV's names at this edge: gripper2base is T_base_flange, target2cam is T_camera_board; eye-to-hand
    # passes base2gripper = T_flange_base in their place.
    poses = invert_transform(T_base_flange[stations]) if eye_to_hand else T_base_flange[stations]
    R_gripper2base = [T[:3, :3] for T in poses]
    t_gripper2base = [T[:3, 3].reshape(3, 1) for T in poses]
    R_target2cam = [T[:3, :3] for T in T_camera_board]
    t_target2cam = [T[:3, 3].reshape(3, 1) for T in T_camera_board]
    results = {}
    logging = getattr(cv2.utils, "logging", None)  # absent in OpenCV 4.10, for one
    level = logging.getLogLevel() if logging else None
    if logging:
        logging.setLogLevel(logging.LOG_LEVEL_SILENT)
    try:
        for name, method in HAND_EYE_METHODS.items():
            R, t = cv2.calibrateHandEye(R_gripper2base, t_gripper2base, R_target2cam, t_target2cam, method=method)
            failed = np.array_equal(R, np.eye(3)) and not np.any(t)
            results[name] = None if failed else make_transform(R, np.ravel(t))
    finally:
        if logging:
            logging.setLogLevel(level)
    return BoardCalibration(K=K, distortion=distortion.ravel(), rms_px=float(rms), T_camera_board=T_camera_board,
                            T_flange_camera=results, stations=stations)
