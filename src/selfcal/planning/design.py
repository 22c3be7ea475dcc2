"""Choosing the stations: an exchange design on the Cramér-Rao bound over feasible candidates.

The reference station is fixed (the points are guessed there). The other slots are filled greedily, then
improved by exchange sweeps (every slot against every candidate of its pool, the best kept, until a sweep
changes nothing) and by a local search around each chosen pose with shrinking steps. The criterion is a
weighted trace of the bound: ``sum (std / target)^2`` over the quantities of a
:class:`~selfcal.planning.information.Target`.

Every plan starts with three pure translations, so that the linear start of every method works; the
``sun2017`` protocol adds two rotating motions (the paper's method), the free design fills the rest with
any feasible motion.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from scipy.spatial.transform import Rotation

from selfcal.errors import DegenerateError, InputError
from selfcal.geometry import invert_transform
from selfcal.planning.candidates import (Bounds, clip_shift, feasible, perturb, reference_problems,
                                         rotating_candidates, translation_candidates, turn_deg)
from selfcal.planning.guesses import DEPTH_ERROR, FOCAL_ERROR, MOUNT_ERROR_DEG, Guesses
from selfcal.planning.information import Target, calibration_covariances, reported_std, station_information
from selfcal.planning.linear_prediction import sun2017_covariances
from selfcal.motions import MotionPlan, Tolerances
from selfcal.session import Session, scene_mount_poses
from selfcal.solvers.engine.model import ModelSpec
from selfcal.solvers.judge.plan import NEAR_DEGENERATE_DEG, check_linear_plan

PROTOCOLS = ("free", "sun2017")
#: Pure translations every plan starts with (the linear methods need three).
TRANSLATIONS = 3
#: Rotating motions of the sun2017 protocol.
SUN2017_ROTATIONS = 2
#: The fewest stations of a free design: the reference, three translations, two rotating motions.
MIN_STATIONS = 1 + TRANSLATIONS + SUN2017_ROTATIONS
#: Candidates drawn of each kind before the feasibility check.
TRANSLATION_DRAWS = 600
ROTATING_DRAWS = 2400
#: Exchange sweeps at most; local-search rounds and neighbours tried per slot and round.
SWEEPS = 6
LOCAL_ROUNDS = 4
NEIGHBOURS = 24
#: A rotating motion of the sun2017 protocol turns by at least this share of the largest rotation.
MIN_PROTOCOL_TURN = 0.25


@dataclass(frozen=True)
class Design:
    """A planned set of stations.

    Attributes
    ----------
    T_scene_mount : numpy.ndarray, shape (S, 4, 4)
        The mount's poses in the scene frame (the flange poses eye-in-hand), the reference first, millimetres.
    kinds : tuple of str
        ``reference``, ``translation`` or ``general`` (a rotation plus a translation) per station.
    spec : ModelSpec
        The model the bound is computed for.
    std : dict of str to float
        Its Cramér-Rao standard errors (:func:`~selfcal.planning.information.reported_std`).
    criterion : float
        The design criterion (sum of squared ratios to the target).
    """

    T_scene_mount: np.ndarray
    kinds: tuple[str, ...]
    spec: ModelSpec
    std: dict
    criterion: float


#: Candidates scored at once (bounds the memory of their information matrices).
CHUNK = 256


class _BoundScore:
    """The criterion on the Cramér-Rao bound: the stations' information adds up."""

    def __init__(self, guesses: Guesses, spec: ModelSpec, target: Target):
        self.guesses, self.spec = guesses, spec
        self.weights = target.weights(spec)
        self.n_cal = len(spec.calibration_names)
        self.coupled = spec.robot_noise is not None

    def covariance(self, poses: np.ndarray) -> np.ndarray:
        information = station_information(self.guesses, poses, self.spec).sum(axis=0)
        return calibration_covariances(information, self.n_cal, points_coupled=self.coupled)

    def __call__(self, chosen: list[np.ndarray], i: int, candidates: np.ndarray) -> np.ndarray:
        """The criterion with station ``i`` of ``chosen`` replaced by each of ``candidates (C, 4, 4)``."""
        rest = station_information(self.guesses, np.array(chosen[:i] + chosen[i + 1:]), self.spec).sum(axis=0)
        scores = []
        for start in range(0, len(candidates), CHUNK):
            added = station_information(self.guesses, candidates[start:start + CHUNK], self.spec)
            covariances = calibration_covariances(rest + added, self.n_cal, points_coupled=self.coupled)
            scores.append(np.einsum("cii,i->c", covariances, self.weights))
        return np.concatenate(scores)


