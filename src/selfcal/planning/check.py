"""The check of a pose list the user already has: its predicted accuracy, its weak directions, and the one
motion that would help it most."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from threadpoolctl import threadpool_limits

from selfcal.planning.candidates import Bounds
from selfcal.planning.design import CandidatePools
from selfcal.planning.guesses import Guesses
from selfcal.planning.information import Target, calibration_covariances, reported_std, station_information
from selfcal.session import scene_mount_poses
from selfcal.solvers.engine.model import ModelSpec

#: Weak directions reported at most, and the share of a direction a parameter must carry to be named in it.
WEAK_DIRECTIONS = 2
NAMED_SHARE = 0.3


@dataclass(frozen=True)
class WeakDirection:
    """A combination of parameters the poses determine badly.

    Attributes
    ----------
    ratio : float
        Its standard error over the target (in the target's weighting).
    components : dict of str to float
        The parameters it is made of, with their share (signed, the vector is of unit length).
    """

    ratio: float
    components: dict

    def describe(self) -> str:
        parts = " ".join(f"{'+' if c >= 0 else '-'} {abs(c):.2f} {name}" for name, c in self.components.items())
        return f"{parts.lstrip('+ ')}: {self.ratio:.3g}x its target"


@dataclass(frozen=True)
class PlanCheck:
    """What :func:`check_poses` found.

    Attributes
    ----------
    std : dict
        The poses' Cramér-Rao standard errors (:func:`~selfcal.planning.information.reported_std`).
    visible : numpy.ndarray of bool, shape (S, N)
        Which points each station was taken to see.
    weak : list of WeakDirection
    best_motion : numpy.ndarray or None, shape (4, 4)
        The feasible flange pose ``T_base_flange`` (millimetres) whose addition lowers the criterion most.
    best_motion_kind : str or None
    std_with_best : dict or None
        The standard errors with it added.
    """

    std: dict
    visible: np.ndarray
    weak: list
    best_motion: np.ndarray | None
    best_motion_kind: str | None
    std_with_best: dict | None


def predicted_visibility(guesses: Guesses, T_scene_mount: np.ndarray, points_px: np.ndarray) -> np.ndarray:
    """Which points each station sees ``(S, N)``: the observed ones where a station has points, else those
    the guesses put inside the image and in front of the camera."""
    observed = np.all(np.isfinite(points_px), axis=2)
    uv = guesses.project(T_scene_mount)
    width, height = guesses.image_size
    with np.errstate(invalid="ignore"):
        predicted = ((uv[..., 0] >= -0.5) & (uv[..., 0] <= width - 0.5) & (uv[..., 1] >= -0.5)
                     & (uv[..., 1] <= height - 0.5))
    has_points = observed.any(axis=1)
    return np.where(has_points[:, None], observed, predicted)


def weak_directions(covariance: np.ndarray, spec: ModelSpec, target: Target) -> list[WeakDirection]:
    """The worst-determined combinations of the target's parameters: the leading eigenvectors of the
    covariance scaled by the target."""
    weights = target.weights(spec)
    index = np.flatnonzero(weights)
    scale = np.sqrt(weights[index])
    values, vectors = np.linalg.eigh(covariance[np.ix_(index, index)] * scale[:, None] * scale[None, :])
    names = [spec.calibration_names[i] for i in index]
    directions = []
    for k in np.argsort(values)[::-1][:WEAK_DIRECTIONS]:
        v = vectors[:, k] * np.sign(vectors[np.argmax(np.abs(vectors[:, k])), k])
        order = np.argsort(-np.abs(v))
        components = {names[i]: float(v[i]) for i in order if abs(v[i]) >= NAMED_SHARE}
        directions.append(WeakDirection(float(np.sqrt(max(values[k], 0.0))), components))
    return directions


def check_poses(guesses: Guesses, T_base_flange: np.ndarray, points_px: np.ndarray, spec: ModelSpec, target: Target,
                bounds: Bounds, rng: np.random.Generator | None = None) -> PlanCheck:
    """Predict the accuracy of the robot's flange poses ``(S, 4, 4)`` (millimetres) whose points ``(S, N, 2)``
    may be missing (NaN at every point of a station: predicted from the guesses), and find the flange pose from
    the guesses' reference that would help most within ``bounds``."""
    with threadpool_limits(1, user_api="blas"):
        return _check_poses(guesses, scene_mount_poses(T_base_flange, guesses.setup), points_px, spec, target,
                            bounds, np.random.default_rng(2017) if rng is None else rng)


def _check_poses(guesses, T_scene_mount, points_px, spec, target, bounds, rng) -> PlanCheck:
    visible = predicted_visibility(guesses, T_scene_mount, points_px)
    n_cal = len(spec.calibration_names)
    total = station_information(guesses, T_scene_mount, spec, visible).sum(axis=0)
    covariance = calibration_covariances(total, n_cal)
    pools = CandidatePools(guesses, bounds, rng)
    candidates, kinds = pools.poses["any"], pools.kinds_of("any")
    best = best_kind = best_std = None
    if len(candidates):
        weights = target.weights(spec)
        with_each = calibration_covariances(total + station_information(guesses, candidates, spec), n_cal)
        k = int(np.argmin(np.einsum("cii,i->c", with_each, weights)))
        best, best_kind, best_std = (scene_mount_poses(candidates[k], guesses.setup), str(kinds[k]),
                                     reported_std(with_each[k], spec))
    return PlanCheck(reported_std(covariance, spec), visible, weak_directions(covariance, spec, target), best,
                     best_kind, best_std)
