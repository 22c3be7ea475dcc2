"""Correspondence: the same physical point at every station.

Before any calibration, the robot's recorded motion type tells how the image may change:

* a **pure translation** keeps the orientation, so every point moves along the line through the focus of
  expansion ``e`` (the image of the translation direction), with ``p_j - e = (z_0 / z_j)(p_0 - e)``. ``e``
  and the range of depth ratios come from SIFT matches (RANSAC, valid for any scene, planar or not); a
  point's match must lie on its segment of that line;
* a **pure rotation about the flange** barely moves the camera centre, so a homography fitted to SIFT
  matches predicts every point whatever its depth; after a **general motion** the same homography is a
  coarser prediction (exact for a planar scene), used with a wider gate.

Among the candidates a prediction allows, the one whose neighbourhood correlates best with the
reference point's wins, if clearly (ambiguous otherwise). Once a rough calibration exists, each point's
3-D position projected through the robot's pose predicts it at every station (general motions included),
and the only candidate near that prediction is assigned (:func:`assign`).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from selfcal.vision.status import TrackStatus

#: Largest image side used for SIFT matching (larger images are downscaled for speed).
MATCH_SIZE = 1200
#: The best neighbourhood correlation must reach this, and the runner-up stay below this share of it.
MIN_APPEARANCE, APPEARANCE_RATIO = 0.5, 0.9


def _sift_features(image: np.ndarray):
    scale = min(1.0, MATCH_SIZE / max(image.shape))
    small = cv2.resize(image, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA) if scale < 1 else image
    keypoints, descriptors = cv2.SIFT_create(nfeatures=4000).detectAndCompute(small, None)
    points = np.array([k.pt for k in keypoints], float).reshape(-1, 2)
    points = (points + 0.5) / scale - 0.5
    return points, descriptors


def _homogeneous(points: np.ndarray) -> np.ndarray:
    return np.column_stack([points, np.ones(len(points))])


class SiftMatcher:
    """SIFT matches from a reference image to other images (Lowe's ratio test)."""

    def __init__(self, reference_image: np.ndarray):
        self.reference_image = reference_image
        self._reference = _sift_features(reference_image)
        self.size = max(reference_image.shape)

    def matches(self, image: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """Matched positions ``(source (K, 2), target (K, 2))``, or None with fewer than 12."""
        points_ref, descriptors_ref = self._reference
        points, descriptors = _sift_features(image)
        if descriptors_ref is None or descriptors is None or len(points) < 2 or len(points_ref) < 2:
            return None
        pairs = cv2.BFMatcher(cv2.NORM_L2).knnMatch(descriptors_ref, descriptors, k=2)
        good = [m[0] for m in pairs if len(m) == 2 and m[0].distance < 0.75 * m[1].distance]
        if len(good) < 12:
            return None
        return points_ref[[m.queryIdx for m in good]], points[[m.trainIdx for m in good]]


def focus_of_expansion(source: np.ndarray, target: np.ndarray, threshold: float, rng: np.random.Generator,
                       iterations: int = 500) -> tuple[np.ndarray, np.ndarray] | None:
    """RANSAC estimate of the homogeneous point ``e`` that every match's line ``(source, target)`` meets.

    Returns ``e (3,)`` (possibly at infinity, for a translation parallel to the image) and the inlier
    mask, or None. A match that barely moves fits any ``e`` and is kept as an inlier.
    """
    lines = np.cross(_homogeneous(source), _homogeneous(target))
    norms = np.hypot(lines[:, 0], lines[:, 1])
    moving = norms > 1e-9
    lines[moving] /= norms[moving, None]
    moved = np.linalg.norm(target - source, axis=1)
    candidates = np.flatnonzero(moved > 2 * threshold)
    if candidates.size < 8:
        return None
    best, best_mask = None, None
    for _ in range(iterations):
        i, j = rng.choice(candidates, 2, replace=False)
        e = np.cross(lines[i], lines[j])
        if not np.any(e):
            continue
        e = e / np.linalg.norm(e)
        # Distance of each target from the line through its source and e.
        through = np.cross(_homogeneous(source), e)
        scale = np.hypot(through[:, 0], through[:, 1])
        distance = np.abs(np.sum(through * _homogeneous(target), axis=1)) / np.maximum(scale, 1e-12)
        mask = (distance < threshold) | (moved <= 2 * threshold)
        if best_mask is None or mask.sum() > best_mask.sum():
            best, best_mask = e, mask
    if best is None or best_mask[candidates].sum() < 8:
        return None
    inliers = np.flatnonzero(best_mask & (moved > 2 * threshold))
    e = np.linalg.svd(lines[inliers])[2][-1]  # the point closest to every inlier line
    return e, best_mask


def appearance_score(reference: np.ndarray, point: np.ndarray, image: np.ndarray, candidate: np.ndarray,
                     affine: np.ndarray | None, half: int) -> float:
    """Normalised cross-correlation of the neighbourhoods of a reference point and of a candidate, the
    reference patch warped by the local linear map ``affine`` (rotation and scale between the views)."""
    size = 2 * half + 1
    patch = cv2.getRectSubPix(reference.astype(np.float32), (size, size), tuple(map(float, point)))
    if affine is not None:
        centre = np.array([half, half], float)
        M = np.column_stack([affine, centre - affine @ centre])
        patch = cv2.warpAffine(patch, M, (size, size), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    inner = int(0.7 * half)
    patch = patch[half - inner:half + inner + 1, half - inner:half + inner + 1]
    target = cv2.getRectSubPix(image.astype(np.float32), patch.shape[::-1], tuple(map(float, candidate)))
    return float(cv2.matchTemplate(target, patch, cv2.TM_CCOEFF_NORMED)[0, 0])


def _pick_by_appearance(reference, point, image, candidates, allowed, affine, half):
    """Index of the best-correlating allowed candidate and a status."""
    if allowed.size == 0:
        return -1, TrackStatus.LOST
    scores = np.array([appearance_score(reference, point, image, candidates[c], affine, half) for c in allowed])
    order = np.argsort(-scores)
    if scores[order[0]] < MIN_APPEARANCE:
        return -1, TrackStatus.LOST
    if len(order) > 1 and scores[order[1]] > APPEARANCE_RATIO * scores[order[0]]:
        return -1, TrackStatus.AMBIGUOUS
    return int(allowed[order[0]]), TrackStatus.OK


def _unique(index: np.ndarray, status: list[TrackStatus]) -> tuple[np.ndarray, list[TrackStatus]]:
    """Two points never share a candidate: a contested candidate goes to neither."""
    taken, counts = np.unique(index[index >= 0], return_counts=True)
    for candidate in taken[counts > 1]:
        for k in np.flatnonzero(index == candidate):
            index[k], status[k] = -1, TrackStatus.AMBIGUOUS
    return index, status


@dataclass(frozen=True)
class TranslationModel:
    """Where points may go after a pure translation: on the line from the focus of expansion ``e``, at a
    depth ratio ``z0 / zj`` within ``[low, high]`` (or, with ``e`` at infinity, shifted by ``[low, high]``
    pixels along parallel lines)."""

    e: np.ndarray
    low: float
    high: float
    threshold: float

    @property
    def e_xy(self) -> np.ndarray | None:
        return self.e[:2] / self.e[2] if abs(self.e[2]) > 1e-9 * np.linalg.norm(self.e[:2]) else None

    def allowed(self, point: np.ndarray, candidates: np.ndarray) -> np.ndarray:
        """Indices of the candidates that the model allows as the image of ``point``."""
        if len(candidates) == 0:
            return np.zeros(0, int)
        line = np.cross(np.append(point, 1.0), self.e)
        off = np.abs(_homogeneous(candidates) @ line) / max(np.hypot(line[0], line[1]), 1e-12)
        e_xy = self.e_xy
        if e_xy is None:
            along = np.linalg.norm(candidates - point, axis=1)
            ok = np.ones(len(candidates), bool)
        else:
            along = np.linalg.norm(candidates - e_xy, axis=1) / max(np.linalg.norm(point - e_xy), 1e-9)
            ok = np.sum((candidates - e_xy) * (point - e_xy), axis=1) > 0
        return np.flatnonzero(ok & (off <= 2 * self.threshold) & (along >= self.low) & (along <= self.high))

    def segment(self, point: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The ends of the allowed segment and the line ``(a, b, c)`` through it."""
        e_xy = self.e_xy
        line = np.cross(np.append(point, 1.0), self.e)
        if e_xy is None:
            direction = self.e[:2] / np.linalg.norm(self.e[:2])
            return point + self.low * direction, point + self.high * direction, line
        return e_xy + self.low * (point - e_xy), e_xy + self.high * (point - e_xy), line


def translation_model(matcher: SiftMatcher, image: np.ndarray, rng: np.random.Generator) -> TranslationModel | None:
    """The :class:`TranslationModel` of ``image`` from its SIFT matches with the reference, or None."""
    found = matcher.matches(image)
    if found is None:
        return None
    source, target = found
    threshold = 0.003 * matcher.size
    fit = focus_of_expansion(source, target, threshold, rng)
    if fit is None:
        return None
    e, inliers = fit
    model = TranslationModel(e, 0.0, 0.0, threshold)
    e_xy = model.e_xy
    if e_xy is not None:
        measure = np.linalg.norm(target[inliers] - e_xy, axis=1) / np.maximum(
            np.linalg.norm(source[inliers] - e_xy, axis=1), 1e-9)
        margin = 0.01
    else:  # translation parallel to the image: points shift along parallel lines
        measure = np.linalg.norm(target[inliers] - source[inliers], axis=1)
        margin = threshold
    low, high = np.percentile(measure, [2, 98])
    spread = high - low
    return TranslationModel(e, max(0.0, low - 0.3 * spread - margin), high + 0.3 * spread + margin, threshold)


def rotation_homography(matcher: SiftMatcher, image: np.ndarray) -> np.ndarray | None:
    """The reference-to-image homography after a rotation about the flange (SIFT matches, RANSAC)."""
    found = matcher.matches(image)
    if found is None:
        return None
    source, target = found
    H, inliers = cv2.findHomography(source.astype(np.float32), target.astype(np.float32), cv2.RANSAC,
                                    0.01 * matcher.size)
    return None if H is None or inliers.sum() < 12 else H


def apply_homography(H: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Map points ``(N, 2)`` through ``H``."""
    mapped = _homogeneous(points) @ H.T
    return mapped[:, :2] / mapped[:, 2:3]


def homography_affine(H: np.ndarray, point: np.ndarray) -> np.ndarray:
    """The local linear map (2x2 Jacobian) of ``H`` at ``point``."""
    h = 0.5
    q = apply_homography(H, np.array([point, point + [h, 0], point + [0, h]]))
    return np.column_stack([(q[1] - q[0]) / h, (q[2] - q[0]) / h])


def match_translation(matcher: SiftMatcher, model: TranslationModel, image: np.ndarray, points: np.ndarray,
                      sizes: np.ndarray, candidates: np.ndarray) -> tuple[np.ndarray, list[TrackStatus]]:
    """Assign candidates after a pure translation by appearance among those the model allows."""
    index = np.full(len(points), -1)
    status = [TrackStatus.LOST] * len(points)
    for k, p in enumerate(points):
        index[k], status[k] = _pick_by_appearance(matcher.reference_image, p, image, candidates,
                                                  model.allowed(p, candidates), None, int(max(8, 3 * sizes[k])))
    return _unique(index, status)


def match_rotation(matcher: SiftMatcher, H: np.ndarray, image: np.ndarray, points: np.ndarray, sizes: np.ndarray,
                   candidates: np.ndarray, gate: float) -> tuple[np.ndarray, list[TrackStatus]]:
    """Assign candidates after a rotation by appearance among those within ``gate`` pixels of ``H p``."""
    predicted = apply_homography(H, points)
    index = np.full(len(points), -1)
    status = [TrackStatus.LOST] * len(points)
    for k, p in enumerate(points):
        allowed = np.flatnonzero(np.linalg.norm(candidates - predicted[k], axis=1) <= gate) if len(candidates) \
            else np.zeros(0, int)
        index[k], status[k] = _pick_by_appearance(matcher.reference_image, p, image, candidates, allowed,
                                                  homography_affine(H, p), int(max(8, 3 * sizes[k])))
    return _unique(index, status)


def assign(candidates: np.ndarray, predicted: np.ndarray, gate: float) -> tuple[np.ndarray, list[TrackStatus]]:
    """Assign candidates ``(M, 2)`` to predicted positions ``(N, 2)`` (NaN rows: no prediction).

    Returns the candidate index per point (-1 where none) and a status per point: ``ok``, ``lost``
    (nothing within ``gate``), ``ambiguous`` (a second candidate within twice the nearest's distance) or
    ``unmatched`` (no prediction).
    """
    index = np.full(len(predicted), -1)
    status = [TrackStatus.LOST] * len(predicted)
    for k, p in enumerate(predicted):
        if not np.all(np.isfinite(p)):
            status[k] = TrackStatus.UNMATCHED
            continue
        if len(candidates) == 0:
            continue
        distance = np.linalg.norm(candidates - p, axis=1)
        order = np.argsort(distance)
        if distance[order[0]] > gate:
            continue
        if len(order) > 1 and distance[order[1]] <= gate and distance[order[1]] < 2 * max(distance[order[0]], 0.5):
            status[k] = TrackStatus.AMBIGUOUS
            continue
        index[k], status[k] = order[0], TrackStatus.OK
    return _unique(index, status)
