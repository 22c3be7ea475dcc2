"""``robot_noise="auto"``: the image noise and the robot's pose noise estimated from the data.

Variance-component estimation (Förstner, :mod:`selfcal.solvers.engine.variance_components`), in two loops:

* inside, at one linearisation point, the weighted least-squares problem is re-solved (linearised, without
  new Jacobians) with each group's current standard deviation, and each standard deviation scaled by the
  square root of its group's variance factor, until every factor is within 1 % of 1;
* outside, the nonlinear problem is refined again at the new standard deviations, started from the
  linearised solution, until they move by less than :data:`TOLERANCE`.

The lens model is chosen once, at the start values (:mod:`selfcal.solvers.refined.lens`), and kept.

A group whose redundancy is below :data:`MIN_REDUNDANCY` cannot be separated from the others (too few
stations or points): its standard deviation stays at the start value and the result says so in a warning.
No standard deviation goes below :data:`~selfcal.solvers.engine.variance_components.FLOOR` times its start value
(exact, simulated data would drive it to 0). The standard error of an estimated standard deviation is
``sigma / sqrt(2 r)``.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from selfcal.motions import MotionPlan
from selfcal.result import Calibration, CalibrationWarning, WarningKind
from selfcal.session import Session
from selfcal.solvers.refined.lens import choose_lens
from selfcal.solvers.options import AUTO_ROBOT_NOISE, Options, RefineOptions
from selfcal.solvers.refined.fit import fit_refined, to_calibration
from selfcal.solvers.engine.variance_components import FLOOR, GROUPS, GroupSystem, linearised_factors

#: Start of the robot's pose noise (mm, deg): a typical industrial arm's reading.
START_ROBOT_NOISE = (0.5, 0.05)
#: Re-solves of the nonlinear problem at most, and the relative change of the sigmas that ends them.
MAX_SOLVES, TOLERANCE = 6, 0.01
#: Fewest redundant observations for a group's variance to be estimated.
MIN_REDUNDANCY = 10.0


def _with_sigmas(options: RefineOptions, sigma: dict[str, float]) -> RefineOptions:
    return dataclasses.replace(options, pixel_noise_px=sigma["pixel"], robot_noise=(sigma["position"], sigma["rotation"]))


def solve_refined_auto(session: Session, plan: MotionPlan, options: Options = RefineOptions()) -> Calibration:
    """Method ``refined``; with ``robot_noise="auto"`` the noise estimated as the module docstring says."""
    options = RefineOptions.of(options)
    if options.robot_noise != AUTO_ROBOT_NOISE:
        return choose_lens(session, plan, options)[0]
    sigma = {"pixel": options.pixel_noise_px, "position": START_ROBOT_NOISE[0], "rotation": START_ROBOT_NOISE[1]}
    current = _with_sigmas(options, sigma)
    chosen, refinement = choose_lens(session, plan, current, polish=False)
    current = dataclasses.replace(current, distortion=chosen.distortion.model)
    system = GroupSystem.at(refinement.model, refinement.fit.x)
    fixed = {g for g, (_, redundancy) in system.components((1.0, 1.0, 1.0), system.normal()).items()
             if redundancy < MIN_REDUNDANCY}
    start, polished = dict(sigma), False
    for _ in range(MAX_SOLVES):
        floors = tuple((FLOOR * start[g] / sigma[g]) ** 2 for g in GROUPS)
        factors, fixed, step = linearised_factors(system, fixed, floors, min_redundancy=MIN_REDUNDANCY)
        sigma = {g: sigma[g] * float(np.sqrt(f)) for g, f in zip(GROUPS, factors)}
        if polished and all(abs(np.sqrt(f) - 1) < TOLERANCE for f in factors):
            break
        current = _with_sigmas(current, sigma)
        # from the linearised solution at the new sigmas: next to the nonlinear one
        linearised = dataclasses.replace(refinement, fit=dataclasses.replace(refinement.fit, x=refinement.fit.x + step))
        refinement, polished = fit_refined(session, plan, current, linearised), True
        system = GroupSystem.at(refinement.model, refinement.fit.x)
    calibration = to_calibration(session, plan, current, refinement)
    components = calibration.fit.variance_components
    estimates: dict = {"not_separable": sorted(fixed)}
    for group, name in (("pixel", "pixel_px"), ("position", "position_mm"), ("rotation", "rotation_deg")):
        estimates[name] = sigma[group]
        redundancy = components[group][1]
        estimates[f"{name}_std"] = (None if group in fixed or not redundancy > 0 else  # NaN: undetermined
                                    float(sigma[group] / np.sqrt(2 * redundancy)))
    report = dataclasses.replace(calibration.fit, noise_estimates=estimates,
                                 distortion_choice=chosen.fit.distortion_choice,
                                 distortion_scores=chosen.fit.distortion_scores,
                                 distortion_undetermined=chosen.fit.distortion_undetermined)
    warnings = calibration.warnings
    if fixed:
        warnings += (CalibrationWarning(WarningKind.NOISE_NOT_ESTIMATED, (
            f"the data cannot separate the {', '.join(sorted(fixed))} noise from the rest (too few stations or "
            f"points): kept at the start value ({', '.join(f'{g} {sigma[g]:g}' for g in sorted(fixed))})")),)
    return dataclasses.replace(calibration, fit=report, warnings=warnings)
