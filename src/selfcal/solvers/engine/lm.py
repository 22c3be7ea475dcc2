"""Levenberg-Marquardt on the normal equations, for plain and robust losses.

scipy's trust-region solvers take a singular value decomposition of the whole Jacobian every iteration; with
many points and pose corrections that dominates the run time, and its cost grows with the cube of the
points. Here each iteration solves the column-equilibrated, damped normal equations that a
:mod:`selfcal.solvers.engine.normal_equations` system provides (by blocks, with the points eliminated, for the
reprojection model): exact gradient ``J^T r``, so the iteration converges to the same optimum.

A robust loss ``rho`` (scipy's, on every residual ``f_i`` with scale ``C``) is minimised by iteratively
reweighted least squares: each iteration weighs residual ``i`` by ``rho'((f_i / C)^2)``, which makes
``J^T W r`` the exact gradient of the robust cost ``0.5 sum C^2 rho((f_i / C)^2)``; steps are accepted
on that cost.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass
class LMResult:
    """What :func:`levenberg_marquardt` found.

    Attributes
    ----------
    x : numpy.ndarray
    fun : numpy.ndarray
        Residuals at ``x``.
    cost : float
        ``0.5 |fun|^2``, or the robust cost.
    nfev : int
        Residual evaluations.
    success : bool
    normal : object
        The normal equations at ``x`` (with the final weights), for the covariance.
    """

    x: np.ndarray
    fun: np.ndarray
    cost: float
    nfev: int
    success: bool
    normal: Any


# A trial step from a start far off (a prior focal length of 5 px) can overflow; its cost is then not finite and
# the step is refused, so numpy's overflow warning says nothing the loop does not handle.
@np.errstate(over="ignore", invalid="ignore")
def levenberg_marquardt(fun, normal_equations, x0: np.ndarray, *, cost=None, max_iterations: int = 200,
                        xtol: float = 1e-12, gtol: float = 1e-12, ftol: float = 1e-12) -> LMResult:
    """Minimise ``cost(fun(x))`` (default ``0.5 |fun(x)|^2``) from ``x0``.

    Parameters
    ----------
    fun : callable
        Residuals ``(m,)`` of ``x (n,)``.
    normal_equations : callable
        ``(x, r)`` to a system with ``scale (n,)``, a scaled ``gradient (n,)``, ``solve(damping)`` (the scaled
        step; ``numpy.linalg.LinAlgError`` when the damped system is not positive definite) and
        ``quadratic(step)`` (``step^T A step``): a :class:`~selfcal.solvers.engine.normal_equations.DenseNormal` or
        :class:`~selfcal.solvers.engine.normal_equations.BlockNormal`, weighted for a robust loss.
    x0 : numpy.ndarray
    cost : callable, optional
        The cost of residuals ``r``; ``0.5 r @ r`` when omitted.
    max_iterations : int
    xtol, gtol, ftol : float
        Stop when the scaled step, the scaled gradient or the relative decrease of the cost is below these.
    """
    cost = cost or (lambda r: 0.5 * float(r @ r))
    x = np.asarray(x0, dtype=float).copy()
    r = fun(x)
    current = cost(r)
    normal = normal_equations(x, r)
    damping = 1e-3
    evaluations = 1
    for _ in range(max_iterations):
        g = normal.gradient
        if np.max(np.abs(g)) < gtol * max(1.0, np.sqrt(2 * current)):
            return LMResult(x, r, current, evaluations, True, normal)
        while True:
            try:
                step_scaled = normal.solve(damping)
            except np.linalg.LinAlgError:
                damping *= 10
                if damping > 1e12:
                    return LMResult(x, r, current, evaluations, False, normal)
                continue
            x_new = x + step_scaled / normal.scale
            r_new = fun(x_new)
            evaluations += 1
            cost_new = cost(r_new)
            predicted = -(g @ step_scaled) - 0.5 * normal.quadratic(step_scaled)
            if np.isfinite(cost_new) and cost_new <= current:
                ratio = (current - cost_new) / predicted if predicted > 0 else 0.0
                converged = (np.linalg.norm(step_scaled) < xtol * (np.linalg.norm(x * normal.scale) + xtol)
                             or current - cost_new <= ftol * current)
                x, r, current = x_new, r_new, cost_new
                normal = normal_equations(x, r)
                damping = damping * max(1 / 3, 1 - (2 * ratio - 1) ** 3) if ratio > 0 else damping
                damping = max(damping, 1e-15)
                if converged:
                    return LMResult(x, r, current, evaluations, True, normal)
                break
            damping *= 4
            if damping > 1e12:
                return LMResult(x, r, current, evaluations, bool(np.linalg.norm(step_scaled) < 1e-9), normal)
    return LMResult(x, r, current, evaluations, False, normal)
