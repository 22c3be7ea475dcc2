"""Monte-Carlo trials of the calibration methods on simulated worlds: the one trial runner of selfcal.

:func:`run_trials` calibrates a batch of noisy observations with each method: ``sun2017`` and ``linear``
either batched with the station roles the simulation planned (as the paper simulates them) or per trial
with the roles the recorded poses give, ``refined`` always per trial.

Errors are signed, estimate minus truth: intrinsics in pixels; the hand-eye rotation as the rotation
vector of ``R_true^T R_est`` about the camera axes (degrees) and its angle; the hand-eye translation
(camera position in the mount frame: the flange's, or the base's for an eye-to-hand world) per axis and as a
length. The same quantities are what
:class:`~selfcal.result.Uncertainty` reports, so errors, standard errors and the Cramér-Rao
bound line up parameter by parameter.

Trials run per trial can run in a process pool (:func:`trial_pool`): each trial's noisy observations are drawn
before, in the parent, so the results are the same whatever the number of processes.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Iterator
from concurrent.futures import Executor, ProcessPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation
from threadpoolctl import threadpool_limits

from selfcal.errors import SelfcalError
from selfcal.motions import MotionPlan
from selfcal.noise import RobotNoise
from selfcal.result import Uncertainty
from selfcal.sim.fixed_camera import FixedCameraWorld
from selfcal.sim.world import World, noisy_observations
from selfcal.solvers import METHODS
from selfcal.solvers.options import Method, Options, options_for
from selfcal.solvers.linear.paper_equations import planned_inputs, solve_linear_batch, solve_sun2017_batch
from selfcal.solvers.engine.uncertainty import cramer_rao_bound

#: Scalar parameters compared with standard errors and the bound.
SCALARS = ("fu", "fv", "skew", "u0", "v0", "rotation_x_deg", "rotation_y_deg", "rotation_z_deg",
           "translation_x", "translation_y", "translation_z")
#: Every reported quantity: the scalars, the rotation angle and the translation length.
QUANTITIES = (*SCALARS, "rotation_deg", "translation")
#: Trials sent to a worker of the pool at a time: few enough that the progress bar moves, enough that sending
#: them costs nothing next to calibrating them.
TRIALS_PER_TASK = 4
#: The batched form of the linear methods.
BATCHED = {Method.SUN2017: solve_sun2017_batch, Method.LINEAR: solve_linear_batch}


def errors_of(K: np.ndarray, T_mount_camera: np.ndarray, world: World | FixedCameraWorld) -> dict[str, float]:
    """Signed errors of an estimate ``(K, T_mount_camera)`` against the world's truth (module docstring)."""
    truth, T_true = world.K, world.T_mount_camera
    errors = {"fu": K[0, 0] - truth[0, 0], "fv": K[1, 1] - truth[1, 1], "skew": K[0, 1] - truth[0, 1],
              "u0": K[0, 2] - truth[0, 2], "v0": K[1, 2] - truth[1, 2]}
    rotvec = Rotation.from_matrix(T_true[:3, :3].T @ T_mount_camera[:3, :3]).as_rotvec(degrees=True)
    translation = T_mount_camera[:3, 3] - T_true[:3, 3]
    for axis, r, t in zip("xyz", rotvec, translation):
        errors[f"rotation_{axis}_deg"], errors[f"translation_{axis}"] = float(r), float(t)
    errors["rotation_deg"] = float(np.linalg.norm(rotvec))
    errors["translation"] = float(np.linalg.norm(translation))
    return {name: float(value) for name, value in errors.items()}


def bound_of(bound: Uncertainty) -> dict[str, float]:
    """The bound's standard deviation of every quantity (``rotation_deg`` and ``translation`` as RMS)."""
    return {**bound.std, "rotation_deg": bound.rotation_std_deg, "translation": bound.translation_std}


@dataclass
class TrialResults:
    """Errors (and, where the method reports them, standard errors) of one method over the trials.

    Attributes
    ----------
    errors, std_errors : list of dict of str to float
        Per successful trial, by quantity (see :data:`QUANTITIES`).
    failures : int
        Trials the method refused.
    """

    errors: list[dict[str, float]] = field(default_factory=list)
    std_errors: list[dict[str, float]] = field(default_factory=list)
    failures: int = 0

    def array(self, name: str) -> np.ndarray:
        return np.array([e[name] for e in self.errors])

    def rms(self, name: str) -> float:
        return float(np.sqrt(np.mean(self.array(name) ** 2)))

    def share_within_one_std(self, name: str) -> float:
        """Share of trials whose error lies within one reported standard error."""
        errors = self.array(name)
        std = np.array([s[name] for s in self.std_errors])
        return float(np.mean(np.abs(errors) <= std))


@dataclass
class LevelResult:
    """Every method's trial results at one level of an experiment, and the bound."""

    methods: dict[str, TrialResults] = field(default_factory=dict)
    bound: dict[str, float] | None = None


def run_trials(worlds: list[World], points: np.ndarray, poses: np.ndarray, *, methods: dict,
               planned_roles: bool = False, progress=lambda: None, pool: Executor | None = None) -> dict[str, TrialResults]:
    """Calibrate every trial of a batch with every method.

    Parameters
    ----------
    worlds : list of World
        The truth of each trial, or one world for all.
    points : numpy.ndarray, shape (B, S, N, 2)
        Observed image points of each trial.
    poses : numpy.ndarray, shape (B, S, 4, 4)
        Recorded flange poses of each trial, millimetres.
    methods : dict
        Method name to its :class:`~selfcal.solvers.options.Options` or their fields by name, e.g.
        ``{"refined": {"skew": True}}``. Fields by name fit ``refined`` without distortion and with exact poses
        unless they say otherwise: the trials measure the method against the bound of the worlds' own model,
        not the lens-model choice or the noise estimation.
    planned_roles : bool
        Run ``sun2017`` and ``linear`` batched with the station roles of ``worlds[0].kinds`` instead of
        classifying each trial's recorded poses.
    progress : callable
        Called once per trial of a method run per trial.
    pool : concurrent.futures.Executor, optional
        Where the trials run per trial are calibrated (:func:`trial_pool`); in this process without one.

    Returns
    -------
    dict of str to TrialResults
        A trial that a method refuses (degenerate under that noise) counts as a failure.
    """
    with threadpool_limits(1, user_api="blas"):  # in this process, as in the workers (_one_blas_thread)
        return _run_trials(worlds, points, poses, methods, planned_roles, progress, pool)


