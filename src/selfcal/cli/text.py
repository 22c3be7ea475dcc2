"""Plain-text rendering of calibrations for people (the CLI prints these; nothing here computes)."""

from __future__ import annotations

import numpy as np

from selfcal.camera import Intrinsics
from selfcal.geometry import invert_transform, log_so3, rotation_difference_deg, transform_to_pose
from selfcal.fit_report import Prediction
from selfcal.result import Calibration

_INTRINSICS = ("fu", "fv", "skew", "u0", "v0")


def _rotvec_deg(T: np.ndarray) -> np.ndarray:
    return np.degrees(log_so3(T[:3, :3]))


def _numbers(values, width: int = 12, digits: int = 4) -> str:
    return " ".join(f"{v:{width}.{digits}f}" for v in values)


def _se(std: dict | None, name: str, scale: float = 1.0) -> str:
    if not std or name not in std or std[name] is None or not np.isfinite(std[name]):
        return ""
    return f"  +- {std[name] * scale:.3g}"


def format_calibration(calibration: Calibration, *, session: str) -> str:
    """A readable table of one calibration: values with standard errors, residuals, verdict, warnings."""
    unit = calibration.length_unit
    stations = calibration.motion_groups
    std = calibration.uncertainty.std if calibration.uncertainty is not None else None
    lines = [
        f"session  {session}",
        f"method   {calibration.method}",
        f"stations reference {calibration.reference}; "
        + "; ".join(f"{len(stations[group])} {group} ({', '.join(stations[group]) or '-'})"
                    for group in ("translations", "rotations", "general")),
        f"verdict  {calibration.verdict or '-'}"
        + "".join(f"\n  - {reason}" for reason in calibration.verdict_reasons),
        "",
        "intrinsics (px)" + ("        (+- one standard error)" if std else ""),
    ]
    for name, value in calibration.intrinsics.as_dict().items():
        lines.append(f"  {name:<6}{value:14.4f}{_se(std, name)}")
    fit = calibration.fit
    if fit is not None:
        lines += fit.automatic_settings_table()
    if any(calibration.distortion.as_dict().values()):
        lines.append("distortion (OpenCV k1, k2, p1, p2)")
        for name, value in calibration.distortion.as_dict().items():
            lines.append(f"  {name:<6}{value:14.6f}{_se(std, name)}")
    T, mount = calibration.T_mount_camera, calibration.mount_frame
    quaternion = transform_to_pose(T, "xyz_quat_xyzw", degrees=True)[3:]
    name = f"T_{mount}_camera"
    title = (f"hand-eye: camera pose in the flange frame, {name} (p_flange = {name} @ p_camera)" if mount == "flange"
             else f"hand-eye (eye-to-hand): the fixed camera's pose in the robot base frame, {name} "
                  f"(p_base = {name} @ p_camera)")
    lines += [
        "",
        title,
        f"  translation ({unit})       {_numbers(T[:3, 3])}",
        f"  rotation vector (deg)    {_numbers(_rotvec_deg(T))}",
        f"  quaternion (x, y, z, w)  {_numbers(quaternion, digits=6)}   (ROS's order)",
    ]
    if mount == "flange":
        lines.append(f"  paper's pm = T_camera_flange translation ({unit}) {_numbers(calibration.T_camera_flange[:3, 3])}")
    if std:
        lines += [
            f"  standard errors: translation ({unit}, {mount} axes) "
            + " ".join(f"{std[f'translation_{a}']:.3g}" for a in "xyz")
            + "; rotation (deg, about camera axes) "
            + " ".join(f"{std[f'rotation_{a}_deg']:.3g}" for a in "xyz"),
        ]
    lines.append("  matrix")
    lines += [f"    {_numbers(row, digits=6)}" for row in T]
    residuals = calibration.residuals
    if residuals is not None:
        worst = sorted(residuals.per_station.items(), key=lambda item: -item[1])[:5]
        lines += ["", f"residuals  RMS {residuals.rms_px:.3g} px over {residuals.count} image points, "
                      f"largest {residuals.max_px:.3g} px",
                  "  largest by station: " + ", ".join(f"{name} {value:.3g}" for name, value in worst),
                  "  by point: " + ", ".join(f"{name} {value:.3g}" for name, value in
                                             list(residuals.per_point.items())[:12])]
    if calibration.prediction is not None:
        lines.append(describe_prediction(calibration.prediction))
    if calibration.downweighted:
        lines.append(f"down-weighted by the robust loss: {len(calibration.downweighted)} observation(s)")
        lines += [f"  {d.station} point {d.point}: {d.residual_px:.3g} px, weight {d.weight:.2g}"
                  for d in calibration.downweighted[:10]]
    lines += ["", "warnings: " + ("none" if not calibration.warnings else "")]
    lines += [f"  - {w}" for w in calibration.warnings]
    return "\n".join(lines)


