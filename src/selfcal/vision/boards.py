"""Calibration-board corners with OpenCV: chessboards, ChArUco boards and circle grids.

selfcal does not need a board; boards serve as a source of well-localised "arbitrary" points (any two or
more corners) and for the board-based reference pipeline of :mod:`selfcal.lab.opencv_board`.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from selfcal.errors import InputError
from selfcal.vision.points import CircleDetector, CrossDetector
from selfcal.io.images import read_image
from selfcal.vision.markers import aruco_dictionary


@dataclass(frozen=True)
class BoardSpec:
    """A board's layout.

    Attributes
    ----------
    kind : str
        ``"chessboard"``, ``"charuco"`` or ``"circlegrid"`` (a symmetric grid of dots, dark or bright).
    cols, rows : int
        Chessboard: inner corners per row and column. ChArUco: squares per row and column. Circle grid: dots
        per row and column.
    square : float
        Square side length, or the circle grid's pitch (any length unit; board coordinates come out in it).
    dictionary : str or None
        ChArUco: the ArUco dictionary name, e.g. ``DICT_5X5_1000``.
    marker : float or None
        ChArUco: marker side length (default 0.75 of the square; the corners are refined on the image, so a wrong
        one moves them little).
    legacy : bool
        ChArUco: the layout of OpenCV before 4.6 (and of ROS-Industrial's and other older boards), which differs
        from today's for an even number of rows.
    """

    kind: str
    cols: int
    rows: int
    square: float = 1.0
    dictionary: str | None = None
    marker: float | None = None
    legacy: bool = False

    @property
    def is_grid(self) -> bool:
        """Whether the corners are a bare grid, numbered by a detector from either end (a chessboard, a circle
        grid; :func:`chessboard_orders`)."""
        return self.kind in ("chessboard", "circlegrid")

    @property
    def n_corners(self) -> int:
        if self.is_grid:
            return self.cols * self.rows
        return (self.cols - 1) * (self.rows - 1)

    def object_points(self) -> np.ndarray:
        """Corner positions ``(n_corners, 3)`` on the board plane (z = 0), indexed by corner id."""
        if self.is_grid:
            grid = np.mgrid[0:self.cols, 0:self.rows].T.reshape(-1, 2)
        else:
            grid = np.mgrid[1:self.cols, 1:self.rows].T.reshape(-1, 2)
        return np.column_stack([grid * self.square, np.zeros(len(grid))])


def parse_board(spec: str) -> BoardSpec:
    """Parse ``chessboard:COLSxROWS[:SQUARE]``, ``circlegrid:COLSxROWS[:PITCH]`` or
    ``charuco:COLSxROWS:SQUARE:DICT[:MARKER][:legacy]``."""
    parts = spec.split(":")
    try:
        cols, rows = (int(v) for v in parts[1].lower().split("x"))
        if cols < 2 or rows < 2:
            raise ValueError
        if parts[0] in ("chessboard", "circlegrid") and len(parts) in (2, 3):
            return BoardSpec(parts[0], cols, rows, float(parts[2]) if len(parts) == 3 else 1.0)
        if parts[0] == "charuco" and 4 <= len(parts) <= 6:
            if not hasattr(cv2.aruco, parts[3]):
                raise InputError(f"board {spec!r}: unknown ArUco dictionary {parts[3]!r}")
            extra = parts[4:]
            legacy = "legacy" in extra
            sizes = [float(v) for v in extra if v != "legacy"]
            if len(sizes) > 1 or (sizes and not 0 < sizes[0] < float(parts[2])):
                raise ValueError
            return BoardSpec("charuco", cols, rows, float(parts[2]), parts[3], sizes[0] if sizes else None, legacy)
    except (IndexError, ValueError):
        pass
    raise InputError(f"board {spec!r}: write chessboard:COLSxROWS[:SQUARE] (inner corners, 2 or more each way), "
                     "circlegrid:COLSxROWS[:PITCH] (dots) or "
                     "charuco:COLSxROWS:SQUARE:DICT[:MARKER][:legacy] (squares; the marker smaller than the square; "
                     "legacy for boards made before OpenCV 4.6 with an even number of rows), e.g. "
                     "charuco:12x9:60:DICT_5X5_1000:45")


class BoardDetector:
    """Finds a board's corners in grayscale images, at sub-pixel accuracy.

    OpenCV finds the corners (``findChessboardCorners``, falling back to ``findChessboardCornersSB``;
    ``CharucoDetector``); each corner is then moved to the saddle point of the intensity
    (:class:`~selfcal.vision.points.CrossDetector`), which is several times more accurate than
    ``cornerSubPix`` on rendered boards (docs/detection.md). A circle grid's dots are found by
    ``findCirclesGrid`` (dark dots, then bright ones in the inverted image) and each moved to the centre of the
    ellipse fitted to its edge (:class:`~selfcal.vision.points.CircleDetector`).
    """

    def __init__(self, board: BoardSpec):
        self.board = board
        self._refiner = CircleDetector() if board.kind == "circlegrid" else CrossDetector(window=4)
        if board.kind == "charuco":
            dictionary = aruco_dictionary(board.dictionary)
            marker = board.marker or 0.75 * board.square
            layout = cv2.aruco.CharucoBoard((board.cols, board.rows), board.square, marker, dictionary)
            layout.setLegacyPattern(board.legacy)
            self._charuco = cv2.aruco.CharucoDetector(layout)

    def detect(self, image: np.ndarray) -> np.ndarray:
        """Corner pixels ``(n_corners, 2)`` by corner id, NaN for corners not found."""
        corners = np.full((self.board.n_corners, 2), np.nan)
        radii = None  # the dots' rough radii (a circle grid)
        if self.board.kind == "chessboard":
            size = (self.board.cols, self.board.rows)
            flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_FAST_CHECK
            found, points = cv2.findChessboardCorners(image, size, flags=flags)
            if not found:
                found, points = cv2.findChessboardCornersSB(image, size, flags=cv2.CALIB_CB_NORMALIZE_IMAGE)
            if found:
                corners[:] = points.reshape(-1, 2)
        elif self.board.kind == "circlegrid":
            corners[:], radii = _find_circle_grid(image, (self.board.cols, self.board.rows))
        else:
            points, ids, _, _ = self._charuco.detectBoard(image)
            if ids is not None:
                corners[ids.ravel()] = points.reshape(-1, 2)
        seen = np.all(np.isfinite(corners), axis=1)
        if seen.any():
            refined = self._refiner.refine(image, corners[seen], radii)
            ok = np.all(np.isfinite(refined), axis=1) & (np.linalg.norm(refined - corners[seen], axis=1) < 1.0)
            corners[np.flatnonzero(seen)[ok]] = refined[ok]
        return corners


def _find_circle_grid(image: np.ndarray, size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray | None]:
    """The dots of a symmetric ``size = (cols, rows)`` grid ``(cols * rows, 2)`` and their radii, dark dots first,
    then bright ones; NaN and None when neither is found. The blob detector takes dots from 3 px across up to a
    fifth of the image."""
    params = cv2.SimpleBlobDetector_Params()
    params.minArea = 7.0
    params.maxArea = 0.04 * image.size
    params.minDistBetweenBlobs = 2.0
    blobs = cv2.SimpleBlobDetector_create(params)
    for gray in (image, 255 - image):
        found, centres = cv2.findCirclesGrid(gray, size, flags=cv2.CALIB_CB_SYMMETRIC_GRID, blobDetector=blobs)
        if found:
            centres = centres.reshape(-1, 2).astype(float)
            keys = blobs.detect(gray)
            xy = np.array([k.pt for k in keys])
            nearest = np.argmin(np.linalg.norm(centres[:, None] - xy[None], axis=2), axis=1)
            return centres, np.array([keys[k].size / 2 for k in nearest])
    return np.full((size[0] * size[1], 2), np.nan), None


def chessboard_orders(cols: int, rows: int) -> list[np.ndarray]:
    """The numberings under which a chessboard's inner-corner grid (or a circle grid) looks the same: itself and
    turned by 180 degrees (and by 90 and 270 when square)."""
    grid = np.arange(cols * rows).reshape(rows, cols)
    orders = [grid.ravel(), grid[::-1, ::-1].ravel()]
    if cols == rows:
        orders += [np.rot90(grid, 1).ravel(), np.rot90(grid, 3).ravel()]
    return orders


def orient_chessboards(corners: np.ndarray, reference: int, cols: int, rows: int) -> np.ndarray:
    """Renumber each image's chessboard corners so that the grid's directions turn least from the reference's.

    A detector may number a chessboard from either end (:func:`chessboard_orders`); this keeps the
    numbering whose first-to-last and first-row directions turn least from the reference's, which is right
    while the camera rolls less than 90 degrees between stations. ``selfcal.vision.extract`` then checks every
    image's numbering against the robot's motion.
    """

    def direction(c):
        return np.array([np.arctan2(*(c[-1] - c[0])[::-1]), np.arctan2(*(c[cols - 1] - c[0])[::-1])])

    out = corners.copy()
    ref = corners[reference]
    if not np.all(np.isfinite(ref)):
        return out
    orders = chessboard_orders(cols, rows)
    for s in range(len(corners)):
        if s == reference or not np.all(np.isfinite(corners[s])):
            continue
        turns = [np.abs(np.angle(np.exp(1j * (direction(corners[s][order]) - direction(ref))))).sum()
                 for order in orders]
        out[s] = corners[s][orders[int(np.argmin(turns))]]
    return out


def detect_in_files(paths, board: BoardSpec, reference: int = 0) -> np.ndarray:
    """Board corners in every image file, ``(S, n_corners, 2)``, NaN where not found; a chessboard's (or circle
    grid's) numbering is made consistent with image ``reference`` (:func:`orient_chessboards`)."""
    detector = BoardDetector(board)
    images = []
    for path in paths:
        images.append(read_image(path))
    corners = np.array([detector.detect(image) for image in images])
    if board.is_grid:
        corners = orient_chessboards(corners, reference, board.cols, board.rows)
    return corners
