"""The ROS formats: ``ros-camera-info`` (camera_calibration_parsers' YAML), ``ros-tf`` (a TransformStamped
with the static_transform_publisher command lines of ROS 1 and ROS 2), ``urdf`` (a fixed joint),
``easy-handeye`` / ``easy-handeye2`` (their calibration files) and ``moveit`` / ``moveit1`` (the launch files
MoveIt's hand-eye calibration writes). Lengths in metres, quaternions ``x, y, z, w``.
"""

from __future__ import annotations

import json
import shlex
from html import escape

import numpy as np

from selfcal.errors import one_line
from selfcal.exports.common import (ExportOptions, comment_block, describe, hand_eye, number, numbers, quaternion_xyzw,
                                    require_image_size, rpy, yaml_name)
from selfcal.result import Calibration
from selfcal.session import Setup


def _pose(calibration: Calibration, options: ExportOptions) -> tuple[list[float], list[float]]:
    """Translation (metres) and quaternion ``x, y, z, w`` of the exported hand-eye transform."""
    T = hand_eye(calibration, options)
    return T[:3, 3].tolist(), quaternion_xyzw(T)


def _ros1_arguments(t: list[float], q: list[float], options: ExportOptions) -> list[str]:
    """tf2_ros' ROS 1 static_transform_publisher arguments: x y z qx qy qz qw parent child."""
    return [*map(number, [*t, *q]), options.parent_frame, options.child_frame]


def _ros2_arguments(t: list[float], q: list[float], options: ExportOptions) -> list[str]:
    """tf2_ros' ROS 2 static_transform_publisher arguments (--x ... --qw, --frame-id, --child-frame-id)."""
    values = dict(zip(("--x", "--y", "--z", "--qx", "--qy", "--qz", "--qw"), map(number, [*t, *q])))
    return ["--frame-id", options.parent_frame, "--child-frame-id", options.child_frame,
            *(item for pair in values.items() for item in pair)]


def _transform_yaml(t: list[float], q: list[float]) -> str:
    """A geometry_msgs/Transform as YAML, at the top level: translation x y z, rotation x y z w."""
    return ("transform:\n  translation:\n" + "".join(f"    {a}: {number(v)}\n" for a, v in zip("xyz", t))
            + "  rotation:\n" + "".join(f"    {a}: {number(v)}\n" for a, v in zip("xyzw", q)))


def _xml_text(text: str) -> str:
    """``&``, ``<`` and ``>`` escaped, as XML text needs (html's, not xml.sax's: that one imports urllib and ssl)."""
    return escape(text, quote=False)


def _xml_comments(lines: list[str]) -> str:
    """Lines as XML comments: one line each, no ``--`` inside (XML forbids it there), ``&`` and ``<`` as entities
    (a comment holds no markup; this keeps a consumer that mishandles comments safe too)."""
    return "".join(f"<!-- {_xml_text(one_line(line)).replace('--', '- -')} -->\n" for line in lines)


def camera_info(calibration: Calibration, options: ExportOptions) -> str:
    width, height = require_image_size(calibration, "ros-camera-info")
    opencv = calibration.to_opencv()
    P = np.hstack([opencv.camera_matrix, np.zeros((3, 1))])

    def matrix(name: str, values: np.ndarray) -> str:
        return f"{name}:\n  rows: {values.shape[0]}\n  cols: {values.shape[1]}\n  data: {numbers(values.ravel())}\n"

    lines = [line for line in describe(calibration, options)
             if not line.startswith(("hand-eye", "standard errors: hand-eye"))]
    return (comment_block(lines + ["projection_matrix is [camera_matrix | 0]: the camera_info of an unrectified "
                                   "monocular camera"])
            + f"image_width: {width}\nimage_height: {height}\ncamera_name: {yaml_name(options.camera_name)}\n"
            + matrix("camera_matrix", opencv.camera_matrix) + "distortion_model: plumb_bob\n"
            + matrix("distortion_coefficients", opencv.dist_coeffs.reshape(1, 5))
            + matrix("rectification_matrix", np.eye(3)) + matrix("projection_matrix", P))


def tf(calibration: Calibration, options: ExportOptions) -> str:
    t, q = _pose(calibration, options)
    ros2 = shlex.join(["ros2", "run", "tf2_ros", "static_transform_publisher", *_ros2_arguments(t, q, options)])
    ros1 = shlex.join(["rosrun", "tf2_ros", "static_transform_publisher", *_ros1_arguments(t, q, options)])
    return (comment_block(describe(calibration, options) + ["publish it with", f"  ROS 2: {ros2}", f"  ROS 1: {ros1}"])
            + f"header:\n  frame_id: {yaml_name(options.parent_frame)}\nchild_frame_id: {yaml_name(options.child_frame)}\n"
            + _transform_yaml(t, q))