def _run_trials(worlds, points, poses, methods, planned_roles, progress, pool) -> dict[str, TrialResults]:
    results = {}
    for name, options in methods.items():
        method = Method.parse(name)
        if not isinstance(options, Options):
            # the trials measure the estimates: no cross-validation unless asked for (folds)
            defaults = {"distortion": "none", "robot_noise": None, "folds": None} if method == Method.REFINED else {}
            options = options_for(method, **{**defaults, **options})
        result = results[name] = TrialResults()
        if planned_roles and method in BATCHED:
            extra = {"image_size": worlds[0].image_size} if method == Method.LINEAR else {}
            with np.errstate(all="ignore"):
                K, T = BATCHED[method](*planned_inputs(worlds[0].kinds, points, poses), **extra)
            good = np.all(np.isfinite(K), axis=(1, 2)) & np.all(np.isfinite(T), axis=(1, 2))
            result.errors = [errors_of(K[b], T[b], worlds[b % len(worlds)]) for b in np.flatnonzero(good)]
            result.failures = int((~good).sum())
            continue
        tasks = [(method, options, worlds[b % len(worlds)], points[b], poses[b]) for b in range(len(points))]
        outcomes = map_trials(pool, _calibrate_trial, tasks)
        for outcome in outcomes:
            progress()
            if outcome is None:
                result.failures += 1
                continue
            result.errors.append(outcome[0])
            if outcome[1] is not None:
                result.std_errors.append(outcome[1])
    return results


def _calibrate_trial(task: tuple) -> tuple[dict[str, float], dict[str, float] | None] | None:
    """One trial of :func:`run_trials`: its errors and standard errors, or None when the method refuses it."""
    method, options, world, points, poses = task
    session = world.session_of(points, poses)
    try:
        calibration = METHODS[method](session, MotionPlan.of(session, options.tolerances), options)
    except SelfcalError:
        return None
    std = None if calibration.uncertainty is None else bound_of(calibration.uncertainty)
    return errors_of(calibration.K, calibration.T_mount_camera, world), std


def map_trials(pool: Executor | None, function, tasks: list) -> Iterator:
    """``function`` over ``tasks``, in order: in this process, or in :func:`trial_pool`'s workers,
    :data:`TRIALS_PER_TASK` at a time."""
    return map(function, tasks) if pool is None else pool.map(function, tasks, chunksize=TRIALS_PER_TASK)


@contextmanager
def trial_pool(jobs: int) -> Iterator[Executor | None]:
    """Processes for :func:`run_trials`, or None for one: ``jobs`` workers started by a fork server that has
    imported the solvers (spawned where there is no fork server), so that a worker starts in milliseconds and
    forks no thread of the parent's."""
    if jobs <= 1:
        yield None
        return
    if "forkserver" in multiprocessing.get_all_start_methods():
        context = multiprocessing.get_context("forkserver")
        context.set_forkserver_preload([__name__])
    else:
        context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(jobs, mp_context=context, initializer=_one_blas_thread) as pool:
        yield pool


def _one_blas_thread() -> None:
    """A trial's systems are small: BLAS threads cost more than they bring, and with a worker per core they
    contend (a global search finalist's Cholesky factorisation, 137 unknowns: about 0.1 ms on one thread, 78 ms
    on two threads of a host whose two cores are busy). The limit holds for the worker's life."""
    threadpool_limits(1, user_api="blas")


def simulate_trials(world: World, *, methods: dict, trials: int, rng: np.random.Generator,
                    image_noise_px: float = 0.0, motion_noise_mm: float = 0.0,
                    rotation_noise_deg: float = 0.0) -> dict[str, TrialResults]:
    """Simulate ``trials`` noisy sessions of ``world`` (:meth:`World.to_session`, one after the other from
    ``rng``) and calibrate each with every method (:func:`run_trials`, the roles from the recorded poses)."""
    draws = [noisy_observations(world, 1, rng, image_noise_px=image_noise_px, motion_noise_mm=motion_noise_mm,
                                rotation_noise_deg=rotation_noise_deg) for _ in range(trials)]
    points = np.concatenate([d[0] for d in draws])
    poses = np.concatenate([d[1] for d in draws])
    return run_trials([world], points, poses, methods=methods)


def world_bound(world: World | FixedCameraWorld, *, image_noise_px: float, skew: bool = True,
                robot_noise: RobotNoise | tuple[float, float] | None = None) -> dict[str, float]:
    """The Cramér-Rao bound of a world's geometry (millimetres) for every quantity, with the robot's noise
    (millimetres and degrees) on the recorded flange poses, eye-in-hand or eye-to-hand."""
    robot = RobotNoise.parse(robot_noise)
    return bound_of(cramer_rao_bound(world.K, world.T_mount_camera, world.points_scene, world.T_base_flange,
                                     pixel_noise_px=image_noise_px, skew=skew,
                                     robot_noise=None if robot is None else robot.sigmas("mm"), setup=world.setup))
