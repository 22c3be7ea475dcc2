"""A start for ``refined`` without pure translations and without priors: a structured multi-start.

Cameras are mounted in a few orientations: the candidates are the 24 axis-aligned mount rotations (the
camera's axes along the flange's, either way) times :data:`FIELDS_OF_VIEW` (the horizontal field of view
setting ``fu = fv``), the principal point at the image centre and the camera at the flange origin. Each is
scored by a cheap pre-fit — Levenberg-Marquardt on the reprojection error of at most :data:`PREFIT_POINTS`
of the best-seen points, poses taken as exact, no distortion, :data:`SCREEN_ITERATIONS` iterations, every
candidate at once (:mod:`selfcal.solvers.refined.global_screen`) — and
the :data:`FINALISTS` best are pre-fitted to convergence, with the robot's pose noise, a radial ``k1`` and
a Huber loss (:data:`HUBER_PX`) in the model. The lowest RMS wins; the finalists that reach
the same calibration (rotation within 0.5 deg, fu within 1 %) count as agreeing, and the RMS of the best
distinct one against the winner's is the gap: below :data:`AMBIGUOUS_GAP` the global optimum is not
certain, and the verdict says so.

A fixed camera (eye-to-hand: its mount is the base, the points ride on the flange) is nowhere near its mount's
origin, the base origin, where those candidates put it; :mod:`selfcal.solvers.refined.fixed_camera_start` adds a candidate per
field of view resected from the marks.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from selfcal.camera import Distortion, DistortionModel
from selfcal.errors import DegenerateError
from selfcal.fit_report import StartKind, StartReport
from selfcal.geometry import invert_transform, make_transform, rotation_difference_deg
from selfcal.session import Session, Setup, scene_mount_poses
from selfcal.solvers.refined.fixed_camera_start import fixed_camera_candidates
from selfcal.solvers.refined.global_screen import screen_prefits
from selfcal.solvers.engine.model import ModelSpec, Observations, ReprojectionModel
from selfcal.noise import Loss
from selfcal.solvers.engine.robust import fit_reprojection
from selfcal.solvers.engine.triangulation import triangulate_points
from selfcal.units import mm_to_length

#: Horizontal fields of view of the focal-length candidates (deg).
FIELDS_OF_VIEW = (30.0, 50.0, 70.0, 95.0)
#: Points the pre-fit uses at most (the best-seen ones).
PREFIT_POINTS = 20
#: Iterations of the screening pre-fit, and how many candidates go on to a converged pre-fit.
SCREEN_ITERATIONS, FINALISTS = 8, 6
#: The finalists' pre-fit models the robot's pose noise (mm, deg): a real robot's poses, taken as exact, can
#: pull the fit away from the right camera (visp-eye-in-hand does, from the truth itself).
FINALIST_ROBOT_NOISE = (0.5, 0.05)
#: The finalists' pre-fit: a Huber loss at this many pixels (natural-feature tracks carry wrong matches).
HUBER_PX = 3.0
#: A candidate is screened only when at least this share of the observations triangulate in front of its camera
#: (a camera looking away from the points, most of the 24 orientations, is no start). Low, because a candidate sits
#: at the flange origin: with a camera as far from the flange as the points are from the camera, the right
#: orientation can put 40 % of them behind; 0.25 keeps 80 % of the gain of 0.5 (docs/benchmarks.md).
SCREEN_IN_FRONT = 0.25
#: A distinct optimum whose RMS is below this many times the winner's makes the start ambiguous.
AMBIGUOUS_GAP = 2.0
#: A pre-fit is kept only with a horizontal field of view in this range (deg) and the principal point in the
#: image: outside it the pre-fit has run into a degenerate camera, not a calibration.
PLAUSIBLE_FOV = (10.0, 150.0)


@dataclass(frozen=True)
class GlobalStart:
    """Where the multi-start began the refinement.

    Attributes
    ----------
    K : numpy.ndarray, shape (3, 3)
    T_mount_camera : numpy.ndarray, shape (4, 4)
        The winner's pre-fit.
    candidates : int
        Starts screened.
    agreeing : int
        Finalists that reached the winner's calibration.
    finalists : int
    gap : float
        RMS of the best distinct optimum over the winner's (infinity when every finalist agrees).
    """

    K: np.ndarray
    T_mount_camera: np.ndarray
    candidates: int
    agreeing: int
    finalists: int
    gap: float

    @property
    def ambiguous(self) -> bool:
        return self.gap < AMBIGUOUS_GAP

    def report(self) -> StartReport:
        return StartReport(StartKind.GLOBAL, self.candidates, self.finalists, self.agreeing,
                           self.gap if np.isfinite(self.gap) else None, self.ambiguous)


def axis_aligned_rotations() -> np.ndarray:
    """The 24 rotations that map the coordinate axes onto the coordinate axes, ``(24, 3, 3)``."""
    out = []
    for order in itertools.permutations(range(3)):
        for signs in itertools.product((1.0, -1.0), repeat=3):
            R = np.zeros((3, 3))
            R[range(3), order] = signs
            if np.linalg.det(R) > 0:
                out.append(R)
    return np.array(out)


def _image_size(session: Session) -> tuple[float, float]:
    if session.image_size is not None:
        return float(session.image_size[0]), float(session.image_size[1])
    observed = session.points_px[np.all(np.isfinite(session.points_px), axis=-1)]
    return float(observed[:, 0].max() * 1.05), float(observed[:, 1].max() * 1.05)


def _plausible(K: np.ndarray, width: float, height: float) -> bool:
    fov = np.degrees(2 * np.arctan(width / 2 / np.array([K[0, 0], K[1, 1] * width / height])))
    return (bool(np.all((PLAUSIBLE_FOV[0] <= fov) & (fov <= PLAUSIBLE_FOV[1])))
            and 0 <= K[0, 2] <= width and 0 <= K[1, 2] <= height)


def _share_in_front(T_scene_camera: np.ndarray, points: np.ndarray, points_px: np.ndarray) -> float:
    """The share of the observations ``(S, N, 2)`` whose triangulated point ``(N, 3)`` lies in front of the camera
    ``(S, 4, 4)`` of its station."""
    T_camera_scene = invert_transform(T_scene_camera)
    depth = np.einsum("sj,nj->sn", T_camera_scene[:, 2, :3], points) + T_camera_scene[:, 2, 3][:, None]
    seen = np.all(np.isfinite(points_px), axis=-1)
    return float(np.mean(depth[seen] > 0))


def _prefit(model: ReprojectionModel, points_px: np.ndarray, K: np.ndarray, T_mount_camera: np.ndarray,
            size: tuple[float, float]):
    """A finalist's pre-fit: triangulate from the start, then Levenberg-Marquardt to convergence with a Huber loss;
    ``(RMS px, x)``, or None when it cannot start or ends at an implausible camera."""
    T_scene_camera = scene_mount_poses(model.obs.T_base_flange, model.spec.setup) @ T_mount_camera
    points = triangulate_points(K, np.zeros(4), T_scene_camera, points_px)
    if not np.all(np.isfinite(points)):
        return None
    x0 = model.pack(K, Distortion(), T_mount_camera, points)
    try:
        with np.errstate(all="ignore"):
            # the robust cost is scipy's, comparable across starts
            fit = fit_reprojection(model, x0, Loss.HUBER, HUBER_PX, ftol=1e-10, max_iterations=100)
    except (ValueError, np.linalg.LinAlgError):  # a start that runs into non-finite numbers is no start
        return None
    rms = float(np.sqrt(2 * fit.cost / len(fit.fun)))
    return (rms, fit.x) if np.isfinite(rms) and _plausible(model.K(fit.x), *size) else None


def _screen(session: Session, observations: Observations, points_px: np.ndarray, starts: list,
            size: tuple[float, float]) -> list[tuple[float, np.ndarray, np.ndarray]]:
    """The screening pre-fit of every start whose points triangulate in front of its camera (at least
    :data:`SCREEN_IN_FRONT` of the observations), all at once (:mod:`~selfcal.solvers.refined.global_screen`):
    ``(RMS px, K, T_mount_camera)`` of those that end at a plausible camera, the best first."""
    T_scene_mount = scene_mount_poses(session.T_base_flange, session.setup)
    kept = []
    for K, T in starts:
        T_scene_camera = T_scene_mount @ T
        points = triangulate_points(K, np.zeros(4), T_scene_camera, points_px)
        if np.all(np.isfinite(points)) and _share_in_front(T_scene_camera, points, points_px) >= SCREEN_IN_FRONT:
            kept.append((K, T, points))
    if not kept:
        return []
    rms, K, T = screen_prefits(invert_transform(T_scene_mount), observations, np.array([k for k, _, _ in kept]),
                               np.array([t for _, t, _ in kept]), np.array([p for _, _, p in kept]), SCREEN_ITERATIONS)
    screened = [(float(rms[b]), K[b], T[b]) for b in np.flatnonzero(np.isfinite(rms)) if _plausible(K[b], *size)]
    return sorted(screened, key=lambda item: item[0])


def global_start(session: Session) -> GlobalStart:
    """Search the candidates of the module docstring for the start of ``session``'s refinement.

    Raises
    ------
    DegenerateError
        When fewer than two points are seen at two or more stations, or no candidate can be started.
    """
    seen = np.all(np.isfinite(session.points_px), axis=-1)
    counts = seen.sum(axis=0)
    usable = np.flatnonzero(counts >= 2)
    if len(usable) < 2:
        raise DegenerateError("fewer than two points are seen at two or more stations: nothing to start from")
    chosen = usable[np.argsort(-counts[usable], kind="stable")[:PREFIT_POINTS]]
    points_px = session.points_px[:, chosen]
    observations = Observations.from_points(points_px, session.T_base_flange)
    width, height = _image_size(session)
    starts, cameras = [], []
    for fov in FIELDS_OF_VIEW:
        f = width / 2 / np.tan(np.radians(fov) / 2)
        K = np.array([[f, 0.0, width / 2], [0.0, f, height / 2], [0.0, 0.0, 1.0]])
        cameras.append(K)
        for R in axis_aligned_rotations():
            starts.append((K, make_transform(R, np.zeros(3))))
    if session.setup == Setup.EYE_TO_HAND:  # a fixed camera: resected from the marks (its mount is T_base_camera)
        starts += fixed_camera_candidates(session.T_base_flange, points_px, cameras)
    screened = _screen(session, observations, points_px, starts, (width, height))
    if not screened:
        raise DegenerateError("no start of the global search could triangulate the points in front of its camera: "
                              "start the refinement from a prior (--prior-intrinsics and --prior-mount)")
    finals = []
    robot_noise = (mm_to_length(FINALIST_ROBOT_NOISE[0], session.length_unit), np.radians(FINALIST_ROBOT_NOISE[1]))
    for _, K, T in screened[:FINALISTS]:
        model = ReprojectionModel(ModelSpec(distortion=DistortionModel.K1, pixel_noise_px=1.0, robot_noise=robot_noise,
                                            setup=session.setup),
                                  observations, T[:3, :3])
        result = _prefit(model, points_px, K, T, (width, height))
        if result is not None:
            finals.append((result[0], model.K(result[1]), model.T_mount_camera(result[1])))
    if not finals:
        raise DegenerateError("no start of the global search converged to a plausible camera: start the refinement "
                              "from a prior (--prior-intrinsics and --prior-mount)")
    finals.sort(key=lambda item: item[0])
    best_rms, best_K, best_T = finals[0]
    same = [abs(K[0, 0] / best_K[0, 0] - 1) < 0.01 and rotation_difference_deg(T[:3, :3], best_T[:3, :3]) < 0.5
            for _, K, T in finals]
    distinct = [rms for (rms, _, _), agree in zip(finals, same) if not agree]
    gap = distinct[0] / max(best_rms, 1e-12) if distinct else float("inf")
    return GlobalStart(best_K, best_T, len(starts), int(sum(same)), len(finals), float(gap))
