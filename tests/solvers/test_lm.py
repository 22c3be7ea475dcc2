"""Levenberg-Marquardt on the normal equations reaches the optimum scipy's solver finds."""

from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares

from selfcal.solvers.engine.lm import levenberg_marquardt
from selfcal.solvers.engine.normal_equations import DenseNormal


def dense(jacobian):
    return lambda x, r: DenseNormal(jacobian(x), r)


def rosenbrock(x):
    return np.array([10 * (x[1] - x[0] ** 2), 1 - x[0]])


def rosenbrock_jacobian(x):
    return np.array([[-20 * x[0], 10.0], [-1.0, 0.0]])


def test_a_curved_valley_converges_to_its_minimum():
    fit = levenberg_marquardt(rosenbrock, dense(rosenbrock_jacobian), np.array([-1.2, 1.0]))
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
    ours = levenberg_marquardt(residuals, dense(jacobian), x0)
    reference = least_squares(residuals, x0, jac=jacobian, method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15)
    assert ours.success
    assert np.allclose(ours.x, reference.x, rtol=1e-6)
    assert np.isclose(ours.cost, reference.cost, rtol=1e-9)
    assert np.allclose(ours.fun, residuals(ours.x))


def test_a_start_already_at_the_optimum_stops_at_once():
    fit = levenberg_marquardt(rosenbrock, dense(rosenbrock_jacobian), np.array([1.0, 1.0]))
    assert fit.success and fit.nfev == 1 and np.array_equal(fit.x, [1.0, 1.0])


def test_a_robust_cost_by_reweighting_matches_scipys_robust_fit():
    rng = np.random.default_rng(1)
    t = np.linspace(0, 1, 60)
    y = 3.0 * t + 0.5 + rng.normal(0, 0.05, t.size)
    y[[5, 30, 47]] += [2.0, -3.0, 4.0]  # outliers

    def residuals(p):
        return p[0] * t + p[1] - y

    def jacobian(p):
        return np.column_stack([t, np.ones_like(t)])

    scale = 0.1

    def weighted(x, r):
        z = np.abs(r) / scale
        w = np.where(z <= 1, 1.0, 1 / np.maximum(z, 1e-300))
        return DenseNormal(np.sqrt(w)[:, None] * jacobian(x), np.sqrt(w) * r)

    def huber(r):
        s = (r / scale) ** 2
        return 0.5 * scale ** 2 * float(np.sum(np.where(s <= 1, s, 2 * np.sqrt(s) - 1)))

    ours = levenberg_marquardt(residuals, weighted, np.zeros(2), cost=huber, ftol=1e-15)
    reference = least_squares(residuals, np.zeros(2), jac=jacobian, loss="huber", f_scale=scale, xtol=1e-15,
                              ftol=1e-15, gtol=1e-15)
    assert ours.success and np.allclose(ours.x, reference.x, rtol=1e-8) and np.isclose(ours.cost, reference.cost)
