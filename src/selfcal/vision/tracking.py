"""Tracking points through the images: which candidate is the same physical point at every station.

Two matchers share one protocol (:class:`CandidateMatcher` for the circle and cross detectors, whose
candidates are found in every image and refined; :class:`TemplateMatcher` for texture patches, found again
by correlation), and one :class:`Tracker` runs the rounds with either:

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

import cv2
import numpy as np
from scipy.spatial import cKDTree

from selfcal.camera import DistortionModel, project
from selfcal.errors import InputError, SelfcalError
from selfcal.geometry import invert_transform
from selfcal.motions import MotionKind
from selfcal.result import Calibration
from selfcal.session import Session, Setup
from selfcal.solvers import calibrate
from selfcal.solvers.options import Loss, Method, Prior, RefineOptions
from selfcal.vision.correspondence import (SiftMatcher, apply_homography, assign, homography_affine, match_rotation,
                                           match_translation, rotation_homography, translation_model)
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


def predict_pixels(calibration: Calibration, points_base: np.ndarray, T_base_flange: np.ndarray) -> np.ndarray:
    """Pixels ``(S, N, 2)`` of base-frame points through a calibration at every pose (NaN behind the camera)."""
    T_camera_base = invert_transform(T_base_flange @ calibration.T_flange_camera)
    return project(calibration.K, calibration.distortion, T_camera_base, points_base)


def build_session(observed: np.ndarray, poses: np.ndarray, names: list[str], images: list, ref: int,
                  length_unit: str, size: tuple[int, int], point_names, session_dir: Path,
                  setup: Setup = Setup.EYE_IN_HAND) -> Session:
    """The session of what is observed, the reference station first, image paths relative to ``session_dir``."""
    order = [ref, *[s for s in range(len(images)) if s != ref]]
    relative = [Path(os.path.relpath(Path(images[s]).resolve(), Path(session_dir).resolve())).as_posix() for s in order]
    return Session.from_arrays(poses[order], observed[order], length_unit=length_unit, image_size=size,
                               names=[names[s] for s in order], point_names=tuple(point_names), images=relative,
                               setup=setup)


def rough_options(pixel_noise_px: float, prior: Prior | None, distortion: DistortionModel) -> RefineOptions:
    """The settings of the trackers' rough calibrations: ``refined`` with a Huber loss at three times the
    expected noise (at least 1 px), a fixed lens model, the poses taken as exact, from ``prior`` if given."""
    return RefineOptions(loss=Loss.HUBER, loss_scale_px=max(1.0, 3 * pixel_noise_px), pixel_noise_px=pixel_noise_px,
                         distortion=distortion, robot_noise=None, prior=prior)


def rough_prediction(session: Session, poses: np.ndarray, pixel_noise_px: float, prior: Prior | None):
    """A rough calibration (``refined``, Huber loss, no distortion) of what is matched so far, and every point's
    predicted pixels at every pose (NaN for points it could not place)."""
    rough = calibrate(session, Method.REFINED, rough_options(pixel_noise_px, prior, DistortionModel.NONE))
    predicted = predict_pixels(rough, np.nan_to_num(rough.points_base), poses)
    predicted[:, ~np.all(np.isfinite(rough.points_base), axis=1)] = np.nan
    return rough, predicted


def calibration_affine(calibration: Calibration, point: np.ndarray, T_base_flange_ref: np.ndarray,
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


class CandidateMatcher:
    """Tracking with a point detector (circles, crosses): its candidates in every image, assigned to the
    points' predictions and refined."""

    def __init__(self, detector, gray: list[np.ndarray], *, drop_static: bool = False):
        self.detector = detector
        self.gray = gray
        self.candidates = [detector.candidates(image) for image in gray]
        if drop_static:
            self.candidates = drop_static_candidates(self.candidates)

    def reference_points(self, ref: int, spec: PointsSpec) -> tuple[np.ndarray, np.ndarray]:
        """The points chosen in the reference image ``(N, 2)`` and their feature sizes ``(N,)``."""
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

    def _keep(self, tracker: Tracker, s: int, index: np.ndarray, states: list[TrackStatus]) -> None:
        tracker.observed[s] = np.nan
        chosen = index >= 0
        if chosen.any():
            candidates = self.candidates[s]
            tracker.observed[s, chosen] = self.detector.refine(self.gray[s], candidates.xy[index[chosen]],
                                                               candidates.size[index[chosen]])
        tracker.status[s] = [state if np.all(np.isfinite(tracker.observed[s, k])) or state != TrackStatus.OK
                             else TrackStatus.LOST for k, state in enumerate(states)]

    def after_translation(self, tracker: Tracker, s: int, matcher: SiftMatcher, model) -> None:
        self._keep(tracker, s, *match_translation(matcher, model, self.gray[s], tracker.ref_points, tracker.ref_sizes,
                                                  self.candidates[s].xy))

    def after_rotation(self, tracker: Tracker, s: int, matcher: SiftMatcher, H: np.ndarray, gate: float) -> None:
        self._keep(tracker, s, *match_rotation(matcher, H, self.gray[s], tracker.ref_points, tracker.ref_sizes,
                                               self.candidates[s].xy, gate))

    def near_prediction(self, tracker: Tracker, s: int, rough: Calibration, predicted: np.ndarray,
                        gate: float) -> None:
        self._keep(tracker, s, *assign(self.candidates[s].xy, predicted, gate))

    def rough_candidates(self) -> tuple[np.ndarray, ...]:
        return tuple(c.xy for c in self.candidates)


