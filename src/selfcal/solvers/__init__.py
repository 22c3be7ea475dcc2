"""Calibration methods: the paper's linear method and what goes beyond it.

:func:`calibrate` classifies the motions once (a :class:`~selfcal.motions.MotionPlan`), runs a method, then
adds what every result gets: reprojection residuals, plan diagnostics and a verdict.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from threadpoolctl import threadpool_limits

from selfcal.errors import DegenerateError, InputError

from selfcal.geometry import rotation_difference_deg
from selfcal.motions import MotionPlan
from selfcal.result import Calibration, CalibrationWarning, Verdict, WarningKind
from selfcal.session import Session, Setup
from selfcal.solvers.linear.general import solve_linear
from selfcal.solvers.options import Method, Options, Prior, RefineOptions, options_for
from selfcal.solvers.judge.plan import check_motions, plan_warnings
from selfcal.solvers.refined.crossval import cross_validate_method
from selfcal.solvers.refined.pipeline import solve_refined
from selfcal.solvers.refined.pose_mistakes import diagnose
from selfcal.solvers.linear.sun2017 import solve_sun2017
from selfcal.solvers.judge.verdict import evaluate_residuals, judge, structure_notes

#: Every method by name, each ``(session, plan, options) -> Calibration``.
METHODS = {Method.SUN2017: solve_sun2017, Method.LINEAR: solve_linear, Method.REFINED: solve_refined}
DEFAULT_METHOD = Method.REFINED


def calibrate(session: Session, method: Method | str = DEFAULT_METHOD, options: Options | None = None,
              **values) -> Calibration:
    """Calibrate ``session`` with the named method, then judge the result.

    Parameters
    ----------
    session : Session
    method : Method or str
        ``sun2017``, ``linear`` or ``refined``.
    options : Options, optional
        The method's options (:class:`~selfcal.solvers.options.RefineOptions` for ``refined``).
    **values
        Instead of ``options``: its fields by name, e.g. ``pixel_noise_px=0.2, distortion="k1k2"``.

    Returns
    -------
    Calibration
        Complete: with residuals, plan warnings, ``verdict`` and ``verdict_reasons``.

    Raises
    ------
    InputError
        An unknown method or option, or a bad option value.
    DegenerateError
        If the motions or points cannot determine the calibration.
    """
    method = Method.parse(method)
    if not np.isfinite(session.points_px).any():
        raise InputError(f"{session.label()}: no station has an image point (every point is null); a plan of "
                         "'selfcal plan' gets its points from the recorded images (selfcal extract), or try it out "
                         "with selfcal simulate --plan")
    if options is None:
        options = options_for(method, **values)
    elif values:
        options = replace(options, **values)
    check_motions(session, options.tolerances)
    # The systems solved are small (the points eliminated): a multi-threaded BLAS spends more time waking its
    # threads than working on them (a 186 x 186 Cholesky: 1.2 ms on two threads, 0.17 ms on one).
    with threadpool_limits(1, user_api="blas"):
        return _calibrate(session, method, options)


def _calibrate(session: Session, method: Method, options: Options) -> Calibration:
    plan = MotionPlan.of(session, options.tolerances)
    try:
        calibration = METHODS[method](session, plan, options)
    except DegenerateError as error:
        message = str(error)
        reading = diagnose(session, options.tolerances, refused=True) if method == Method.REFINED else None
        if reading:  # a wrong reading of the poses is named, not only the refusal it leads to
            message += f"; {reading}"
        if session.setup == Setup.EYE_TO_HAND:
            message += f" ({EYE_TO_HAND_TERMS})"
        if message == str(error):
            raise
        raise DegenerateError(message) from None
    calibration = replace(calibration, setup=session.setup)
    if method != Method.REFINED and options.folds is not None:  # refined predicts within its own stages
        calibration = replace(calibration, prediction=cross_validate_method(session, options, METHODS[method]))
    if calibration.residuals is None:
        residuals, points = evaluate_residuals(session, calibration)
        calibration = replace(calibration, residuals=residuals, points_scene=points)
    warnings = plan_warnings(session, plan, calibration, options.pixel_noise_px)
    warnings += [CalibrationWarning(WarningKind.STRUCTURE, note) for note in structure_notes(calibration, options.thresholds)]
    verdict, reasons = judge(calibration, pixel_noise_px=options.pixel_noise_px, thresholds=options.thresholds)
    if method != Method.REFINED and verdict == Verdict.GOOD:
        bias = _linear_bias(session, plan, calibration, options)
        if bias:
            verdict, reasons = Verdict.POOR, [bias]
    if verdict == Verdict.FAILED:  # a wrong reading of the poses is named, not absorbed (a failed calibration
        # is as good as refused: a reading that calibrates where the session's own does not is named too)
        reading = diagnose(session, options.tolerances, refused=True)
        if reading:
            reasons.append(reading)
    return replace(calibration, warnings=(*calibration.warnings, *warnings), verdict=verdict,
                   verdict_reasons=tuple(reasons), image_size=tuple(session.image_size),
                   point_names=tuple(session.point_names), session_source=session.source)


#: A linear estimate this many of the maximum-likelihood fit's standard errors from it is biased by its equations.
LINEAR_BIAS_SE = 3.0


def _linear_bias(session: Session, plan: MotionPlan, calibration: Calibration, options: Options) -> str | None:
    """The linear methods give no standard errors, and their equations (the paper's equal depths, one equation
    solved after the other) bias them: the maximum-likelihood fit of the same data (exact poses, the same lens,
    started from the linear estimate) says by how much, in its standard errors; None when it is within
    :data:`LINEAR_BIAS_SE` of them or cannot be computed."""
    refine = RefineOptions(pixel_noise_px=options.pixel_noise_px, tolerances=options.tolerances,
                           thresholds=options.thresholds, folds=None, distortion=calibration.distortion.model,
                           robot_noise=None, skew=bool(calibration.intrinsics.skew),
                           prior=Prior(calibration.K, calibration.T_mount_camera))
    try:
        reference = solve_refined(session, plan, refine)
    except (DegenerateError, InputError):
        return None
    if reference.uncertainty is None:
        return None
    std = reference.uncertainty.std
    ours, theirs = calibration.intrinsics, reference.intrinsics
    gaps = {name: (getattr(ours, name), getattr(theirs, name), std[name]) for name in ("fu", "fv", "u0", "v0")}
    rotation = rotation_difference_deg(calibration.T_mount_camera[:3, :3], reference.T_mount_camera[:3, :3])
    translation = float(np.linalg.norm(calibration.T_mount_camera[:3, 3] - reference.T_mount_camera[:3, 3]))
    ratios = {name: abs(a - b) / se for name, (a, b, se) in gaps.items() if se > 0}
    ratios["rotation"] = rotation / max(reference.uncertainty.rotation_std_deg, 1e-12)
    ratios["translation"] = translation / max(reference.uncertainty.translation_std, 1e-300)
    worst = max(ratios, key=ratios.get)
    if not ratios[worst] > LINEAR_BIAS_SE:
        return None
    if worst in gaps:
        a, b, se = gaps[worst]
        detail = f"{worst} {a:.1f} against {b:.1f} +- {se:.2g} px"
    elif worst == "rotation":
        detail = f"the hand-eye rotation {rotation:.3g} deg from it, +- {reference.uncertainty.rotation_std_deg:.2g} deg"
    else:
        detail = (f"the hand-eye translation {translation:.3g} {session.length_unit} from it, "
                  f"+- {reference.uncertainty.translation_std:.2g} {session.length_unit}")
    return (f"the {calibration.method} estimate lies {ratios[worst]:.1f} standard errors from the maximum-likelihood "
            f"fit of the same data ({detail}): the linear equations' assumptions bias it, and it has no standard "
            "errors of its own; use --method refined (the default)")


#: How the motion words of a refusal read for an eye-to-hand session (docs/conventions.md).
EYE_TO_HAND_TERMS = ("eye-to-hand: a pure translation is one of the flange, as for eye-in-hand; any rotation of the "
                     "flange counts as a rotating motion; a pure rotation is a rotation of the flange about the robot "
                     "base's origin")
