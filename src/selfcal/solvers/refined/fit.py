"""The start and the fit stages of method ``refined`` (:mod:`selfcal.solvers.refined.pipeline`).

**Start** (:func:`find_start`): the user's priors, method ``linear``, or (without enough pure translations and
rotations) the global search of :mod:`selfcal.solvers.refined.global_start`.

**Fit** (:func:`fit`, :func:`refit`): triangulate every point from every station that sees it, then minimise the
reprojection error of all observations (general motions included) over the intrinsics, distortion, hand-eye
transform and points with Levenberg-Marquardt on the block normal equations of
:mod:`selfcal.solvers.engine.normal_equations` (the points eliminated, so time and memory grow linearly with
them; robust losses by iteratively reweighted least squares) and the analytic Jacobian of
:mod:`selfcal.solvers.engine.model`, for one lens model at one stated noise. :func:`summarise` gives what the
later stages and the result read of a fit: the covariance is the inverse Gauss-Newton normal matrix at the
optimum, from the same reduced system, scaled by the residual variance; with robot noise only the image share is
scaled (:func:`selfcal.solvers.engine.variance_components.pixel_share`): the robot's stated noise is not
something the image residuals measure.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from selfcal.camera import Distortion
from selfcal.errors import DegenerateError
from selfcal.fit_report import (Choice, LensChoice, NoiseEstimate, Outlier, Prediction, ResidualStructure, StartKind,
                                StartReport, VarianceComponent)
from selfcal.motions import MotionPlan
from selfcal.noise import Loss, NoiseModel
from selfcal.result import CalibrationWarning, Downweighted, Residuals, Uncertainty, WarningKind, listed
from selfcal.session import Session
from selfcal.solvers.engine.lm import LMResult
from selfcal.solvers.engine.model import ModelSpec, Observations, ReprojectionModel
from selfcal.solvers.engine.robust import fit_reprojection, robust_weight
from selfcal.solvers.engine.triangulation import triangulate_points
from selfcal.solvers.engine.uncertainty import calibration_covariance
from selfcal.solvers.engine.variance_components import GroupSystem, pixel_share
from selfcal.solvers.judge.plan import check_flange_moves, points_outside_image
from selfcal.solvers.judge.residual_structure import residual_structure
from selfcal.solvers.linear import solve_linear
from selfcal.solvers.options import Prior
from selfcal.solvers.refined.global_start import global_start
from selfcal.solvers.refined.outlier_test import suspects

#: Median length of a 2-D standard Gaussian vector, sqrt(2 ln 2).
MEDIAN_2D_GAUSSIAN = float(np.sqrt(2 * np.log(2)))


@dataclass(frozen=True)
class Start:
    """Where the refinement begins.

    Attributes
    ----------
    K : numpy.ndarray, shape (3, 3)
    distortion : Distortion
    T_mount_camera : numpy.ndarray, shape (4, 4)
    warnings : tuple of CalibrationWarning
        The start's own (the linear method's, or the points outside the image).
    report : StartReport
    """

    K: np.ndarray
    distortion: Distortion
    T_mount_camera: np.ndarray
    warnings: tuple[CalibrationWarning, ...]
    report: StartReport


def find_start(session: Session, plan: MotionPlan, prior: Prior | None) -> Start:
    """The start of ``session``'s refinement: ``prior``, the linear method, or the global search."""
    if prior is not None:
        return Start(prior.K, prior.distortion, prior.T_mount_camera, tuple(points_outside_image(session)),
                     StartReport(StartKind.PRIOR))
    if len(plan.translations) >= 3 and len(plan.rotating) >= 2:
        try:
            linear = solve_linear(session, plan)
            return Start(linear.K, Distortion(), linear.T_mount_camera, linear.warnings, StartReport(StartKind.LINEAR))
        except DegenerateError:
            pass  # coplanar translations, parallel axes: the global search still may start it
    check_flange_moves(plan, "no start for the refinement")
    found = global_start(session)
    return Start(found.K, Distortion(), found.T_mount_camera, tuple(points_outside_image(session)), found.report())