class _Sun2017Score:
    """The criterion on the linearised covariance of the paper's method (stations in protocol order)."""

    def __init__(self, guesses: Guesses, spec: ModelSpec, target: Target, kinds: list[str]):
        self.guesses, self.kinds, self.noise = guesses, kinds, spec.pixel_noise_px
        self.weights = target.weights(ModelSpec(skew=True))

    def __call__(self, chosen: list[np.ndarray], i: int, candidates: np.ndarray) -> np.ndarray:
        designs = np.repeat(np.array(chosen)[None], len(candidates), axis=0)
        designs[:, i] = candidates
        covariances = sun2017_covariances(self.guesses, designs, self.kinds, self.noise)
        with np.errstate(invalid="ignore"):
            scores = np.einsum("cii,i->c", covariances, self.weights)
        return np.where(np.isfinite(scores), scores, np.inf)


class CandidatePools:
    """The feasible candidates of each kind (``translation``, ``general``, and both as ``any``)."""

    def __init__(self, guesses: Guesses, bounds: Bounds, rng: np.random.Generator, min_turn_deg: float = 0.0):
        self.guesses, self.bounds = guesses, bounds
        self.scenarios = guesses.scenarios()
        translations = translation_candidates(guesses, bounds, rng, TRANSLATION_DRAWS)
        rotating = rotating_candidates(guesses, bounds, rng, ROTATING_DRAWS)
        self.min_turn_deg = min_turn_deg
        self.poses = {"translation": translations[feasible(translations, guesses, self.scenarios, bounds)],
                      "general": rotating[feasible(rotating, guesses, self.scenarios, bounds)]}
        self.poses["any"] = np.concatenate([self.poses["translation"], self.poses["general"]])

    def kinds_of(self, slot: str) -> np.ndarray:
        if slot != "any":
            return np.full(len(self.poses[slot]), slot)
        return np.array(["translation"] * len(self.poses["translation"]) + ["general"] * len(self.poses["general"]))

    def neighbours(self, pose: np.ndarray, kind: str, rng: np.random.Generator, scale: float) -> np.ndarray:
        """Feasible random neighbours of ``pose`` of the same kind (a translation stays one)."""
        reference = self.guesses.T_scene_mount_reference
        near = perturb(np.repeat(pose[None], NEIGHBOURS, axis=0), rng, scale * self.bounds.max_rotation_deg,
                       scale * self.bounds.max_translation_mm, rotate=kind != "translation")
        near = clip_shift(near, self.guesses, self.bounds.max_translation_mm)
        if kind != "translation":
            near = near[turn_deg(near, reference) >= self.min_turn_deg]
        return near[feasible(near, self.guesses, self.scenarios, self.bounds)]

    def check(self, slots: list[str]) -> None:
        """Refuse bounds that leave too few candidates for the slots."""
        for kind in ("translation", "general"):
            needed = sum(slot in (kind, "any") for slot in slots)
            if len(self.poses[kind]) < max(needed, 1) * 3:
                bounds = self.bounds
                what = "pure translations" if kind == "translation" else "rotating motions"
                raise DegenerateError(
                    f"only {len(self.poses[kind])} of the drawn {what} keep every point at least {bounds.margin_px:g} "
                    f"px inside the image (also with the focal length {FOCAL_ERROR:.0%} off, the mount "
                    f"{MOUNT_ERROR_DEG:g} deg off and the depths {DEPTH_ERROR:.0%} off) within "
                    f"{bounds.max_translation_mm:g} mm and {bounds.max_rotation_deg:g} deg; move the reference pose "
                    "so that the points lie nearer the image centre, lower --margin, or allow larger motions")


#: Translations within this angle of one plane, or rotation axes within it of each other, are not planned.
SPREAD_DEG = NEAR_DEGENERATE_DEG


