"""The motion plan: the refusals that must pass before a linear solve means anything, and the warnings.

One set of tests (translation coplanarity, rotation-axis spread) with the refusal and the warning limits
side by side:

* refused (:class:`~selfcal.errors.DegenerateError`): fewer than three pure translations, or translations
  within :data:`COPLANAR_LIMIT_DEG` of one line or plane; fewer than two rotating motions, or their axes
  within :data:`PARALLEL_AXES_LIMIT_DEG` of each other;
* warned of (each warning with the accuracy the Cramér-Rao bound predicts for the plan): translations or
  axes within :data:`NEAR_DEGENERATE_DEG`; the paper's "degenerate" translations, along a camera axis or two
  parallel to one camera plane (measured, docs/accuracy.md, neither is degenerate for the linear methods
  nor for the bound; they are reported because the paper warns of them); motions that move the points
  less than :data:`SMALL_MOTION_SIGMAS` noise sigmas; stations at the reference pose; points outside the
  image.

The camera-axis checks need the camera's orientation on the flange, so they use the method's estimate.
"""

from __future__ import annotations

import numpy as np

from selfcal.errors import DegenerateError
from selfcal.geometry import log_so3, rotation_angle_deg
from selfcal.motions import Motion, MotionKind, MotionPlan, Tolerances
from selfcal.result import Calibration, CalibrationWarning, Uncertainty, WarningKind, listed
from selfcal.session import Session
from selfcal.solvers.engine.uncertainty import cramer_rao_bound
from selfcal.units import length_to_mm

#: Refused: translations whose directions all lie within this angle of one plane (or one line).
COPLANAR_LIMIT_DEG = 1.0
#: Refused: rotation axes that are all within this angle of each other.
PARALLEL_AXES_LIMIT_DEG = 1.0
#: Warned of: translations within this angle of one plane, or rotation axes within it of each other.
NEAR_DEGENERATE_DEG = 5.0
#: Warned of: a translation within this angle of a camera axis, or parallel to a camera plane.
CAMERA_AXIS_LIMIT_DEG = 5.0
#: A plan refused whose flange moves by less than this (mm) is named as a likely unit mistake.
UNIT_HINT_MM = 2.0
#: Warned of: a motion whose largest image displacement is below this many noise sigmas.
SMALL_MOTION_SIGMAS = 20.0


def _names(motions: list[Motion]) -> str:
    return ", ".join(m.name for m in motions)


def _angle_to_plane_deg(direction: np.ndarray, normal: np.ndarray) -> float:
    return float(np.degrees(np.arcsin(np.clip(abs(direction @ normal), 0, 1))))


def _line_and_plane_spread_deg(translations: list[Motion]) -> tuple[float, float]:
    """How far the translation directions spread from their best line and their best plane (degrees)."""
    directions = np.array([m.b / np.linalg.norm(m.b) for m in translations])
    _, _, Vt = np.linalg.svd(directions)
    off_line = np.degrees(np.arcsin(np.clip(np.linalg.norm(np.cross(directions, Vt[0]), axis=1), 0, 1)))
    off_plane = np.degrees(np.arcsin(np.clip(np.abs(directions @ Vt[2]), 0, 1)))
    return float(off_line.max()), float(off_plane.max())


#: Rotation axes compared pair by pair; of more, those farthest from their mean line (for 20 000 stations).
AXES_COMPARED = 1000


def _widest_axis_angle_deg(rotating: list[Motion]) -> float:
    """The largest angle between two rotation axes (as lines, so at most 90 degrees)."""
    axes = log_so3(np.array([m.R for m in rotating]))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    if len(axes) > AXES_COMPARED:  # the widest pair lies among the axes farthest from the dominant line
        dominant = np.linalg.eigh(axes.T @ axes)[1][:, -1]
        axes = axes[np.argsort(np.abs(axes @ dominant))[:AXES_COMPARED]]
    cosines = np.clip(np.abs(axes @ axes.T), 0, 1)
    return float(np.degrees(np.arccos(cosines.min())))


def check_translations(translations: list[Motion]) -> None:
    """Refuse fewer than three translations, or translations that are collinear or coplanar.

    Raises
    ------
    DegenerateError
        Naming the stations.
    """
    if len(translations) < 3:
        raise DegenerateError(
            f"{len(translations)} pure translation(s) ({_names(translations) or 'none'}); the method needs "
            "at least three pure translations (same flange orientation as the reference) that are not coplanar")
    off_line, off_plane = _line_and_plane_spread_deg(translations)
    if off_line < COPLANAR_LIMIT_DEG:
        raise DegenerateError(
            f"translations {_names(translations)} are collinear (all within {off_line:.2g} deg of one "
            "line); add translations in two more directions")
    if off_plane < COPLANAR_LIMIT_DEG:
        raise DegenerateError(
            f"translations {_names(translations)} are coplanar (all within {off_plane:.2g} deg of one "
            "plane); add a translation out of that plane")


