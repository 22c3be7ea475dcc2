"""Wrong correspondences found and left out by default: Baarda's data snooping on a refined fit.

For every observation (a point at a station, two coordinates) the test statistic is
``T = r^T Q^-1 r / s^2``: ``r`` its whitened residual, ``Q = I - J_m N^-1 J_m^T`` its residuals' cofactor block
(``N`` the normal matrix, the points and the pose corrections included: an observation the fit leans on has
a small residual for its size, and ``Q`` scales it back), ``s^2`` a robust scale, the median of the
statistics over that of a chi-square with 2 degrees of freedom (so that the wrong observations do not
inflate it). Under no outlier each ``T`` is chi-square(2); the critical value keeps the chance of any false
alarm in a session at :data:`FALSE_ALARM` (Bonferroni over the observations). An observation fails when its
``T`` exceeds it and its estimated error ``|Q^-1 r|`` is at least :data:`MIN_ERROR_PX` and
:data:`MIN_ERROR_SIGMAS` times the image noise ``s`` implies.

:func:`solve_refined_screened` (method ``refined`` with the default, linear loss) leaves out the failing
observations (the worst first, no two of one station or one point in a round: a wrong observation drags the
others of its station and its point along) and solves again, for at most :data:`MAX_ROUNDS` rounds and up to
:data:`MAX_REMOVED` observations or :data:`MAX_REMOVED_SHARE` of them, and names each in a warning. A wrong
observation can also spoil the start, or bend the fit around itself so that no test fails; when the largest
residual is far beyond the bulk's noise, a Cauchy fit names the culprits instead (:func:`_robust_suspects`).
With a robust loss given, the down-weighted observations are named and nothing is left out.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from selfcal.errors import SelfcalError
from selfcal.motions import MotionPlan
from selfcal.result import Calibration, CalibrationWarning, Outlier, WarningKind
from selfcal.session import Session, Station
from selfcal.solvers.model import ReprojectionModel
from selfcal.solvers.normal_equations import BlockNormal
from selfcal.solvers.options import Loss, Options, RefineOptions

#: Chance of at least one false alarm in a clean session.
FALSE_ALARM = 0.005
#: Observations whose redundancy (of 2) is below this are not tested: the fit absorbs them whatever they are.
MIN_REDUNDANCY = 0.05
#: Rounds of leaving out and solving again at most; observations left out at most (the larger of the count
#: and the share of all observations).
MAX_ROUNDS = 3
MAX_REMOVED, MAX_REMOVED_SHARE = 5, 0.03
#: The test is skipped when observations x camera-side unknowns^2 exceeds this (its cost).
MAX_WORK = 2e9
#: An observation is left out only when its estimated error is at least this large (pixels): detectors' heavy
#: tails at a few noise sigmas are not wrong correspondences, and leaving them out changes little.
MIN_ERROR_PX = 1.0
#: ... and at least this many times the image noise the residuals show (a heavy-tailed detector's tail is not
#: a wrong correspondence either).
MIN_ERROR_SIGMAS = 5.0
#: A fit without a failing observation whose largest residual exceeds this many times its bulk noise, or whose
#: bulk noise exceeds this many times the expected (``--pixel-noise``), or whose normal matrix is singular, is
#: fitted again with a Cauchy loss to find the culprits; those it weighs below ROBUST_WEIGHT are left out.
ROBUST_TRIGGER_SIGMAS, ROBUST_TRIGGER_NOISE, ROBUST_WEIGHT = 20.0, 5.0, 0.1
#: Median of a chi-square with 2 degrees of freedom.
CHI2_2_MEDIAN = 2 * np.log(2)


def critical_value(n_tests: int) -> float:
    """The chi-square(2) quantile that one of ``n_tests`` exceeds with probability :data:`FALSE_ALARM`."""
    return float(-2 * np.log(FALSE_ALARM / max(n_tests, 1)))


def observation_tests(model: ReprojectionModel, x: np.ndarray,
                      normal: BlockNormal) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """``r^T Q^-1 r`` (whitened, without the scale), the estimated error ``|Q^-1 r|`` in pixels and the
    redundancy ``trace Q`` of every observation, ``(M,)`` each (NaN where not testable); None when the normal
    matrix is singular or the test too costly."""
    covariance, condition = normal.camera_covariance()
    obs = model.obs
    M, C = obs.station.size, len(covariance)
    if not np.isfinite(condition) or M * C * C > MAX_WORK:
        return None
    blocks = model.jacobian_blocks(x)
    camera = np.zeros((M, 2, C))
    camera[:, :, : model.n_calibration] = blocks.calibration
    if blocks.pose is not None:
        columns = model.n_calibration + 6 * obs.station[:, None] + np.arange(6)
        camera[np.arange(M)[:, None], :, columns] = np.swapaxes(blocks.pose, 1, 2)
    V_inverse = np.linalg.inv(normal.blocks.V)[obs.point]  # (M, 3, 3), unscaled
    P = blocks.point @ V_inverse  # J_p V^-1
    G = camera - P @ np.swapaxes(normal.blocks.W[obs.point], 1, 2)  # J_c - J_p V^-1 W^T
    hat = np.einsum("mic,mjc->mij", G @ covariance, G) + P @ np.swapaxes(blocks.point, 1, 2)
    Q = np.eye(2) - hat
    redundancy = np.trace(Q, axis1=1, axis2=2)
    r = model.residuals(x)[: 2 * M].reshape(M, 2)
    statistic, error_px = np.full(M, np.nan), np.full(M, np.nan)
    testable = redundancy > MIN_REDUNDANCY
    if testable.any():
        error = np.linalg.solve(Q[testable] + 1e-12 * np.eye(2), r[testable][..., None])[..., 0]
        statistic[testable] = np.einsum("mi,mi->m", r[testable], error)
        error_px[testable] = np.linalg.norm(error, axis=1) * model.spec.pixel_noise_px
    return statistic, error_px, redundancy


def suspects(model: ReprojectionModel, x: np.ndarray, normal: BlockNormal, session: Session,
             point_index: np.ndarray) -> tuple[Outlier, ...]:
    """The observations whose test exceeds the critical value and whose estimated error is material (the
    module docstring), worst first (``point_index``: each observation's point in the session)."""
    tests = observation_tests(model, x, normal)
    if tests is None:
        return ()
    statistic, error_px, _ = tests
    tested = np.isfinite(statistic)
    if tested.sum() < 10:
        return ()
    scale = max(np.median(statistic[tested]) / CHI2_2_MEDIAN, 1e-12)
    critical = critical_value(int(tested.sum()))
    normalised = np.where(tested, statistic / scale, -np.inf)
    material = max(MIN_ERROR_PX, MIN_ERROR_SIGMAS * np.sqrt(scale) * model.spec.pixel_noise_px)
    obs = model.obs
    return tuple(Outlier(session.names[obs.station[m]], session.point_names[point_index[m]],
                         float(error_px[m]), float(normalised[m]), critical)
                 for m in np.argsort(-normalised) if normalised[m] > critical and error_px[m] >= material)


def _without(session: Session, outliers: list[Outlier]) -> Session:
    """The session with the outliers' observations set to null."""
    column = {name: k for k, name in enumerate(session.point_names)}
    by_station: dict[str, list[int]] = {}
    for o in outliers:
        by_station.setdefault(o.station, []).append(column[o.point])
    stations = []
    for s in session.stations:
        if s.name in by_station:
            points = s.points_px.copy()
            points[by_station[s.name]] = np.nan
            s = Station(s.name, s.T_base_flange, points, s.image)
        stations.append(s)
    return dataclasses.replace(session, stations=tuple(stations))


def independent(suspects: tuple[Outlier, ...], limit: int) -> list[Outlier]:
    """The worst suspects, at most ``limit``, no two at the same station or of the same point: a wrong
    observation drags its station's and its point's other residuals with it, so those wait for the next round."""
    chosen, stations, points = [], set(), set()
    for o in suspects:
        if len(chosen) == limit:
            break
        if o.station not in stations and o.point not in points:
            chosen.append(o)
            stations.add(o.station)
            points.add(o.point)
    return chosen


def _robust_suspects(session: Session, plan: MotionPlan, options: RefineOptions,
                     calibration: Calibration) -> tuple[Outlier, ...]:
    """When no observation of a fit fails the test but its largest residual is far beyond the noise the bulk of
    its residuals show, or the bulk is far beyond the expected noise, or the fit is singular (a wrong
    observation that spoilt the start, or that the fit bent itself around), the observations a Cauchy fit at
    three times the bulk's noise weighs down to under :data:`ROBUST_WEIGHT`."""
    from selfcal.solvers.noise_estimation import solve_refined_auto

    sigma = calibration.fit.robust_noise_px
    spoilt = (sigma > ROBUST_TRIGGER_NOISE * options.pixel_noise_px or calibration.uncertainty is None
              or not np.isfinite(calibration.uncertainty.condition))
    if not (spoilt or calibration.residuals.max_px > max(MIN_ERROR_PX, ROBUST_TRIGGER_SIGMAS * sigma)):
        return ()
    try:
        robust = solve_refined_auto(session, plan, dataclasses.replace(options, loss=Loss.CAUCHY,
                                                                       loss_scale_px=3 * sigma))
    except SelfcalError:
        return ()
    return tuple(Outlier(d.station, d.point, d.residual_px, float("nan"), float("nan")) for d in robust.downweighted
                 if d.weight < ROBUST_WEIGHT and d.residual_px >= max(MIN_ERROR_PX, MIN_ERROR_SIGMAS * sigma))


def solve_refined_screened(session: Session, plan: MotionPlan, options: Options = RefineOptions()) -> Calibration:
    """Method ``refined``: :func:`~selfcal.solvers.noise_estimation.solve_refined_auto`, then, with the linear
    loss, the wrong observations left out (the module docstring)."""
    from selfcal.solvers.noise_estimation import solve_refined_auto

    options = RefineOptions.of(options)
    calibration = solve_refined_auto(session, plan, options)
    if options.loss != Loss.LINEAR:
        return calibration
    removed: list[Outlier] = []
    current = session
    budget = max(MAX_REMOVED, int(MAX_REMOVED_SHARE * calibration.residuals.count))
    for round_ in range(MAX_ROUNDS):
        found = calibration.fit.suspects
        if not found and round_ == 0:
            found = _robust_suspects(session, plan, options, calibration)
        batch = independent(found, budget - len(removed))
        if not batch:
            break
        candidate = _without(current, batch)
        try:
            refit = solve_refined_auto(candidate, plan, options)
        except SelfcalError:  # without them the session no longer determines the calibration: keep them
            break
        current, calibration = candidate, refit
        removed += batch
    if not removed:
        return calibration
    warnings = tuple(CalibrationWarning(WarningKind.OUTLIER, (
        f"station {o.station!r}, point {o.point!r} is {o.error_px:.3g} px from where the rest of the data put it "
        + (f"(test {o.statistic:.3g}, critical {o.critical:.3g})" if np.isfinite(o.statistic) else
           "(a robust fit weighs it down)") + ": a wrong correspondence? it is left out")) for o in removed)
    left = calibration.fit.suspects
    if left:
        warnings += (CalibrationWarning(WarningKind.OUTLIER, (
            f"{len(left)} more observation(s) fail the outlier test after {len(removed)} were left out (worst: station "
            f"{left[0].station!r}, point {left[0].point!r}, {left[0].error_px:.3g} px); check the correspondences or "
            "use --loss cauchy")),)
    return dataclasses.replace(calibration, warnings=calibration.warnings + warnings,
                               fit=dataclasses.replace(calibration.fit, outliers=tuple(removed)))
