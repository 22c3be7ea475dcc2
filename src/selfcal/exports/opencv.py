"""``opencv-yaml``: OpenCV's FileStorage YAML, as ``cv2.FileStorage(path, cv2.FILE_STORAGE_READ)`` reads it.

Names: ``camera_matrix``, ``distortion_coefficients`` (1 x 5: k1 k2 p1 p2 k3), ``image_width``,
``image_height`` (OpenCV's calibration sample), and the hand-eye as ``cv2.calibrateHandEye`` returns it:
``R_cam2gripper`` (3 x 3) and ``t_cam2gripper`` (3 x 1), the camera frame to the gripper (flange) frame, in
``length_unit`` (a string field). For an eye-to-hand calibration ``R_cam2base`` and ``t_cam2base``: what
``cv2.calibrateHandEye`` returns when given the inverted gripper poses (OpenCV's documentation of eye-to-hand).
"""

from __future__ import annotations

import numpy as np

from selfcal.exports.common import ExportOptions, comment_block, describe, hand_eye, numbers, require_image_size
from selfcal.result import Calibration
from selfcal.session import Setup


def _matrix(name: str, matrix: np.ndarray) -> str:
    rows, cols = matrix.shape
    return (f"{name}: !!opencv-matrix\n   rows: {rows}\n   cols: {cols}\n   dt: d\n"
            f"   data: {numbers(matrix.ravel())}\n")


def opencv_yaml(calibration: Calibration, options: ExportOptions) -> str:
    width, height = require_image_size(calibration, "opencv-yaml")
    unit = options.length_unit or calibration.length_unit
    T = hand_eye(calibration, options, unit)
    opencv = calibration.to_opencv()
    target = "base" if calibration.setup == Setup.EYE_TO_HAND else "gripper"
    return ("%YAML:1.0\n---\n" + comment_block(describe(calibration, options, unit))
            + f"image_width: {width}\nimage_height: {height}\n"
            + _matrix("camera_matrix", opencv.camera_matrix)
            + _matrix("distortion_coefficients", opencv.dist_coeffs.reshape(1, 5))
            + _matrix(f"R_cam2{target}", T[:3, :3]) + _matrix(f"t_cam2{target}", T[:3, 3:])
            + f'length_unit: "{unit}"\n')
