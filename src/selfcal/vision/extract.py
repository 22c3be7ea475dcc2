"""From images and robot poses to a session: detect the points, keep each the same physical point.

``selfcal extract`` calls :func:`extract`. Detectors (``--detector``):

* ``circles``: filled dots or rings, dark or bright (a ring's centre is corrected for perspective);
* ``crosses``: cross or checker corners (saddle points);
* ``template``: a patch around each point of the reference image, found again by correlation;
* ``chessboard:COLSxROWS`` (inner corners) and ``charuco:COLSxROWS:SQUARE_MM:DICT``: board corners by id,
  so that any two or more corners can serve as the "arbitrary" points (the board's geometry is not used).

Points (``--points``): ``auto:N`` (N strong, well-spread points of the reference image), board corner ids
(``0,475``), or pixel seeds in the reference image (``u,v;u,v``; a single seed ends with ``;``).

Correspondence: boards by id (a chessboard's 180-degree ambiguity is resolved against the reference).
Other detectors first predict every reference point in every image from the SIFT matches around it, then, once a
rough calibration of the assigned points exists, with the robot's recorded motion; a point goes where
exactly one candidate is near its prediction, else it is null (lost or ambiguous) at that image.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from selfcal.camera import project
from selfcal.errors import InputError, SelfcalError
from selfcal.geometry import invert_transform
from selfcal.motions import MotionKind, classify_poses
from selfcal.vision.boards import BoardDetector, chessboard_orders, orient_chessboards, parse_board
from selfcal.vision.correspondence import (SiftMatcher, apply_homography, assign, homography_affine,
                                             match_rotation, match_translation, rotation_homography,
                                             translation_model)
from selfcal.vision.points import CircleDetector, CrossDetector
from selfcal.vision.template import extract_patch, match_template
from selfcal.result import Calibration
from selfcal.session import Session
from selfcal.solvers import calibrate
from selfcal.solvers.options import Loss, Method, RefineOptions

POINT_DETECTORS = ("circles", "crosses", "template")
#: Half-size of the template patch in pixels.
TEMPLATE_HALF = 20


@dataclass
class Extraction:
    """What :func:`extract` found.

    Attributes
    ----------
    session : Session
    notes : list of str
        Every point that was lost or ambiguous at an image, and every image where something failed.
    candidates : list of numpy.ndarray
        Rough candidate positions per image (empty for boards and templates), for overlays.
    predicted : numpy.ndarray or None, shape (S, N, 2)
        The last prediction of every point in every image (NaN where none).
    status : list of list of str
        Per image and point: ``ok``, ``lost``, ``ambiguous``, ``unmatched`` (no prediction) or ``reference``.
    images, names : list
        The image files and their station names, in image order (``candidates``, ``predicted`` and
        ``status`` follow it; the session puts the reference first).
    """

    session: Session
    notes: list[str] = field(default_factory=list)
    candidates: list[np.ndarray] = field(default_factory=list)
    predicted: np.ndarray | None = None
    status: list[list[str]] = field(default_factory=list)
    images: list[Path] = field(default_factory=list)
    names: list[str] = field(default_factory=list)


def load_gray(path: Path) -> np.ndarray:
    image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if image is None:
        raise InputError(f"{path}: cannot read the image (missing file or not an image)")
    return image


def _farthest_point_sampling(points: np.ndarray, count: int) -> list[int]:
    """Indices of ``count`` well-spread points: start near the centroid, then always the farthest."""
    if count >= len(points):
        return list(range(len(points)))
    chosen = [int(np.argmin(np.linalg.norm(points - points.mean(axis=0), axis=1)))]
    distance = np.linalg.norm(points - points[chosen[0]], axis=1)
    while len(chosen) < count:
        chosen.append(int(np.argmax(distance)))
        distance = np.minimum(distance, np.linalg.norm(points - points[chosen[-1]], axis=1))
    return chosen


def parse_points_spec(spec: str | None, *, board: bool):
    """``("auto", N)``, ``("ids", [...])``, ``("seeds", (K, 2))`` or ``("all", None)``."""
    if spec is None:
        return ("all", None) if board else ("auto", 8)
    text = spec.strip()
    if text.startswith("auto:"):
        try:
            count = int(text[5:])
        except ValueError:
            count = 0
        if count < 2:
            raise InputError(f"--points {spec!r}: auto:N needs a whole number N of at least 2")
        return "auto", count
    if board and ";" not in text:
        try:
            ids = [int(v) for v in text.split(",") if v.strip()]
        except ValueError:
            raise InputError(f"--points {spec!r}: board corner ids are whole numbers, e.g. 0,475") from None
        if len(ids) < 2 or len(set(ids)) != len(ids):
            raise InputError(f"--points {spec!r}: give two or more different corner ids")
        return "ids", ids
    try:
        seeds = np.array([[float(v) for v in pair.split(",")] for pair in text.split(";") if pair.strip()])
    except ValueError:
        seeds = np.zeros((0, 3))
    if seeds.ndim != 2 or seeds.shape[1] != 2 or len(seeds) < 1:
        raise InputError(f"--points {spec!r}: use auto:N, corner ids (0,475) or pixel seeds (u,v;u,v)")
    return "seeds", seeds


def _make_detector(spec: str):
    if spec == "circles":
        return CircleDetector()
    if spec == "crosses":
        return CrossDetector()
    if spec == "template":
        return None
    if spec.startswith(("chessboard:", "charuco:")):
        return BoardDetector(parse_board(spec))
    raise InputError(f"unknown detector {spec!r}; use circles, crosses, template, chessboard:COLSxROWS or "
                     "charuco:COLSxROWS:SQUARE_MM:DICT")


def predict_pixels(calibration: Calibration, points_base: np.ndarray, T_base_flange: np.ndarray) -> np.ndarray:
    """Pixels ``(S, N, 2)`` of base-frame points through a calibration at every pose (NaN behind the camera)."""
    T_camera_base = invert_transform(T_base_flange @ calibration.T_flange_camera)
    return project(calibration.K, calibration.distortion, T_camera_base, points_base)


def _calibration_affine(calibration: Calibration, point: np.ndarray, T_base_flange_ref: np.ndarray,
                        T_base_flange_station: np.ndarray):
    """Local affine map of a patch, treating it as facing the reference camera at the point's depth."""
    T_base_camera = T_base_flange_ref @ calibration.T_flange_camera
    depth = (invert_transform(T_base_camera) @ np.append(point, 1.0))[2]
    step = depth / calibration.intrinsics.fu
    offsets = np.array([point, point + step * T_base_camera[:3, 0], point + step * T_base_camera[:3, 1]])
    ref = predict_pixels(calibration, offsets, T_base_flange_ref[None])[0]
    there = predict_pixels(calibration, offsets, T_base_flange_station[None])[0]
    A_ref = np.column_stack([ref[1] - ref[0], ref[2] - ref[0]])
    A_there = np.column_stack([there[1] - there[0], there[2] - there[0]])
    if not (np.all(np.isfinite(A_ref)) and np.all(np.isfinite(A_there))):
        return None
    return A_there @ np.linalg.inv(A_ref)