@dataclass(frozen=True)
class Fit:
    """A refinement of one lens model at one stated noise.

    Attributes
    ----------
    model : ReprojectionModel
        Its points are the session's points where ``used`` is set, in order.
    result : LMResult
    used : numpy.ndarray of bool, shape (N,)
        The session's points the model carries (seen at two or more stations).
    noise : NoiseModel
        The stated noise it was weighted with (its loss and loss scale too).
    start : Start
    warnings : tuple of CalibrationWarning
        The start's, and the points it could not use.
    """

    model: ReprojectionModel
    result: LMResult
    used: np.ndarray
    noise: NoiseModel
    start: Start
    warnings: tuple[CalibrationWarning, ...]

    @property
    def x(self) -> np.ndarray:
        return self.result.x


def lm(model: ReprojectionModel, x0: np.ndarray, noise: NoiseModel, ftol: float,
       max_iterations: int = 200) -> LMResult:
    """Levenberg-Marquardt of ``model`` from ``x0``, weighted with ``noise`` (its loss at its scale)."""
    return fit_reprojection(model, x0, noise.loss, noise.loss_scale_px / model.spec.pixel_noise_px, ftol,
                            max_iterations)


def fit(session: Session, start: Start, spec: ModelSpec, noise: NoiseModel, ftol: float = 1e-12) -> Fit:
    """Refine ``start`` on every observation of ``session`` until the cost decreases by less than ``ftol``
    (relative); ``spec`` is weighted with ``noise`` (:meth:`ModelSpec.of`)."""
    K0 = start.K
    if not spec.skew:
        K0 = K0.copy()
        K0[0, 1] = 0.0
    T_scene_camera = session.T_scene_mount @ start.T_mount_camera
    points0 = triangulate_points(K0, start.distortion.vector, T_scene_camera, session.points_px)
    used = np.all(np.isfinite(points0), axis=1)
    if not used.any():
        raise DegenerateError("no point is seen at two stations: nothing to refine on")
    observations = Observations.from_points(session.points_px[:, used], session.T_base_flange)
    model = ReprojectionModel(spec, observations, start.T_mount_camera[:3, :3])
    check_redundancy(model)
    x0 = model.pack(K0, start.distortion, start.T_mount_camera, points0[used])
    warnings = start.warnings
    if not used.all():
        unused = [session.point_names[k] for k in np.flatnonzero(~used)]
        warnings += (CalibrationWarning(
            WarningKind.UNUSED_POINTS, f"{len(unused)} point(s) ({listed(unused)}) are seen at fewer than two "
            "stations; refinement does not use them"),)
    return Fit(model, lm(model, x0, noise, ftol), used, noise, start, warnings)


def refit(previous: Fit, spec: ModelSpec, noise: NoiseModel | None = None, *, ftol: float = 1e-12,
          x: np.ndarray | None = None) -> Fit:
    """Refine again, warm: from ``previous``'s solution (or from ``x`` in its parameters), its points and pose
    corrections too, with another lens model or noise (default ``previous.noise``)."""
    old, x = previous.model, previous.x if x is None else x
    noise = previous.noise if noise is None else noise
    model = ReprojectionModel(spec, old.obs, old.R_mount_camera0, old.fixed)
    check_redundancy(model)
    x0 = model.pack(old.K(x), old.distortion(x), old.T_mount_camera(x), old.points(x), old.pose_corrections(x))
    return Fit(model, lm(model, x0, noise, ftol), previous.used, noise, previous.start, previous.warnings)


def check_redundancy(model: ReprojectionModel) -> None:
    """Refuse a model with no more image coordinates than free parameters."""
    n_free = model.size - (6 * model.n_stations if model.spec.robot_noise else 0)
    n_coordinates = model.obs.station.size * 2
    if n_coordinates <= n_free:
        raise DegenerateError(f"{n_coordinates} image coordinates for {model.n_calibration} calibration parameters "
                              f"and {3 * model.obs.n_points} point coordinates: more stations or points are needed")


