"""From images and robot poses to a session: detect the points, keep each the same physical point.

``selfcal extract`` calls :func:`extract`. Detectors (``--detector``):

* ``circles``: filled dots or rings, dark or bright (a ring's centre is corrected for perspective);
* ``crosses``: cross or checker corners (saddle points);
* ``template``: a patch around each point of the reference image, found again by correlation;
* ``features``: natural scene points (SIFT keypoints matched between the stations and bootstrapped through
  the robot's motion, :mod:`selfcal.vision.feature_tracking`): no board, no markers;
* ``chessboard:COLSxROWS`` (inner corners), ``charuco:COLSxROWS:SQUARE_MM:DICT`` and ``circlegrid:COLSxROWS``
  (a symmetric grid of dots, dark or bright): board corners (dot centres) by id,
  so that any two or more corners can serve as the "arbitrary" points (the board's geometry is not used);
* ``aruco:DICT`` and ``apriltag:FAMILY`` (Kalibr's AprilGrid is ``apriltag:36h11``): the four corners of every
  marker in view, by id (``4 * marker + corner``, :mod:`selfcal.vision.markers`); no layout is needed.

Points (``--points``): ``auto:N`` (N strong, well-spread points of the reference image; for ``features``
the N tracks seen at the most stations, spread in the image and in depth), board corner ids (``0,475``), or
pixel seeds in the reference image (``u,v;u,v``; a single seed ends with ``;``).

Correspondence: boards by id (:mod:`selfcal.vision.board_tracking`; a grid's 180-degree ambiguity is
resolved against the reference and the robot's motion, :mod:`selfcal.vision.board_numbering`). Other detectors are tracked by
:mod:`selfcal.vision.tracking`: first from the SIFT matches around each point, then, once a rough
calibration of the assigned points exists, with the robot's recorded motion; a point goes where exactly one
candidate is near its prediction, else it is null (lost or ambiguous) at that image.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from selfcal.errors import InputError
from selfcal.motions import MotionKind, classify_poses
from selfcal.session import Session, Setup
from selfcal.solvers.options import PIXEL_NOISE_PX, Prior
from selfcal.vision.progress import progress
from selfcal.vision.board_tracking import BoardTracker
from selfcal.vision.boards import BoardDetector, parse_board
from selfcal.vision.feature_tracking import DEFAULT_COUNT, FeatureTracker
from selfcal.vision.markers import MarkerDetector, parse_markers
from selfcal.vision.masks import load_mask
from selfcal.vision.points import CircleDetector, CrossDetector
from selfcal.vision.status import TrackStatus
from selfcal.io.images import read_image
from selfcal.vision.tracking import (CandidateMatcher, PointTracker, TemplateMatcher, Tracker, Tracks, TrackingInput,
                                     parse_points_spec)

DETECTORS = ("circles", "crosses", "template", "features", "chessboard:COLSxROWS", "charuco:COLSxROWS:SQUARE_MM:DICT",
             "circlegrid:COLSxROWS", "aruco:DICT", "apriltag:FAMILY")


@dataclass(frozen=True)
class Extraction:
    """What :func:`extract` found.

    Attributes
    ----------
    session : Session
    notes : tuple of str
        Every point that was lost or ambiguous at an image, and every image where something failed.
    candidates : tuple of numpy.ndarray
        Rough candidate positions per image (empty for boards and templates), for overlays.
    predicted : numpy.ndarray or None, shape (S, N, 2)
        The last prediction of every point in every image (NaN where none).
    status : tuple of tuple of TrackStatus
        Per image and point.
    images, names : tuple
        The image files and their station names, in image order (``candidates``, ``predicted`` and
        ``status`` follow it; the session puts the reference first).
    dropped : tuple of str
        Natural feature tracks dropped as wrong by the last robust solve.
    """

    session: Session
    notes: tuple[str, ...]
    candidates: tuple[np.ndarray, ...]
    predicted: np.ndarray | None
    status: tuple[tuple[TrackStatus, ...], ...]
    images: tuple[Path, ...]
    names: tuple[str, ...]
    dropped: tuple[str, ...] = ()


def load_gray(path: Path) -> np.ndarray:
    """An image file as 8-bit gray."""
    return read_image(path)


def extract(images: list[Path], poses: np.ndarray, *, length_unit: str, detector: str,
            points: str | None = None, reference: str | None = None, session_dir: Path = Path("."),
            pixel_noise_px: float = PIXEL_NOISE_PX, prior: Prior | None = None,
            mask: Path | None = None, setup: Setup | str = Setup.EYE_IN_HAND, jobs: int = 1) -> Extraction:
    """Detect and track points in ``images`` taken at flange poses ``poses (S, 4, 4)``.

    Parameters
    ----------
    images : list of pathlib.Path
        In station order (pair them with the poses before calling:
        :func:`selfcal.io.pose_files.pair_images_with_poses`).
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
    prior : Prior, optional
        Start of the rough calibrations when the session has no pure translations.
    mask : pathlib.Path, optional
        Regions where no natural feature may be taken (:mod:`selfcal.vision.masks`); ``features`` only.
    setup : Setup or str
        ``eye-to-hand``: the points are on the gripper and the camera is fixed. The trackers' rough calibrations
        are eye-to-hand sessions, their predictions go through the mount's poses in the scene frame
        (:func:`selfcal.session.scene_mount_poses`), where they hold as they do for eye-in-hand, and a point
        detector's candidates that stay at one pixel in most images (the static background) are left out.
        ``prior`` then holds ``T_base_camera``.
    jobs : int
        Threads that find, match and align natural features (``features``); the session is the same for any
        number.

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
    gray = [load_gray(path) for path in progress(images, "reading images")]
    height, width = gray[0].shape
    for path, image in zip(images, gray):
        if image.shape != (height, width):
            raise InputError(f"{path}: the image is {image.shape[1]} x {image.shape[0]}, the first one "
                             f"{width} x {height}; all images must have the same size")
    names = _station_names(images)
    ref = _default_reference(poses, length_unit) if reference is None else _reference_index(reference, names, images)
    if mask is not None and detector != "features":
        raise InputError(f"--mask applies to --detector features, not {detector}")
    mask_image = None if mask is None else load_mask(mask, (width, height))
    setup = Setup.parse(setup, "--setup")
    inputs = TrackingInput(tuple(gray), np.asarray(poses, float), ref, tuple(names), tuple(images), length_unit,
                           pixel_noise_px, setup, prior)
    tracks = _track(detector, inputs, points, mask_image, jobs)
    if tracks.observed.shape[1] < 2:
        found = "no point" if tracks.observed.shape[1] == 0 else "one point"
        raise InputError(f"--detector {detector} found {found} in the {len(images)} images; a calibration needs two "
                         "or more points (check the detector and its parameters, the points, or --overlays)")
    seen = np.all(np.isfinite(tracks.observed), axis=2)
    for k in range(tracks.observed.shape[1]):
        if seen[:, k].sum() < 2:
            where = [images[s].name for s in np.flatnonzero(seen[:, k])]
            raise InputError(f"point {tracks.point_names[k]} is found only in image {', '.join(where) or 'none'}; "
                             "every point must be found in two or more images (check the detector, the points, or "
                             "the overlays)")
    notes = [*tracks.notes, *(f"image {images[s].name}: no point found; the station is kept with every point null"
                              for s in np.flatnonzero(~seen.any(axis=1)))]
    session = inputs.session(tracks.observed, tracks.point_names, session_dir)
    return Extraction(session, tuple(notes), tracks.candidates, tracks.predicted, tracks.status, tuple(images),
                      tuple(names), tracks.dropped)


