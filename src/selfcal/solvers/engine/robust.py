"""Robust losses (scipy's, by name) and the one Levenberg-Marquardt fit of the reprojection model that
method ``refined`` and its global start share."""

from __future__ import annotations

import numpy as np

from selfcal.solvers.engine.lm import levenberg_marquardt
from selfcal.solvers.engine.model import ReprojectionModel
from selfcal.solvers.engine.normal_equations import reprojection_normal
from selfcal.noise import Loss


def robust_weight(loss: Loss, z: np.ndarray) -> np.ndarray:
    """The weight ``rho'(z^2)`` that a robust loss gives a residual of scaled size ``z``."""
    s = z * z
    if loss == Loss.HUBER:
        return np.where(s <= 1, 1.0, 1 / np.sqrt(np.maximum(s, 1e-300)))
    if loss == Loss.SOFT_L1:
        return 1 / np.sqrt(1 + s)
    if loss == Loss.CAUCHY:
        return 1 / (1 + s)
    return np.ones_like(z)


def robust_rho(loss: Loss, s: np.ndarray) -> np.ndarray:
    """scipy's ``rho(s)`` of a squared scaled residual ``s``."""
    if loss == Loss.HUBER:
        return np.where(s <= 1, s, 2 * np.sqrt(np.maximum(s, 0.0)) - 1)
    if loss == Loss.SOFT_L1:
        return 2 * (np.sqrt(1 + s) - 1)
    if loss == Loss.CAUCHY:
        return np.log1p(s)
    return s


def fit_reprojection(model: ReprojectionModel, x0: np.ndarray, loss: Loss, scale: float, ftol: float = 1e-12,
                     max_iterations: int = 200):
    """Levenberg-Marquardt on the block normal equations of ``model`` from ``x0``; a robust loss of scale
    ``scale`` (whitened units) by iteratively reweighted least squares (see :mod:`selfcal.solvers.engine.lm`)."""
    if loss == Loss.LINEAR:
        return levenberg_marquardt(model.residuals, lambda x, r: reprojection_normal(model, x, residuals=r), x0,
                                   ftol=ftol, max_iterations=max_iterations)
    return levenberg_marquardt(
        model.residuals, lambda x, r: reprojection_normal(model, x, robust_weight(loss, r / scale), r), x0,
        cost=lambda r: 0.5 * scale ** 2 * float(np.sum(robust_rho(loss, (r / scale) ** 2))), ftol=ftol,
        max_iterations=max_iterations)
