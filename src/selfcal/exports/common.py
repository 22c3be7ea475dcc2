"""What every export needs: the frames and units of the hand-eye transform, and the header comment.

The exported transform is ``T_<parent>_<child>``: ``parent`` is the flange frame (``tool0`` in ROS-Industrial,
REP 199) of an eye-in-hand calibration, the robot's base frame (``base_link``) of an eye-to-hand one, ``child``
the camera's optical frame (z forward, x right, y down: the frame selfcal estimates), or,
with ``mount_frame``, the camera's body frame of REP 103 (x forward, y left, z up), which many camera drivers
put at the top of their own tf tree.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, replace

import numpy as np

from selfcal._version import __version__
from selfcal.errors import InputError, one_line
from selfcal.geometry import quaternion_xyzw as geometry_quaternion
from selfcal.result import Calibration, Verdict
from selfcal.session import Setup
from selfcal.units import LENGTH_UNITS_IN_MM

#: ``T_optical_body``: the REP 103 body frame (x forward, y left, z up) seen from the optical frame (z forward,
#: x right, y down); ROS drivers publish ``camera_link -> camera_optical_frame`` as its inverse.
T_OPTICAL_BODY = np.array([[0.0, -1.0, 0.0, 0.0], [0.0, 0.0, -1.0, 0.0], [1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]])

#: Largest shift in pixels that dropping the skew may cause at the image's edge in a format without skew.
SKEW_DROP_PX = 0.01

#: ROS's rule for a name (wiki.ros.org/Names), which tf2 frame ids and camera names follow: tokens of letters,
#: digits and underscores, each starting with a letter, separated by ``/``. Nothing else reaches a file.
ROS_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]*(?:/[A-Za-z][A-Za-z0-9_]*)*")


#: The plain words YAML 1.1 (PyYAML, ROS 1) or yaml-cpp (ROS 2) read as a boolean or null, not as text.
YAML_NON_TEXT = re.compile(r"y|Y|yes|Yes|YES|n|N|no|No|NO|true|True|TRUE|false|False|FALSE|on|On|ON|off|Off|OFF"
                           r"|null|Null|NULL")


def yaml_name(name: str) -> str:
    """A ROS name (:func:`check_ros_name`) as a YAML scalar that every reader takes as text: quoted when it is a
    word YAML reads otherwise (``No``, ``null``); a ROS name holds no quote, so single quotes need no escape."""
    return f"'{name}'" if YAML_NON_TEXT.fullmatch(name) else name


def check_ros_name(value: str, field: str) -> str:
    """``value`` if it is a ROS name (:data:`ROS_NAME`), else an InputError naming ``field`` and the rule."""
    if not isinstance(value, str) or not ROS_NAME.fullmatch(value):
        raise InputError(f"{field}: {value!r} is not a ROS name: letters, digits and _, each part starting with a "
                         "letter, parts separated by / (for example tool0, camera_color_optical_frame)")
    return value


@dataclass(frozen=True)
class ExportOptions:
    """How an export names and expresses the hand-eye transform.

    Attributes
    ----------
    parent, child : str or None
        Frame names (default ``tool0``, ``base_link`` for an eye-to-hand calibration (:meth:`for_calibration`),
        and ``camera_optical_frame``, or ``camera_link`` with ``mount_frame``).
    mount_frame : bool
        Export the mount-to-body transform (REP 103) instead of mount-to-optical.
    camera_name : str
        The camera's name where a format has one (camera_info, kalibr's topic).
    length_unit : str or None
        For the formats that have no fixed unit (``opencv-yaml``, ``pose:``): ``mm`` or ``m`` (default the
        calibration's). ROS formats, kalibr and mrcal always use metres.
    force : bool
        Export a calibration whose verdict is ``failed``.
    """

    parent: str | None = None
    child: str | None = None
    mount_frame: bool = False
    camera_name: str = "camera"
    length_unit: str | None = None
    force: bool = False

    def __post_init__(self):
        for field, value in (("--parent", self.parent), ("--child", self.child), ("--camera-name", self.camera_name)):
            if value is not None:
                check_ros_name(value, field)
        if self.length_unit is not None and self.length_unit not in LENGTH_UNITS_IN_MM:
            raise InputError(f"--units: {self.length_unit!r}; use mm or m")

    @property
    def parent_frame(self) -> str:
        return self.parent or "tool0"

    @property
    def child_frame(self) -> str:
        return self.child or ("camera_link" if self.mount_frame else "camera_optical_frame")

    def for_calibration(self, calibration: Calibration) -> ExportOptions:
        """These options with the parent frame defaulting to the calibration's mount: ``base_link`` for a fixed
        camera (eye-to-hand), ``tool0`` for one on the flange."""
        options = self
        if self.parent is None and calibration.setup == Setup.EYE_TO_HAND:
            options = replace(self, parent="base_link")
        if options.parent_frame == options.child_frame:
            raise InputError(f"--parent and --child are both {options.parent_frame!r}: the camera's frame must differ "
                             f"from the {'base' if calibration.setup == Setup.EYE_TO_HAND else 'flange'} frame it "
                             "hangs from (a transform from a frame to itself is a loop in tf)")
        return options


def mount_words(calibration: Calibration) -> str:
    """What the parent frame is, for comments: ``the flange`` or ``the robot's base frame``."""
    return "the robot's base frame" if calibration.setup == Setup.EYE_TO_HAND else "the flange"


def hand_eye(calibration: Calibration, options: ExportOptions, length_unit: str = "m") -> np.ndarray:
    """``T_<parent>_<child>`` (4x4), translation in ``length_unit``: ``T_flange_camera`` (eye-in-hand) or
    ``T_base_camera`` (eye-to-hand), to the body frame with ``mount_frame``."""
    T = calibration.T_mount_camera.copy()
    T[:3, 3] *= LENGTH_UNITS_IN_MM[calibration.length_unit] / LENGTH_UNITS_IN_MM[length_unit]
    return T @ T_OPTICAL_BODY if options.mount_frame else T


def quaternion_xyzw(T: np.ndarray) -> list[float]:
    """The rotation of ``T`` as a unit quaternion ``x, y, z, w`` with ``w >= 0`` (ROS's order)."""
    return geometry_quaternion(np.asarray(T, dtype=float)[:3, :3]).tolist()


def rpy(T: np.ndarray) -> list[float]:
    """URDF's roll, pitch, yaw in radians: rotations about the fixed x, then y, then z axes
    (``R = Rz(yaw) Ry(pitch) Rx(roll)``)."""
    R = np.asarray(T, dtype=float)[:3, :3]
    cos_pitch = np.hypot(R[0, 0], R[1, 0])
    pitch = np.arctan2(-R[2, 0], cos_pitch)  # not arcsin: that loses half the digits near +-90 deg
    if cos_pitch < 1e-9:  # gimbal lock: only roll - yaw (pitch +90) or roll + yaw is defined
        return [float(np.arctan2(-R[1, 2], R[1, 1])), float(pitch), 0.0]
    return [float(np.arctan2(R[2, 1], R[2, 2])), float(pitch), float(np.arctan2(R[1, 0], R[0, 0]))]


def require_usable(calibration: Calibration, options: ExportOptions) -> None:
    """Refuse to export a calibration whose verdict is ``failed`` (unless forced) or that has no image size."""
    if calibration.verdict == Verdict.FAILED and not options.force:
        reasons = "; ".join(calibration.verdict_reasons) or "see selfcal solve"
        raise InputError(f"the calibration's verdict is failed ({reasons}); fix the session, or give --force to "
                         "export it anyway")


def require_image_size(calibration: Calibration, format_name: str) -> tuple[int, int]:
    if calibration.image_size is None:
        raise InputError(f"{format_name} needs the image size, which this result (written by selfcal 0.1) lacks; "
                         "solve the session again to write a result that has it")
    return calibration.image_size


def require_no_skew(calibration: Calibration, format_name: str) -> None:
    """Refuse a skew that a format without one would lose visibly (more than SKEW_DROP_PX at the edge)."""
    intrinsics = calibration.intrinsics
    height = calibration.image_size[1] if calibration.image_size else 2 * intrinsics.v0
    shift = abs(intrinsics.skew) * max(intrinsics.v0, height - intrinsics.v0) / intrinsics.fv
    if shift > SKEW_DROP_PX:
        raise InputError(f"{format_name} has no skew, and this calibration's skew {intrinsics.skew:.3g} px moves "
                         f"points up to {shift:.2g} px; solve with --skew zero to export it")


def describe(calibration: Calibration, options: ExportOptions, length_unit: str = "m") -> list[str]:
    """Comment lines for a file's header: provenance, verdict, frames and standard errors."""
    lines = [f"written by selfcal {__version__} from a {calibration.method} calibration"
             + (f" of {calibration.session_source}" if calibration.session_source else ""),
             f"verdict: {calibration.verdict or 'not judged (a method run without selfcal.calibrate)'}"
             + (f" ({'; '.join(calibration.verdict_reasons)})" if calibration.verdict_reasons else "")]
    if calibration.setup == Setup.EYE_TO_HAND:
        lines.append("eye-to-hand: the camera is fixed; the transform below is its pose in the robot's base frame")
    lines.append(f"hand-eye: T_{options.parent_frame}_{options.child_frame} (p_{options.parent_frame} = T "
                 f"p_{options.child_frame}), lengths in {length_unit}; the child is the camera's "
                 + ("body frame (REP 103: x forward, y left, z up)" if options.mount_frame else
                    "optical frame (z forward, x right, y down)"))
    if calibration.uncertainty is not None:
        scale = LENGTH_UNITS_IN_MM[calibration.length_unit] / LENGTH_UNITS_IN_MM[length_unit]
        std = calibration.uncertainty.std
        def error(value: float) -> str:
            return f"{value:.3g}" if np.isfinite(value) else "undetermined"

        pixels = ", ".join(f"{name} {error(value)}" for name, value in std.items()
                           if not name.startswith(("rotation_", "translation_")))
        rotation = " ".join(error(std[f"rotation_{a}_deg"]) for a in "xyz")
        translation = " ".join(error(std[f"translation_{a}"] * scale) for a in "xyz")
        lines.append(f"standard errors: {pixels} (pixels; distortion coefficients unitless)")
        lines.append(f"standard errors: hand-eye rotation {rotation} deg (about the optical frame's x y z), "
                     f"translation {translation} {length_unit} (along the {'base frame' if calibration.setup == Setup.EYE_TO_HAND else 'flange'}'s x y z)")
    else:
        lines.append(f"standard errors: none (method {calibration.method} gives none; use method refined)")
    return lines


def comment_block(lines: list[str], prefix: str = "# ") -> str:
    """Lines as comments, each one line (:func:`one_line`): nothing in them can end the comment."""
    return "".join(f"{prefix}{one_line(line)}\n" for line in lines)


def number(value: float, digits: int = 12) -> str:
    """A number with enough digits to round-trip a calibration, written so that every YAML reader takes it for a
    number: an exponent gets a decimal point (``1.0e-05``; PyYAML's YAML 1.1 reads ``1e-05`` as a string)."""
    text = f"{float(value):.{digits}g}"
    mantissa, e, exponent = text.partition("e")
    return f"{mantissa}{'' if '.' in mantissa else '.0'}e{exponent}" if e else text


def numbers(values, digits: int = 12) -> str:
    """Numbers as a comma-separated list in ``[...]`` (:func:`number`)."""
    return "[" + ", ".join(number(v, digits) for v in values) + "]"
