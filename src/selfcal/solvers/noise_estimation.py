"""``robot_noise="auto"``: the image noise and the robot's pose noise estimated from the data.

Variance-component estimation (Förstner): solve with the current standard deviations of the three
observation groups (image coordinates, flange rotations, flange positions); each group's variance factor is
its weighted squared residuals over its redundancy (:attr:`selfcal.result.FitReport.variance_components`);
scale each standard deviation by the square root of its factor and solve again, until every factor is
within :data:`TOLERANCE` of 1. The lens model is chosen once, at the start (:mod:`selfcal.solvers.lens_choice`),
and kept through the iterations.

A group whose redundancy is below :data:`MIN_REDUNDANCY` cannot be separated from the others (too few
stations): its standard deviation stays at the stated start value and the result says so in a warning.
The standard error of an estimated standard deviation is ``sigma / sqrt(2 r)``.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from selfcal.motions import MotionPlan
from selfcal.result import Calibration, CalibrationWarning, WarningKind
from selfcal.session import Session
from selfcal.solvers.lens_choice import solve_refined_any
from selfcal.solvers.options import AUTO_ROBOT_NOISE, Options, Prior, RefineOptions

#: Start of the robot's pose noise (mm, deg): a typical industrial arm's reading.
START_ROBOT_NOISE = (0.5, 0.05)
#: Iterations at most, and the variance factors' distance from 1 that ends them.
MAX_ITERATIONS, TOLERANCE = 15, 0.01
#: Fewest redundant observations for a group's variance to be estimated.
MIN_REDUNDANCY = 10.0


def solve_refined_auto(session: Session, plan: MotionPlan, options: Options = RefineOptions()) -> Calibration:
    """Method ``refined``; with ``robot_noise="auto"`` the noise estimated as the module docstring says."""
    if not isinstance(options, RefineOptions) or options.robot_noise != AUTO_ROBOT_NOISE:
        return solve_refined_any(session, plan, options)
    sigma = {"pixel": options.pixel_noise_px, "position": START_ROBOT_NOISE[0], "rotation": START_ROBOT_NOISE[1]}
    current = dataclasses.replace(options, robot_noise=(sigma["position"], sigma["rotation"]))
    calibration = solve_refined_any(session, plan, current)
    chosen_lens = calibration.fit
    fixed: set[str] = set()
    for _ in range(MAX_ITERATIONS):
        components = calibration.fit.variance_components
        factors = {}
        for group, (squares, redundancy) in components.items():
            if redundancy < MIN_REDUNDANCY:
                fixed.add(group)
            else:
                factors[group] = squares / redundancy
        if all(abs(f - 1) < TOLERANCE for f in factors.values()):
            break
        for group, factor in factors.items():
            sigma[group] *= float(np.sqrt(factor))
        current = dataclasses.replace(current, pixel_noise_px=sigma["pixel"],
                                      robot_noise=(sigma["position"], sigma["rotation"]),
                                      distortion=calibration.distortion.model,
                                      prior=Prior(calibration.K, calibration.T_flange_camera, calibration.distortion))
        calibration = solve_refined_any(session, plan, current)
    components = calibration.fit.variance_components
    estimates = {"pixel_px": sigma["pixel"], "position_mm": sigma["position"], "rotation_deg": sigma["rotation"]}
    for group, name in (("pixel", "pixel_px"), ("position", "position_mm"), ("rotation", "rotation_deg")):
        redundancy = components[group][1]
        estimates[f"{name}_std"] = float(sigma[group] / np.sqrt(2 * redundancy)) if group not in fixed else None
    report = dataclasses.replace(calibration.fit, noise_estimates=estimates,
                                 distortion_choice=chosen_lens.distortion_choice,
                                 distortion_scores=chosen_lens.distortion_scores,
                                 distortion_undetermined=chosen_lens.distortion_undetermined)
    warnings = calibration.warnings
    if fixed:
        warnings += (CalibrationWarning(WarningKind.NOISE_NOT_ESTIMATED, (
            f"the data cannot separate the {', '.join(sorted(fixed))} noise from the rest (too few stations or "
            f"points): kept at the start value ({', '.join(f'{g} {sigma[g]:g}' for g in sorted(fixed))})")),)
    return dataclasses.replace(calibration, fit=report, warnings=warnings)
