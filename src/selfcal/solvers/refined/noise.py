"""The noise stage of method ``refined`` (``robot_noise="auto"``, the default): the image noise and the robot's
pose noise estimated from the data.

Variance-component estimation (Förstner, :mod:`selfcal.solvers.engine.variance_components`), in two loops,
from a fit at :data:`START_ROBOT_NOISE` (the lens model already chosen there, and kept):

* inside, at one linearisation point, the weighted least-squares problem is re-solved (linearised, without
  new Jacobians) with each group's current standard deviation, and each standard deviation scaled by the
  square root of its group's variance factor, until every factor is within 1 % of 1;
* outside, the nonlinear problem is refined again at the new standard deviations, started from the
  linearised solution, until they move by less than :data:`TOLERANCE`.

A group whose redundancy is below :data:`MIN_REDUNDANCY` cannot be separated from the others (too few
stations or points): its standard deviation stays at the start value and the result says so in a warning.
No standard deviation goes below :data:`~selfcal.solvers.engine.variance_components.FLOOR` times its start value
(exact, simulated data would drive it to 0). The standard error of an estimated standard deviation is
``sigma / sqrt(2 r)``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import numpy as np

from selfcal.fit_report import NoiseEstimate
from selfcal.noise import MAX_ROBOT_NOISE_DEG, MAX_ROBOT_NOISE_MM, NoiseModel, RobotNoise
from selfcal.result import CalibrationWarning, WarningKind
from selfcal.session import Session
from selfcal.solvers.engine.model import ModelSpec
from selfcal.solvers.engine.variance_components import FLOOR, GROUPS, GroupSystem, linearised_factors
from selfcal.solvers.refined.fit import Fit, FitSummary, refit, summarise

#: Start of the robot's pose noise: a typical industrial arm's reading.
START_ROBOT_NOISE = RobotNoise(0.5, 0.05)
#: Re-solves of the nonlinear problem at most, and the relative change of the sigmas that ends them.
MAX_SOLVES, TOLERANCE = 6, 0.01
#: Fewest redundant observations for a group's variance to be estimated.
MIN_REDUNDANCY = 10.0
#: The largest noise an estimate may reach, what a stated noise may be: poses read wrongly (radians as degrees)
#: can drive the robot's past it, and the verdict then names the session's fault.
CEILING = {"pixel": np.inf, "position": MAX_ROBOT_NOISE_MM, "rotation": MAX_ROBOT_NOISE_DEG}


def _stated(noise: NoiseModel, sigma: dict[str, float]) -> NoiseModel:
    return replace(noise, pixel_px=sigma["pixel"], robot=RobotNoise(sigma["position"], sigma["rotation"]))


def estimate_noise(session: Session, fitted: Fit, spec_of: Callable[[NoiseModel], ModelSpec]
                   ) -> tuple[NoiseEstimate, Fit, FitSummary, tuple[CalibrationWarning, ...]]:
    """The noise of the module docstring, from ``fitted`` (a fit at the start noise; ``spec_of`` gives the
    model of a stated noise): the estimate, the final fit and its summary, and the warning when a group could
    not be separated."""
    start_noise = fitted.noise
    sigma = {"pixel": start_noise.pixel_px, "position": start_noise.robot.position_mm,
             "rotation": start_noise.robot.rotation_deg}
    system = GroupSystem.at(fitted.model, fitted.x)
    fixed = {g for g, (_, redundancy) in system.components((1.0, 1.0, 1.0), system.normal()).items()
             if redundancy < MIN_REDUNDANCY}
    start, polished = dict(sigma), False
    for _ in range(MAX_SOLVES):
        floors = tuple((FLOOR * start[g] / sigma[g]) ** 2 for g in GROUPS)
        factors, fixed, step = linearised_factors(system, fixed, floors, min_redundancy=MIN_REDUNDANCY)
        sigma = {g: min(sigma[g] * float(np.sqrt(f)), CEILING[g]) for g, f in zip(GROUPS, factors)}
        if polished and all(abs(np.sqrt(f) - 1) < TOLERANCE for f in factors):
            break
        noise = _stated(start_noise, sigma)
        # from the linearised solution at the new sigmas: next to the nonlinear one
        fitted, polished = refit(fitted, spec_of(noise), noise, x=fitted.x + step), True
        system = GroupSystem.at(fitted.model, fitted.x)
    summary = summarise(fitted, session)
    values = {}
    for group, name in (("pixel", "pixel_px"), ("position", "position_mm"), ("rotation", "rotation_deg")):
        redundancy = summary.variance_components[group].redundancy
        values[name] = sigma[group]
        values[f"{name}_std"] = (None if group in fixed or not redundancy > 0  # NaN: undetermined
                                 or sigma[group] >= CEILING[group]  # a bound, not an estimate
                                 else float(sigma[group] / np.sqrt(2 * redundancy)))
    warnings = ()
    if fixed:
        warnings = (CalibrationWarning(WarningKind.NOISE_NOT_ESTIMATED, (
            f"the data cannot separate the {', '.join(sorted(fixed))} noise from the rest (too few stations or "
            f"points): kept at the start value ({', '.join(f'{g} {sigma[g]:g}' for g in sorted(fixed))})")),)
    return NoiseEstimate(**values, not_separable=tuple(sorted(fixed))), fitted, summary, warnings
