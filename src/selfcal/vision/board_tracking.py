"""Board or marker corners as the points: corners by id in every image, the chessboard's numbering checked
against the robot's motion. The board's geometry is never used, only the identity of its corners."""

from __future__ import annotations

import numpy as np

from selfcal.errors import InputError, SelfcalError
from selfcal.motions import MotionPlan
from selfcal.session import Session
from selfcal.solvers.linear.general import solve_linear
from selfcal.solvers.options import Options
from selfcal.solvers.engine.triangulation import triangulate_points
from selfcal.vision.boards import BoardDetector, chessboard_orders, orient_chessboards
from selfcal.vision.status import TrackStatus
from selfcal.vision.tracking import (PointsSpec, Tracks, TrackingInput, farthest_point_sampling, predict_pixels,
                                     rough_prediction)

#: Rounds of renumbering a chessboard against the rough calibration's prediction.
NUMBERING_ROUNDS = 3
#: The numbering check calibrates on at most this many well-spread corners (more add nothing to it).
NUMBERING_POINTS = 40
#: A pixel seed picks the board corner within this distance.
SEED_RADIUS_PX = 20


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


def _chosen_ids(corners_ref: np.ndarray, spec: PointsSpec, board, reference_name: str) -> list[int]:
    seen_ref = np.all(np.isfinite(corners_ref), axis=1)
    if spec.kind == "all":
        return list(np.flatnonzero(seen_ref))
    if spec.kind == "auto":
        candidates = np.flatnonzero(seen_ref)
        return list(candidates[farthest_point_sampling(corners_ref[candidates], spec.count)])
    if spec.kind == "ids":
        for i in spec.ids:
            if not 0 <= i < board.n_corners:
                raise InputError(f"--points: corner id {i} does not exist (the ids are 0-{board.n_corners - 1})")
            if not seen_ref[i]:
                raise InputError(f"{reference_name} (the reference image): corner {i} is not found")
        return list(spec.ids)
    visible = np.flatnonzero(seen_ref)
    ids = []
    for u, v in spec.seeds:
        d = np.linalg.norm(corners_ref[visible] - [u, v], axis=1)
        if d.min() > SEED_RADIUS_PX:
            raise InputError(f"{reference_name}: no board corner within {SEED_RADIUS_PX} px of the seed ({u:g}, {v:g})")
        ids.append(int(visible[np.argmin(d)]))
    return ids


class BoardTracker:
    """Board corners by id, over one set of images.

    Parameters
    ----------
    inputs : TrackingInput
    detector : BoardDetector
    spec : PointsSpec
        ``all`` corners, ``auto``, corner ``ids`` or pixel ``seeds`` in the reference image.
    """

    def __init__(self, inputs: TrackingInput, detector: BoardDetector, spec: PointsSpec):
        self.inputs, self.detector, self.spec = inputs, detector, spec

    def run(self) -> Tracks:
        """The chosen board corners in every image, by id."""
        gray, ref, images = self.inputs.gray, self.inputs.ref, self.inputs.images
        board = self.detector.board
        corners = np.array([self.detector.detect(image) for image in gray])
        missing = "no marker was found" if board.kind == "markers" else "the board was not found"
        notes = [f"image {images[s].name}: {missing}" for s in range(len(gray))
                 if not np.isfinite(corners[s]).any()]
        if board.kind == "chessboard":
            corners = orient_chessboards(corners, ref, board.cols, board.rows)
            corners, more = check_chessboard_numbering(corners, self.inputs, board)
            notes += more
        if not np.all(np.isfinite(corners[ref]), axis=1).any():
            raise InputError(f"{images[ref].name} (the reference image): {missing}")
        ids = _chosen_ids(corners[ref], self.spec, board, images[ref].name)
        observed = corners[:, ids]
        status = [tuple(TrackStatus.OK if np.all(np.isfinite(p)) else TrackStatus.LOST for p in station)
                  for station in observed]
        status[ref] = (TrackStatus.REFERENCE,) * len(ids)
        return Tracks(observed, tuple(str(i) for i in ids), tuple(notes), tuple(np.zeros((0, 2)) for _ in gray), None,
                      tuple(status))
