"""Exports of a calibration into the files other tools read: OpenCV, ROS (camera_info, tf, URDF, easy_handeye,
MoveIt), kalibr, mrcal and robot controllers' pose conventions.

>>> from selfcal.exports import FORMATS
>>> sorted(FORMATS)[:4]
['easy-handeye', 'easy-handeye2', 'kalibr', 'moveit']

Every format is a function ``(calibration, options) -> str``; :func:`export` checks the calibration once
(a ``failed`` verdict is refused unless forced) and calls it. Frames and units: :mod:`selfcal.exports.common`
and docs/conventions.md.
"""

from __future__ import annotations

from collections.abc import Callable

from selfcal.errors import InputError
from selfcal.exports.camera_models import kalibr, mrcal
from selfcal.exports.common import ExportOptions, require_usable
from selfcal.exports.opencv import opencv_yaml
from selfcal.exports.robot import pose
from selfcal.exports.ros import camera_info, easy_handeye, easy_handeye2, moveit, moveit1, tf, urdf
from selfcal.geometry import parse_pose_convention
from selfcal.result import Calibration

#: Every export format by name (``pose:CONVENTION`` apart), with what it is for.
FORMATS: dict[str, tuple[Callable[[Calibration, ExportOptions], str], str]] = {
    "opencv-yaml": (opencv_yaml, "OpenCV FileStorage YAML: camera_matrix, distortion_coefficients, R/t_cam2gripper "
                                 "(R/t_cam2base for eye-to-hand)"),
    "ros-camera-info": (camera_info, "ROS camera_info YAML (camera_calibration_parsers), plumb_bob"),
    "ros-tf": (tf, "the hand-eye as a ROS TransformStamped, with ROS 1 and ROS 2 static_transform_publisher lines"),
    "urdf": (urdf, "a fixed URDF joint (xyz, rpy)"),
    "easy-handeye": (easy_handeye, "easy_handeye's calibration YAML (ROS 1)"),
    "easy-handeye2": (easy_handeye2, "easy_handeye2's .calib file (ROS 2)"),
    "moveit": (moveit, "MoveIt 2 calibration's camera_pose.launch.py"),
    "moveit1": (moveit1, "MoveIt 1 calibration's launch file"),
    "kalibr": (kalibr, "a kalibr camchain YAML (pinhole, radtan)"),
    "mrcal": (mrcal, "an mrcal .cameramodel (LENSMODEL_OPENCV4)"),
}

#: Formats whose lengths are fixed by the format (metres); the others take ``length_unit``.
METRIC_FORMATS = frozenset(FORMATS) - {"opencv-yaml"}
#: Formats whose camera frame is the optical frame by definition (OpenCV's, mrcal's): no ``mount_frame``.
OPTICAL_FORMATS = frozenset({"opencv-yaml", "ros-camera-info", "kalibr", "mrcal"})


def format_names() -> list[str]:
    return [*FORMATS, "pose:CONVENTION"]


def export(calibration: Calibration, format_name: str, options: ExportOptions | None = None) -> str:
    """The text of ``calibration`` in ``format_name`` (one of :data:`FORMATS` or ``pose:CONVENTION``).

    Raises
    ------
    InputError
        An unknown format or pose convention, a ``failed`` calibration (unless ``options.force``), or a
        calibration the format cannot hold (a skew in a format without one, a result without image size).
    """
    options = (options or ExportOptions()).for_calibration(calibration)
    writer = writer_for(format_name, options)
    require_usable(calibration, options)
    return writer(calibration, options)


def writer_for(format_name: str, options: ExportOptions) -> Callable[[Calibration, ExportOptions], str]:
    """The writer of a format, after checking the name and that the options fit it."""
    kind, _, convention = format_name.partition(":")
    if kind == "pose":
        parse_pose_convention(convention)
        return lambda c, o: pose(c, o, convention)
    if format_name not in FORMATS:
        raise InputError(f"unknown export format {format_name!r}; use one of {', '.join(format_names())}")
    if options.length_unit is not None and format_name in METRIC_FORMATS:
        raise InputError(f"--units: {format_name} files are in metres by definition; drop the option")
    if options.mount_frame and format_name in OPTICAL_FORMATS:
        raise InputError(f"--mount-frame: {format_name}'s camera frame is the optical frame (z forward, x right, "
                         "y down); the option applies to ros-tf, urdf, easy-handeye, moveit and pose:")
    return FORMATS[format_name][0]


__all__ = ["FORMATS", "ExportOptions", "export", "format_names", "writer_for"]
