"""The verdict on a calibration (``good``, ``poor``, ``failed``) and the residuals of the linear methods."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from selfcal.camera import project
from selfcal.geometry import invert_transform
from selfcal.result import Calibration, FitReport, Residuals, Verdict
from selfcal.session import Session, Setup
from selfcal.solvers.engine.triangulation import triangulate_points
from selfcal.units import length_to_mm


@dataclass(frozen=True)
class Thresholds:
    """When a calibration is ``poor`` or ``failed`` (translation limits in millimetres)."""

    noise_ratio_poor: float = 3.0
    noise_ratio_failed: float = 10.0
    focal_relative_poor: float = 0.01
    focal_relative_failed: float = 0.10
    rotation_deg_poor: float = 0.5
    rotation_deg_failed: float = 5.0
    translation_mm_poor: float = 5.0
    translation_mm_failed: float = 50.0
    condition_poor: float = 1e12
    hand_eye_mm_implausible: float = 2000.0
    points_mm_implausible: float = 1e6
    fixed_camera_mm_implausible: float = 20000.0  # eye-to-hand: the camera from the robot's base
    gripper_points_mm_implausible: float = 3000.0  # eye-to-hand: the marks from the flange
    structure_f_poor: float = 10.0
    station_f_poor: float = 4.0
    robot_factor_poor: float = 4.0
    robot_rotation_deg_implausible: float = 1.0  # an estimated pose noise beyond any robot's: the poses read wrongly
    robot_position_mm_implausible: float = 10.0
    downweighted_share_poor: float = 0.2  # a robust loss that weighs down this share of the observations ...
    downweighted_share_failed: float = 0.5  # ... or most of them: the fit follows a minority of the data


def evaluate_residuals(session: Session, calibration: Calibration) -> tuple[Residuals | None, np.ndarray]:
    """Reprojection residuals of a calibration whose method does not fit points (the linear ones).

    Points are triangulated from every station with the calibration, then reprojected.

    Returns
    -------
    residuals : Residuals or None
        None when no point could be triangulated.
    points_base : numpy.ndarray, shape (N, 3)
        The triangulated points, NaN where a point could not be placed.
    """
    K, distortion = calibration.K, calibration.distortion
    T_scene_camera = session.T_scene_mount @ calibration.T_mount_camera
    points = triangulate_points(K, distortion.vector, T_scene_camera, session.points_px)
    used = np.all(np.isfinite(points), axis=1)
    if not used.any():
        return None, points
    predicted = project(K, distortion, invert_transform(T_scene_camera), points[used], behind="project")
    observed = session.points_px[:, used]
    station, point = np.nonzero(np.all(np.isfinite(observed), axis=-1))
    residual = predicted[station, point] - observed[station, point]
    return Residuals.from_observations(residual, station, np.flatnonzero(used)[point], session), points


def judge(calibration: Calibration, *, pixel_noise_px: float,
          thresholds: Thresholds = Thresholds()) -> tuple[Verdict, list[str]]:
    """The verdict and its reasons."""
    failed, poor = [], []
    fixed = calibration.setup == Setup.EYE_TO_HAND
    hint = ("the poses' lengths look like millimetres declared as metres (units.length)"
            if calibration.length_unit == "m" else "check the unit of the poses' lengths (units.length)")
    offset_mm = length_to_mm(float(np.linalg.norm(calibration.T_mount_camera[:3, 3])), calibration.length_unit)
    if offset_mm > (thresholds.fixed_camera_mm_implausible if fixed else thresholds.hand_eye_mm_implausible):
        where = "the robot's base, implausible for a camera in a robot cell" if fixed else \
            "the flange, implausible for a camera on a robot's flange"
        failed.append(f"the camera comes out {offset_mm / 1000:.3g} m from {where}: {hint}")
    points = calibration.points_scene
    if points is not None and np.isfinite(points).any():
        with np.errstate(over="ignore"):  # a point far beyond 1e154 is infinitely far: failed below, not a warning
            distance_mm = length_to_mm(float(np.nanmedian(np.linalg.norm(points, axis=1))), calibration.length_unit)
        if fixed and distance_mm > thresholds.gripper_points_mm_implausible:
            failed.append(f"the points come out {distance_mm / 1000:.3g} m from the flange, implausible for marks on "
                          f"the gripper: {hint}, and check the point order")
        elif not fixed and distance_mm > thresholds.points_mm_implausible:
            failed.append(f"the scene points come out {distance_mm / 1e6:.3g} km from the robot's base, implausible "
                          "for a robot cell: check the unit of the poses' lengths (units.length) and the point order")
    fit = calibration.fit
    if fit is not None and not fit.converged:
        failed.append("the refinement did not converge")
    residuals = calibration.residuals
    if residuals is not None:
        noise = fit.noise_estimate_px if fit is not None else residuals.rms_px
        ratio = noise / pixel_noise_px
        text = (f"the image residuals ({noise:.3g} px) are {ratio:.1f} times the expected noise "
                f"({pixel_noise_px:g} px)")
        if ratio > thresholds.noise_ratio_failed and fit is None:
            # A linear method's estimate is not fitted to the residuals: weak motions alone make them large.
            failed.append(text + ": the linear equations amplify the image noise where the motions determine the "
                                 "camera weakly (plan the motions, docs/planning.md, or use --method refined, which "
                                 "fits the residuals), or the data do not fit the model (wrong point order, units or "
                                 "pose convention, a moving point)")
        elif ratio > thresholds.noise_ratio_failed:
            failed.append(text + ": the data do not fit the model (wrong point order, units or pose "
                                 "convention, a moving point, or unmodelled distortion)")
        elif ratio > thresholds.noise_ratio_poor:
            poor.append(text + ": check --pixel-noise, lens distortion (--distortion) and the robot's pose "
                               "noise (--robot-noise)")
        share = len(calibration.downweighted) / max(residuals.count, 1)
        if share > thresholds.downweighted_share_poor:
            text = (f"the robust loss weighs down {len(calibration.downweighted)} of {residuals.count} observations "
                    f"({100 * share:.0f} %; the RMS of all is {residuals.rms_px:.3g} px): wrong correspondences, or a "
                    "model that fits only part of the data; check the points (--overlays, --report)")
            (failed if share > thresholds.downweighted_share_failed else poor).append(text)
    if fit is not None:
        poor += _fit_reasons(fit, thresholds)
        noise = fit.noise
        if noise is not None and (noise.rotation_deg > thresholds.robot_rotation_deg_implausible
                                  or noise.position_mm > thresholds.robot_position_mm_implausible):
            failed.append(f"the data show a pose noise of {noise.rotation_deg:.2g} deg and {noise.position_mm:.2g} mm, "
                          "far beyond any robot's (arms repeat to hundredths of a degree and tenths of a millimetre): "
                          "the poses are read wrongly; check pose_convention (the quaternion order, the Euler "
                          "sequence), the angle unit and the length unit")
    uncertainty = calibration.uncertainty
    if uncertainty is not None:
        std = uncertainty.std
        if not np.isfinite(uncertainty.condition) or not all(np.isfinite(list(std.values()))):
            failed.append("the data do not determine every parameter (singular normal matrix)")
        else:
            unit_mm = length_to_mm(1.0, calibration.length_unit)
            checks = [
                (std["fu"] / calibration.intrinsics.fu, thresholds.focal_relative_poor,
                 thresholds.focal_relative_failed, f"fu's standard error is {std['fu']:.3g} px "
                 f"({100 * std['fu'] / calibration.intrinsics.fu:.2g} % of fu)"),
                (uncertainty.rotation_std_deg, thresholds.rotation_deg_poor, thresholds.rotation_deg_failed,
                 f"the hand-eye rotation's standard error is {uncertainty.rotation_std_deg:.3g} deg"),
                (uncertainty.translation_std * unit_mm, thresholds.translation_mm_poor,
                 thresholds.translation_mm_failed,
                 f"the hand-eye translation's standard error is {uncertainty.translation_std:.3g} "
                 f"{calibration.length_unit}"),
            ]
            for value, poor_limit, failed_limit, text in checks:
                if value > failed_limit:
                    failed.append(text)
                elif value > poor_limit:
                    poor.append(text)
            if uncertainty.condition > thresholds.condition_poor:
                poor.append(f"the problem is ill-conditioned (condition number {uncertainty.condition:.2g})")
    if failed:
        return Verdict.FAILED, failed + poor
    if poor:
        return Verdict.POOR, poor
    return Verdict.GOOD, []


#: Fewest redundant observations for a robot-noise group to be judged.
MIN_REDUNDANCY = 10.0
#: Structure in the residuals smaller than this (px) matters to no camera.
IMMATERIAL_PX = 0.02


def _structure(fit: FitReport, thresholds: Thresholds) -> tuple[list[str], list[str]]:
    """What the residuals say the model lacks, a radial trend (the lens) or per-station offsets (the robot): the
    reasons that make a calibration ``poor``, and the notes of a model the choice by held-out prediction found no
    better (a richer model that fits the residuals but predicts new stations no better is not what is missing)."""
    reasons, notes = [], []
    structure, material = fit.structure, max(fit.noise_estimate_px / 2, IMMATERIAL_PX)
    if structure is None:
        return reasons, notes
    if structure.radial_f > thresholds.structure_f_poor and structure.radial_px > material:
        finding = (f"the residuals grow with the distance from the principal point ({structure.radial_px:.2g} px at the "
                   f"edge, F = {structure.radial_f:.3g})")
        if fit.choice is not None and fit.lens is not None:
            notes.append(f"{finding}: a richer lens model fits them, but predicted held-out stations no better than "
                         f"{fit.distortion}")
        else:
            reasons.append(f"{finding}: lens distortion that the {fit.distortion} model lacks; use --distortion auto "
                           "or a richer model")
    if structure.station_f > thresholds.station_f_poor and structure.station_offset_px > material:
        finding = (f"the residuals share an offset at each station ({structure.station_offset_px:.2g} px RMS, "
                   f"F = {structure.station_f:.3g})")
        if fit.choice is not None and fit.noise is not None:
            notes.append(f"{finding}: the recorded poses are noisier than {'exact' if fit.robot_noise is None else 'modelled'}, "
                         "but modelling more of their noise predicted held-out stations no better")
        else:
            reasons.append(f"{finding}: the recorded flange poses are noisier than modelled; use --robot-noise auto")
    return reasons, notes


def structure_notes(calibration: Calibration, thresholds: Thresholds = Thresholds()) -> list[str]:
    """The residual structure that the choice by held-out prediction found not worth modelling (warnings, not
    reasons of the verdict)."""
    return [] if calibration.fit is None else _structure(calibration.fit, thresholds)[1]


def _fit_reasons(fit: FitReport, thresholds: Thresholds) -> list[str]:
    """What the fit says is questionable: an ambiguous start, structure in the residuals, pose corrections out of
    proportion to the stated robot noise."""
    reasons = []
    if fit.start.ambiguous:
        reasons.append(f"the global search found another calibration whose RMS is only {fit.start.gap:.3g} times "
                       "this one's: the optimum may not be the global one; give a prior (--prior-intrinsics, "
                       "--prior-mount) or add pure translations")
    reasons += _structure(fit, thresholds)[0]
    if fit.robot_noise is not None and fit.noise is None and fit.variance_components:
        for group, stated, unit in (("position", fit.robot_noise.position_mm, "mm"),
                                    ("rotation", fit.robot_noise.rotation_deg, "deg")):
            squares, redundancy = (fit.variance_components[group].weighted_squares,
                                   fit.variance_components[group].redundancy)
            if redundancy < MIN_REDUNDANCY:
                continue
            factor = squares / redundancy
            if not 1 / thresholds.robot_factor_poor <= factor <= thresholds.robot_factor_poor:
                reasons.append(f"the flange {group} corrections are {np.sqrt(factor):.2g} times the stated robot noise "
                               f"({stated:g} {unit}): use --robot-noise auto")
    return reasons
