"""Method ``refined`` on one page: maximum likelihood on the reprojection error of every station and point, with
its automatic choices and its screening.

The stages, in order (each in its own module, each returning its own record):

1. **start** (:func:`~.fit.find_start`): the priors, method ``linear``, or the global search without pure
   translations -> :class:`~.fit.Start`;
2. **fit** (:func:`~.fit.fit`): Levenberg-Marquardt of one lens model at one stated noise -> :class:`~.fit.Fit`;
3. **lens** (:func:`~.lens.choose_lens`, ``distortion="auto"``): the candidates fitted in turn and one chosen by
   an information criterion -> :class:`~selfcal.fit_report.LensChoice`; the chosen one refined to the end;
4. **noise** (:func:`~.noise.estimate_noise`, ``robot_noise="auto"``): the image and pose noise estimated by
   variance components, the fit refined at the estimates -> :class:`~selfcal.fit_report.NoiseEstimate`;
5. **screen** (:func:`~.screening.screen`, linear loss): wrong correspondences left out, stages 1-4 run again on
   the session without them -> :class:`~.screening.Screening`.

:func:`solve_refined` attaches every record to the :class:`~selfcal.result.Calibration` once, in
:func:`_calibration`; no stage writes another's fields.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from selfcal.camera import DistortionModel, Intrinsics
from selfcal.fit_report import FitReport
from selfcal.motions import MotionPlan
from selfcal.noise import Loss, NoiseModel
from selfcal.result import Calibration, Method
from selfcal.session import Session
from selfcal.solvers.engine.model import ModelSpec
from selfcal.solvers.options import AUTO_DISTORTION, Options, RefineOptions
from selfcal.solvers.refined.fit import Solved, downweighted_of, find_start, fit, refit, summarise, suspects_of
from selfcal.solvers.refined.lens import choose_lens
from selfcal.solvers.refined.noise import START_ROBOT_NOISE, estimate_noise
from selfcal.solvers.refined.screening import Screening, screen


def solve_refined(session: Session, plan: MotionPlan, options: Options = RefineOptions(), *,
                  screened: bool = True) -> Calibration:
    """Method ``refined`` (the module docstring); without ``screened`` no observation is left out.

    Parameters
    ----------
    session : Session
    plan : MotionPlan
        The session's motions, classified.
    options : RefineOptions
        Skew, lens model, loss, noise and prior.
    """
    options = RefineOptions.of(options)
    solved = _solve(session, plan, options)
    screening = Screening()
    if screened and options.loss == Loss.LINEAR:
        solved, screening = screen(session, options, solved, lambda s, o: _solve(s, plan, o))
    return _calibration(plan, solved, screening)


def _solve(session: Session, plan: MotionPlan, options: RefineOptions) -> Solved:
    """Stages 1-4."""
    noise = options.noise
    stated = replace(noise, robot=START_ROBOT_NOISE) if noise.estimated else noise

    def spec(distortion: DistortionModel, weighted: NoiseModel) -> ModelSpec:
        return ModelSpec.of(weighted, session.length_unit, skew=options.skew, distortion=distortion,
                            setup=session.setup)

    start = find_start(session, plan, options.prior)  # 1
    lens = None
    if options.distortion == AUTO_DISTORTION:  # 3, over 2
        lens, fitted = choose_lens(session, start, lambda model: spec(model, stated), stated)
        if not noise.estimated:
            fitted = refit(fitted, spec(lens.chosen, stated))
    else:  # 2
        fitted = fit(session, start, spec(options.distortion, stated), stated)
    estimate, warnings = None, fitted.warnings
    if noise.estimated:  # 4
        chosen = fitted.model.spec.distortion
        estimate, fitted, summary, noise_warnings = estimate_noise(session, fitted, lambda n: spec(chosen, n))
        warnings += noise_warnings
    else:
        summary = summarise(fitted, session)
    suspects = suspects_of(fitted, summary, session) if noise.loss == Loss.LINEAR else ()
    return Solved(session, fitted, summary, lens, estimate, suspects, warnings)


def _calibration(plan: MotionPlan, solved: Solved, screening: Screening) -> Calibration:
    """The result: the fit's calibration with every stage's record attached."""
    fitted, summary, session = solved.fit, solved.summary, solved.session
    model, x = fitted.model, fitted.x
    report = FitReport(
        converged=bool(fitted.result.success), iterations=int(fitted.result.nfev), dof=summary.dof,
        noise_estimate_px=summary.noise_estimate_px, pixel_noise_px=fitted.noise.pixel_px, loss=fitted.noise.loss,
        loss_scale_px=fitted.noise.loss_scale_px, skew=model.spec.skew, distortion=model.spec.distortion,
        robot_noise=fitted.noise.robot, start=fitted.start.report, lens=solved.lens, noise=solved.noise,
        variance_components=summary.variance_components, structure=summary.structure,
        robust_noise_px=summary.robust_noise_px, suspects=solved.suspects, outliers=screening.outliers)
    points_scene = np.full((fitted.used.size, 3), np.nan)
    points_scene[fitted.used] = model.points(x)
    return Calibration(
        method=Method.REFINED, intrinsics=Intrinsics.from_K(model.K(x)), T_mount_camera=model.T_mount_camera(x),
        length_unit=session.length_unit, reference=session.reference, motion_groups=plan.groups(),
        warnings=solved.warnings + screening.warnings, distortion=model.distortion(x),
        uncertainty=summary.uncertainty, residuals=summary.residuals,
        downweighted=downweighted_of(fitted, summary, session), points_scene=points_scene, fit=report)
