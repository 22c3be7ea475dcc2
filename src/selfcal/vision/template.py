"""Template matching: a patch around a point of the reference image, found again at sub-pixel accuracy.

The patch is warped by the local affine map that the current prediction gives (from a homography or a
rough calibration), matched by normalised cross-correlation in a window around the predicted position,
and the correlation peak is located to sub-pixel by a quadratic fit.
"""

from __future__ import annotations

import cv2
import numpy as np

from selfcal.vision.status import TrackStatus

#: Lowest normalised cross-correlation accepted as a match.
MIN_CORRELATION = 0.8
#: A second peak this close to the best one (in correlation) makes the match ambiguous.
AMBIGUITY_RATIO = 0.95


def extract_patch(image: np.ndarray, centre: np.ndarray, half: int) -> np.ndarray:
    """The ``(2 half + 1)^2`` patch centred (to sub-pixel) on ``centre``."""
    return cv2.getRectSubPix(np.asarray(image, np.float32), (2 * half + 1, 2 * half + 1), tuple(map(float, centre)))


def match_template(image: np.ndarray, patch: np.ndarray, predicted: np.ndarray, affine: np.ndarray | None,
                   search: int, line: np.ndarray | None = None, band: float = 0.0
                   ) -> tuple[np.ndarray | None, float, str]:
    """Find ``patch`` near ``predicted`` in ``image``.

    Parameters
    ----------
    image : numpy.ndarray
        8-bit or float32 (pass float32 when matching many patches in one image: no conversion each time).
    patch : numpy.ndarray
        Square template centred on the point.
    predicted : numpy.ndarray, shape (2,)
    affine : numpy.ndarray, shape (2, 2), optional
        Local linear map from reference-image offsets to this image's offsets.
    search : int
        Half-size of the search window in pixels.
    line, band : numpy.ndarray (3,) and float, optional
        An epipolar line ``a u + b v + c = 0``: only positions within ``band`` pixels of it count.

    Returns
    -------
    position : numpy.ndarray or None
    score : float
        The correlation at the peak.
    status : TrackStatus
        ``ok``, ``lost`` (no peak above :data:`MIN_CORRELATION`) or ``ambiguous``.
    """
    half = patch.shape[0] // 2
    template = patch
    if affine is not None:
        centre = np.array([half, half], float)
        M = np.column_stack([affine, centre - affine @ centre])
        template = cv2.warpAffine(patch, M, patch.shape[::-1], flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        inner = int(half * 0.7)
        template = template[half - inner:half + inner + 1, half - inner:half + inner + 1]
    t_half = template.shape[0] // 2
    size = 2 * (search + t_half) + 1
    window = cv2.getRectSubPix(np.asarray(image, np.float32), (size, size), tuple(map(float, predicted)))
    score = cv2.matchTemplate(window, template, cv2.TM_CCOEFF_NORMED)
    if not np.all(np.isfinite(score)):
        return None, 0.0, TrackStatus.LOST
    if line is not None:
        ys, xs = np.mgrid[0:score.shape[0], 0:score.shape[1]]
        u = predicted[0] + xs - search
        v = predicted[1] + ys - search
        off = np.abs(line[0] * u + line[1] * v + line[2]) / max(np.hypot(line[0], line[1]), 1e-12)
        score = np.where(off <= band, score, -1.0).astype(np.float32)
    y, x = np.unravel_index(int(np.argmax(score)), score.shape)
    best = float(score[y, x])
    if best < MIN_CORRELATION:
        return None, best, TrackStatus.LOST
    masked = score.copy()
    masked[max(0, y - 4):y + 5, max(0, x - 4):x + 5] = -1
    if masked.max() > AMBIGUITY_RATIO * best:
        return None, best, TrackStatus.AMBIGUOUS
    dx = dy = 0.0
    if 0 < x < score.shape[1] - 1:
        a, b, c = score[y, x - 1], score[y, x], score[y, x + 1]
        dx = 0.5 * (a - c) / (a - 2 * b + c) if (a - 2 * b + c) < 0 else 0.0
    if 0 < y < score.shape[0] - 1:
        a, b, c = score[y - 1, x], score[y, x], score[y + 1, x]
        dy = 0.5 * (a - c) / (a - 2 * b + c) if (a - 2 * b + c) < 0 else 0.0
    position = np.asarray(predicted, float) + np.array([x + dx - search, y + dy - search])
    return position, best, TrackStatus.OK


def align_patch(image: np.ndarray, patch: np.ndarray, position: np.ndarray, affine: np.ndarray,
                search: int) -> tuple[np.ndarray | None, float]:
    """Sub-pixel position of ``patch``'s centre in ``image``: an affine warp fitted by OpenCV's ECC
    (``findTransformECC``, enhanced correlation), started at ``position`` with the local linear map ``affine``.

    Parameters
    ----------
    image : numpy.ndarray
        float32.
    patch : numpy.ndarray, shape (2 h + 1, 2 h + 1)
        float32, centred on the point.
    position : numpy.ndarray, shape (2,)
        Start.
    affine : numpy.ndarray, shape (2, 2)
        Reference-image offsets to this image's offsets.
    search : int
        How far (pixels) the point may move.

    Returns
    -------
    position : numpy.ndarray or None
        None when ECC does not converge or the point moves more than ``search``.
    correlation : float
        ECC's correlation coefficient at the end (1 for a perfect match).
    """
    half = patch.shape[0] // 2
    reach = int(np.ceil(np.abs(affine).sum(axis=1).max() * half)) + search + 3
    origin = np.floor(position).astype(int) - reach
    size = 2 * reach + 1
    window = cv2.getRectSubPix(np.asarray(image, np.float32), (size, size),
                               (float(origin[0] + reach), float(origin[1] + reach)))
    warp = np.zeros((2, 3), np.float32)
    warp[:, :2] = affine
    warp[:, 2] = (position - origin) - affine @ np.array([half, half])
    try:
        correlation, warp = cv2.findTransformECC(patch, window, warp, cv2.MOTION_AFFINE,
                                                 (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-5), None, 1)
    except cv2.error:  # did not converge, or a flat patch
        return None, 0.0
    found = warp[:, :2] @ np.array([half, half]) + warp[:, 2] + origin
    if not np.all(np.isfinite(found)) or np.linalg.norm(found - position) > search:
        return None, float(correlation)
    return found.astype(float), float(correlation)
