"""Method ``refined``: maximum likelihood on the reprojection error over every station and point.

Starts from method ``linear`` (or from priors when the session has no pure translations), triangulates
every point from every station that sees it, then minimises the reprojection error of all observations
(general motions included) over the intrinsics, distortion, hand-eye transform and points with
Levenberg-Marquardt on the block normal equations of :mod:`selfcal.solvers.engine.normal_equations` (the points
eliminated, so time and memory grow linearly with them; robust losses by iteratively reweighted least
squares) and the analytic Jacobian of :mod:`selfcal.solvers.engine.model`. The covariance is the inverse
Gauss-Newton normal matrix at the optimum, from the same reduced system, scaled by the residual variance;
with robot noise only the image share is scaled (:func:`selfcal.solvers.engine.variance_components.pixel_share`):
the robot's stated noise is not something the image residuals measure.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from selfcal.camera import Distortion, Intrinsics
from selfcal.errors import DegenerateError
from selfcal.motions import MotionPlan
from selfcal.result import Calibration, CalibrationWarning, Downweighted, FitReport, Residuals, WarningKind
from selfcal.session import Session
from selfcal.solvers.refined.global_start import global_start
from selfcal.solvers.linear.general import solve_linear
from selfcal.solvers.engine.lm import LMResult
from selfcal.solvers.engine.model import ModelSpec, Observations, ReprojectionModel
from selfcal.solvers.refined.outlier_test import suspects
from selfcal.solvers.options import AUTO_DISTORTION, AUTO_ROBOT_NOISE, Loss, Method, Prior, RefineOptions
from selfcal.solvers.engine.robust import fit_reprojection, robust_weight
from selfcal.solvers.judge.plan import check_flange_moves, points_outside_image
from selfcal.solvers.judge.residual_structure import residual_structure
from selfcal.solvers.engine.triangulation import triangulate_points
from selfcal.solvers.engine.uncertainty import calibration_covariance
from selfcal.solvers.engine.variance_components import GroupSystem, pixel_share
from selfcal.units import mm_to_length


#: Median length of a 2-D standard Gaussian vector, sqrt(2 ln 2).
MEDIAN_2D_GAUSSIAN = float(np.sqrt(2 * np.log(2)))


def _initial_calibration(session: Session, plan: MotionPlan, prior: Prior | None):
    """``K, distortion, T_flange_camera, warnings, start``: from the prior, the linear method, or (without
    enough pure translations and rotations) the global search of :mod:`selfcal.solvers.refined.global_start`."""
    if prior is not None:
        return prior.K, prior.distortion, prior.T_mount_camera, points_outside_image(session), {"kind": "prior"}
    if len(plan.translations) >= 3 and len(plan.rotating) >= 2:
        try:
            linear = solve_linear(session, plan)
            return linear.K, Distortion(), linear.T_mount_camera, list(linear.warnings), {"kind": "linear"}
        except DegenerateError:
            pass  # coplanar translations, parallel axes: the global search still may start it
    check_flange_moves(plan, "no start for the refinement")
    start = global_start(session)
    return start.K, Distortion(), start.T_mount_camera, points_outside_image(session), start.as_dict()


def refine(session: Session, K0: np.ndarray, T_flange_camera0: np.ndarray, *, spec: ModelSpec,
           loss: Loss = Loss.LINEAR, loss_scale_px: float = 1.0, distortion0: Distortion = Distortion(),
           ftol: float = 1e-12):
    """Refine a starting calibration on every observation of ``session`` (until the cost decreases by less
    than ``ftol``, relative).

    Returns
    -------
    model : ReprojectionModel
        Its points are the session's points where ``used_points`` is set, in order.
    fit : selfcal.solvers.engine.lm.LMResult
    used_points : numpy.ndarray of bool, shape (N,)
        Points that could be triangulated (seen at two or more stations).
    """
    loss = Loss.parse(loss)
    T_scene_camera = session.T_scene_mount @ T_flange_camera0
    points0 = triangulate_points(K0, distortion0.vector, T_scene_camera, session.points_px)
    used = np.all(np.isfinite(points0), axis=1)
    if not used.any():
        raise DegenerateError("no point is seen at two stations: nothing to refine on")
    observations = Observations.from_points(session.points_px[:, used], session.T_base_flange)
    model = ReprojectionModel(spec, observations, T_flange_camera0[:3, :3])
    _check_redundancy(model)
    x0 = model.pack(K0, distortion0, T_flange_camera0, points0[used])
    return model, fit_reprojection(model, x0, loss, loss_scale_px / spec.pixel_noise_px, ftol), used


def _check_redundancy(model: ReprojectionModel) -> None:
    n_free = model.size - (6 * model.n_stations if model.spec.robot_noise else 0)
    n_coordinates = model.obs.station.size * 2
    if n_coordinates <= n_free:
        raise DegenerateError(f"{n_coordinates} image coordinates for {model.n_calibration} calibration parameters "
                              f"and {3 * model.obs.n_points} point coordinates: more stations or points are needed")


@dataclass(frozen=True)
class Refinement:
    """A refined fit before it becomes a :class:`~selfcal.result.Calibration`.

    Attributes
    ----------
    model : ReprojectionModel
    fit : selfcal.solvers.engine.lm.LMResult
    used : numpy.ndarray of bool, shape (N,)
        The session's points the model carries.
    warnings : list of CalibrationWarning
        From the start (the linear method's).
    start : dict
        How the refinement was started (``kind``: ``linear``, ``prior`` or ``global``, and the global
        search's counts).
    """

    model: ReprojectionModel
    fit: LMResult
    used: np.ndarray
    warnings: list[CalibrationWarning]
    start: dict


def _spec(session: Session, options: RefineOptions) -> ModelSpec:
    if options.distortion == AUTO_DISTORTION:
        raise ValueError("fit_refined fits one distortion model; selfcal.solvers.refined.lens chooses the model")
    return ModelSpec.of(options.noise, session.length_unit, skew=options.skew, distortion=options.distortion,
                        setup=session.setup)


def fit_refined(session: Session, plan: MotionPlan, options: RefineOptions, start: Refinement | None = None,
                ftol: float = 1e-12) -> Refinement:
    """Refine from the linear method or ``options.prior``, or, warm, from an earlier refinement ``start``
    of the same session (its points and pose corrections too; its distortion model and noise may differ),
    until the cost decreases by less than ``ftol`` (relative)."""
    spec = _spec(session, options)
    scale = options.loss_scale_px / spec.pixel_noise_px
    if start is not None:
        old, x = start.model, start.fit.x
        model = ReprojectionModel(spec, old.obs, old.R_mount_camera0)
        _check_redundancy(model)
        x0 = model.pack(old.K(x), old.distortion(x), old.T_mount_camera(x), old.points(x), old.pose_corrections(x))
        return Refinement(model, fit_reprojection(model, x0, options.loss, scale, ftol), start.used, start.warnings,
                          start.start)
    K0, distortion0, T_flange_camera0, warnings, how = _initial_calibration(session, plan, options.prior)
    if not options.skew:
        K0 = K0.copy()
        K0[0, 1] = 0.0
    model, fit, used = refine(session, K0, T_flange_camera0, spec=spec, loss=options.loss,
                              loss_scale_px=options.loss_scale_px, distortion0=distortion0, ftol=ftol)
    if not used.all():
        warnings.append(CalibrationWarning(
            WarningKind.UNUSED_POINTS, "point(s) " + ", ".join(session.point_names[k] for k in np.flatnonzero(~used))
            + " are seen at fewer than two stations; refinement does not use them"))
    return Refinement(model, fit, used, warnings, how)


def _scatter_points(points: np.ndarray, used: np.ndarray) -> np.ndarray:
    out = np.full((used.size, 3), np.nan)
    out[used] = points
    return out


def _downweighted(loss: Loss, loss_scale_px: float, residual_px: np.ndarray, station: np.ndarray,
                  point: np.ndarray, session: Session) -> tuple[Downweighted, ...]:
    """The observations a robust loss weighs down (scaled residual above 1), largest first."""
    if loss == Loss.LINEAR:
        return ()
    size = np.linalg.norm(residual_px, axis=1) / loss_scale_px
    weight = robust_weight(loss, size)
    return tuple(Downweighted(session.names[station[e]], session.point_names[point[e]],
                              float(size[e] * loss_scale_px), float(weight[e]))
                 for e in np.argsort(-size) if size[e] > 1)


def solve_refined(session: Session, plan: MotionPlan, options: RefineOptions) -> Calibration:
    """Calibrate by maximum likelihood on the reprojection error, with standard errors, for one distortion
    model and stated noise (``"auto"`` for either: :mod:`selfcal.solvers.refined.noise`).

    Parameters
    ----------
    session : Session
    plan : MotionPlan
        The session's motions, classified.
    options : RefineOptions
        Skew, distortion model, loss, expected pixel noise, robot noise and prior.
    """
    return to_calibration(session, plan, options, fit_refined(session, plan, options))


def to_calibration(session: Session, plan: MotionPlan, options: RefineOptions, refinement: Refinement) -> Calibration:
    """The calibration, its standard errors, residuals and fit report of a refinement."""
    model, fit, used, warnings = refinement.model, refinement.fit, refinement.used, list(refinement.warnings)
    noise = model.spec.robot_noise
    x = fit.x
    n_obs = 2 * model.obs.station.size
    dof = n_obs - (model.size - (6 * model.n_stations if noise else 0))
    variance_factor = 2.0 * fit.cost / dof
    normal, components = fit.normal, None
    if noise:
        weights = None
        if options.loss != Loss.LINEAR:
            weights = robust_weight(options.loss, fit.fun / (options.loss_scale_px / model.spec.pixel_noise_px))
        normal, components, variance_factor = pixel_share(GroupSystem.at(model, x, weights))
    residual_px = model.pixel_residuals(x)
    point_index = np.flatnonzero(used)[model.obs.point]
    report = FitReport(converged=bool(fit.success), iterations=int(fit.nfev), dof=int(dof),
                       noise_estimate_px=float(options.pixel_noise_px * np.sqrt(variance_factor)),
                       pixel_noise_px=options.pixel_noise_px, loss=str(options.loss),
                       loss_scale_px=options.loss_scale_px, skew="free" if options.skew else "zero",
                       distortion=str(options.distortion),
                       robot_noise=None if options.robot_noise is None else (options.robot_noise.position_mm,
                                                                             options.robot_noise.rotation_deg),
                       variance_components=components, start=refinement.start,
                       structure=residual_structure(residual_px, model.obs.uv, model.K(x)[:2, 2], model.obs.station),
                       robust_noise_px=float(np.median(np.linalg.norm(residual_px, axis=1)) / MEDIAN_2D_GAUSSIAN),
                       suspects=suspects(model, x, fit.normal, session, point_index)
                       if options.loss == Loss.LINEAR else ())
    return Calibration(
        method=Method.REFINED, intrinsics=Intrinsics.from_K(model.K(x)), T_mount_camera=model.T_mount_camera(x),
        length_unit=session.length_unit, reference=session.reference, motion_groups=plan.groups(),
        warnings=tuple(warnings), distortion=model.distortion(x),
        uncertainty=calibration_covariance(normal, model, 1.0 if noise else variance_factor),
        residuals=Residuals.from_observations(residual_px, model.obs.station, point_index, session),
        downweighted=_downweighted(options.loss, options.loss_scale_px, residual_px, model.obs.station,
                                   point_index, session),
        points_scene=_scatter_points(model.points(x), used), fit=report,
    )
