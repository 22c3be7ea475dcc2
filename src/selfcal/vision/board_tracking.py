"""Board or marker corners as the points: corners by id in every image, the chessboard's numbering checked
against the robot's motion. The calibration uses only the identity of the corners, never the board's geometry
(which only helps to number a grid, :mod:`selfcal.vision.board_numbering`)."""

from __future__ import annotations

import numpy as np

from selfcal.errors import InputError
from selfcal.vision.board_numbering import check_pairing, number_grids
from selfcal.vision.boards import BoardDetector
from selfcal.vision.status import TrackStatus
from selfcal.vision.tracking import PointsSpec, Tracks, TrackingInput, farthest_point_sampling

#: A pixel seed picks the board corner within this distance.
SEED_RADIUS_PX = 20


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
        if board.is_grid:
            corners, more = number_grids(corners, self.inputs, board)
            notes = [*more, *notes]
        elif board.kind == "charuco":  # a board's geometry gives its turns: do they follow the flange's?
            notes = [*check_pairing(corners, self.inputs, board), *notes]
        if not np.all(np.isfinite(corners[ref]), axis=1).any():
            raise InputError(f"{images[ref].name} (the reference image): {missing}")
        ids = _chosen_ids(corners[ref], self.spec, board, images[ref].name)
        observed = corners[:, ids]
        status = [tuple(TrackStatus.OK if np.all(np.isfinite(p)) else TrackStatus.LOST for p in station)
                  for station in observed]
        status[ref] = (TrackStatus.REFERENCE,) * len(ids)
        return Tracks(observed, tuple(str(i) for i in ids), tuple(notes), tuple(np.zeros((0, 2)) for _ in gray), None,
                      tuple(status))