def extract(images: list[Path], poses: np.ndarray, *, length_unit: str, detector: str,
            points: str | None = None, reference: str | None = None, session_dir: Path = Path("."),
            pixel_noise_px: float = 0.5, prior=None) -> Extraction:
    """Detect and track points in ``images`` taken at flange poses ``poses (S, 4, 4)``.

    Parameters
    ----------
    images : list of pathlib.Path
        In station order (pair them with the poses before calling).
    poses : numpy.ndarray, shape (S, 4, 4)
        ``T_base_flange`` of each image, in ``length_unit``.
    length_unit : str
    detector, points : str
        See the module docstring.
    reference : str, optional
        Name (file stem) of the reference image; default the image whose flange orientation the most other
        images share (so that they are pure translations from it), the first of equals.
    session_dir : pathlib.Path
        Folder of the session file to be written (image paths are stored relative to it).
    pixel_noise_px : float
        Expected noise, for the rough calibrations that check correspondences.
    prior : selfcal.solvers.refine.Prior, optional
        Start of the rough calibrations when the session has no pure translations.

    Raises
    ------
    InputError
        Unreadable images, sizes that differ, a bad points spec, a seed with no feature near it, or a point
        found in fewer than two images.
    """
    if len(images) != len(poses):
        raise InputError(f"{len(images)} images but {len(poses)} poses; images pair with poses by sorted file "
                         "name and line order, so the counts must match")
    if len(images) < 2:
        raise InputError("extract needs two or more images")
    gray = [load_gray(path) for path in images]
    height, width = gray[0].shape
    for path, image in zip(images, gray):
        if image.shape != (height, width):
            raise InputError(f"{path}: the image is {image.shape[1]} x {image.shape[0]}, the first one "
                             f"{width} x {height}; all images must have the same size")
    names = _station_names(images)
    ref = _default_reference(poses, length_unit) if reference is None else _reference_index(reference, names, images)
    found = _make_detector(detector)
    if isinstance(found, BoardDetector):
        result = _extract_board(found, gray, ref, points, images, poses, length_unit, pixel_noise_px, prior)
    else:
        result = _extract_points(found, gray, ref, points, poses, names, images, (width, height), length_unit,
                                 pixel_noise_px, prior)
    observed, point_names, notes, candidates, predicted, status = result
    seen = np.all(np.isfinite(observed), axis=2)
    for k in range(observed.shape[1]):
        if seen[:, k].sum() < 2:
            where = [images[s].name for s in np.flatnonzero(seen[:, k])]
            raise InputError(f"point {point_names[k]} is found only in image {', '.join(where) or 'none'}; every "
                             "point must be found in two or more images (check the detector, the points, or "
                             "the overlays)")
    for s in np.flatnonzero(~seen.any(axis=1)):
        notes.append(f"image {images[s].name}: no point found; the station is kept with every point null")
    session = _build_session(observed, poses, names, images, ref, length_unit, (width, height), point_names,
                             session_dir)
    return Extraction(session, notes, candidates, predicted, status, list(images), names)