class TemplateMatcher:
    """Tracking by texture: a patch around each reference point, found again by correlation near its
    prediction (warped by the local affine map the prediction gives)."""

    name = "template"

    def __init__(self, gray: list[np.ndarray]):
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

    def _match(self, tracker: Tracker, s: int, centres, affines, search, lines=None, band: float = 0.0) -> None:
        for k in range(tracker.n_points):
            if not np.all(np.isfinite(centres[k])):
                tracker.observed[s, k], tracker.status[s][k] = np.nan, TrackStatus.UNMATCHED
                continue
            # A window beyond the image finds nothing more; unbounded, a poor rough calibration's gate made
            # windows of gigabytes.
            window = int(np.ceil(min(search[k], max(self.gray[s].shape))))
            position, _, state = match_template(self.gray[s], self.patches[k], centres[k], affines[k], window,
                                                None if lines is None else lines[k], band)
            tracker.observed[s, k] = position if position is not None else np.nan
            tracker.status[s][k] = state

    def after_translation(self, tracker: Tracker, s: int, matcher: SiftMatcher, model) -> None:
        ends = [model.segment(p) for p in tracker.ref_points]
        centres = np.array([(a + b) / 2 for a, b, _ in ends])
        search = [np.linalg.norm(b - a) / 2 + 2 * model.threshold for a, b, _ in ends]
        self._match(tracker, s, centres, [None] * tracker.n_points, search, [line for *_, line in ends],
                    2 * model.threshold)

    def after_rotation(self, tracker: Tracker, s: int, matcher: SiftMatcher, H: np.ndarray, gate: float) -> None:
        self._match(tracker, s, apply_homography(H, tracker.ref_points),
                    [homography_affine(H, p) for p in tracker.ref_points], [gate] * tracker.n_points)

    def near_prediction(self, tracker: Tracker, s: int, rough: Calibration, predicted: np.ndarray,
                        gate: float) -> None:
        poses, ref = tracker.poses, tracker.ref
        affines = [calibration_affine(rough, p, poses[ref], poses[s]) if np.all(np.isfinite(p)) else None
                   for p in rough.points_base]
        self._match(tracker, s, predicted, affines, [gate] * tracker.n_points)

    def rough_candidates(self) -> tuple[np.ndarray, ...]:
        return tuple(np.zeros((0, 2)) for _ in self.gray)


