"""Levenberg-Marquardt on the normal equations reaches the optimum scipy's solver finds."""

from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares

from selfcal.solvers.lm import levenberg_marquardt


def rosenbrock(x):
    return np.array([10 * (x[1] - x[0] ** 2), 1 - x[0]])


def rosenbrock_jacobian(x):
    return np.array([[-20 * x[0], 10.0], [-1.0, 0.0]])


def test_a_curved_valley_converges_to_its_minimum():
    fit = levenberg_marquardt(rosenbrock, rosenbrock_jacobian, np.array([-1.2, 1.0]))
    assert fit.success and np.allclose(fit.x, [1.0, 1.0], atol=1e-8) and fit.cost < 1e-20


def test_badly_scaled_curve_fit_matches_scipy():
    rng = np.random.default_rng(0)
    t = np.linspace(0, 10, 80)
    truth = np.array([2e3, 0.3, 1e-3])
    y = truth[0] * np.exp(-truth[1] * t) + truth[2] * t ** 2 + rng.normal(0, 1.0, t.size)

    def residuals(p):
        return p[0] * np.exp(-p[1] * t) + p[2] * t ** 2 - y

    def jacobian(p):
        return np.column_stack([np.exp(-p[1] * t), -p[0] * t * np.exp(-p[1] * t), t ** 2])

    x0 = np.array([1e3, 0.1, 0.0])
    ours = levenberg_marquardt(residuals, jacobian, x0)
    reference = least_squares(residuals, x0, jac=jacobian, method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15)
    assert ours.success
    assert np.allclose(ours.x, reference.x, rtol=1e-6)
    assert np.isclose(ours.cost, reference.cost, rtol=1e-9)
    assert np.allclose(ours.jac, jacobian(ours.x)) and np.allclose(ours.fun, residuals(ours.x))


def test_a_start_already_at_the_optimum_stops_at_once():
    fit = levenberg_marquardt(rosenbrock, rosenbrock_jacobian, np.array([1.0, 1.0]))
    assert fit.success and fit.nfev == 1 and np.array_equal(fit.x, [1.0, 1.0])
