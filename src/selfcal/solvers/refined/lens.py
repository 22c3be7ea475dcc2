"""``distortion="auto"`` (the default of method ``refined``): the lens model chosen from the data.

The candidates ``none``, ``k1``, ``k1k2`` and ``k1k2p1p2`` are refined in turn, each started from the
previous one's solution (its points and pose corrections too), to a tolerance that is enough to compare
them (:data:`SCREENING_FTOL`); the chosen one is then refined to the end. Each is scored by the Bayesian
information criterion

    BIC_m = RSS_m / sigma^2 + k_m ln(n),

``RSS_m`` the sum of the squared pixel residuals, ``n`` the image coordinates, ``k_m`` the model's
coefficients and ``sigma`` the image noise: the larger of the expected pixel noise and the richest
determined model's estimate, so that neither an optimistic expectation nor exact data lets every small
improvement count. A model is eligible only when the data determine each of its coefficients
(``|value| >= DETERMINED x`` its standard error) and its fit converged; of the eligible models the lowest
BIC wins. The calibration names the chosen model and carries every model's score
(:attr:`selfcal.result.FitReport.distortion_scores`).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from selfcal.camera import DistortionModel
from selfcal.errors import DegenerateError
from selfcal.motions import MotionPlan
from selfcal.result import Calibration
from selfcal.session import Session
from selfcal.solvers.options import AUTO_DISTORTION, Options, RefineOptions
from selfcal.solvers.refined.fit import Refinement, fit_refined, to_calibration

#: The models tried, simplest first.
CANDIDATES = (DistortionModel.NONE, DistortionModel.K1, DistortionModel.K1K2, DistortionModel.K1K2P1P2)
#: A coefficient counts as determined when its value is at least this many standard errors.
DETERMINED = 3.0
#: The candidates are refined until the cost decreases by less than this (relative), the chosen one then to
#: the end: a relative cost error of 1e-6 moves a score by about 1e-6 n, far below the ln(n) per coefficient
#: that separates the models.
SCREENING_FTOL = 1e-6


def residual_sum_of_squares(calibration: Calibration) -> tuple[float, int]:
    """``RSS`` in px^2 and the number of image coordinates of a refined calibration."""
    n = 2 * calibration.residuals.count
    return calibration.residuals.rms_px ** 2 * n, n


def determined(calibration: Calibration) -> bool:
    """Whether every free distortion coefficient is at least :data:`DETERMINED` standard errors."""
    std = calibration.uncertainty.std
    return all(abs(value) >= DETERMINED * std.get(name, np.inf) for name, value in calibration.distortion.as_dict().items())


def solve_refined_any(session: Session, plan: MotionPlan, options: Options = RefineOptions()) -> Calibration:
    """Method ``refined`` with a fixed distortion model, or the model chosen as the module docstring says,
    at stated noise."""
    return choose_lens(session, plan, options)[0]


def choose_lens(session: Session, plan: MotionPlan, options: Options = RefineOptions(),
                start: Refinement | None = None, *, polish: bool = True) -> tuple[Calibration, Refinement]:
    """:func:`solve_refined_any`, with the chosen model's refinement (warm-started from ``start``); without
    ``polish`` the chosen model's fit is left at the screening tolerance (for a caller that refines it
    again)."""
    options = RefineOptions.of(options)
    if options.distortion != AUTO_DISTORTION:
        refinement = fit_refined(session, plan, options, start)
        return to_calibration(session, plan, options, refinement), refinement
    fits: list[tuple[Calibration, Refinement]] = []
    for model in CANDIDATES:
        model_options = dataclasses.replace(options, distortion=model)
        try:
            start = fit_refined(session, plan, model_options, start, ftol=SCREENING_FTOL)
        except DegenerateError:
            if not fits:
                raise
            break  # more coefficients than the observations carry
        fits.append((to_calibration(session, plan, model_options, start), start))
    ok = [fit.fit.converged and determined(fit) for fit, _ in fits]
    ok[0] = ok[0] or not any(ok)  # the simplest model when none is determined
    eligible = [fit for (fit, _), good in zip(fits, ok) if good]
    sigma = max(options.pixel_noise_px, eligible[-1].fit.noise_estimate_px)
    scores = {}
    for fit, _ in fits:
        rss, n = residual_sum_of_squares(fit)
        scores[str(fit.distortion.model)] = float(rss / sigma ** 2 + len(fit.distortion.model.names) * np.log(n))
    best = min(range(len(fits)), key=lambda i: scores[str(fits[i][0].distortion.model)] if ok[i] else np.inf)
    undetermined = [str(fit.distortion.model) for (fit, _), good in zip(fits, ok) if not good]
    calibration, refinement = fits[best]
    if polish:
        options = dataclasses.replace(options, distortion=calibration.distortion.model)
        refinement = fit_refined(session, plan, options, refinement)
        calibration = to_calibration(session, plan, options, refinement)
    report = dataclasses.replace(calibration.fit, distortion_choice="auto", distortion_scores=scores,
                                 distortion_undetermined=tuple(undetermined))
    return dataclasses.replace(calibration, fit=report), refinement
