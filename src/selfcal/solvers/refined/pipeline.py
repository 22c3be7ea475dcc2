"""Method ``refined`` on one page: maximum likelihood on the reprojection error of every station and point, with
its automatic choices and its screening.

The stages, in order (each in its own module, each returning its own record):

1. **start** (:func:`~.fit.find_start`): the priors, method ``linear``, or the global search without pure
   translations -> :class:`~.fit.Start`;
2. **fit** (:func:`~.fit.fit`): Levenberg-Marquardt of one lens model at one stated noise -> :class:`~.fit.Fit`;
3. **lens** (:func:`~.lens.choose_lens`, ``distortion="auto"``): the candidates fitted in turn, scored by an
   information criterion, the undetermined ones left out -> :class:`~selfcal.fit_report.LensChoice`;
4. **noise** (:func:`~.noise.estimate_noise`, ``robot_noise="auto"``): the image and pose noise estimated by
   variance components, the fit refined at the estimates -> :class:`~selfcal.fit_report.NoiseEstimate`;
5. **choose** (:func:`~.choice.choose`): every candidate (the lens models, with exact poses, a typical robot's noise
   and the estimate) cross-validated by station and one chosen by its held-out error ->
   :class:`~selfcal.fit_report.Choice` and the :class:`~selfcal.fit_report.Prediction` of the chosen one (a single
   setting is only cross-validated; ``folds=None`` skips it, the in-sample choice kept);
6. **screen** (:func:`~.screening.screen`, linear loss): wrong correspondences left out, stages 1-5 run again on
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
from selfcal.solvers.refined.choice import choose, lens_sensitivity
from selfcal.solvers.refined.crossval import cross_validate
from selfcal.solvers.refined.fit import (Solved, Start, downweighted_of, find_start, fit, refit, summarise,
                                         suspects_of)
from selfcal.solvers.refined.lens import choose_lens
from selfcal.solvers.refined.noise import START_ROBOT_NOISE, estimate_noise
from selfcal.solvers.refined.screening import Screening, impossible_observations, screen, without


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
    impossible, warnings = impossible_observations(session) if screened else ([], ())
    session = without(session, impossible)
    start = find_start(session, plan, options.prior)  # 1
    solved = _solve(session, plan, options, start)
    screening = Screening()
    if screened and options.loss == Loss.LINEAR:
        # the same session (a robust loss tried on it) keeps its start; one without observations starts anew,
        # since a wrong observation may have spoilt the start
        solved, screening = screen(session, options, solved,
                                   lambda s, o: _solve(s, plan, o, start if s is session else None))
    screening = Screening((*impossible, *screening.outliers), warnings + screening.warnings)
    return _calibration(plan, solved, screening)


def _solve(session: Session, plan: MotionPlan, options: RefineOptions, start: Start | None = None) -> Solved:
    """Stages 1-5 (the module docstring), from ``start`` when given (stage 1 depends on the session alone)."""
    noise = options.noise
    stated = replace(noise, robot=START_ROBOT_NOISE) if noise.estimated else noise

    def spec(distortion: DistortionModel, weighted: NoiseModel) -> ModelSpec:
        return ModelSpec.of(weighted, session.length_unit, skew=options.skew, distortion=distortion,
                            setup=session.setup)

    if start is None:
        start = find_start(session, plan, options.prior)  # 1
    lens = None
    if options.distortion == AUTO_DISTORTION:  # 3, over 2: the models the information criterion finds determined
        lens, chain = choose_lens(session, start, lambda model: spec(model, stated), stated)
        models = [model for model in chain if model not in lens.undetermined]
        preferred = chain[lens.chosen]
    else:  # 2
        preferred = fit(session, start, spec(options.distortion, stated), stated)
        models, chain = [options.distortion], {options.distortion: preferred}
    estimate, warnings = None, preferred.warnings
    validated = options.folds is not None
    fits, estimated = [], []
    if noise.estimated:  # 4: the noise estimated once, with the preferred lens model
        model = preferred.model.spec.distortion
        estimate, fitted, summary, noise_warnings = estimate_noise(session, preferred, lambda n: spec(model, n))
        warnings += noise_warnings
        # the candidates: exact poses and the typical robot noise with every lens model, the estimate with the one
        # it was estimated with (the in-sample choice, taken without cross-validation or when it cannot be made)
        if validated:
            for weighted in (replace(noise, robot=None), stated):
                fits += [refit(chain[m], spec(m, weighted), weighted) for m in models]
        fits.append(fitted)
        estimated = [False] * (len(fits) - 1) + [True]
    elif validated and len(models) > 1:
        fits = [refit(chain[m], spec(m, stated)) for m in models]
        estimated = [False] * len(fits)
    else:
        fits, estimated = [refit(preferred, spec(preferred.model.spec.distortion, stated)) if lens else preferred], [False]
    fallback = len(fits) - 1 if noise.estimated else models.index(lens.chosen) if len(fits) > 1 else 0
    choice, prediction, index = None, None, fallback  # 5: by held-out prediction
    determined = estimate is not None and not estimate.not_separable
    chosen = choose(session, fits, estimated, options.folds, determined=determined) if validated and len(fits) > 1 \
        else None
    if chosen is not None:
        choice, index, predictions = chosen
        prediction = predictions[index]
    fitted = fits[index]
    if validated and len(fits) == 1:
        prediction = cross_validate(fitted, session, options.folds)
    summary = summarise(fitted, session)
    if chosen is not None:
        warnings += lens_sensitivity(fits, predictions, estimated, index, summary.uncertainty, session.length_unit)
    suspects = suspects_of(fitted, summary, session) if noise.loss == Loss.LINEAR else ()
    return Solved(session, fitted, summary, lens, estimate, suspects, warnings, prediction, choice)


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
        robust_noise_px=summary.robust_noise_px, suspects=solved.suspects, outliers=screening.outliers,
        choice=solved.choice)
    points_scene = np.full((fitted.used.size, 3), np.nan)
    points_scene[fitted.used] = model.points(x)
    return Calibration(
        method=Method.REFINED, intrinsics=Intrinsics.from_K(model.K(x)), T_mount_camera=model.T_mount_camera(x),
        length_unit=session.length_unit, reference=session.reference, motion_groups=plan.groups(),
        warnings=solved.warnings + screening.warnings, distortion=model.distortion(x),
        uncertainty=summary.uncertainty, residuals=summary.residuals,
        downweighted=downweighted_of(fitted, summary, session), points_scene=points_scene, fit=report,
        prediction=solved.prediction)
