"""Tracking points through the images: which candidate is the same physical point at every station.

Every tracker (:class:`Tracker` here, :class:`~selfcal.vision.board_tracking.BoardTracker`,
:class:`~selfcal.vision.feature_tracking.FeatureTracker`) follows :class:`PointTracker`: made from one
:class:`TrackingInput` (the images, the recorded poses, the setup, the rough calibrations' settings) and its own
options, its ``run()`` gives the :class:`Tracks` in image order. Its rough calibrations are sessions of the setup
(:meth:`TrackingInput.session`, the reference first as in the session file); their predictions go through the
camera's mount in the points' frame (:func:`selfcal.session.scene_mount_poses`), so they hold for eye-in-hand and
eye-to-hand alike.

Two matchers follow :class:`Matcher` (:class:`CandidateMatcher` for the circle and cross detectors, whose
candidates are found in every image and refined; :class:`TemplateMatcher` for texture patches, found again
by correlation): each gives a station's positions and statuses, which the :class:`Tracker` keeps. The
:class:`Tracker` runs the rounds with either:

1. what the robot's motion type allows before any calibration: after a pure translation the points move
   along lines through the focus of expansion of the SIFT matches; after a rotation they follow the
   homography of the SIFT matches;
2. up to three rounds through a rough calibration (``refined``, Huber loss) of what is matched so far:
   every point is predicted at every station from the robot's recorded motion;
3. with ``--points auto:N``, of the tentative points the N tracked at the most stations, best spread.

A point goes where exactly one candidate is near its prediction, else it is null there (lost or ambiguous).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

import cv2
import numpy as np
from scipy.spatial import cKDTree

from selfcal.camera import DistortionModel, project
from selfcal.errors import InputError, SelfcalError
from selfcal.geometry import invert_transform
from selfcal.motions import MotionKind, classify_poses
from selfcal.result import Calibration
from selfcal.session import Session, Setup, scene_mount_poses
from selfcal.solvers import calibrate
from selfcal.solvers.options import Loss, Method, Prior, RefineOptions
from selfcal.vision.correspondence import (SiftMatcher, TranslationModel, apply_homography, assign, homography_affine,
                                           match_rotation, match_translation, rotation_homography, translation_model)
from selfcal.vision.points import Candidates
from selfcal.vision.status import TrackStatus
from selfcal.vision.template import extract_patch, match_template

#: Half-size of the template patch in pixels.
TEMPLATE_HALF = 20
#: Rough-calibration rounds of the tracker.
CALIBRATION_ROUNDS = 3


@dataclass(frozen=True)
class Tracks:
    """What a tracker found.

    Attributes
    ----------
    observed : numpy.ndarray, shape (S, N, 2)
        Every point at every image (NaN where not found), in image order.
    point_names : tuple of str
    notes : tuple of str
        Every point lost or ambiguous at an image, and every image where something failed.
    candidates : tuple of numpy.ndarray
        Rough candidate positions per image (empty for boards and templates), for overlays.
    predicted : numpy.ndarray or None, shape (S, N, 2)
        The last prediction of every point in every image.
    status : tuple of tuple of TrackStatus
        Per image and point.
    dropped : tuple of str
        Tracks dropped as wrong by the last robust solve (natural features).
    """

    observed: np.ndarray
    point_names: tuple[str, ...]
    notes: tuple[str, ...]
    candidates: tuple[np.ndarray, ...]
    predicted: np.ndarray | None
    status: tuple[tuple[TrackStatus, ...], ...]
    dropped: tuple[str, ...] = ()


@dataclass(frozen=True)
class TrackingInput:
    """What every tracker reads.

    Attributes
    ----------
    gray : tuple of numpy.ndarray, shape (H, W)
        The images, 8-bit gray, in image order.
    T_base_flange : numpy.ndarray, shape (S, 4, 4)
        The recorded flange pose of each image, translations in ``length_unit``.
    ref : int
        The reference image.
    names : tuple of str
        Station names.
    images : tuple of pathlib.Path
        The image files.
    length_unit : str
    pixel_noise_px : float
        Expected noise, for the rough calibrations that check the correspondences.
    setup : Setup
    prior : Prior, optional
        Start of the rough calibrations; its mount pose is ``T_mount_camera`` (``T_base_camera`` eye-to-hand).
    """

    gray: tuple[np.ndarray, ...]
    T_base_flange: np.ndarray
    ref: int
    names: tuple[str, ...]
    images: tuple[Path, ...]
    length_unit: str
    pixel_noise_px: float
    setup: Setup = Setup.EYE_IN_HAND
    prior: Prior | None = None

    @property
    def size(self) -> tuple[int, int]:
        """``(width, height)`` of the images."""
        return self.gray[0].shape[::-1]

    @property
    def T_scene_mount(self) -> np.ndarray:
        """The camera's mount in the points' frame at every image, ``(S, 4, 4)``
        (:func:`selfcal.session.scene_mount_poses`)."""
        return scene_mount_poses(self.T_base_flange, self.setup)

    @property
    def session_order(self) -> list[int]:
        """The image of each station of :meth:`session`: the reference first, then the others in image order."""
        return [self.ref, *[s for s in range(len(self.gray)) if s != self.ref]]

    def session(self, observed: np.ndarray, point_names, session_dir: Path | None = None) -> Session:
        """The points ``observed (S, N, 2)`` (image order) as a session of the setup, in :attr:`session_order`.

        Image paths relative to ``session_dir`` if given (the session file's), none otherwise (a rough
        calibration's).
        """
        order = self.session_order
        images = None
        if session_dir is not None:
            folder = Path(session_dir).resolve()
            images = [Path(os.path.relpath(Path(self.images[s]).resolve(), folder)).as_posix() for s in order]
        return Session.from_arrays(self.T_base_flange[order], observed[order], length_unit=self.length_unit,
                                   image_size=self.size, names=[self.names[s] for s in order],
                                   point_names=tuple(point_names), images=images, setup=self.setup)


class PointTracker(Protocol):
    """What every tracker is: made from a :class:`TrackingInput` and its own options (a matcher, a board
    detector, a points spec), then run once."""

    def run(self) -> Tracks:
        """The points at every image."""


@dataclass(frozen=True)
class PointsSpec:
    """``--points``: ``auto`` (``count`` strong, well-spread points), board corner ``ids``, pixel ``seeds`` in
    the reference image ``(K, 2)``, or ``all`` board corners."""

    kind: str
    count: int | None = None
    ids: tuple[int, ...] = ()
    seeds: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))


def parse_points_spec(spec: str | None, *, board: bool) -> PointsSpec:
    """Parse ``--points`` (``auto:N``, ``0,475``, ``u,v;u,v``); the default is every corner of a board and
    ``auto:8`` otherwise."""
    if spec is None:
        return PointsSpec("all") if board else PointsSpec("auto", count=8)
    text = spec.strip()
    if text.startswith("auto:"):
        try:
            count = int(text[5:])
        except ValueError:
            count = 0
        if count < 2:
            raise InputError(f"--points {spec!r}: auto:N needs a whole number N of at least 2")
        return PointsSpec("auto", count=count)
    if board and ";" not in text:
        try:
            ids = [int(v) for v in text.split(",") if v.strip()]
        except ValueError:
            raise InputError(f"--points {spec!r}: board corner ids are whole numbers, e.g. 0,475") from None
        if len(ids) < 2 or len(set(ids)) != len(ids):
            raise InputError(f"--points {spec!r}: give two or more different corner ids")
        return PointsSpec("ids", ids=tuple(ids))
    try:
        seeds = np.array([[float(v) for v in pair.split(",")] for pair in text.split(";") if pair.strip()])
    except ValueError:
        seeds = np.zeros((0, 3))
    if seeds.ndim != 2 or seeds.shape[1] != 2 or len(seeds) < 1:
        raise InputError(f"--points {spec!r}: use auto:N, corner ids (0,475) or pixel seeds (u,v;u,v)")
    return PointsSpec("seeds", seeds=seeds)


def farthest_point_sampling(points: np.ndarray, count: int) -> list[int]:
    """Indices of ``count`` distinct, well-spread points: start near the centroid, then always the farthest
    (points at the same place as a chosen one come last, never twice)."""
    if count >= len(points):
        return list(range(len(points)))
    chosen = [int(np.argmin(np.linalg.norm(points - points.mean(axis=0), axis=1)))]
    distance = np.linalg.norm(points - points[chosen[0]], axis=1)
    distance[chosen[0]] = -1.0
    while len(chosen) < count:
        chosen.append(int(np.argmax(distance)))
        distance = np.minimum(distance, np.linalg.norm(points - points[chosen[-1]], axis=1))
        distance[chosen] = -1.0
    return chosen


def predict_pixels(calibration: Calibration, points_scene: np.ndarray, T_scene_mount: np.ndarray) -> np.ndarray:
    """Pixels ``(S, N, 2)`` of points in the scene frame through a calibration, the camera's mount at
    ``T_scene_mount (S, 4, 4)`` (NaN behind the camera)."""
    T_camera_scene = invert_transform(T_scene_mount @ calibration.T_mount_camera)
    return project(calibration.K, calibration.distortion, T_camera_scene, points_scene)


def rough_options(pixel_noise_px: float, prior: Prior | None, distortion: DistortionModel) -> RefineOptions:
    """The settings of the trackers' rough calibrations: ``refined`` with a Huber loss at three times the
    expected noise (at least 1 px), a fixed lens model, the poses taken as exact, from ``prior`` if given."""
    return RefineOptions(loss=Loss.HUBER, loss_scale_px=max(1.0, 3 * pixel_noise_px), pixel_noise_px=pixel_noise_px,
                         distortion=distortion, robot_noise=None, prior=prior, folds=None)


@dataclass(frozen=True)
class RoughPrediction:
    """A rough calibration of what is matched so far and what it predicts, in image order.

    Attributes
    ----------
    calibration : Calibration
    T_scene_mount : numpy.ndarray, shape (S, 4, 4)
        The camera's mount in the points' frame at every image.
    pixels : numpy.ndarray, shape (S, N, 2)
        Every point at every image, NaN for the points it could not place.
    """

    calibration: Calibration
    T_scene_mount: np.ndarray
    pixels: np.ndarray


def rough_prediction(session: Session, T_scene_mount: np.ndarray, pixel_noise_px: float,
                     prior: Prior | None) -> RoughPrediction:
    """A rough calibration (``refined``, Huber loss, no distortion) of what is matched so far (``session``), and
    every point's predicted pixels at the mount poses ``T_scene_mount (S, 4, 4)`` of the images."""
    rough = calibrate(session, Method.REFINED, rough_options(pixel_noise_px, prior, DistortionModel.NONE))
    predicted = predict_pixels(rough, np.nan_to_num(rough.points_scene), T_scene_mount)
    predicted[:, ~np.all(np.isfinite(rough.points_scene), axis=1)] = np.nan
    return RoughPrediction(rough, T_scene_mount, predicted)


def calibration_affine(calibration: Calibration, point: np.ndarray, T_scene_mount_ref: np.ndarray,
                       T_scene_mount_station: np.ndarray) -> np.ndarray | None:
    """:func:`calibration_affines` at one station ``(4, 4)``: ``(2, 2)``, or None where the calibration cannot
    place the patch."""
    affine = calibration_affines(calibration, point, T_scene_mount_ref, T_scene_mount_station[None])[0]
    return affine if np.all(np.isfinite(affine)) else None


def calibration_affines(calibration: Calibration, point: np.ndarray, T_scene_mount_ref: np.ndarray,
                        T_scene_mount_stations: np.ndarray) -> np.ndarray:
    """Local affine maps ``(M, 2, 2)`` of a patch around ``point`` (scene frame) from the reference image to
    the images of ``M`` stations, the camera's mount at ``T_scene_mount_stations (M, 4, 4)``, treating the patch
    as facing the reference camera at the point's depth; NaN where the calibration cannot place it."""
    T_scene_camera = T_scene_mount_ref @ calibration.T_mount_camera
    depth = (invert_transform(T_scene_camera) @ np.append(point, 1.0))[2]
    step = depth / calibration.intrinsics.fu
    offsets = np.array([point, point + step * T_scene_camera[:3, 0], point + step * T_scene_camera[:3, 1]])
    ref = predict_pixels(calibration, offsets, T_scene_mount_ref[None])[0]
    there = predict_pixels(calibration, offsets, T_scene_mount_stations)  # (M, 3, 2)
    A_ref = np.column_stack([ref[1] - ref[0], ref[2] - ref[0]])
    A_there = np.stack([there[:, 1] - there[:, 0], there[:, 2] - there[:, 0]], axis=2)
    if not np.all(np.isfinite(A_ref)) or abs(np.linalg.det(A_ref)) < 1e-12:
        return np.full((len(T_scene_mount_stations), 2, 2), np.nan)
    return A_there @ np.linalg.inv(A_ref)


#: A candidate with one within this many pixels in more than half of the other images is static (eye-to-hand).
STATIC_PX = 2.0


def drop_static_candidates(candidates: list[Candidates]) -> list[Candidates]:
    """Leave out the candidates that stay put: with a fixed camera (eye-to-hand) the points on the gripper move
    between the images and the background does not."""
    kept = []
    for s, own in enumerate(candidates):
        if len(own.xy) == 0 or len(candidates) < 3:
            kept.append(own)
            continue
        repeats = np.zeros(len(own.xy), int)
        for t, other in enumerate(candidates):
            if t != s and len(other.xy):
                repeats += cKDTree(other.xy).query(own.xy, distance_upper_bound=STATIC_PX)[0] <= STATIC_PX
        moving = repeats <= (len(candidates) - 1) / 2
        kept.append(Candidates(own.xy[moving], own.score[moving], own.size[moving]))
    return kept


#: What a matcher finds at a station: each point's position ``(N, 2)`` (NaN where not found) and status.
Found = tuple[np.ndarray, list[TrackStatus]]


class Matcher(Protocol):
    """How a :class:`Tracker` finds its points again at station ``s``, in each round of the module docstring;
    every round gives what it finds there (:data:`Found`), which the tracker keeps."""

    def reference_points(self, ref: int, spec: PointsSpec) -> tuple[np.ndarray, np.ndarray]:
        """The points chosen in the reference image ``(N, 2)`` and their feature sizes ``(N,)``."""

    def after_translation(self, s: int, sift: SiftMatcher, model: TranslationModel, ref_points: np.ndarray,
                          ref_sizes: np.ndarray) -> Found:
        """Round 1 after a pure translation: along the lines through the focus of expansion of ``model``."""

    def after_rotation(self, s: int, sift: SiftMatcher, H: np.ndarray, gate: float, ref_points: np.ndarray,
                       ref_sizes: np.ndarray) -> Found:
        """Round 1 after a rotation: near the homography ``H`` of the SIFT matches, within ``gate`` pixels."""

    def near_prediction(self, s: int, ref: int, prediction: RoughPrediction, gate: float) -> Found:
        """Rounds 2-4: within ``gate`` pixels of the rough calibration's prediction."""

    def rough_candidates(self) -> tuple[np.ndarray, ...]:
        """Rough candidate positions per image, for overlays."""


class CandidateMatcher:
    """Tracking with a point detector (circles, crosses): its candidates in every image, assigned to the
    points' predictions and refined."""

    def __init__(self, detector, gray: tuple[np.ndarray, ...], *, drop_static: bool = False):
        self.detector = detector
        self.gray = gray
        self.candidates = [detector.candidates(image) for image in gray]
        if drop_static:
            self.candidates = drop_static_candidates(self.candidates)

    def reference_points(self, ref: int, spec: PointsSpec) -> tuple[np.ndarray, np.ndarray]:
        detector, image, candidates = self.detector, self.gray[ref], self.candidates[ref]
        if len(candidates.xy) == 0:
            raise InputError(f"the reference image has no {detector.name} feature")
        if spec.kind == "seeds":
            chosen = []
            for u, v in spec.seeds:
                d = np.linalg.norm(candidates.xy - [u, v], axis=1)
                if d.min() > 15:
                    raise InputError(f"the reference image has no {detector.name} feature within 15 px of the seed "
                                     f"({u:g}, {v:g})")
                chosen.append(int(np.argmin(d)))
            points = detector.refine(image, candidates.xy[chosen], candidates.size[chosen])
            bad = np.flatnonzero(~np.all(np.isfinite(points), axis=1))
            if bad.size:
                raise InputError(f"the reference image: the feature near seed {tuple(spec.seeds[bad[0]])} could not "
                                 f"be refined as {detector.name}")
        else:  # auto: the strongest candidates that refine; the tracker keeps the N best tracked and spread
            order = np.argsort(-candidates.score)[: 3 * spec.count]
            points = detector.refine(image, candidates.xy[order], candidates.size[order])
            good = np.all(np.isfinite(points), axis=1)
            if good.sum() < 2:
                raise InputError(f"the reference image has fewer than two {detector.name} features")
            points = points[good]
        nearest = [int(np.argmin(np.linalg.norm(candidates.xy - p, axis=1))) for p in points]
        return points, candidates.size[nearest]

    def _refined(self, s: int, index: np.ndarray, states: list[TrackStatus]) -> Found:
        """The candidates ``index (N,)`` of station ``s`` (-1 for none) refined; one that does not refine is lost."""
        positions = np.full((len(index), 2), np.nan)
        chosen = index >= 0
        if chosen.any():
            candidates = self.candidates[s]
            positions[chosen] = self.detector.refine(self.gray[s], candidates.xy[index[chosen]],
                                                     candidates.size[index[chosen]])
        return positions, [state if np.all(np.isfinite(positions[k])) or state != TrackStatus.OK
                           else TrackStatus.LOST for k, state in enumerate(states)]

    def after_translation(self, s: int, sift: SiftMatcher, model: TranslationModel, ref_points: np.ndarray,
                          ref_sizes: np.ndarray) -> Found:
        return self._refined(s, *match_translation(sift, model, self.gray[s], ref_points, ref_sizes,
                                                   self.candidates[s].xy))

    def after_rotation(self, s: int, sift: SiftMatcher, H: np.ndarray, gate: float, ref_points: np.ndarray,
                       ref_sizes: np.ndarray) -> Found:
        return self._refined(s, *match_rotation(sift, H, self.gray[s], ref_points, ref_sizes,
                                                self.candidates[s].xy, gate))

    def near_prediction(self, s: int, ref: int, prediction: RoughPrediction, gate: float) -> Found:
        return self._refined(s, *assign(self.candidates[s].xy, prediction.pixels[s], gate))

    def rough_candidates(self) -> tuple[np.ndarray, ...]:
        return tuple(c.xy for c in self.candidates)


class TemplateMatcher:
    """Tracking by texture: a patch around each reference point, found again by correlation near its
    prediction (warped by the local affine map the prediction gives)."""

    name = "template"

    def __init__(self, gray: tuple[np.ndarray, ...]):
        self.gray = gray
        self.patches: list[np.ndarray] = []

    def reference_points(self, ref: int, spec: PointsSpec) -> tuple[np.ndarray, np.ndarray]:
        image = self.gray[ref]
        if spec.kind == "seeds":
            points = np.asarray(spec.seeds, float)
        else:  # any textured point will do
            corners = cv2.goodFeaturesToTrack(image, 400, 0.05, 2 * TEMPLATE_HALF, blockSize=7)
            if corners is None:
                raise InputError("the reference image has no textured point to track")
            corners = corners.reshape(-1, 2).astype(float)
            margin = 2 * TEMPLATE_HALF
            inside = ((corners[:, 0] > margin) & (corners[:, 1] > margin) & (corners[:, 0] < image.shape[1] - margin)
                      & (corners[:, 1] < image.shape[0] - margin))
            points = corners[inside][: 3 * spec.count]
        self.patches = [extract_patch(image, p, TEMPLATE_HALF) for p in points]
        return points, np.full(len(points), TEMPLATE_HALF / 3)

    def _match(self, s: int, centres, affines, search, lines=None, band: float = 0.0) -> Found:
        """Each patch ``k`` searched for at station ``s`` within ``search[k]`` pixels of ``centres[k]`` (warped by
        ``affines[k]``, along ``lines[k]`` within ``band`` if given); unmatched where there is no centre."""
        positions = np.full((len(centres), 2), np.nan)
        statuses = [TrackStatus.UNMATCHED] * len(centres)
        for k in range(len(centres)):
            if not np.all(np.isfinite(centres[k])):
                continue
            # A window beyond the image finds nothing more; unbounded, a poor rough calibration's gate made
            # windows of gigabytes.
            window = int(np.ceil(min(search[k], max(self.gray[s].shape))))
            position, _, statuses[k] = match_template(self.gray[s], self.patches[k], centres[k], affines[k], window,
                                                      None if lines is None else lines[k], band)
            if position is not None:
                positions[k] = position
        return positions, statuses

    def after_translation(self, s: int, sift: SiftMatcher, model: TranslationModel, ref_points: np.ndarray,
                          ref_sizes: np.ndarray) -> Found:
        ends = [model.segment(p) for p in ref_points]
        centres = np.array([(a + b) / 2 for a, b, _ in ends])
        search = [np.linalg.norm(b - a) / 2 + 2 * model.threshold for a, b, _ in ends]
        return self._match(s, centres, [None] * len(ref_points), search, [line for *_, line in ends],
                           2 * model.threshold)

    def after_rotation(self, s: int, sift: SiftMatcher, H: np.ndarray, gate: float, ref_points: np.ndarray,
                       ref_sizes: np.ndarray) -> Found:
        return self._match(s, apply_homography(H, ref_points), [homography_affine(H, p) for p in ref_points],
                           [gate] * len(ref_points))

    def near_prediction(self, s: int, ref: int, prediction: RoughPrediction, gate: float) -> Found:
        rough, T_scene_mount = prediction.calibration, prediction.T_scene_mount
        affines = [calibration_affine(rough, p, T_scene_mount[ref], T_scene_mount[s]) if np.all(np.isfinite(p))
                   else None for p in rough.points_scene]
        return self._match(s, prediction.pixels[s], affines, [gate] * len(affines))

    def rough_candidates(self) -> tuple[np.ndarray, ...]:
        return tuple(np.zeros((0, 2)) for _ in self.gray)


class Tracker:
    """The tracking rounds of the module docstring, over one set of images, with one matcher.

    Parameters
    ----------
    inputs : TrackingInput
    matcher : Matcher
        A :class:`CandidateMatcher` or :class:`TemplateMatcher` over ``inputs.gray``.
    spec : PointsSpec
        ``auto`` or pixel ``seeds`` in the reference image.
    """

    def __init__(self, inputs: TrackingInput, matcher: Matcher, spec: PointsSpec):
        self.inputs, self.matcher, self.spec = inputs, matcher, spec
        self.ref = inputs.ref
        # the motions of the camera's mount in the points' frame, as MotionPlan.of classifies a session's
        self.kinds = [m.kind for m in classify_poses(inputs.T_scene_mount, self.ref, inputs.length_unit)]
        self.ref_points, self.ref_sizes = matcher.reference_points(self.ref, spec)
        self.n_points = len(self.ref_points)
        S = len(inputs.gray)
        self.observed = np.full((S, self.n_points, 2), np.nan)
        self.observed[self.ref] = self.ref_points
        self.status = [[TrackStatus.UNMATCHED] * self.n_points for _ in range(S)]
        self.status[self.ref] = [TrackStatus.REFERENCE] * self.n_points
        self.predicted = None
        self.notes: list[str] = []

    def _keep(self, s: int, found: Found) -> None:
        self.observed[s], self.status[s] = found

    def by_motion_type(self) -> None:
        """Round 1: what each image's motion type allows, before any calibration."""
        gray, images = self.inputs.gray, self.inputs.images
        sift = SiftMatcher(gray[self.ref])
        rng = np.random.default_rng(0)
        for s, kind in enumerate(self.kinds):
            if kind == MotionKind.TRANSLATION:
                model = translation_model(sift, gray[s], rng)
                if model is None:
                    self.notes.append(f"image {images[s].name}: too few SIFT matches consistent with a translation")
                else:
                    self._keep(s, self.matcher.after_translation(s, sift, model, self.ref_points, self.ref_sizes))
            elif kind in (MotionKind.ROTATION, MotionKind.GENERAL):
                H = rotation_homography(sift, gray[s])
                gate = (0.03 if kind == MotionKind.ROTATION else 0.06) * max(self.inputs.size)
                if H is None:
                    self.notes.append(f"image {images[s].name}: too few SIFT matches consistent with a homography")
                else:
                    self._keep(s, self.matcher.after_rotation(s, sift, H, gate, self.ref_points, self.ref_sizes))

    def through_rough_calibrations(self) -> None:
        """Rounds 2-4: every image, each point predicted through a rough calibration of what is matched."""
        point_names = [str(k) for k in range(self.n_points)]
        T_scene_mount = self.inputs.T_scene_mount
        for _ in range(CALIBRATION_ROUNDS):
            session = self.inputs.session(self.observed, point_names)
            try:
                prediction = rough_prediction(session, T_scene_mount, self.inputs.pixel_noise_px, self.inputs.prior)
            except SelfcalError as error:
                self.notes.append(f"the correspondences could not be checked with a rough calibration ({error}); "
                                  "the image-to-image matches are kept")
                break
            self.predicted = prediction.pixels
            residuals = prediction.calibration.residuals
            gate = max(5.0, 8.0 * (residuals.rms_px if residuals else 1.0))
            for s in range(len(self.observed)):
                if s != self.ref:
                    self._keep(s, self.matcher.near_prediction(s, self.ref, prediction, gate))

    def keep_best(self, count: int) -> None:
        """Of the tentative points, keep ``count``: those tracked at the most stations, then the best spread."""
        if self.n_points <= count:
            return
        tracked = np.all(np.isfinite(self.observed), axis=2).sum(axis=0)
        threshold = max(2, np.sort(tracked)[::-1][count - 1])
        best = np.flatnonzero(tracked >= threshold)
        keep = sorted(best[farthest_point_sampling(self.ref_points[best], count)])
        self.observed = self.observed[:, keep]
        self.status = [[row[k] for k in keep] for row in self.status]
        self.predicted = None if self.predicted is None else self.predicted[:, keep]
        self.n_points = len(keep)

    def run(self) -> Tracks:
        """Every round; the tracks with a note for every point lost, ambiguous or unmatched at an image."""
        self.by_motion_type()
        self.through_rough_calibrations()
        if self.spec.kind == "auto":
            self.keep_best(self.spec.count)
        point_names = tuple(str(k) for k in range(self.n_points))
        notes = list(self.notes)
        for s, image in enumerate(self.inputs.images):
            for k in range(self.n_points):
                if self.status[s][k].is_failure:
                    notes.append(f"image {image.name}, point {point_names[k]}: {self.status[s][k]}")
        return Tracks(self.observed, point_names, tuple(notes), self.matcher.rough_candidates(), self.predicted,
                      tuple(tuple(row) for row in self.status))
