"""The screening stage of method ``refined`` (with the default, linear loss): wrong correspondences left out, on
the test of :mod:`selfcal.solvers.refined.outlier_test`.

:func:`screen` leaves out the failing observations (the worst first, no two of one station or one point in a
round and none far smaller than the worst: a wrong observation drags the others of its station and its point,
and a little of every residual, along) and solves the session again, for at most :data:`MAX_ROUNDS` rounds and
up to :data:`MAX_REMOVED` observations or :data:`MAX_REMOVED_SHARE` of them, and names each in a warning. A wrong
observation can also spoil the start, or bend the fit around itself so that no test fails; when the largest
residual is far beyond the bulk's noise, a Cauchy fit names the culprits instead (:func:`_robust_suspects`).
A round whose fit comes out undetermined or with a larger bulk residual is undone (a false alarm whose loss
leaves a station with too little). With a robust loss given, nothing is screened: the down-weighted observations
are named instead.

Before any of it, :func:`impossible_observations` leaves out, whatever the loss, the observations that lie farther
outside the image than the image is wide or high: no camera of that size sees a point there, and such a number
(a typing slip, a detector's sentinel value) can spoil the start before any test sees it.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from selfcal.errors import SelfcalError
from selfcal.fit_report import Outlier
from selfcal.noise import Loss
from selfcal.result import CalibrationWarning, WarningKind
from selfcal.session import Session, Station
from selfcal.solvers.options import RefineOptions
from selfcal.solvers.refined.fit import Solved, downweighted_of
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
#: A round is kept only when the bulk of the residuals grows by at most this factor without its observations.
NO_WORSE = 1.2


@dataclass(frozen=True)
class Screening:
    """What the screening left out and says.

    Attributes
    ----------
    outliers : tuple of Outlier
        The observations left out, in the order they were.
    warnings : tuple of CalibrationWarning
        One per observation left out, and one for the suspects left in.
    """

    outliers: tuple[Outlier, ...] = ()
    warnings: tuple[CalibrationWarning, ...] = ()


def impossible_observations(session: Session) -> tuple[list[Outlier], tuple[CalibrationWarning, ...]]:
    """The observations of ``session`` farther outside its image than the image's width (or height), as outliers
    (``error_px``: how far outside), and a warning naming each."""
    width, height = session.image_size
    u, v = session.points_px[..., 0], session.points_px[..., 1]
    with np.errstate(invalid="ignore"):
        beyond = np.maximum(np.maximum(-u, u - width) / width, np.maximum(-v, v - height) / height)
    found, warnings = [], []
    for s, k in zip(*np.nonzero(beyond > 1.0)):
        station, point = session.stations[s].name, session.point_names[k]
        found.append(Outlier(station, point, float(beyond[s, k] * max(width, height)), float("nan"), float("nan")))
        warnings.append(CalibrationWarning(WarningKind.OUTLIER, (
            f"station {station!r}, point {point!r} at ({u[s, k]:.4g}, {v[s, k]:.4g}) px lies far outside the {width} x "
            f"{height} image, where no camera of that size sees a point: it is left out")))
    return found, tuple(warnings)


def without(session: Session, outliers: list[Outlier]) -> Session:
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


def _robust_suspects(session: Session, options: RefineOptions, solved: Solved, solve: Callable) -> tuple[Outlier, ...]:
    """When no observation of a fit fails the test but its largest residual is far beyond the noise the bulk of
    its residuals show, or the bulk is far beyond the expected noise, or the fit is singular (a wrong
    observation that spoilt the start, or that the fit bent itself around), the observations a Cauchy fit at
    three times the bulk's noise weighs down to under :data:`ROBUST_WEIGHT`."""
    summary = solved.summary
    sigma = summary.robust_noise_px
    spoilt = (sigma > ROBUST_TRIGGER_NOISE * options.pixel_noise_px
              or not np.isfinite(summary.uncertainty.condition))
    if not (spoilt or summary.residuals.max_px > max(MIN_ERROR_PX, ROBUST_TRIGGER_SIGMAS * sigma)):
        return ()
    try:
        robust = solve(session, dataclasses.replace(options, loss=Loss.CAUCHY, loss_scale_px=3 * sigma))
    except SelfcalError:
        return ()
    return tuple(Outlier(d.station, d.point, d.residual_px, float("nan"), float("nan"))
                 for d in downweighted_of(robust.fit, robust.summary, session)
                 if d.weight < ROBUST_WEIGHT and d.residual_px >= material_error_px(sigma))


def _no_worse(refit: Solved, before: Solved) -> bool:
    """Whether leaving observations out gave a fit at least as sound: determined, and its bulk residual not
    larger (leaving out wrong observations shrinks it; a fit that lost what it needed grows it)."""
    return (bool(np.isfinite(refit.summary.uncertainty.condition))
            and refit.summary.robust_noise_px <= NO_WORSE * before.summary.robust_noise_px + 1e-12)


def screen(session: Session, options: RefineOptions, solved: Solved,
           solve: Callable[[Session, RefineOptions], Solved]) -> tuple[Solved, Screening]:
    """Screen ``solved`` (the pipeline's solve of ``session``); ``solve(session, options)`` solves another
    session or loss. Returns the solve kept and the :class:`Screening`."""
    removed: list[Outlier] = []
    current = session
    budget = max(MAX_REMOVED, int(MAX_REMOVED_SHARE * solved.summary.residuals.count))
    for round_ in range(MAX_ROUNDS):
        found = solved.suspects
        if not found and round_ == 0:
            found = _robust_suspects(session, options, solved, solve)
        batch = independent(found, budget - len(removed))
        if not batch:
            break
        candidate = without(current, batch)
        try:
            refit = solve(candidate, options)
        except SelfcalError:  # without them the session no longer determines the calibration: keep them
            break
        if not _no_worse(refit, solved):  # a false alarm whose loss leaves too little (two points, say)
            break
        current, solved = candidate, refit
        removed += batch
    warnings = tuple(CalibrationWarning(WarningKind.OUTLIER, (
        f"station {o.station!r}, point {o.point!r} is {o.error_px:.3g} px from where the rest of the data put it "
        + (f"(test {o.statistic:.3g}, critical {o.critical:.3g})" if np.isfinite(o.statistic) else
           "(a robust fit weighs it down)") + ": a wrong correspondence? it is left out")) for o in removed)
    left = solved.suspects
    if left:
        after = f" after {len(removed)} were left out" if removed else " (leaving them out leaves too little)"
        warnings += (CalibrationWarning(WarningKind.OUTLIER, (
            f"{len(left)} {'more ' if removed else ''}observation(s) fail the outlier test{after} (worst: station "
            f"{left[0].station!r}, point {left[0].point!r}, {left[0].error_px:.3g} px); check the correspondences or "
            "use --loss cauchy")),)
    return solved, Screening(tuple(removed), warnings)
