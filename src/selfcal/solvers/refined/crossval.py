"""Held-out prediction: cross-validation of a calibration by station.

What a user needs from a hand-eye calibration is that it predicts what the camera sees at poses it was not
calibrated on. The stations are dealt into ``K`` folds (station ``i`` into fold ``i mod K``, so that every fold
holds some of each kind of motion). Each fold calibrates on the other stations (:func:`cross_validate`: warm,
from the fit of all stations, its points and pose corrections too, with its settings), locates the points from
those stations alone, and predicts every held-out observation from its recorded pose: no pose correction exists
for a new pose. :func:`held_out` measures what it predicts: the image residual, and the distance of the located
point from the ray of its held-out observation (how far off a point located at a new pose would be).

The result (:class:`~selfcal.fit_report.Prediction`) is the RMS of every held-out residual, with a standard
error that treats the stations as the sampling units, by station and by point.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from selfcal.camera import Distortion, distort_normalized, normalized_to_pixels, pixels_to_normalized, undistort_pixels
from selfcal.errors import DegenerateError, SelfcalError
from selfcal.fit_report import Prediction
from selfcal.geometry import invert_transform
from selfcal.motions import MotionPlan
from selfcal.session import Session, scene_mount_poses
from selfcal.solvers.engine.model import Observations, ReprojectionModel
from selfcal.solvers.options import FOLDS
from selfcal.solvers.engine.triangulation import triangulate_points
from selfcal.solvers.refined.fit import Fit, check_redundancy, lm
from selfcal.units import length_to_mm

#: The folds' fits stop when the cost changes by less than this (relative): enough to compare settings (the lens
#: stage screens at the same tolerance); or after this many iterations (from the fit of all stations a fold's
#: optimum is a few steps away: more is a fold that does not settle, a robust loss among wrong matches).
FOLD_FTOL, FOLD_ITERATIONS = 1e-6, 20


def folds_of(n_stations: int, folds: int = FOLDS) -> np.ndarray:
    """The fold of every station ``(S,)``: station ``i`` in fold ``i mod K``, ``K`` at most the stations."""
    return np.arange(n_stations) % max(1, min(folds, n_stations))


@dataclass(frozen=True)
class HeldOut:
    """What a fold's calibration predicts at its held-out observations.

    Attributes
    ----------
    rows : numpy.ndarray of int, shape (H,)
        The observations (rows of the full fit's model) predicted.
    residual_px : numpy.ndarray, shape (H, 2)
        Predicted minus observed.
    distance : numpy.ndarray, shape (H,)
        The located point's distance from the observation's ray, in the session's length unit.
    """

    rows: np.ndarray
    residual_px: np.ndarray
    distance: np.ndarray


@np.errstate(over="ignore")  # an absurd calibration (a fold fitted from a far-off start) predicts at infinity
def held_out(K: np.ndarray, distortion: Distortion, T_mount_camera: np.ndarray, points_scene: np.ndarray,
             observations: Observations, rows: np.ndarray, setup) -> HeldOut:
    """Predict observations ``rows`` from their recorded poses with a calibration and located points ``(N, 3)``
    (NaN for points not located: those rows are left out)."""
    point = observations.point[rows]
    rows = rows[np.all(np.isfinite(points_scene[point]), axis=1)]
    station, point, uv = observations.station[rows], observations.point[rows], observations.uv[rows]
    T_scene_camera = scene_mount_poses(observations.T_base_flange[station], setup) @ T_mount_camera  # (H, 4, 4)
    P = points_scene[point]
    T_camera_scene = invert_transform(T_scene_camera)
    p_camera = np.einsum("hij,hj->hi", T_camera_scene[:, :3, :3], P) + T_camera_scene[:, :3, 3]
    predicted = normalized_to_pixels(K, distort_normalized(p_camera[:, :2] / p_camera[:, 2:], distortion.vector))
    xy = pixels_to_normalized(K, undistort_pixels(K, distortion.vector, uv))
    ray = np.einsum("hij,hj->hi", T_scene_camera[:, :3, :3], np.column_stack([xy, np.ones(len(xy))]))
    ray /= np.linalg.norm(ray, axis=1, keepdims=True)
    offset = P - T_scene_camera[:, :3, 3]
    distance = np.linalg.norm(offset - np.einsum("hi,hi->h", offset, ray)[:, None] * ray, axis=1)
    return HeldOut(rows, predicted - uv, distance)


def _fold_fit(fitted: Fit, held: np.ndarray, ftol: float):
    """The fit of the stations not ``held`` (``(S,)`` bool), warm from ``fitted``: its model, solution and the
    points it places ``(N,)`` bool; None when those stations cannot determine the calibration."""
    model, x = fitted.model, fitted.x
    obs = model.obs
    train = ~held[obs.station]
    placed = np.bincount(obs.point[train], minlength=obs.n_points) >= 2
    rows = train & placed[obs.point]
    stations = np.flatnonzero(~held)
    station_index = np.full(len(held), -1)
    station_index[stations] = np.arange(len(stations))
    point_index = np.cumsum(placed) - 1
    fold_obs = Observations(station_index[obs.station[rows]], point_index[obs.point[rows]], obs.uv[rows],
                            obs.T_base_flange[stations], int(placed.sum()))
    fold_model = ReprojectionModel(model.spec, fold_obs, model.R_mount_camera0, model.fixed)
    try:
        check_redundancy(fold_model)
    except DegenerateError:
        return None
    x0 = fold_model.pack(model.K(x), model.distortion(x), model.T_mount_camera(x), model.points(x)[placed],
                         model.pose_corrections(x)[stations])
    result = lm(fold_model, x0, fitted.noise, ftol, FOLD_ITERATIONS)
    if not np.all(np.isfinite(result.x)):
        return None
    return fold_model, result.x, placed


def cross_validate(fitted: Fit, session: Session, folds: int = FOLDS, ftol: float = FOLD_FTOL) -> Prediction | None:
    """The held-out prediction of ``fitted``'s settings on ``session`` (the module docstring); None when fewer
    than two folds can be calibrated or no observation can be predicted."""
    model = fitted.model
    obs = model.obs
    fold = folds_of(model.n_stations, folds)
    parts: list[HeldOut] = []
    for k in range(int(fold.max()) + 1):
        held = fold == k
        found = _fold_fit(fitted, held, ftol)
        if found is None:
            continue
        fold_model, x, placed = found
        points = np.full((obs.n_points, 3), np.nan)
        points[placed] = fold_model.points(x)
        parts.append(held_out(fold_model.K(x), fold_model.distortion(x), fold_model.T_mount_camera(x), points, obs,
                              np.flatnonzero(held[obs.station]), model.spec.setup))
    if len(parts) < 2:
        return None
    rows = np.concatenate([p.rows for p in parts])
    if rows.size == 0:
        return None
    residual = np.concatenate([p.residual_px for p in parts])
    distance = np.concatenate([p.distance for p in parts])
    point_index = np.flatnonzero(fitted.used)[obs.point[rows]]
    return summarise_prediction(residual, distance, obs.station[rows], point_index, session, len(parts),
                                unpredicted=int(obs.station.size - rows.size))


def summarise_prediction(residual_px: np.ndarray, distance: np.ndarray, station: np.ndarray, point: np.ndarray,
                         session: Session, folds: int, unpredicted: int = 0) -> Prediction:
    """The :class:`~selfcal.fit_report.Prediction` of held-out residuals ``(H, 2)`` and distances ``(H,)`` at
    stations and points ``(H,)`` (indices into the session)."""
    squared = np.sum(residual_px ** 2, axis=1) / 2  # per coordinate
    mse = float(squared.mean())
    counts = np.bincount(station, minlength=len(session.stations))
    sums = np.bincount(station, weights=squared, minlength=len(session.stations))
    seen = counts > 0
    n = int(seen.sum())
    # the stations as the sampling units: the variance of a ratio estimator of the mean squared error
    spread = float(np.sum((sums[seen] - mse * counts[seen]) ** 2) / counts.sum() ** 2 * n / max(n - 1, 1))
    rms = float(np.sqrt(mse))
    by_point_counts = np.bincount(point, minlength=session.n_points)
    by_point_sums = np.bincount(point, weights=squared, minlength=session.n_points)
    return Prediction(
        rms_px=rms, rms_px_std=float(np.sqrt(spread) / (2 * rms)) if rms > 0 else 0.0,
        distance_mm=float(length_to_mm(np.sqrt(np.mean(distance ** 2)), session.length_unit)),
        per_station={session.names[s]: float(np.sqrt(sums[s] / counts[s])) for s in np.flatnonzero(seen)},
        per_point={session.point_names[k]: float(np.sqrt(by_point_sums[k] / by_point_counts[k]))
                   for k in np.flatnonzero(by_point_counts)},
        folds=folds, predicted=int(len(squared)), unpredicted=unpredicted)


def cross_validate_method(session: Session, options, solve: Callable) -> Prediction | None:
    """The held-out prediction of a method that fits no points (the linear ones): each fold runs ``solve(session,
    plan, options)`` on the other stations (the reference always among them: the motions are measured from it),
    triangulates the points from them and predicts the held-out stations; None when fewer than two folds can be
    solved."""
    observations = Observations.from_points(session.points_px, session.T_base_flange)
    fold = folds_of(len(session.stations), options.folds)
    fold[session.reference_index] = -1
    parts = []
    for k in range(int(fold.max()) + 1):
        held = fold == k
        training = replace(session, stations=tuple(s for s, out in zip(session.stations, held) if not out),
                           written=None)
        try:
            calibration = solve(training, MotionPlan.of(training, options.tolerances), options)
        except SelfcalError:
            continue
        points = triangulate_points(calibration.K, calibration.distortion.vector,
                                    training.T_scene_mount @ calibration.T_mount_camera, training.points_px)
        parts.append(held_out(calibration.K, calibration.distortion, calibration.T_mount_camera, points,
                              observations, np.flatnonzero(held[observations.station]), session.setup))
    rows = np.concatenate([p.rows for p in parts]) if len(parts) >= 2 else np.zeros(0, int)
    if rows.size == 0:
        return None
    return summarise_prediction(np.concatenate([p.residual_px for p in parts]),
                                np.concatenate([p.distance for p in parts]), observations.station[rows],
                                observations.point[rows], session, len(parts),
                                unpredicted=int(observations.station.size - rows.size))