class Tracker:
    """The tracking rounds of the module docstring, over one set of images, with one matcher.

    Parameters
    ----------
    matcher : CandidateMatcher or TemplateMatcher
    gray : list of numpy.ndarray
        The images, in station order.
    poses : numpy.ndarray, shape (S, 4, 4)
        ``T_base_flange`` of each image.
    ref : int
        The reference image.
    kinds : list of MotionKind
        Each image's motion from the reference.
    spec : PointsSpec
    names, images : list
        Station names and image files (for the rough calibrations' sessions and the notes).
    length_unit : str
    pixel_noise_px : float
    prior : Prior, optional
        Start of the rough calibrations when the session has no pure translations.
    """

    def __init__(self, matcher, gray, poses, ref, kinds, spec, names, images, length_unit, pixel_noise_px,
                 prior=None):
        self.matcher, self.gray, self.poses, self.ref, self.kinds = matcher, gray, poses, ref, kinds
        self.spec, self.names, self.images = spec, names, images
        self.length_unit, self.pixel_noise_px, self.prior = length_unit, pixel_noise_px, prior
        self.size = gray[0].shape[::-1]
        self.ref_points, self.ref_sizes = matcher.reference_points(ref, spec)
        self.n_points = len(self.ref_points)
        S = len(gray)
        self.observed = np.full((S, self.n_points, 2), np.nan)
        self.observed[ref] = self.ref_points
        self.status = [[TrackStatus.UNMATCHED] * self.n_points for _ in range(S)]
        self.status[ref] = [TrackStatus.REFERENCE] * self.n_points
        self.predicted = None
        self.notes: list[str] = []

    def by_motion_type(self) -> None:
        """Round 1: what each image's motion type allows, before any calibration."""
        matcher = SiftMatcher(self.gray[self.ref])
        rng = np.random.default_rng(0)
        for s, kind in enumerate(self.kinds):
            if kind == MotionKind.TRANSLATION:
                model = translation_model(matcher, self.gray[s], rng)
                if model is None:
                    self.notes.append(f"image {self.images[s].name}: too few SIFT matches consistent with a "
                                      "translation")
                else:
                    self.matcher.after_translation(self, s, matcher, model)
            elif kind in (MotionKind.ROTATION, MotionKind.GENERAL):
                H = rotation_homography(matcher, self.gray[s])
                gate = (0.03 if kind == MotionKind.ROTATION else 0.06) * max(self.size)
                if H is None:
                    self.notes.append(f"image {self.images[s].name}: too few SIFT matches consistent with a "
                                      "homography")
                else:
                    self.matcher.after_rotation(self, s, matcher, H, gate)

    def through_rough_calibrations(self) -> None:
        """Rounds 2-4: every image, each point predicted through a rough calibration of what is matched."""
        point_names = [str(k) for k in range(self.n_points)]
        for _ in range(CALIBRATION_ROUNDS):
            session = build_session(self.observed, self.poses, self.names, self.images, self.ref, self.length_unit,
                                    self.size, point_names, Path("."))
            try:
                rough, self.predicted = rough_prediction(session, self.poses, self.pixel_noise_px, self.prior)
            except SelfcalError as error:
                self.notes.append(f"the correspondences could not be checked with a rough calibration ({error}); "
                                  "the image-to-image matches are kept")
                break
            gate = max(5.0, 8.0 * (rough.residuals.rms_px if rough.residuals else 1.0))
            for s in range(len(self.gray)):
                if s != self.ref:
                    self.matcher.near_prediction(self, s, rough, self.predicted[s], gate)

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
        for s in range(len(self.gray)):
            for k in range(self.n_points):
                if self.status[s][k].is_failure:
                    notes.append(f"image {self.images[s].name}, point {point_names[k]}: {self.status[s][k]}")
        return Tracks(self.observed, point_names, tuple(notes), self.matcher.rough_candidates(), self.predicted,
                      tuple(tuple(row) for row in self.status))
