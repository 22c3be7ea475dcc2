"""``--detector features``: natural scene points tracked across the stations, no board, no markers.

The tracks of :mod:`selfcal.vision.keypoints` (verified by two-view geometry only) are bootstrapped
through the robot's recorded motion:

1. **Start.** With pure translations and rotations, RANSAC over the tracks: the linear method on
   :data:`START_SAMPLE` random tracks seen at the reference, the translations and the rotations; the sample
   whose calibration places the most tracks within :data:`START_GATE_PX` (wide: the lens is not modelled
   yet) wins, after as many samples as a clean one needs at the best inlier share (:data:`START_CONFIDENCE`). Without them, the prior (``--prior-intrinsics``, ``--prior-mount``), or without one the global
   search of :mod:`selfcal.solvers.refined.global_start` on the best-seen tracks. Then ``refined`` with a
   Huber loss and ``k1k2`` distortion on the winning tracks.
2. **Growth.** Every track is triangulated through the current calibration; an observation farther than
   the gate (:func:`gate_of`) from its prediction is dropped (the worst first, until the track agrees with
   itself); every track is predicted in every image that lacks it and takes the keypoint there whose
   descriptor is clearly the nearest to its own; the tracks are calibrated again; until no track grows.
3. **Sub-pixel.** Each observation is refined against its track's reference patch (at the reference image,
   else the first image that sees it): an affine warp, started from the local map the calibration predicts,
   fitted by enhanced correlation (:func:`selfcal.vision.template.align_patch`); an observation whose patch
   does not align (correlation below :data:`MIN_ALIGNMENT`) is dropped.
4. **Selection.** ``--points auto:N``: the N tracks seen at the most stations (three or more), spread over
   the reference image and in depth (farthest-point sampling).
5. **Wrong tracks.** Robust solves of the selection drop the observations beyond the gate of their
   residuals (:func:`gate_of`), until none is; a track left at fewer than three stations is dropped and
   named.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np
from scipy.spatial import cKDTree

from selfcal.camera import DistortionModel
from selfcal.errors import InputError, SelfcalError
from selfcal.motions import MotionPlan
from selfcal.result import Calibration
from selfcal.session import Session
from selfcal.solvers import calibrate
from selfcal.solvers.linear.general import solve_linear
from selfcal.solvers.options import Method, Options, Prior
from selfcal.solvers.engine.triangulation import triangulate_points
from selfcal.vision.progress import progress
from selfcal.vision.keypoints import Keypoints, assemble_tracks, detect_keypoints, match_pairs, station_pairs
from selfcal.vision.status import TrackStatus
from selfcal.vision.template import align_patch, extract_patch
from selfcal.vision.tracking import (PointsSpec, Tracks, TrackingInput, calibration_affines, farthest_point_sampling,
                                     predict_pixels, rough_options)

#: Tracks per RANSAC sample of the start, RANSAC iterations at most, and the start's inlier distance in pixels.
START_SAMPLE, START_ITERATIONS, START_GATE_PX = 5, 150, 15.0
#: The start's RANSAC stops after at least this many iterations once it has drawn, with this confidence, a sample
#: of inliers only (at the best inlier share so far).
START_MIN_ITERATIONS, START_CONFIDENCE = 30, 0.9999
#: Tracks the start's RANSAC scores on at most (well-spread; more add nothing to it).
START_CANDIDATES = 400
#: Growth rounds at most; growth stops when fewer observations than this share are added.
GROWTH_ROUNDS, GROWTH_STOP = 4, 0.01
#: Tracks the rough calibrations of the growth use at most (the best seen, well spread).
ROUGH_TRACKS = 300
#: A predicted track takes a keypoint within the gate whose descriptor distance is below this share of the
#: runner-up's.
GUIDED_RATIO = 0.8
#: Patch half-size (pixels) and search radius (pixels) of the sub-pixel step, and the lowest correlation kept.
PATCH_HALF, SUBPIXEL_SEARCH, MIN_ALIGNMENT = 15, 3, 0.8
#: The fewest stations a kept track is seen at.
MIN_VIEWS = 3
#: Default of ``--points`` for this detector.
DEFAULT_COUNT = 200
#: The gate: this many robust standard deviations of the reprojection errors, at least MIN_GATE_PX.
GATE_SIGMAS, MIN_GATE_PX = 4.0, 3.0
#: Robust solves of the selection at most, each dropping the observations beyond the gate.
WRONG_ROUNDS = 3


def gate_of(error: np.ndarray) -> float:
    """:data:`GATE_SIGMAS` robust standard deviations of reprojection distances (NaN ignored; the median of
    a 2-D Gaussian error's length is 1.1774 sigma), at least :data:`MIN_GATE_PX`."""
    sigma = np.nanmedian(error) / 1.1774 if np.isfinite(error).any() else np.inf
    return float(max(MIN_GATE_PX, GATE_SIGMAS * sigma))


def prior_of(calibration: Calibration) -> Prior:
    return Prior(calibration.K, calibration.T_mount_camera, calibration.distortion)


class FeatureTracker:
    """The steps of the module docstring over one set of images.

    Parameters
    ----------
    inputs : TrackingInput
        Its prior starts the tracks when the session has no pure translations and rotations.
    spec : PointsSpec
        ``auto`` or pixel ``seeds`` in the reference image.
    mask : numpy.ndarray, optional, shape (H, W)
        0 where no keypoint may be (the robot, moving parts).
    """

    def __init__(self, inputs: TrackingInput, spec: PointsSpec, mask: np.ndarray | None = None, jobs: int = 1):
        self.inputs, self.spec = inputs, spec
        self.gray, self.ref, self.size = inputs.gray, inputs.ref, inputs.size
        self.T_scene_mount = inputs.T_scene_mount  # (S, 4, 4), the camera's mount in the points' frame
        self.notes: list[str] = []
        self.jobs = jobs
        pairs = station_pairs(self.T_scene_mount, self.ref)
        with ThreadPoolExecutor(jobs) as threads:  # OpenCV's SIFT releases the GIL: threads share the images
            found = threads.map(lambda image: detect_keypoints(image, mask), self.gray)
            self.keypoints: list[Keypoints] = list(progress(found, "finding features", len(self.gray)))
        matches = match_pairs(self.keypoints, pairs, jobs)
        tracks = assemble_tracks(self.keypoints, matches)
        if tracks.conflicting:
            self.notes.append(f"{tracks.conflicting} match chains joined two keypoints of one image and were dropped")
        self.keypoint = tracks.keypoint  # (S, T), -1 where not seen
        self.observed = tracks.positions(self.keypoints)  # (S, T, 2)
        self.dropped: list[str] = []

    # -- helpers ------------------------------------------------------------------------------------------

    @property
    def seen(self) -> np.ndarray:
        return np.all(np.isfinite(self.observed), axis=2)

    def _session(self, columns: np.ndarray) -> Session:
        """The tracks ``columns`` as a session (the reference first), each point named by its track id."""
        return self.inputs.session(self.observed[:, columns], [str(k) for k in columns])

    def _calibrate(self, columns: np.ndarray, start: Prior | None) -> Calibration:
        return calibrate(self._session(columns), Method.REFINED,
                         rough_options(self.inputs.pixel_noise_px, start, DistortionModel.K1K2))

    def _forget(self, mask: np.ndarray) -> None:
        """Drop the observations where ``mask (S, T)`` is set."""
        self.observed[mask] = np.nan
        self.keypoint[mask] = -1

    def _well_seen(self, count: int, columns: np.ndarray | None = None) -> np.ndarray:
        """Of ``columns`` (default every track with :data:`MIN_VIEWS` views), ``count`` tracks: the most
        seen, spread over the image where they are first seen."""
        seen = self.seen
        if columns is None:
            columns = np.flatnonzero(seen.sum(axis=0) >= MIN_VIEWS)
        return self._most_seen(columns, count, lambda best: self.observed[np.argmax(seen[:, best], axis=0), best])

    def _most_seen(self, columns: np.ndarray, count: int, spread_of) -> np.ndarray:
        """Of ``columns``, ``count`` tracks: those seen at the most stations, then the best spread in the
        coordinates ``spread_of(best) (B, D)`` (farthest-point sampling); all of them when no more."""
        if len(columns) <= count:
            return columns
        views = self.seen[:, columns].sum(axis=0)
        best = columns[views >= np.sort(views)[::-1][count - 1]]
        return np.sort(best[farthest_point_sampling(spread_of(best), count)])

    # -- steps ----------------------------------------------------------------------------------------------

    def start(self) -> Calibration:
        """Step 1: the first calibration, from RANSAC over the tracks with the linear method or from the prior."""
        session = self._session(np.zeros(0, int))
        plan = MotionPlan.of(session)
        if len(plan.translations) >= 3 and len(plan.rotating) >= 2:
            return self._calibrate(*self._ransac_linear(plan))
        # the prior, or without one refined's global search (solvers.refined.global_start) on the best-seen tracks
        return self._calibrate(self._well_seen(ROUGH_TRACKS), self.inputs.prior)

    def _ransac_linear(self, plan: MotionPlan) -> tuple[np.ndarray, Prior]:
        order = self.inputs.session_order  # session order -> image
        translations = [order[m.index] for m in plan.translations]
        rotating = [order[m.index] for m in plan.rotating]
        seen = self.seen
        candidates = np.flatnonzero(seen[self.ref] & (seen[translations].sum(axis=0) >= 3)
                                    & (seen[rotating].sum(axis=0) >= 2))
        if len(candidates) < START_SAMPLE:
            raise InputError(f"only {len(candidates)} natural feature track(s) are seen at the reference, three "
                             "translations and two rotations; more texture or overlap between the images is needed")
        candidates = self._well_seen(START_CANDIDATES, candidates)
        rng = np.random.default_rng(0)
        best, best_count, needed = None, 0, START_ITERATIONS
        for iteration in range(START_ITERATIONS):
            if iteration >= max(START_MIN_ITERATIONS, needed):
                break
            sample = rng.choice(candidates, START_SAMPLE, replace=False)
            try:
                linear = solve_linear(self._session(sample), plan, Options(pixel_noise_px=self.inputs.pixel_noise_px))
            except SelfcalError:
                continue
            inliers = candidates[self._agrees(linear, candidates, START_GATE_PX)]
            if len(inliers) > best_count:
                best, best_count = (inliers, linear), len(inliers)
                clean_sample = (best_count / len(candidates)) ** START_SAMPLE  # the chance that a draw is all inliers
                needed = np.log(1 - START_CONFIDENCE) / np.log1p(-clean_sample) if clean_sample < 1 else 0
        if best is None or best_count < 2 * START_SAMPLE:
            raise InputError("no consistent set of natural feature tracks fits the robot's motions (RANSAC over the "
                             "linear method); check the poses, their unit and the images' order")
        inliers, linear = best
        return inliers, prior_of(linear)

    def _agrees(self, calibration: Calibration, columns: np.ndarray, gate: float) -> np.ndarray:
        """Which tracks ``columns`` the calibration places within ``gate`` pixels at every station."""
        error, _ = self._errors(calibration, columns)
        return np.isfinite(error).any(axis=0) & np.all(~(error > gate), axis=0)

    def _errors(self, calibration: Calibration, columns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Reprojection distances ``(S, len(columns))`` (NaN where unseen or unplaced) and the points."""
        T_scene_camera = self.T_scene_mount @ calibration.T_mount_camera
        points = triangulate_points(calibration.K, calibration.distortion.vector, T_scene_camera,
                                    self.observed[:, columns])
        predicted = predict_pixels(calibration, np.nan_to_num(points), self.T_scene_mount)
        error = np.linalg.norm(predicted - self.observed[:, columns], axis=2)
        error[:, ~np.all(np.isfinite(points), axis=1)] = np.nan
        return error, points

    def _gate(self, calibration: Calibration) -> float:
        """The gate of the tracks the calibration was made from (:func:`gate_of` their reprojection errors)."""
        return gate_of(self._errors(calibration, self._well_seen(ROUGH_TRACKS))[0])

    def clean(self, calibration: Calibration, gate: float) -> np.ndarray:
        """Drop, track by track, the worst observation while it is beyond ``gate``; the points ``(T, 3)``."""
        columns = np.arange(self.observed.shape[1])
        points = np.full((len(columns), 3), np.nan)
        for _ in range(len(self.gray)):  # only the tracks just changed are triangulated again
            error, points[columns] = self._errors(calibration, columns)
            worst = np.argmax(np.where(np.isfinite(error), error, -1.0), axis=0)
            bad = np.flatnonzero(error[worst, np.arange(len(columns))] > gate)
            if bad.size == 0:
                return points
            self._forget_pairs(worst[bad], columns[bad])
            columns = columns[bad]
        _, points[columns] = self._errors(calibration, columns)
        return points

    def _forget_pairs(self, stations: np.ndarray, columns: np.ndarray) -> None:
        mask = np.zeros(self.keypoint.shape, bool)
        mask[stations, columns] = True
        self._forget(mask)

    def grow(self, calibration: Calibration, points: np.ndarray, gate: float) -> int:
        """Step 2's guided matching: observations added."""
        descriptors = self._track_descriptors()
        placed = np.all(np.isfinite(points), axis=1)
        predicted = predict_pixels(calibration, np.nan_to_num(points), self.T_scene_mount)
        width, height = self.size
        added = 0
        for s, found in enumerate(self.keypoints):
            if len(found.xy) < 2:
                continue
            want = np.flatnonzero(placed & (self.keypoint[s] < 0) & np.all(np.isfinite(predicted[s]), axis=1))
            p = predicted[s, want]
            inside = (p[:, 0] >= 0) & (p[:, 1] >= 0) & (p[:, 0] <= width - 1) & (p[:, 1] <= height - 1)
            want, p = want[inside], p[inside]
            if want.size == 0:
                continue
            distance, index = cKDTree(found.xy).query(p, k=4, distance_upper_bound=gate)
            near = np.isfinite(distance)
            index = np.where(near, index, 0)
            descriptor_distance = np.linalg.norm(found.descriptors[index] - descriptors[want][:, None], axis=2)
            descriptor_distance[~near] = np.inf
            ranked = np.sort(descriptor_distance, axis=1)
            pick = index[np.arange(len(want)), np.argmin(descriptor_distance, axis=1)]
            clear = np.isfinite(ranked[:, 0]) & (ranked[:, 0] < GUIDED_RATIO * ranked[:, 1])
            used = np.zeros(len(found.xy), int)
            np.add.at(used, self.keypoint[s][self.keypoint[s] >= 0], 1)
            np.add.at(used, pick[clear], 1)
            take = clear & (used[pick] == 1)  # a keypoint another track has or wants goes to neither
            self.keypoint[s, want[take]] = pick[take]
            self.observed[s, want[take]] = found.xy[pick[take]]
            added += int(take.sum())
        return added

    def _track_descriptors(self) -> np.ndarray:
        """Each track's descriptor ``(T, 128)``: at its anchor (the reference, else the first station seen)."""
        anchor = self._anchors()
        out = np.zeros((self.keypoint.shape[1], 128), np.float32)
        for s, found in enumerate(self.keypoints):
            mine = np.flatnonzero(anchor == s)
            out[mine] = found.descriptors[self.keypoint[s, mine]]
        return out

    def _anchors(self) -> np.ndarray:
        seen = self.seen
        return np.where(seen[self.ref], self.ref, np.argmax(seen, axis=0))

    def subpixel(self, calibration: Calibration, points: np.ndarray, columns: np.ndarray) -> None:
        """Step 3: every observation of the tracks ``columns`` matched to its track's anchor patch, warped by
        the calibration."""
        anchor, seen = self._anchors(), self.seen
        images = [np.asarray(image, np.float32) for image in self.gray]

        def align(t: int) -> None:  # one track's observations: no other thread writes them
            a = anchor[t]
            patch = extract_patch(images[a], self.observed[a, t], PATCH_HALF)
            stations = np.flatnonzero(seen[:, t])
            stations = stations[stations != a]
            affines = calibration_affines(calibration, points[t], self.T_scene_mount[a], self.T_scene_mount[stations])
            for s, affine in zip(stations, affines):
                position, correlation = (None, 0.0) if not np.all(np.isfinite(affine)) else align_patch(
                    images[s], patch, self.observed[s, t], affine, SUBPIXEL_SEARCH)
                if position is not None and correlation >= MIN_ALIGNMENT:
                    self.observed[s, t] = position
                else:
                    self.observed[s, t] = np.nan
                    self.keypoint[s, t] = -1

        with ThreadPoolExecutor(self.jobs) as threads:  # OpenCV's ECC releases the GIL
            list(threads.map(align, columns[np.all(np.isfinite(points[columns]), axis=1)]))

    def choose(self, calibration: Calibration, points: np.ndarray, count: int,
               among: np.ndarray | None = None) -> np.ndarray:
        """Step 4: ``count`` tracks to keep (of ``among``, default all), or those nearest the seeds."""
        seen = self.seen
        usable = np.flatnonzero((seen.sum(axis=0) >= MIN_VIEWS) & np.all(np.isfinite(points), axis=1))
        if among is not None:
            usable = np.intersect1d(usable, among)
        if self.spec.kind == "seeds":
            chosen = []
            at_ref = usable[seen[self.ref, usable]]
            for u, v in self.spec.seeds:
                d = np.linalg.norm(self.observed[self.ref, at_ref] - [u, v], axis=1) if at_ref.size else np.zeros(0)
                if d.size == 0 or d.min() > 15:
                    raise InputError(f"the reference image has no natural feature track within 15 px of the seed "
                                     f"({u:g}, {v:g}) seen at {MIN_VIEWS} or more images")
                chosen.append(int(at_ref[np.argmin(d)]))
            return np.array(chosen)
        return self._most_seen(usable, count, lambda best: self._image_and_depth(calibration, points, best))

    def _image_and_depth(self, calibration: Calibration, points: np.ndarray, columns: np.ndarray) -> np.ndarray:
        """Each track's anchor pixel and its log depth there, scaled to the image size: ``(len(columns), 3)``."""
        anchor = self._anchors()[columns]
        T_camera_scene = np.linalg.inv(self.T_scene_mount[anchor] @ calibration.T_mount_camera)
        homogeneous = np.column_stack([points[columns], np.ones(len(columns))])
        depth = np.einsum("tij,tj->ti", T_camera_scene[:, :3], homogeneous)[:, 2]
        log_depth = np.log(np.maximum(depth, 1e-9) / np.median(depth))
        return np.column_stack([self.observed[anchor, columns], max(self.size) * log_depth])

    def drop_wrong(self, calibration: Calibration, columns: np.ndarray) -> tuple[np.ndarray, Calibration]:
        """Step 5: robust solves of the selection; observations beyond the gate of their residuals dropped
        (until none is), and the tracks left at fewer than :data:`MIN_VIEWS` images."""
        wrong = np.zeros(self.keypoint.shape, bool)
        for _ in range(WRONG_ROUNDS):
            calibration = self._calibrate(columns, prior_of(calibration))
            predicted = predict_pixels(calibration, np.nan_to_num(calibration.points_scene), self.T_scene_mount)
            error = np.linalg.norm(predicted - self.observed[:, columns], axis=2)
            beyond = error > gate_of(error)
            if not beyond.any():
                break
            wrong[:, columns] |= beyond
            self._forget(wrong)
            columns = columns[self.seen[:, columns].sum(axis=0) >= 2]
        enough = self.seen[:, columns].sum(axis=0) >= MIN_VIEWS
        short, kept = columns[~enough], columns[enough]
        self.dropped += [str(t) for t in short]
        if wrong.any():
            self.notes.append(f"the robust solve found {int(wrong.sum())} wrong observation(s) of "
                              f"{int(wrong.any(axis=0).sum())} track(s); dropped"
                              + (f", and {short.size} track(s) left at fewer than {MIN_VIEWS} images" if short.size
                                 else ""))
        return kept, calibration

    def run(self) -> Tracks:
        """Every step; the kept tracks, each point named by its track id."""
        calibration = self.start()
        points = self.clean(calibration, START_GATE_PX)
        for _ in range(GROWTH_ROUNDS):
            added = self.grow(calibration, points, self._gate(calibration))
            calibration = self._calibrate(self._well_seen(ROUGH_TRACKS), prior_of(calibration))
            gate = self._gate(calibration)
            points = self.clean(calibration, gate)
            if added < GROWTH_STOP * self.seen.sum():
                break
        count = self.spec.count or DEFAULT_COUNT
        candidates = self.choose(calibration, points, 3 * count // 2)  # sub-pixel work for those that may be kept
        self.subpixel(calibration, points, candidates)
        points = self.clean(calibration, gate)
        kept, calibration = self.drop_wrong(calibration, self.choose(calibration, points, count, candidates))
        if len(kept) < 2:
            raise InputError(f"only {len(kept)} natural feature track(s) are seen at {MIN_VIEWS} or more images and "
                             "agree with the robot's motions; more texture or overlap between the images is needed")
        observed = self.observed[:, kept]
        status = tuple(tuple((TrackStatus.REFERENCE if s == self.ref else TrackStatus.OK) if np.all(np.isfinite(p))
                             else TrackStatus.UNMATCHED for p in row) for s, row in enumerate(observed))
        predicted = predict_pixels(calibration, np.nan_to_num(calibration.points_scene), self.T_scene_mount)
        no_candidates = tuple(np.zeros((0, 2)) for _ in self.gray)  # thousands of keypoints would hide the tracks
        return Tracks(observed, tuple(str(t) for t in kept), tuple(self.notes), no_candidates, predicted, status,
                      tuple(self.dropped))