def check_rotation_axes(rotations: list[Motion]) -> None:
    """Refuse fewer than two rotating motions, or rotating motions whose axes are all parallel.

    With one rotation axis the component of the hand-eye translation along it cannot be observed.
    """
    if len(rotations) < 2:
        raise DegenerateError(
            f"{len(rotations)} rotating motion(s) ({_names(rotations) or 'none'}); the hand-eye translation "
            "needs at least two rotations (pure or with translation) about different axes")
    widest = _widest_axis_angle_deg(rotations)
    if widest < PARALLEL_AXES_LIMIT_DEG:
        raise DegenerateError(
            f"rotations {_names(rotations)} all turn about parallel axes (at most {widest:.2g} deg apart); "
            "the hand-eye translation along that axis cannot be determined; rotate about a second axis")


def check_flange_moves(plan: MotionPlan, reason: str) -> None:
    """Refuse, with ``reason`` first, a session whose flange barely moves at all: the lengths may be in metres
    written as millimetres."""
    largest_mm = length_to_mm(max((m.displacement for m in plan.motions), default=0.0), plan.length_unit)
    if largest_mm < UNIT_HINT_MM:
        raise DegenerateError(f"{reason}; the flange moves by at most {largest_mm:.3g} mm between stations, "
                              "which no calibration can use: if the poses are in metres, the session must "
                              "say units.length: m (selfcal extract --units m)")


def check_motions(session: Session, tolerances: Tolerances) -> None:
    """Refuse, for every method, stations that cannot determine a hand-eye calibration, in the robot's terms and
    before anything else: a flange that never turns (the camera's place on it cannot be told from the scene's), a
    flange origin that never moves (the scale of the scene and of the hand-eye translation cannot be told apart),
    or one that moves by less than :data:`UNIT_HINT_MM` (metres written as millimetres)."""
    T = session.T_base_flange
    reference = T[session.reference_index]
    turn = np.asarray(rotation_angle_deg(np.swapaxes(T[:, :3, :3], 1, 2) @ reference[:3, :3]))
    moved_mm = length_to_mm(float(np.linalg.norm(T[:, :3, 3] - reference[:3, 3], axis=1).max()), session.length_unit)
    if turn.max() <= tolerances.orientation_deg:
        raise DegenerateError(
            f"no station turns the flange: every one keeps the reference orientation (within {turn.max():.2g} deg), "
            "so the camera's position on the flange cannot be told from the scene's; add stations that rotate the "
            "flange about two different axes")
    if moved_mm < UNIT_HINT_MM:
        raise DegenerateError(
            f"the flange moves by at most {moved_mm:.3g} mm between stations, which no calibration can use (the scale "
            "of the scene and of the hand-eye translation cannot be told apart): if the poses are in metres, the "
            "session must say units.length: m (selfcal extract --units m); else add stations that move the flange")


def check_linear_plan(plan: MotionPlan) -> None:
    """The refusals of the linear methods: enough translations and rotations, none degenerate. When the
    flange barely moves at all, the refusal says that the lengths may be in metres written as millimetres."""
    try:
        check_translations(plan.translations)
    except DegenerateError as error:
        check_flange_moves(plan, str(error))
        raise
    check_rotation_axes(plan.rotating)


def session_warnings(session: Session, plan: MotionPlan) -> list[CalibrationWarning]:
    """Warnings every linear method gives: stations that repeat the reference pose, points outside the image."""
    return [CalibrationWarning(WarningKind.REPEAT, f"station {m.name!r} is at the reference pose (no motion); "
                                                   "it is not used")
            for m in plan.of_kind(MotionKind.REPEAT)] + points_outside_image(session)


def points_outside_image(session: Session) -> list[CalibrationWarning]:
    """Warnings for image points outside the session's image (a real camera could not have seen them)."""
    width, height = session.image_size
    warnings = []
    for station in session.stations:
        u, v = station.points_px.T
        outside = np.flatnonzero((u < -0.5) | (u > width - 0.5) | (v < -0.5) | (v > height - 0.5))
        if outside.size:
            listed = ", ".join(f"{session.point_names[k]} at ({u[k]:.1f}, {v[k]:.1f})" for k in outside[:4])
            warnings.append(CalibrationWarning(
                WarningKind.OUTSIDE_IMAGE, f"station {station.name!r}: point(s) {listed} lie outside the {width} x "
                f"{height} image; a real camera would not see them (check image_size and the points)"))
    return warnings