@dataclass(frozen=True)
class FitSummary:
    """What the later stages and the result read of a fit.

    Attributes
    ----------
    uncertainty : Uncertainty
    residuals : Residuals
    residual_px : numpy.ndarray, shape (M, 2)
        Every observation's residual, predicted minus observed.
    point_index : numpy.ndarray of int, shape (M,)
        Each observation's point in the session.
    dof : int
    noise_estimate_px : float
        The image noise the residuals imply.
    variance_components : dict of str to VarianceComponent or None
        With robot noise.
    structure : ResidualStructure
    robust_noise_px : float
    """

    uncertainty: Uncertainty
    residuals: Residuals
    residual_px: np.ndarray
    point_index: np.ndarray
    dof: int
    noise_estimate_px: float
    variance_components: dict[str, VarianceComponent] | None
    structure: ResidualStructure
    robust_noise_px: float


def summarise(fitted: Fit, session: Session) -> FitSummary:
    """The covariance, residuals and noise of a fit (the module docstring)."""
    model, result, x = fitted.model, fitted.result, fitted.x
    robot = model.spec.robot_noise
    dof = 2 * model.obs.station.size - (model.size - (6 * model.n_stations if robot else 0))
    variance_factor = 2.0 * result.cost / dof
    normal, components = result.normal, None
    if robot:
        weights = None
        if fitted.noise.loss != Loss.LINEAR:
            weights = robust_weight(fitted.noise.loss, result.fun / (fitted.noise.loss_scale_px / model.spec.pixel_noise_px))
        normal, groups, variance_factor = pixel_share(GroupSystem.at(model, x, weights))
        components = {group: VarianceComponent(*values) for group, values in groups.items()}
    residual_px = model.pixel_residuals(x)
    point_index = np.flatnonzero(fitted.used)[model.obs.point]
    return FitSummary(
        uncertainty=calibration_covariance(normal, model, 1.0 if robot else variance_factor),
        residuals=Residuals.from_observations(residual_px, model.obs.station, point_index, session),
        residual_px=residual_px, point_index=point_index, dof=int(dof),
        noise_estimate_px=float(model.spec.pixel_noise_px * np.sqrt(variance_factor)), variance_components=components,
        structure=residual_structure(residual_px, model.obs.uv, model.K(x)[:2, 2], model.obs.station),
        robust_noise_px=float(np.median(np.linalg.norm(residual_px, axis=1)) / MEDIAN_2D_GAUSSIAN))


def suspects_of(fitted: Fit, summary: FitSummary, session: Session) -> tuple[Outlier, ...]:
    """The observations of a linear-loss fit that fail the outlier test (:mod:`.outlier_test`), worst first."""
    return suspects(fitted.model, fitted.x, fitted.result.normal, session, summary.point_index)


def downweighted_of(fitted: Fit, summary: FitSummary, session: Session) -> tuple[Downweighted, ...]:
    """The observations a robust loss weighs down (scaled residual above 1), largest first."""
    loss, scale = fitted.noise.loss, fitted.noise.loss_scale_px
    if loss == Loss.LINEAR:
        return ()
    size = np.linalg.norm(summary.residual_px, axis=1) / scale
    weight = robust_weight(loss, size)
    station = fitted.model.obs.station
    return tuple(Downweighted(session.names[station[e]], session.point_names[summary.point_index[e]],
                              float(size[e] * scale), float(weight[e]))
                 for e in np.argsort(-size) if size[e] > 1)


@dataclass(frozen=True)
class Solved:
    """Stages 1-4 of the pipeline (:mod:`.pipeline`) on one session.

    Attributes
    ----------
    session : Session
        The session fitted.
    fit : Fit
    summary : FitSummary
    lens : LensChoice or None
    noise : NoiseEstimate or None
    suspects : tuple of Outlier
        With the linear loss: the observations that fail the outlier test.
    warnings : tuple of CalibrationWarning
    prediction : Prediction or None
        The fit's held-out prediction.
    choice : Choice or None
        With automatic settings: the candidates and the one chosen.
    """

    session: Session
    fit: Fit
    summary: FitSummary
    lens: LensChoice | None
    noise: NoiseEstimate | None
    suspects: tuple[Outlier, ...]
    warnings: tuple[CalibrationWarning, ...]
    prediction: Prediction | None = None
    choice: Choice | None = None