def _spread_ok(designs: np.ndarray, kinds: list[str]) -> np.ndarray:
    """Which designs ``(C, S, 4, 4)`` (station 0 the reference) keep their translations off one plane and their
    rotation axes apart by :data:`SPREAD_DEG`, ``(C,)`` bool."""
    motions = invert_transform(designs[:, 1:]) @ designs[:, :1]  # T_flangej_flangeref
    kinds = np.array(kinds[1:])
    ok = np.ones(len(designs), dtype=bool)
    translations = motions[:, kinds == "translation"][..., :3, 3]
    if translations.shape[1] >= 3:
        directions = translations / np.linalg.norm(translations, axis=2, keepdims=True)
        normal = np.linalg.svd(directions)[2][:, 2]
        off_plane = np.degrees(np.arcsin(np.clip(np.abs(np.einsum("cti,ci->ct", directions, normal)), 0, 1)))
        ok &= off_plane.max(axis=1) >= SPREAD_DEG
    rotating = motions[:, kinds != "translation"][..., :3, :3]
    if rotating.shape[1] >= 2:
        C, J = rotating.shape[:2]
        axes = Rotation.from_matrix(rotating.reshape(-1, 3, 3)).as_rotvec().reshape(C, J, 3)
        axes /= np.linalg.norm(axes, axis=2, keepdims=True)
        cosines = np.abs(np.einsum("cji,cki->cjk", axes, axes))
        ok &= np.degrees(np.arccos(np.clip(cosines.min(axis=(1, 2)), 0, 1))) >= SPREAD_DEG
    return ok


def _valid(chosen: list[np.ndarray], kinds: list[str], i: int, candidates: np.ndarray,
           candidate_kinds: np.ndarray) -> np.ndarray:
    """Which candidates may take station ``i`` of ``chosen``: not a pose the plan has already, and the
    motions left spread (:func:`_spread_ok`), ``(C,)`` bool."""
    others = np.array(chosen[:i] + chosen[i + 1:])
    valid = ~np.any(np.all(np.isclose(candidates[:, None], others[None]), axis=(2, 3)), axis=1)
    designs = np.repeat(np.array(chosen)[None], len(candidates), axis=0)
    designs[:, i] = candidates
    for kind in np.unique(candidate_kinds):
        same = candidate_kinds == kind
        valid[same] &= _spread_ok(designs[same], kinds[:i] + [str(kind)] + kinds[i + 1:])
    return valid


def _exchange(score, pools: CandidatePools, slots: list[str], chosen: list[np.ndarray], kinds: list[str],
              rng: np.random.Generator, *, sweeps: int, pool_limit: int | None = None) -> None:
    """Improve ``chosen`` (station 0 the reference, fixed) in place: exchange sweeps over the pools, then a
    local search with shrinking steps; a replacement must keep the motions spread (:func:`_spread_ok`)."""
    def try_replace(i: int, candidates: np.ndarray, candidate_kinds: np.ndarray) -> bool:
        valid = _valid(chosen, kinds, i, candidates, candidate_kinds)
        if not valid.any():
            return False
        candidates, candidate_kinds = candidates[valid], candidate_kinds[valid]
        current, *scores = score(chosen, i, np.concatenate([chosen[i][None], candidates]))  # one call, one rest
        best = int(np.argmin(scores))
        current_valid = _spread_ok(np.array(chosen)[None], kinds)[0]
        if current_valid and not scores[best] < current * (1 - 1e-9):
            return False
        chosen[i], kinds[i] = candidates[best], str(candidate_kinds[best])
        return True

    for _ in range(sweeps):
        changed = False
        for i, slot in enumerate(slots, start=1):
            candidates, candidate_kinds = pools.poses[slot], pools.kinds_of(slot)
            if pool_limit is not None and len(candidates) > pool_limit:
                pick = rng.choice(len(candidates), pool_limit, replace=False)
                candidates, candidate_kinds = candidates[pick], candidate_kinds[pick]
            changed |= try_replace(i, candidates, candidate_kinds)
        if not changed:
            break
    for round_ in range(LOCAL_ROUNDS):
        scale = 0.3 * 0.5 ** round_
        for i in range(1, len(chosen)):
            near = pools.neighbours(chosen[i], kinds[i], rng, scale)
            if len(near):
                try_replace(i, near, np.full(len(near), kinds[i]))