def _motion_kinds(poses: np.ndarray, reference: int, length_unit: str) -> list[MotionKind]:
    """The motion kind of every station relative to the reference, from the poses alone."""
    return [m.kind for m in classify_poses(poses, reference, length_unit)]


def _default_reference(poses: np.ndarray, length_unit: str) -> int:
    """The image whose orientation the most other images share (pure translations from it); the first of
    equals."""
    counts = [_motion_kinds(poses, i, length_unit).count(MotionKind.TRANSLATION) for i in range(len(poses))]
    return int(np.argmax(counts))


def _station_names(images: list[Path]) -> list[str]:
    stems = [p.stem for p in images]
    return stems if len(set(stems)) == len(stems) else [p.name for p in images]


def _reference_index(reference: str, names: list[str], images: list[Path]) -> int:
    for i, (name, path) in enumerate(zip(names, images)):
        if reference in (name, path.name, str(path)):
            return i
    raise InputError(f"--reference {reference!r} names no image; the images are {', '.join(names[:6])} ...")


def _build_session(observed, poses, names, images, ref, length_unit, size, point_names, session_dir) -> Session:
    """The session of what is observed, the reference station first, image paths relative to ``session_dir``."""
    order = [ref, *[s for s in range(len(images)) if s != ref]]
    relative = [Path(os.path.relpath(Path(images[s]).resolve(), Path(session_dir).resolve())).as_posix() for s in order]
    return Session.from_arrays(poses[order], observed[order], length_unit=length_unit, image_size=size,
                               names=[names[s] for s in order], point_names=tuple(point_names), images=relative)