def _track(detector: str, inputs: TrackingInput, points: str | None, mask: np.ndarray | None, jobs: int) -> Tracks:
    """The tracker of ``detector`` over ``inputs``, run."""
    tracker: PointTracker
    if detector.startswith(("chessboard:", "charuco:", "circlegrid:")):
        tracker = BoardTracker(inputs, BoardDetector(parse_board(detector)), parse_points_spec(points, board=True))
    elif detector.startswith(("aruco:", "apriltag:")):
        tracker = BoardTracker(inputs, MarkerDetector(parse_markers(detector)), parse_points_spec(points, board=True))
    elif detector == "features":
        tracker = FeatureTracker(inputs, parse_points_spec(points or f"auto:{DEFAULT_COUNT}", board=False), mask, jobs)
    else:
        # with a fixed camera, the candidates that stay put are the background
        drop_static = inputs.setup == Setup.EYE_TO_HAND
        matchers = {"circles": lambda: CandidateMatcher(CircleDetector(), inputs.gray, drop_static=drop_static),
                    "crosses": lambda: CandidateMatcher(CrossDetector(), inputs.gray, drop_static=drop_static),
                    "template": lambda: TemplateMatcher(inputs.gray)}
        if detector not in matchers:
            raise InputError(f"unknown detector {detector!r}; use {', '.join(DETECTORS[:-1])} or {DETECTORS[-1]}")
        spec = parse_points_spec(points, board=False)
        tracker = Tracker(inputs, matchers[detector](), spec)
    return tracker.run()


def _default_reference(poses: np.ndarray, length_unit: str) -> int:
    """The image whose orientation the most other images share (pure translations from it); the first of
    equals."""
    counts = [[m.kind for m in classify_poses(poses, i, length_unit)].count(MotionKind.TRANSLATION)
              for i in range(len(poses))]
    return int(np.argmax(counts))


def _station_names(images: list[Path]) -> list[str]:
    stems = [p.stem for p in images]
    return stems if len(set(stems)) == len(stems) else [p.name for p in images]


def _reference_index(reference: str, names: list[str], images: list[Path]) -> int:
    for i, (name, path) in enumerate(zip(names, images)):
        if reference in (name, path.name, str(path)):
            return i
    raise InputError(f"--reference {reference!r} names no image; the images are {', '.join(names[:6])} ...")