def predicted_accuracy(session: Session, calibration: Calibration, pixel_noise_px: float) -> Uncertainty | None:
    """The Cramér-Rao bound of the session's geometry at the calibration's estimate."""
    points = calibration.points_scene
    if points is None:
        return None
    used = np.all(np.isfinite(points), axis=1)
    visible = np.all(np.isfinite(session.points_px), axis=2)[:, used]
    distortion = calibration.distortion
    model = "k1k2p1p2" if np.any(distortion.vector) else "none"
    bound = cramer_rao_bound(calibration.K, calibration.T_mount_camera, points[used], session.T_base_flange,
                             pixel_noise_px=pixel_noise_px, visible=visible, skew=False,
                             distortion_model=model, distortion=distortion, setup=session.setup)
    return None if not np.isfinite(bound.condition) else bound


def describe_accuracy(bound: Uncertainty | None, pixel_noise_px: float, unit: str) -> str:
    """One phrase: the predicted standard errors of fu, the rotation and the translation."""
    if bound is None:
        return "the plan's accuracy could not be predicted"
    std = bound.std
    return (f"predicted (Cramér-Rao, {pixel_noise_px:g} px): fu +-{std['fu']:.3g} px, rotation "
            f"+-{bound.rotation_std_deg:.3g} deg, translation +-{bound.translation_std:.3g} {unit}")


def plan_findings(session: Session, plan: MotionPlan, calibration: Calibration, pixel_noise_px: float) -> list[str]:
    """What is questionable about the plan, without the accuracy phrase (see :func:`plan_warnings`)."""
    findings = []
    translations, rotating = plan.translations, plan.rotating
    R_camera_flange = calibration.T_mount_camera[:3, :3].T
    in_camera = {m.name: R_camera_flange @ (m.b / np.linalg.norm(m.b)) for m in translations}
    # the cases the paper calls degenerate, in one finding: along a camera axis, parallel to a camera plane
    along = {axis: [] for axis in "xyz"}
    for name, d in in_camera.items():
        axis = int(np.argmax(np.abs(d)))
        off = float(np.degrees(np.arccos(np.clip(abs(d[axis]), 0, 1))))
        if off < CAMERA_AXIS_LIMIT_DEG:
            along["xyz"[axis]].append((name, off))
    cases = [f"{listed([n for n, _ in near])} along {axis} (within {max(o for _, o in near):.1f} deg)"
             for axis, near in along.items() if near]
    for axis in range(3):
        near = [n for n, d in in_camera.items() if _angle_to_plane_deg(d, np.eye(3)[axis]) < CAMERA_AXIS_LIMIT_DEG]
        if len(near) >= 2:
            cases.append(f"{listed(near)} parallel to {'xyz'.replace('xyz'[axis], '')}")
    if cases:
        findings.append("translations along the camera's axes or parallel to its planes, which the paper calls "
                        f"degenerate (measured, they are not): {'; '.join(cases)}")
    if len(translations) >= 3:
        _, spread = _line_and_plane_spread_deg(translations)
        if COPLANAR_LIMIT_DEG <= spread < NEAR_DEGENERATE_DEG:
            findings.append(f"translations {', '.join(in_camera)} are nearly coplanar (all within "
                            f"{spread:.1f} deg of one plane)")
    if len(rotating) >= 2:
        widest = _widest_axis_angle_deg(rotating)
        if PARALLEL_AXES_LIMIT_DEG <= widest < NEAR_DEGENERATE_DEG:
            findings.append(f"rotations {_names(rotating)} turn about nearly parallel axes "
                            f"(at most {widest:.1f} deg apart)")
    reference = session.stations[plan.reference_index].points_px
    for m in plan.of_kind(MotionKind.TRANSLATION, MotionKind.ROTATION, MotionKind.GENERAL):
        moved = np.linalg.norm(session.stations[m.index].points_px - reference, axis=1)
        moved = moved[np.isfinite(moved)]
        if moved.size and moved.max() < SMALL_MOTION_SIGMAS * pixel_noise_px:
            findings.append(f"{m.kind} {m.name} moves the points by at most {moved.max():.2g} px, under "
                            f"{SMALL_MOTION_SIGMAS:g} times the expected noise of {pixel_noise_px:g} px")
    return findings


def plan_warnings(session: Session, plan: MotionPlan, calibration: Calibration,
                  pixel_noise_px: float) -> list[CalibrationWarning]:
    """Plan diagnostics as warnings, each with the accuracy the plan is predicted to reach."""
    findings = plan_findings(session, plan, calibration, pixel_noise_px)
    if not findings:
        return []
    accuracy = describe_accuracy(predicted_accuracy(session, calibration, pixel_noise_px), pixel_noise_px,
                                 calibration.length_unit)
    return [CalibrationWarning(WarningKind.PLAN, f"{finding}; {accuracy}") for finding in findings]