def _rough_prediction(session: Session, poses: np.ndarray, pixel_noise_px: float, prior):
    """A rough calibration (``refined``, Huber loss) of what is matched so far, and every point's predicted
    pixels at every pose (NaN for points it could not place)."""
    rough = calibrate(session, Method.REFINED, RefineOptions(loss=Loss.HUBER, loss_scale_px=max(1.0, 3 * pixel_noise_px),
                                                             pixel_noise_px=pixel_noise_px, prior=prior))
    predicted = predict_pixels(rough, np.nan_to_num(rough.points_base), poses)
    predicted[:, ~np.all(np.isfinite(rough.points_base), axis=1)] = np.nan
    return rough, predicted


def _check_chessboard_numbering(corners, poses, ref, board, length_unit, size, pixel_noise_px, prior, notes):
    """Renumber each image's chessboard to fit the robot's motion: the numbering nearest the corners'
    prediction through a rough calibration of all corners (until no image changes)."""
    orders = chessboard_orders(board.cols, board.rows)
    names = [str(s) for s in range(len(corners))]
    for _ in range(3):
        session = _build_session(corners, poses, names, names, ref, length_unit, size, names[:0], Path("."))
        try:
            _, predicted = _rough_prediction(session, poses, pixel_noise_px, prior)
        except SelfcalError as error:
            notes.append(f"the chessboard numbering could not be checked against the robot's motion ({error}); "
                         "it relies on the camera rolling less than 90 degrees between images")
            return corners
        changed = False
        for s in range(len(corners)):
            if s == ref or not np.all(np.isfinite(corners[s])):
                continue
            cost = [np.nanmedian(np.linalg.norm(corners[s][o] - predicted[s], axis=1)) for o in orders]
            best = int(np.argmin(cost))
            if best:
                corners[s] = corners[s][orders[best]]
                changed = True
        if not changed:
            break
    return corners


def _extract_board(detector: BoardDetector, gray, ref, points_spec, images, poses, length_unit, pixel_noise_px,
                   prior):
    board = detector.board
    corners = np.array([detector.detect(image) for image in gray])
    notes = [f"image {images[s].name}: the board was not found" for s in range(len(gray))
             if not np.isfinite(corners[s]).any()]
    if board.kind == "chessboard":
        corners = orient_chessboards(corners, ref, board.cols, board.rows)
        size = gray[0].shape[::-1]
        corners = _check_chessboard_numbering(corners, poses, ref, board, length_unit, size, pixel_noise_px, prior,
                                              notes)
    seen_ref = np.all(np.isfinite(corners[ref]), axis=1)
    if not seen_ref.any():
        raise InputError(f"{images[ref].name} (the reference image): the board was not found")
    kind, value = parse_points_spec(points_spec, board=True)
    if kind == "all":
        ids = list(np.flatnonzero(seen_ref))
    elif kind == "auto":
        candidates = np.flatnonzero(seen_ref)
        ids = list(candidates[_farthest_point_sampling(corners[ref][candidates], value)])
    elif kind == "ids":
        ids = value
        for i in ids:
            if not 0 <= i < board.n_corners:
                raise InputError(f"--points: corner id {i} does not exist (the board has ids 0-{board.n_corners - 1})")
            if not seen_ref[i]:
                raise InputError(f"{images[ref].name} (the reference image): corner {i} is not found")
    else:
        visible = np.flatnonzero(seen_ref)
        ids = []
        for u, v in value:
            d = np.linalg.norm(corners[ref][visible] - [u, v], axis=1)
            if d.min() > 20:
                raise InputError(f"{images[ref].name}: no board corner within 20 px of the seed ({u:g}, {v:g})")
            ids.append(int(visible[np.argmin(d)]))
    observed = corners[:, ids]
    status = [["ok" if np.all(np.isfinite(p)) else "lost" for p in station] for station in observed]
    status[ref] = ["reference"] * len(ids)
    return observed, [str(i) for i in ids], notes, [np.zeros((0, 2))] * len(gray), None, status


