"""Wrong correspondences left out by default: the screening of method ``refined`` on the test of
:mod:`selfcal.solvers.refined.outlier_test`.

:func:`solve_refined_screened` (method ``refined`` with the default, linear loss) leaves out the failing
observations (the worst first, no two of one station or one point in a round and none far smaller than the
worst: a wrong observation drags the others of its station and its point, and a little of every residual,
along) and solves again, for at most :data:`MAX_ROUNDS` rounds and up to
:data:`MAX_REMOVED` observations or :data:`MAX_REMOVED_SHARE` of them, and names each in a warning. A wrong
observation can also spoil the start, or bend the fit around itself so that no test fails; when the largest
residual is far beyond the bulk's noise, a Cauchy fit names the culprits instead (:func:`_robust_suspects`).
A round whose fit comes out undetermined or with a larger bulk residual is undone (a false alarm whose loss
leaves a station with too little). With a robust loss given, the down-weighted observations are named and nothing is left out.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from selfcal.errors import SelfcalError
from selfcal.motions import MotionPlan
from selfcal.result import Calibration, CalibrationWarning, Outlier, WarningKind
from selfcal.session import Session, Station
from selfcal.solvers.refined.noise import solve_refined_auto
from selfcal.solvers.options import Loss, Options, RefineOptions
from selfcal.solvers.refined.outlier_test import MIN_ERROR_PX, material_error_px

#: Rounds of leaving out and solving again at most; observations left out at most (the larger of the count
#: and the share of all observations).
MAX_ROUNDS = 4
MAX_REMOVED, MAX_REMOVED_SHARE = 5, 0.03
#: A round leaves out only suspects whose estimated error is at least this share of the worst one's.
BATCH_SHARE = 0.3
#: A fit without a failing observation whose largest residual exceeds this many times its bulk noise, or whose
#: bulk noise exceeds this many times the expected (``--pixel-noise``), or whose normal matrix is singular, is
#: fitted again with a Cauchy loss to find the culprits; those it weighs below ROBUST_WEIGHT are left out.
ROBUST_TRIGGER_SIGMAS, ROBUST_TRIGGER_NOISE, ROBUST_WEIGHT = 20.0, 5.0, 0.1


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
    """The worst suspects, at most ``limit``, no two at the same station or of the same point and none with an
    estimated error under a :data:`BATCH_SHARE` of the worst's: a wrong observation drags its station's and
    its point's residuals, and a little of everyone's, with it, so those wait for the next round."""
    chosen, stations, points = [], set(), set()
    worst = max((o.error_px for o in suspects), default=0.0)
    for o in suspects:
        if len(chosen) == limit:
            break
        if o.station not in stations and o.point not in points and o.error_px >= BATCH_SHARE * worst:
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
                 if d.weight < ROBUST_WEIGHT and d.residual_px >= material_error_px(sigma))


#: A round is kept only when the bulk of the residuals grows by at most this factor without its observations.
NO_WORSE = 1.2


def _no_worse(refit: Calibration, before: Calibration) -> bool:
    """Whether leaving observations out gave a fit at least as sound: determined, and its bulk residual not
    larger (leaving out wrong observations shrinks it; a fit that lost what it needed grows it)."""
    uncertainty = refit.uncertainty
    return (uncertainty is not None and bool(np.isfinite(uncertainty.condition))
            and refit.fit.robust_noise_px <= NO_WORSE * before.fit.robust_noise_px + 1e-12)


def solve_refined_screened(session: Session, plan: MotionPlan, options: Options = RefineOptions()) -> Calibration:
    """Method ``refined``: :func:`~selfcal.solvers.refined.noise.solve_refined_auto`, then, with the linear
    loss, the wrong observations left out (the module docstring)."""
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
        if not _no_worse(refit, calibration):  # a false alarm whose loss leaves too little (two points, say)
            break
        current, calibration = candidate, refit
        removed += batch
    warnings = tuple(CalibrationWarning(WarningKind.OUTLIER, (
        f"station {o.station!r}, point {o.point!r} is {o.error_px:.3g} px from where the rest of the data put it "
        + (f"(test {o.statistic:.3g}, critical {o.critical:.3g})" if np.isfinite(o.statistic) else
           "(a robust fit weighs it down)") + ": a wrong correspondence? it is left out")) for o in removed)
    left = calibration.fit.suspects
    if left:
        after = f" after {len(removed)} were left out" if removed else " (leaving them out leaves too little)"
        warnings += (CalibrationWarning(WarningKind.OUTLIER, (
            f"{len(left)} {'more ' if removed else ''}observation(s) fail the outlier test{after} (worst: station "
            f"{left[0].station!r}, point {left[0].point!r}, {left[0].error_px:.3g} px); check the correspondences or "
            "use --loss cauchy")),)
    if not warnings:
        return calibration
    return dataclasses.replace(calibration, warnings=calibration.warnings + warnings,
                               fit=dataclasses.replace(calibration.fit, outliers=tuple(removed)))
