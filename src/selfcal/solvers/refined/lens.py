"""The lens stage of method ``refined`` (``distortion="auto"``, the default): the lens model chosen from the data.

The candidates ``none``, ``k1``, ``k1k2`` and ``k1k2p1p2`` are refined in turn, each started from the
previous one's solution (its points and pose corrections too), to a tolerance that is enough to compare
them (:data:`SCREENING_FTOL`); the pipeline then refines the chosen one to the end. Each is scored by the
Bayesian information criterion

    BIC_m = RSS_m / sigma^2 + k_m ln(n),

``RSS_m`` the sum of the squared pixel residuals, ``n`` the image coordinates, ``k_m`` the model's
coefficients and ``sigma`` the image noise: the larger of the expected pixel noise and the richest
determined model's estimate, so that neither an optimistic expectation nor exact data lets every small
improvement count. A model is eligible only when the data determine each of its coefficients
(``|value| >= DETERMINED x`` its standard error) and its fit converged; of the eligible models the lowest
BIC wins (:class:`~selfcal.fit_report.LensChoice` carries every model's score). The eligible models then go on
to the choice by held-out prediction (:mod:`selfcal.solvers.refined.pipeline`), the criterion a pre-screen.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from selfcal.camera import DistortionModel
from selfcal.errors import DegenerateError
from selfcal.fit_report import LensChoice
from selfcal.noise import NoiseModel
from selfcal.session import Session
from selfcal.solvers.engine.model import ModelSpec
from selfcal.solvers.refined.fit import Fit, FitSummary, Start, fit, refit, summarise

#: The models tried, simplest first.
CANDIDATES = (DistortionModel.NONE, DistortionModel.K1, DistortionModel.K1K2, DistortionModel.K1K2P1P2)
#: A coefficient counts as determined when its value is at least this many standard errors.
DETERMINED = 3.0
#: The candidates are refined until the cost decreases by less than this (relative), the chosen one then to
#: the end: a relative cost error of 1e-6 moves a score by about 1e-6 n, far below the ln(n) per coefficient
#: that separates the models.
SCREENING_FTOL = 1e-6


def determined(fitted: Fit, summary: FitSummary) -> bool:
    """Whether every free distortion coefficient is at least :data:`DETERMINED` standard errors."""
    std = summary.uncertainty.std
    return all(abs(value) >= DETERMINED * std.get(name, np.inf)
               for name, value in fitted.model.distortion(fitted.x).as_dict().items())


def choose_lens(session: Session, start: Start, spec_of: Callable[[DistortionModel], ModelSpec],
                noise: NoiseModel) -> tuple[LensChoice, dict[DistortionModel, Fit]]:
    """Refine every candidate from ``start`` at the stated ``noise`` (a :class:`~selfcal.noise.NoiseModel`;
    ``spec_of`` gives each candidate's model) and choose one by the information criterion; every candidate's fit,
    at :data:`SCREENING_FTOL`."""
    fits: list[tuple[Fit, FitSummary]] = []
    for model in CANDIDATES:
        try:
            current = (fit(session, start, spec_of(model), noise, SCREENING_FTOL) if not fits
                       else refit(fits[-1][0], spec_of(model), ftol=SCREENING_FTOL))
        except DegenerateError:
            if not fits:
                raise
            break  # more coefficients than the observations carry
        fits.append((current, summarise(current, session)))
    ok = [f.result.success and determined(f, summary) for f, summary in fits]
    ok[0] = ok[0] or not any(ok)  # the simplest model when none is determined
    eligible = [summary for (_, summary), good in zip(fits, ok) if good]
    sigma = max(noise.pixel_px, eligible[-1].noise_estimate_px)
    scores = {}
    for f, summary in fits:
        n = 2 * summary.residuals.count
        rss = summary.residuals.rms_px ** 2 * n
        scores[str(f.model.spec.distortion)] = float(rss / sigma ** 2 + len(f.model.spec.distortion_names) * np.log(n))
    best = min(range(len(fits)), key=lambda i: scores[str(fits[i][0].model.spec.distortion)] if ok[i] else np.inf)
    undetermined = tuple(f.model.spec.distortion for (f, _), good in zip(fits, ok) if not good)
    return (LensChoice(fits[best][0].model.spec.distortion, scores, undetermined),
            {f.model.spec.distortion: f for f, _ in fits})