def _select_reference_points(detector, image, candidates, spec):
    kind, value = parse_points_spec(spec, board=False)
    if kind == "ids":
        raise InputError("--points: corner ids need a board detector")
    if detector is None:  # template: any textured point will do
        if kind == "seeds":
            return np.asarray(value, float)
        corners = cv2.goodFeaturesToTrack(image, 400, 0.05, 2 * TEMPLATE_HALF, blockSize=7)
        if corners is None:
            raise InputError("the reference image has no textured point to track")
        corners = corners.reshape(-1, 2).astype(float)
        margin = 2 * TEMPLATE_HALF
        inside = ((corners[:, 0] > margin) & (corners[:, 1] > margin) & (corners[:, 0] < image.shape[1] - margin)
                  & (corners[:, 1] < image.shape[0] - margin))
        return corners[inside][: 3 * value]
    if len(candidates.xy) == 0:
        raise InputError(f"the reference image has no {detector.name} feature")
    if kind == "seeds":
        chosen = []
        for u, v in value:
            d = np.linalg.norm(candidates.xy - [u, v], axis=1)
            if d.min() > 15:
                raise InputError(f"the reference image has no {detector.name} feature within 15 px of the seed "
                                 f"({u:g}, {v:g})")
            chosen.append(int(np.argmin(d)))
        refined = detector.refine(image, candidates.xy[chosen], candidates.size[chosen])
        bad = np.flatnonzero(~np.all(np.isfinite(refined), axis=1))
        if bad.size:
            raise InputError(f"the reference image: the feature near seed {tuple(value[bad[0]])} could not be "
                             f"refined as {detector.name}")
        return refined
    # auto: the strongest candidates that refine; extract() keeps the N best tracked and best spread
    order = np.argsort(-candidates.score)[: 3 * value]
    refined = detector.refine(image, candidates.xy[order], candidates.size[order])
    good = np.all(np.isfinite(refined), axis=1)
    if good.sum() < 2:
        raise InputError(f"the reference image has fewer than two {detector.name} features")
    return refined[good]