def describe_prediction(prediction: Prediction) -> str:
    """One line: the expected error at a new pose (the cross-validation by station)."""
    return (f"expected error at a new pose: {prediction.rms_px:.3g} +- {prediction.rms_px_std:.2g} px RMS, a point located "
            f"there {prediction.distance_mm:.3g} mm from where the other stations put it ({prediction.folds}-fold "
            "cross-validation by station)")


def format_prediction(prediction: Prediction) -> list[str]:
    """The held-out prediction, whole: its RMS, the distance, and by station and by point."""
    worst = sorted(prediction.per_station.items(), key=lambda item: -item[1])
    return [describe_prediction(prediction),
            f"  over {prediction.predicted} held-out observations"
            + (f" ({prediction.unpredicted} of points the other stations could not place left out)"
               if prediction.unpredicted else ""),
            "  by station (px, worst first): " + ", ".join(f"{name} {value:.3g}" for name, value in worst),
            "  by point (px): " + ", ".join(f"{name} {value:.3g}" for name, value in prediction.per_point.items())]


def format_comparison(calibration: Calibration, *, K_true: np.ndarray, T_flange_camera_true: np.ndarray) -> str:
    """Estimate, truth, error (and standard error, where the method gives one) side by side."""
    unit = calibration.length_unit
    truth = Intrinsics.from_K(K_true).as_dict()
    estimate = calibration.intrinsics.as_dict()
    std = calibration.uncertainty.std if calibration.uncertainty is not None else {}
    header = f"  {'parameter':<30}{'estimate':>16}{'truth':>16}{'error':>14}" + (f"{'std error':>12}" if std else "")
    lines = [header, "  " + "-" * (len(header) - 2)]

    def row(label, est, true, se_name=None):
        se = std.get(se_name) if se_name else None
        lines.append(f"  {label:<30}{est:16.6f}{true:16.6f}{est - true:14.3g}"
                     + (f"{se:12.3g}" if se is not None else ""))

    for name in _INTRINSICS:
        row(f"{name} (px)", estimate[name], truth[name], name)
    T_flange_camera, T_flange_camera_true = calibration.T_flange_camera, T_flange_camera_true
    for axis, est, true in zip("xyz", T_flange_camera[:3, 3], T_flange_camera_true[:3, 3]):
        row(f"T_flange_camera t{axis} ({unit})", est, true, f"translation_{axis}")
    for axis, est, true in zip("xyz", _rotvec_deg(T_flange_camera), _rotvec_deg(T_flange_camera_true)):
        row(f"T_flange_camera rotvec {axis} (deg)", est, true)
    pm, pm_true = calibration.T_camera_flange[:3, 3], invert_transform(T_flange_camera_true)[:3, 3]
    for axis, est, true in zip("xyz", pm, pm_true):
        row(f"paper's pm {axis} ({unit})", est, true)
    angle = rotation_difference_deg(T_flange_camera[:3, :3], T_flange_camera_true[:3, :3])
    distance = float(np.linalg.norm(T_flange_camera[:3, 3] - T_flange_camera_true[:3, 3]))
    summary = f"  hand-eye rotation error {angle:.3g} deg, translation error {distance:.3g} {unit}"
    if calibration.uncertainty is not None:
        summary += (f" (standard errors {calibration.uncertainty.rotation_std_deg:.3g} deg, "
                    f"{calibration.uncertainty.translation_std:.3g} {unit})")
    lines += ["", summary]
    return "\n".join(lines)
