"""Square fiducial markers as the points: the four corners of every ArUco or AprilTag marker in view, with
OpenCV's ArUco module (which holds the AprilTag families too). Kalibr's AprilGrid is a grid of AprilTag 36h11
markers: ``apriltag:36h11`` reads it. No layout is needed: a marker's id names its corners wherever it is.

Corner ``c`` (0-3: the marker's top-left, top-right, bottom-right and bottom-left, as printed) of marker ``m``
is point ``4 m + c``.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from selfcal.errors import InputError
from selfcal.vision.points import _sample

#: The AprilTag families OpenCV knows, by the name AprilTag gives them.
APRILTAG_FAMILIES = ("16h5", "25h9", "36h10", "36h11")
#: Corners per marker.
CORNERS = 4
#: Edge refinement: the share of each edge sampled (its ends are left out: the corner rounds them), the samples
#: along it, the search along its normal (px; at most a third of a bit cell) and the step of that search (px).
EDGE_SPAN, EDGE_SAMPLES, EDGE_SEARCH_PX, EDGE_STEP_PX = (0.15, 0.85), 16, 2.0, 0.25


@dataclass(frozen=True)
class MarkerSpec:
    """A marker dictionary (``DICT_...`` of ``cv2.aruco``); its markers' corners are the candidate points."""

    dictionary: str
    kind: str = "markers"
    is_grid = False  # each corner has its id: no numbering to fix

    @property
    def n_corners(self) -> int:
        return CORNERS * len(aruco_dictionary(self.dictionary).bytesList)


def aruco_dictionary(name: str):
    """OpenCV's predefined marker dictionary ``name`` (``DICT_...``)."""
    return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, name))


def parse_markers(spec: str) -> MarkerSpec:
    """Parse ``aruco:DICT`` (an ArUco dictionary, e.g. ``aruco:DICT_4X4_50``) or ``apriltag:FAMILY``
    (e.g. ``apriltag:36h11``, the family of Kalibr's AprilGrid)."""
    kind, _, name = spec.partition(":")
    if kind == "apriltag" and name in APRILTAG_FAMILIES:
        return MarkerSpec(f"DICT_APRILTAG_{name}")
    if kind == "aruco" and name.startswith("DICT_") and "APRILTAG" not in name and hasattr(cv2.aruco, name):
        return MarkerSpec(name)
    raise InputError(f"detector {spec!r}: write aruco:DICT (an ArUco dictionary of OpenCV, e.g. aruco:DICT_4X4_50 "
                     f"or aruco:DICT_ARUCO_ORIGINAL) or apriltag:FAMILY (one of {', '.join(APRILTAG_FAMILIES)}; "
                     "Kalibr's AprilGrid is apriltag:36h11)")


def _line(points: np.ndarray) -> np.ndarray:
    """The total-least-squares line ``(a, b, c)``, ``a x + b y = c`` with ``a^2 + b^2 = 1``, through ``points (K, 2)``."""
    mean = points.mean(axis=0)
    normal = np.linalg.svd(points - mean)[2][1]
    return np.array([*normal, normal @ mean])


def refine_quad(image: np.ndarray, quad: np.ndarray, bits: int) -> np.ndarray:
    """A marker's corners ``quad (4, 2)`` (clockwise in the image, dark inside) moved to the intersections of its
    four edges, each a line fitted to the steepest dark-to-bright step across it; NaN where an edge is not found.

    Corner detectors that look at the corner itself (``cornerSubPix``, OpenCV's contour and AprilTag
    refinements) pull the corner of a blurred square inwards (measured on rendered AprilTags: 0.19 px RMS with
    ``cornerSubPix``, 0.51 px and more with the others, against 0.04 px from the edges: tests/vision/test_markers.py).
    The middle of a straight edge's rise stays put under any symmetric blur.
    """
    image = np.asarray(image, np.float32)
    cell = np.linalg.norm(np.roll(quad, -1, axis=0) - quad, axis=1).min() / (bits + 2)
    offsets = np.arange(-EDGE_SEARCH_PX, EDGE_SEARCH_PX + EDGE_STEP_PX / 2, EDGE_STEP_PX)
    offsets = offsets[np.abs(offsets) <= max(cell / 3, 2 * EDGE_STEP_PX)]
    lines = []
    for k in range(CORNERS):
        a, b = quad[k], quad[(k + 1) % CORNERS]
        along = b - a
        outward = np.array([along[1], -along[0]]) / np.linalg.norm(along)  # clockwise quad: the left of a -> b
        base = a + np.outer(np.linspace(*EDGE_SPAN, EDGE_SAMPLES), along)
        where = base[:, None, :] + offsets[None, :, None] * outward
        profile = _sample(image, where[..., 0], where[..., 1])
        step = np.diff(profile, axis=1)  # bright outside: rising outwards
        # the edge is the centroid of the rise, which keeps the sub-pixel information that the pixels' areas hold
        # (the peak of a bilinear profile sticks to the pixel boundaries when the edge is along a pixel row)
        weight = np.clip(step - 0.1 * step.max(axis=1, keepdims=True), 0, None)
        ok = step.max(axis=1) > 0
        if ok.sum() < EDGE_SAMPLES // 2:
            return np.full_like(quad, np.nan)
        middle = offsets[:-1] + EDGE_STEP_PX / 2  # the steps lie between the samples
        edge = (weight[ok] * middle).sum(axis=1) / weight[ok].sum(axis=1)
        lines.append(_line(base[ok] + edge[:, None] * outward))
    corners = np.empty_like(quad)
    for k in range(CORNERS):
        before, after = lines[k - 1], lines[k]
        corners[k] = np.linalg.solve(np.array([before[:2], after[:2]]), [before[2], after[2]])
    return corners


class MarkerDetector:
    """Finds the corners of a dictionary's markers in grayscale images (OpenCV's ``ArucoDetector``), then moves
    each to the intersection of the marker's edges (:func:`refine_quad`). A marker seen twice in one image (two
    copies printed) names no point: both are left out."""

    def __init__(self, spec: MarkerSpec):
        self.board = spec
        dictionary = aruco_dictionary(spec.dictionary)
        self._bits = dictionary.markerSize
        self._n_corners = CORNERS * len(dictionary.bytesList)
        parameters = cv2.aruco.DetectorParameters()
        parameters.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
        self._detector = cv2.aruco.ArucoDetector(dictionary, parameters)

    def detect(self, image: np.ndarray) -> np.ndarray:
        """Corner pixels ``(n_corners, 2)`` by point id (``4 * marker + corner``), NaN for corners not found."""
        corners = np.full((self._n_corners, 2), np.nan)
        found, ids, _ = self._detector.detectMarkers(image)
        if ids is None:
            return corners
        ids = ids.ravel()
        unique, counts = np.unique(ids, return_counts=True)
        once = np.isin(ids, unique[counts == 1])
        image32 = np.asarray(image, np.float32)  # converted once for every marker's edges
        for marker, quad in zip(ids[once], np.asarray(found)[once]):
            quad = quad.reshape(CORNERS, 2).astype(float)
            refined = refine_quad(image32, quad, self._bits)
            moved = np.linalg.norm(refined - quad, axis=1)
            if np.all(moved < 1.0):  # NaN (an edge not found) fails too: keep OpenCV's corners
                quad = refined
            corners[CORNERS * marker:CORNERS * (marker + 1)] = quad
        return corners