def _extract_points(detector, gray, ref, points_spec, poses, names, images, size, length_unit, pixel_noise_px,
                    prior):
    candidates = [detector.candidates(image) if detector is not None else None for image in gray]
    ref_points = _select_reference_points(detector, gray[ref], candidates[ref], points_spec)
    n_points = len(ref_points)
    if detector is None:
        ref_sizes = np.full(n_points, TEMPLATE_HALF / 3)
    else:
        nearest = [int(np.argmin(np.linalg.norm(candidates[ref].xy - p, axis=1))) for p in ref_points]
        ref_sizes = candidates[ref].size[nearest]
    point_names = [str(k) for k in range(n_points)]
    patches = [extract_patch(gray[ref], p, TEMPLATE_HALF) for p in ref_points] if detector is None else None
    S = len(gray)
    observed = np.full((S, n_points, 2), np.nan)
    observed[ref] = ref_points
    status = [["unmatched"] * n_points for _ in range(S)]
    status[ref] = ["reference"] * n_points
    notes = []

    def keep_assigned(s, index, states):
        observed[s] = np.nan
        chosen = index >= 0
        if chosen.any():
            observed[s, chosen] = detector.refine(gray[s], candidates[s].xy[index[chosen]],
                                                  candidates[s].size[index[chosen]])
        status[s] = [state if np.all(np.isfinite(observed[s, k])) or state != "ok" else "lost"
                     for k, state in enumerate(states)]

    def match_templates(s, centres, affines, search, lines=None, band=0.0):
        for k in range(n_points):
            if not np.all(np.isfinite(centres[k])):
                observed[s, k], status[s][k] = np.nan, "unmatched"
                continue
            position, _, state = match_template(gray[s], patches[k], centres[k], affines[k], int(np.ceil(search[k])),
                                                None if lines is None else lines[k], band)
            observed[s, k] = position if position is not None else np.nan
            status[s][k] = state

    # First round: what the robot's motion type allows, before any calibration.
    kinds = _motion_kinds(poses, ref, length_unit)
    matcher = SiftMatcher(gray[ref])
    rng = np.random.default_rng(0)
    for s in range(S):
        if kinds[s] == "translation":
            model = translation_model(matcher, gray[s], rng)
            if model is None:
                notes.append(f"image {images[s].name}: too few SIFT matches consistent with a translation")
            elif detector is None:
                ends = [model.segment(p) for p in ref_points]
                centres = np.array([(a + b) / 2 for a, b, _ in ends])
                search = [np.linalg.norm(b - a) / 2 + 2 * model.threshold for a, b, _ in ends]
                match_templates(s, centres, [None] * n_points, search, [line for *_, line in ends],
                                2 * model.threshold)
            else:
                keep_assigned(s, *match_translation(matcher, model, gray[s], ref_points, ref_sizes, candidates[s].xy))
        elif kinds[s] in ("rotation", "general"):
            H = rotation_homography(matcher, gray[s])
            gate = (0.03 if kinds[s] == "rotation" else 0.06) * max(size)
            if H is None:
                notes.append(f"image {images[s].name}: too few SIFT matches consistent with a homography")
            elif detector is None:
                match_templates(s, apply_homography(H, ref_points), [homography_affine(H, p) for p in ref_points],
                                [gate] * n_points)
            else:
                keep_assigned(s, *match_rotation(matcher, H, gray[s], ref_points, ref_sizes, candidates[s].xy, gate))

    # Later rounds: every station, predicted through a rough calibration of what is matched so far.
    predicted = None
    for _ in range(3):
        session = _build_session(observed, poses, names, images, ref, length_unit, size, point_names, Path("."))
        try:
            rough, predicted = _rough_prediction(session, poses, pixel_noise_px, prior)
        except SelfcalError as error:
            notes.append(f"the correspondences could not be checked with a rough calibration ({error}); the "
                         "image-to-image matches are kept")
            break
        points_base = rough.points_base
        gate = max(5.0, 8.0 * (rough.residuals.rms_px if rough.residuals else 1.0))
        for s in range(S):
            if s == ref:
                continue
            if detector is None:
                affines = [_calibration_affine(rough, p, poses[ref], poses[s]) if np.all(np.isfinite(p)) else None
                           for p in points_base]
                match_templates(s, predicted[s], affines, [gate] * n_points)
            else:
                keep_assigned(s, *assign(candidates[s].xy, predicted[s], gate))
    kind, count = parse_points_spec(points_spec, board=False)
    if kind == "auto" and n_points > count:
        # Of the tentative points, keep N: those tracked at the most stations, then the best spread.
        tracked = np.all(np.isfinite(observed), axis=2).sum(axis=0)
        threshold = max(2, np.sort(tracked)[::-1][count - 1])
        best = np.flatnonzero(tracked >= threshold)
        keep = sorted(best[_farthest_point_sampling(ref_points[best], count)])
        observed = observed[:, keep]
        status = [[row[k] for k in keep] for row in status]
        predicted = None if predicted is None else predicted[:, keep]
        point_names = [str(k) for k in range(len(keep))]
        n_points = len(keep)
    for s in range(S):
        for k in range(n_points):
            if status[s][k] in ("lost", "ambiguous", "unmatched"):
                notes.append(f"image {images[s].name}, point {point_names[k]}: {status[s][k]}")
    rough_candidates = [c.xy if c is not None else np.zeros((0, 2)) for c in candidates]
    return observed, point_names, notes, rough_candidates, predicted, status
