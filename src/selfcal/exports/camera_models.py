"""Camera-model formats of other calibration tools: ``kalibr`` (a camchain YAML, pinhole-radtan) and ``mrcal``
(a ``.cameramodel``, LENSMODEL_OPENCV4). Neither has a skew; kalibr has no hand-eye field (the transform is in
the comment), mrcal's extrinsics are ``rt_cam_ref`` with the flange (the robot's base for eye-to-hand) as the reference frame,
in metres.
"""

from __future__ import annotations


from selfcal.exports.common import (ExportOptions, mount_words, comment_block, describe, hand_eye, numbers, require_image_size,
                                    require_no_skew)
from selfcal.geometry import invert_transform, log_so3
from selfcal.result import Calibration


def kalibr(calibration: Calibration, options: ExportOptions) -> str:
    width, height = require_image_size(calibration, "kalibr")
    require_no_skew(calibration, "kalibr's pinhole model")
    i = calibration.intrinsics
    return (comment_block(describe(calibration, options)
                          + ["kalibr's camchain holds no hand-eye transform: export ros-tf for it"])
            + "cam0:\n  camera_model: pinhole\n"
            + f"  intrinsics: {numbers([i.fu, i.fv, i.u0, i.v0])}\n"
            + "  distortion_model: radtan\n"
            + f"  distortion_coeffs: {numbers(calibration.distortion.vector)}\n"
            + f"  resolution: [{width}, {height}]\n"
            + f"  rostopic: /{options.camera_name}/image_raw\n")


def mrcal(calibration: Calibration, options: ExportOptions) -> str:
    width, height = require_image_size(calibration, "mrcal")

    require_no_skew(calibration, "mrcal's LENSMODEL_OPENCV4")
    i = calibration.intrinsics
    T_camera_parent = invert_transform(hand_eye(calibration, options))
    rt = [*log_so3(T_camera_parent[:3, :3]), *T_camera_parent[:3, 3]]
    notes = describe(calibration, options) + [
        f"extrinsics: rt_cam_ref, the reference frame being {options.parent_frame} ({mount_words(calibration)}), metres"]
    return (comment_block(notes) + "{\n    'lensmodel': 'LENSMODEL_OPENCV4',\n"
            + f"    'intrinsics': {numbers([i.fu, i.fv, i.u0, i.v0, *calibration.distortion.vector])},\n"
            + f"    'imagersize': [{width}, {height}],\n"
            + f"    'extrinsics': {numbers(rt)},\n}}\n")
