"""``pose:CONVENTION``: the camera on the flange (``T_flange_camera``, or the body frame with ``mount_frame``;
``T_base_camera`` for a fixed camera, which a controller takes as a base or user frame) in
any of selfcal's pose conventions, as a one-row CSV that a robot controller's tool frame takes
(``kuka_abc``: X, Y, Z, A, B, C; ``ur_rotvec``: the TCP offset; ...), read back by ``read_pose_csv``.
Angles in degrees (radians for ``ur_rotvec``, as UR's controller writes them).
"""

from __future__ import annotations

import numpy as np

from selfcal.exports.common import ExportOptions, hand_eye
from selfcal.geometry import parse_pose_convention
from selfcal.result import Calibration


def pose_degrees(convention: str) -> bool:
    """Whether a convention's angles are written in degrees here (UR's rotation vector is in radians)."""
    return parse_pose_convention(convention).name != "ur_rotvec"


def pose(calibration: Calibration, options: ExportOptions, convention: str) -> str:
    from selfcal.io.pose_files import pose_csv_text  # here: the other exports start without the pose readers

    unit = options.length_unit or calibration.length_unit
    T = hand_eye(calibration, options, unit)
    return pose_csv_text([f"T_{options.parent_frame}_{options.child_frame}_{unit}"], np.array([T]), convention,
                         degrees=pose_degrees(convention), name_column="frame")