def plan_design(guesses: Guesses, bounds: Bounds, spec: ModelSpec, target: Target, *, stations: int = 12,
                protocol: str = "free", rng: np.random.Generator | None = None) -> Design:
    """Choose the stations of a plan.

    Parameters
    ----------
    guesses : Guesses
    bounds : Bounds
    spec : ModelSpec
        Free parameters and the noise (pixels; robot noise in millimetres and radians).
    target : Target
        The quantities the criterion weighs.
    stations : int
        Stations of a free design, the reference included (at least :data:`MIN_STATIONS`); the sun2017
        protocol always has six.
    protocol : str
        ``free`` (for method ``refined``) or ``sun2017``: three translations and two rotations chosen first on
        the bound, then on the linearised covariance of the paper's method.
    rng : numpy.random.Generator, optional
        Draws the candidates (default: a fixed seed, so that a plan is reproducible).

    Raises
    ------
    DegenerateError
        When the bounds leave too few stations that keep the points in view.
    """
    if protocol not in PROTOCOLS:
        raise InputError(f"--protocol {protocol!r}: use one of {', '.join(PROTOCOLS)}")
    if protocol == "sun2017":
        slots = ["translation"] * TRANSLATIONS + ["general"] * SUN2017_ROTATIONS
    elif stations < MIN_STATIONS:
        raise InputError(f"--stations {stations}: a plan needs at least {MIN_STATIONS} stations (the reference, "
                         f"{TRANSLATIONS} translations and two rotations)")
    else:
        slots = ["translation"] * TRANSLATIONS + ["any"] * (stations - 1 - TRANSLATIONS)
    problems = reference_problems(guesses)
    if problems:
        raise InputError(f"at the reference pose {problems[0]}; check --points-camera, --intrinsics-guess and "
                         "--image-size")
    rng = np.random.default_rng(2017) if rng is None else rng
    min_turn = MIN_PROTOCOL_TURN * bounds.max_rotation_deg if protocol == "sun2017" else 0.0
    pools = CandidatePools(guesses, bounds, rng, min_turn)
    pools.check(slots)
    reference = guesses.T_scene_mount_reference

    bound_score = _BoundScore(guesses, spec, target)
    chosen, kinds = [reference], ["reference"]
    for slot in slots:  # greedy start: each slot the best valid addition to the stations before it
        candidates, candidate_kinds = pools.poses[slot], pools.kinds_of(slot)
        valid = _valid(chosen + [reference], kinds + ["general"], len(chosen), candidates, candidate_kinds)
        scores = np.where(valid, bound_score(chosen + [reference], len(chosen), candidates), np.inf)
        best = int(np.argmin(scores))
        chosen.append(candidates[best])
        kinds.append(str(candidate_kinds[best]))
    _exchange(bound_score, pools, slots, chosen, kinds, rng, sweeps=SWEEPS)
    if protocol == "sun2017":
        _exchange(_Sun2017Score(guesses, spec, target, kinds), pools, slots, chosen, kinds, rng, sweeps=3,
                  pool_limit=800)
    poses = np.array(chosen)
    _check_not_degenerate(poses, guesses)
    covariance = bound_score.covariance(poses)
    return Design(T_scene_mount=poses, kinds=tuple(kinds), spec=spec,
                  std=reported_std(covariance, spec),
                  criterion=float(np.einsum("ii,i->", covariance, bound_score.weights)))


def _check_not_degenerate(poses: np.ndarray, guesses: Guesses) -> None:
    """Refuse a plan that the linear methods would refuse: the criterion avoids it, but a plan is checked
    before the robot moves."""
    session = Session.from_arrays(scene_mount_poses(poses, guesses.setup), guesses.project(poses), length_unit="mm",
                                  image_size=guesses.image_size, setup=guesses.setup)
    check_linear_plan(MotionPlan.of(session, Tolerances()))


def meets(std: dict, target: Target) -> bool:
    """Whether every target quantity is reached."""
    return all(value <= target.std[key] for key, value in target.reached(std).items())


def smallest_design(guesses: Guesses, bounds: Bounds, spec: ModelSpec, target: Target, *, max_stations: int,
                    rng_seed: int = 2017) -> tuple[Design, bool]:
    """The free design with the fewest stations whose bound meets ``target``; when even ``max_stations``
    do not, that design and False."""
    def design(stations: int) -> Design:
        return plan_design(guesses, bounds, spec, target, stations=stations, rng=np.random.default_rng(rng_seed))

    largest = design(max_stations)
    if not meets(largest.std, target):
        return largest, False
    low, high, found = MIN_STATIONS, max_stations, {max_stations: largest}
    while low < high:  # the bound shrinks with every station added
        middle = (low + high) // 2
        found[middle] = design(middle)
        if meets(found[middle].std, target):
            high = middle
        else:
            low = middle + 1
    return found.get(low) or design(low), True
