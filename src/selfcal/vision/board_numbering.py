"""A board's corners checked against the robot's motion: a grid's numbering, whatever the camera's roll, and the
pairing of images with poses.

A chessboard's grid (or a circle grid) looks the same turned by 180 degrees (and by 90 when square), so a detector
numbers it from either end (:func:`selfcal.vision.boards.chessboard_orders`). Two checks fix the numbering against
the robot:

* by rotations (:func:`number_by_rotations`), for any motions: the board's orientation in each camera (from
  OpenCV's board calibration; here alone the board's geometry is used, :class:`BoardTurns`) must turn with the
  recorded flange rotations through one hand-eye rotation;
* by prediction (:func:`check_chessboard_numbering`): every image's corners against where a rough calibration
  of the reference and the pure translations (or of a prior) puts them.

The same turns name the images whose board turns otherwise than their poses (:func:`pairing_notes`): images
paired with the wrong poses.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from selfcal.errors import SelfcalError
from selfcal.geometry import rotation_angle_deg
from selfcal.motions import MotionPlan
from selfcal.session import Session
from selfcal.solvers.engine.triangulation import triangulate_points
from selfcal.solvers.linear.general import solve_linear
from selfcal.solvers.options import Options
from selfcal.vision.boards import BoardSpec, chessboard_orders, orient_chessboards
from selfcal.vision.tracking import TrackingInput, farthest_point_sampling, predict_pixels, rough_prediction

#: Rounds of renumbering a chessboard against the rough calibration's prediction (or the hand-eye rotation).
NUMBERING_ROUNDS = 3
#: The numbering check calibrates on at most this many well-spread corners (more add nothing to it).
NUMBERING_POINTS = 40
#: A numbering by rotations is kept when every board's orientation in the scene lies within this of the
#: reference's (the other numberings lie 90 or 180 degrees away).
ROTATION_TOLERANCE_DEG = 20.0
#: An image whose board turns to the others differ from the flange's by more than this (median) is named.
PAIRING_TOLERANCE_DEG = 15.0
#: The pairing check uses the images with at least this many board corners.
PAIRING_MIN_CORNERS = 6
#: Station pairs whose flange rotation is this far from 0 and 180 degrees give the hand-eye rotation its axes.
AXIS_MARGIN_DEG = 15.0


@dataclass(frozen=True)
class BoardTurns:
    """The board's rotation in the camera at the images where enough of it is seen, beside the mount's.

    Attributes
    ----------
    views : numpy.ndarray, shape (V,)
        The images (indices into the tracker's images).
    R_camera_board : numpy.ndarray, shape (V, O, 3, 3)
        The board's rotation in the camera at each view under each numbering of
        :func:`~selfcal.vision.boards.chessboard_orders` (one, ``O = 1``, for a board whose corners have ids).
    R_scene_mount : numpy.ndarray, shape (V, 3, 3)
        The recorded rotation of the camera's mount in the points' frame at each view.
    """

    views: np.ndarray
    R_camera_board: np.ndarray
    R_scene_mount: np.ndarray

    def gaps(self, chosen: np.ndarray | None = None) -> np.ndarray:
        """``(V, V)`` how far the angle of the board's turn between two views is from the flange's (degrees;
        the diagonal NaN), for the numbering ``chosen (V,)`` or, if None, the numbering of each pair's second
        view that fits best (a gap then says nothing of the numbering)."""
        V = len(self.views)
        i, j = np.triu_indices(V, 1)
        flange = rotation_angle_deg(np.swapaxes(self.R_scene_mount[i], 1, 2) @ self.R_scene_mount[j])
        first = self.R_camera_board[i, 0] if chosen is None else self.R_camera_board[i, chosen[i]]
        second = self.R_camera_board[j] if chosen is None else self.R_camera_board[j, chosen[j]][:, None]
        seen = rotation_angle_deg(first[:, None] @ np.swapaxes(second, -1, -2))  # (pairs, O)
        gap = np.full((V, V), np.nan)
        gap[i, j] = gap[j, i] = np.abs(seen - flange[:, None]).min(axis=1)
        return gap


def board_turns(corners: np.ndarray, inputs: TrackingInput, board: BoardSpec) -> BoardTurns | None:
    """:class:`BoardTurns` of the images with the whole grid (a chessboard, a circle grid) or at least
    :data:`PAIRING_MIN_CORNERS` corners (a ChArUco board) in ``corners (S, C, 2)``; None with fewer than
    three such images or when OpenCV cannot calibrate them."""
    if board.is_grid:
        views = np.flatnonzero(np.all(np.isfinite(corners), axis=(1, 2)))
        turns = _object_turns(board, chessboard_orders(board.cols, board.rows))
    else:
        views = np.flatnonzero(np.isfinite(corners).all(axis=2).sum(axis=1) >= PAIRING_MIN_CORNERS)
        turns = np.eye(3)[None]
    if len(views) < 3:
        return None
    try:
        R_camera_board = _camera_board_rotations(corners[views], board, inputs.size)
    except cv2.error:
        return None
    return BoardTurns(views, R_camera_board[:, None] @ turns[None], inputs.T_scene_mount[views, :3, :3])


def _object_turns(board: BoardSpec, orders: list[np.ndarray]) -> np.ndarray:
    """The in-plane rotation ``(O, 3, 3)`` of the board that each numbering amounts to: corner ``k`` of the
    renumbered grid is the board point ``G @ (P[k] - c) + c``."""
    points = board.object_points()
    centred = points - points.mean(axis=0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # a planar grid: scipy notes the third axis is free
        return np.array([Rotation.align_vectors(centred[order], centred)[0].as_matrix() for order in orders])


def _camera_board_rotations(corners: np.ndarray, board: BoardSpec, size: tuple[int, int]) -> np.ndarray:
    """The board's rotation in each camera ``R_camera_board (V, 3, 3)`` for the views ``corners (V, C, 2)`` (NaN
    where not found), from OpenCV's calibration of them (any numbering of a grid gives the same camera); when that
    camera is implausible (views that only roll about the board's normal leave the focal length free), from each
    view's pose with a focal length of the image's width (a wrong one tilts the board but keeps its roll)."""
    seen = [np.all(np.isfinite(view), axis=1) for view in corners]
    objects = [board.object_points()[found].astype(np.float32) for found in seen]
    images = [view[found].astype(np.float32) for view, found in zip(corners, seen)]
    flags = cv2.CALIB_ZERO_TANGENT_DIST | cv2.CALIB_FIX_K3
    _, K, _, rvecs, _ = cv2.calibrateCamera(objects, images, size, None, None, flags=flags)
    if not 0.1 < K[0, 0] / max(size) < 10.0:
        K = np.array([[max(size), 0.0, size[0] / 2], [0.0, max(size), size[1] / 2], [0.0, 0.0, 1.0]])
        rvecs = [cv2.solvePnP(o, i, K, None)[1] for o, i in zip(objects, images)]
    return Rotation.from_rotvec(np.array(rvecs).reshape(-1, 3)).as_matrix()


def _mispaired(turns: BoardTurns) -> np.ndarray:
    """``(V,)`` the median gap of each view's turns to the others (degrees, :meth:`BoardTurns.gaps`)."""
    return np.nanmedian(turns.gaps(), axis=1)


def pairing_notes(turns: BoardTurns | None, inputs: TrackingInput) -> list[str]:
    """A note naming the images whose board turns to the other images differ from the flange's by more than
    :data:`PAIRING_TOLERANCE_DEG` (median), if any: such an image and its pose do not belong together.

    Only angles are compared (a hand-eye rotation keeps them), so this needs no calibration; it sees images
    paired with the wrong poses, or poses in another convention, wherever the flange turns between images
    (not among pure translations).
    """
    if turns is None:
        return []
    mismatch = _mispaired(turns)
    wrong = np.flatnonzero(mismatch > PAIRING_TOLERANCE_DEG)
    if not len(wrong):
        return []
    named = ", ".join(f"{inputs.images[turns.views[v]].name} ({mismatch[v]:.0f} deg)" for v in wrong[:3])
    more = f" and {len(wrong) - 3} more" if len(wrong) > 3 else ""
    return [f"{len(wrong)} of {len(turns.views)} images turn otherwise than their poses: {named}{more} (the median "
            "gap between the board's turns to the other images and the flange's): check that the images pair with "
            "the right poses (their order, or the poses' image column) and the poses' convention"]


def check_pairing(corners: np.ndarray, inputs: TrackingInput, board: BoardSpec) -> list[str]:
    """:func:`pairing_notes` of a board's numbered ``corners (S, C, 2)``."""
    return pairing_notes(board_turns(corners, inputs, board), inputs)


def number_grids(corners: np.ndarray, inputs: TrackingInput, board: BoardSpec) -> tuple[np.ndarray, list[str]]:
    """Every image's chessboard or circle-grid ``corners (S, C, 2)`` (image order, NaN where not found) numbered
    like the reference image's, by the robot's rotations and then by prediction; the corners and the notes of
    :func:`pairing_notes` and of a numbering that neither check could make."""
    corners = orient_chessboards(corners, inputs.ref, board.cols, board.rows)
    turns = board_turns(corners, inputs, board)
    corners, by_rotations = number_by_rotations(corners, turns, inputs.ref, board)
    corners, notes = check_chessboard_numbering(corners, inputs, board)
    return corners, [*pairing_notes(turns, inputs), *([] if by_rotations else notes)]


def _hand_eye_rotation(R_scene_mount: np.ndarray, R_camera_board: np.ndarray) -> np.ndarray | None:
    """``R_mount_camera`` from the rotation axes of every pair of views (``axis(M) = X axis(N)`` where
    ``M = R_scene_mount_i^T R_scene_mount_j`` and ``N = R_camera_board_i R_camera_board_j^T``), or None when no
    pair turns enough."""
    i, j = np.triu_indices(len(R_scene_mount), 1)
    M = Rotation.from_matrix(np.swapaxes(R_scene_mount[i], 1, 2) @ R_scene_mount[j]).as_rotvec()
    N = Rotation.from_matrix(R_camera_board[i] @ np.swapaxes(R_camera_board[j], 1, 2)).as_rotvec()
    angle = np.degrees(np.linalg.norm(M, axis=1))
    use = (angle > AXIS_MARGIN_DEG) & (angle < 180.0 - AXIS_MARGIN_DEG) & (np.linalg.norm(N, axis=1) > 1e-9)
    if not use.any():
        return None
    unit_M = M[use] / np.linalg.norm(M[use], axis=1, keepdims=True)
    unit_N = N[use] / np.linalg.norm(N[use], axis=1, keepdims=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # one axis only: the turn about it is free, and harmless
        return Rotation.align_vectors(unit_M, unit_N, weights=np.sin(np.radians(angle[use])))[0].as_matrix()


def number_by_rotations(corners: np.ndarray, turns: BoardTurns | None, reference: int,
                        board: BoardSpec) -> tuple[np.ndarray, bool]:
    """Renumber the fully found grids in ``corners (S, C, 2)`` so that the board keeps one orientation in the
    scene through the recorded rotations (``turns``, :func:`board_turns`); the corners and whether the check
    was made.

    The images whose turns do not fit their poses whatever their numbering (:func:`pairing_notes`) are left
    out. The numbering of each other view is first chosen by the angles of its turns to the others (the median
    gap; a hand-eye rotation keeps angles), then, the hand-eye rotation fitted to the turns' axes, by the
    board's orientation in the scene against the reference's. Nothing changes, and the check is not made, with
    fewer than three such views, no turn between them, or a view no numbering fits within
    :data:`ROTATION_TOLERANCE_DEG`.
    """
    if turns is None or reference not in turns.views:
        return corners, False
    use = np.flatnonzero((_mispaired(turns) <= PAIRING_TOLERANCE_DEG) | (turns.views == reference))
    if len(use) < 3:
        return corners, False
    views, R_views, R_scene_mount = turns.views[use], turns.R_camera_board[use], turns.R_scene_mount[use]
    ref = int(np.flatnonzero(views == reference)[0])
    turns = BoardTurns(views, R_views, R_scene_mount)
    chosen = np.zeros(len(views), int)
    for _ in range(NUMBERING_ROUNDS):
        before = chosen.copy()
        for v in range(len(views)):
            if v != ref:
                costs = [np.nanmedian(turns.gaps(np.where(np.arange(len(views)) == v, o, chosen))[v])
                         for o in range(R_views.shape[1])]
                chosen[v] = int(np.argmin(costs))
        if np.array_equal(chosen, before):
            break
    for _ in range(NUMBERING_ROUNDS):
        X = _hand_eye_rotation(R_scene_mount, R_views[np.arange(len(views)), chosen])
        if X is None:
            return corners, False
        R_scene_board = R_scene_mount[:, None] @ X @ R_views  # (V, O, 3, 3)
        distance = rotation_angle_deg(R_scene_board @ R_scene_board[ref, 0].T)  # (V, O)
        before, chosen = chosen, np.argmin(distance, axis=1)
        chosen[ref] = 0
        if np.array_equal(chosen, before):
            break
    if np.max(distance[np.arange(len(views)), chosen]) > ROTATION_TOLERANCE_DEG:
        return corners, False
    orders = chessboard_orders(board.cols, board.rows)
    out = corners.copy()
    for v, s in enumerate(views):
        out[s] = corners[s][orders[chosen[v]]]
    return out, True


def _linear_prediction(session: Session, T_scene_mount: np.ndarray, pixel_noise_px: float) -> np.ndarray:
    """Every corner predicted ``(S, C, 2)`` at the images' mount poses ``T_scene_mount (S, 4, 4)`` through the
    linear method's calibration of at most :data:`NUMBERING_POINTS` well-spread corners, every corner placed
    from the reference and the pure translations alone: the stations whose numbering the reference fixes."""
    plan = MotionPlan.of(session)
    reference = session.points_px[plan.reference_index]
    seen = np.flatnonzero(np.all(np.isfinite(reference), axis=1))
    subset = seen[farthest_point_sampling(reference[seen], NUMBERING_POINTS)]
    few = Session.from_arrays(session.T_base_flange, session.points_px[:, subset], length_unit=session.length_unit,
                              image_size=session.image_size, names=session.names, reference=session.reference,
                              setup=session.setup)
    rough = solve_linear(few, plan, Options(pixel_noise_px=pixel_noise_px))  # same poses: the same plan
    trusted = [plan.reference_index, *(m.index for m in plan.translations)]
    points = triangulate_points(rough.K, rough.distortion.vector,
                                session.T_scene_mount[trusted] @ rough.T_mount_camera, session.points_px[trusted])
    predicted = predict_pixels(rough, np.nan_to_num(points), T_scene_mount)
    predicted[:, ~np.all(np.isfinite(points), axis=1)] = np.nan
    return predicted


def check_chessboard_numbering(corners: np.ndarray, inputs: TrackingInput, board) -> tuple[np.ndarray, list[str]]:
    """Renumber each image's chessboard ``corners (S, C, 2)`` to fit the robot's motion: the numbering nearest
    the corners' prediction (until no image changes); the corners and a note if it could not be checked.

    The prediction comes from the linear method where the motions allow it (no prior given), the corners
    placed from the reference and the pure translations, whose numbering the reference fixes; with a prior,
    from a rough refinement of all corners. A robust refinement of every image would fit the misnumbered
    ones too well: with a quarter of the images turned by 180 degrees, the Huber cost is lowest for a
    degenerate camera (measured: fu 22 px for 800).
    """
    orders = chessboard_orders(board.cols, board.rows)
    T_scene_mount = inputs.T_scene_mount
    for _ in range(NUMBERING_ROUNDS):
        session = inputs.session(corners, ())
        try:
            if inputs.prior is None:
                predicted = _linear_prediction(session, T_scene_mount, inputs.pixel_noise_px)
            else:
                predicted = rough_prediction(session, T_scene_mount, inputs.pixel_noise_px, inputs.prior).pixels
        except SelfcalError as error:
            return corners, [f"the chessboard numbering could not be checked against the robot's motion ({error}); "
                             "it relies on the camera rolling less than 90 degrees between images"]
        changed = False
        for s in range(len(corners)):
            if s == inputs.ref or not np.all(np.isfinite(corners[s])):
                continue
            distance = [np.linalg.norm(corners[s][o] - predicted[s], axis=1) for o in orders]
            cost = [np.median(d[np.isfinite(d)]) if np.isfinite(d).any() else np.inf for d in distance]
            best = int(np.argmin(cost))
            if best:
                corners[s] = corners[s][orders[best]]
                changed = True
        if not changed:
            break
    return corners, []