def urdf(calibration: Calibration, options: ExportOptions) -> str:
    T = hand_eye(calibration, options)
    parent, child = options.parent_frame, options.child_frame
    notes = describe(calibration, options) + ["rpy: roll, pitch, yaw in radians about the fixed x, y, z axes; "
                                              f"add <link name=\"{child}\"/> if the robot description has none"]
    return (_xml_comments(notes) + f'<joint name="{parent}_to_{child}" type="fixed">\n  <parent link="{parent}"/>\n'
            + f'  <child link="{child}"/>\n'
            + f'  <origin xyz="{" ".join(map(number, T[:3, 3]))}" rpy="{" ".join(map(number, rpy(T)))}"/>\n</joint>\n')


def _fixed(calibration: Calibration) -> bool:
    return calibration.setup == Setup.EYE_TO_HAND


def _easy_handeye_frames(calibration: Calibration, options: ExportOptions) -> dict:
    """easy_handeye's frames: its transform is robot_effector_frame -> tracking_base_frame on the hand,
    robot_base_frame -> tracking_base_frame on the base (eye_on_base)."""
    base, effector = (options.parent_frame, "tool0") if _fixed(calibration) else ("base_link", options.parent_frame)
    return {"robot_base_frame": base, "robot_effector_frame": effector,
            "tracking_base_frame": options.child_frame, "tracking_marker_frame": "",
            "move_group_namespace": "/", "move_group": "manipulator"}


def easy_handeye(calibration: Calibration, options: ExportOptions) -> str:
    """easy_handeye (ROS 1): ``~/.ros/easy_handeye/<namespace>.yaml``, its HandeyeCalibration.to_dict layout."""
    t, q = _pose(calibration, options)
    frames = _easy_handeye_frames(calibration, options)
    where = "base" if _fixed(calibration) else "hand"
    return (comment_block(describe(calibration, options))
            + f"parameters:\n  namespace: /selfcal_eye_on_{where}/\n  eye_on_hand: {str(not _fixed(calibration)).lower()}\n"
            + "".join(f"  {k}: '{v}'\n" for k, v in frames.items())
            + "transformation:\n" + "".join(f"  {k}: {number(v)}\n" for k, v in zip(("x", "y", "z"), t))
            + "".join(f"  {k}: {number(v)}\n" for k, v in zip(("qx", "qy", "qz", "qw"), q)))


def easy_handeye2(calibration: Calibration, options: ExportOptions) -> str:
    """easy_handeye2 (ROS 2): ``~/.ros2/easy_handeye2/calibrations/<name>.calib``."""
    t, q = _pose(calibration, options)
    frames = _easy_handeye_frames(calibration, options)
    kind = "eye_on_base" if _fixed(calibration) else "eye_in_hand"
    return (comment_block(describe(calibration, options))
            + f"parameters:\n  name: selfcal\n  calibration_type: {kind}\n"
            + "".join(f"  {k}: '{frames[k]}'\n" for k in ("robot_base_frame", "robot_effector_frame",
                                                          "tracking_base_frame", "tracking_marker_frame"))
            + "  freehand_robot_movement: true\n  move_group_namespace: /\n  move_group: manipulator\n"
            + _transform_yaml(t, q))


def moveit(calibration: Calibration, options: ExportOptions) -> str:
    """MoveIt 2 calibration's ``camera_pose.launch.py``: a static_transform_publisher node."""
    arguments = _ros2_arguments(*_pose(calibration, options), options)
    listed = "".join(f"                {json.dumps(a)},\n" for a in arguments)  # Python string literals
    return (f'""" Static transform publisher of a selfcal hand-eye calibration """\n'
            f'""" {"EYE-TO-HAND" if _fixed(calibration) else "EYE-IN-HAND"}: {options.parent_frame} -> '
            f'{options.child_frame} """\n'
            + comment_block(describe(calibration, options))
            + "from launch import LaunchDescription\nfrom launch_ros.actions import Node\n\n\n"
            + "def generate_launch_description() -> LaunchDescription:\n    nodes = [\n        Node(\n"
            + '            package="tf2_ros",\n            executable="static_transform_publisher",\n'
            + '            output="log",\n            arguments=[\n' + listed + "            ],\n        ),\n"
            + "    ]\n    return LaunchDescription(nodes)\n")


def moveit1(calibration: Calibration, options: ExportOptions) -> str:
    """MoveIt 1 calibration's launch file: a tf2_ros static_transform_publisher node."""
    T = hand_eye(calibration, options)
    t, q = T[:3, 3].tolist(), quaternion_xyzw(T)
    notes = describe(calibration, options) + [
        "The rpy below uses the extrinsic XYZ convention (as in a URDF), radians",
        f'xyz="{" ".join(map(number, t))}" rpy="{" ".join(map(number, rpy(T)))}"']
    node = options.child_frame.replace("/", "_") + "_broadcaster"  # a node name holds no /
    arguments = _xml_text(" ".join(_ros1_arguments(t, q, options))).replace('"', "&quot;")
    return ("<launch>\n" + _xml_comments(notes)
            + f'<node pkg="tf2_ros" type="static_transform_publisher" name="{node}"\n'
            + f'      args="{arguments}" />\n</launch>\n')
