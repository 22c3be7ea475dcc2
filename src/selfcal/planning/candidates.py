"""Candidate stations for a plan: flange poses within the motion bounds that keep every point in view.

A candidate is a pose of the camera's mount in the scene frame, ``T_scene_mount`` (the flange pose eye-in-hand;
eye-to-hand its inverse, :func:`~selfcal.session.scene_mount_poses`). Pure translations keep the reference
orientation. Rotating candidates turn the camera about a pivot on the line from the camera to the scene's centre
(the camera itself, the scene, or between), then shift the flange back inside the translation bound: a rotation
plus a translation, as the paper's rotations are not (theirs carry the points out of the image). The motion
bounds hold for the robot's flange poses. Every candidate is checked against every scenario of
:meth:`~selfcal.planning.guesses.Guesses.scenarios`, so that a plan made with wrong guesses still sees its points.
Lengths are millimetres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from selfcal.errors import InputError
from selfcal.geometry import make_transform, rotation_angle_deg
from selfcal.planning.guesses import Guesses
from selfcal.session import MAX_REACH_M, scene_mount_poses

#: Points nearer the camera than this share of their guessed reference depth count as not in front of it.
MIN_DEPTH_SHARE = 0.3
#: Rotating candidates turn by at least this share of the largest rotation.
MIN_TURN_SHARE = 0.25
#: Translations move by at least this share of the largest translation.
MIN_SHIFT_SHARE = 0.4


@dataclass(frozen=True)
class Bounds:
    """Where the robot may go, relative to the reference pose.

    Attributes
    ----------
    max_translation_mm : float
        Largest displacement of the flange origin from the reference.
    max_rotation_deg : float
        Largest change of the flange orientation from the reference.
    workspace_mm : numpy.ndarray or None, shape (3, 2)
        ``[[xmin, xmax], [ymin, ymax], [zmin, zmax]]`` of the flange origin in the base frame.
    margin_px : float
        Every point stays this far inside the image at every station (under every scenario).
    """

    max_translation_mm: float = 50.0
    max_rotation_deg: float = 30.0
    workspace_mm: np.ndarray | None = None
    margin_px: float = 20.0

    def __post_init__(self):
        if not 0 < self.max_translation_mm <= MAX_REACH_M * 1000.0:
            raise InputError(f"--max-translation must be positive and at most {MAX_REACH_M:g} m, got "
                             f"{self.max_translation_mm:g} mm")
        if not 0 < self.max_rotation_deg <= 90:
            raise InputError(f"--max-rotation must be above 0 and at most 90 deg, got {self.max_rotation_deg}")
        if not 0 <= self.margin_px < np.inf:
            raise InputError(f"--margin must be at least 0 px, got {self.margin_px}")
        if self.workspace_mm is not None:
            box = np.asarray(self.workspace_mm, dtype=float)
            if (box.shape != (3, 2) or not np.all(np.abs(box) <= MAX_REACH_M * 1000.0)
                    or np.any(box[:, 0] >= box[:, 1])):
                raise InputError("--workspace: give XMIN,XMAX,YMIN,YMAX,ZMIN,ZMAX with each minimum below its maximum")
            object.__setattr__(self, "workspace_mm", box)


def turn_deg(T_base_flange: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """The flange orientation change of poses ``(C, 4, 4)`` from the reference, degrees ``(C,)``."""
    return np.asarray(rotation_angle_deg(np.swapaxes(T_base_flange[:, :3, :3], 1, 2) @ reference[:3, :3]))


def within_bounds(T_scene_mount: np.ndarray, guesses: Guesses, bounds: Bounds) -> np.ndarray:
    """Which mount poses ``(C, 4, 4)`` put the flange within the motion bounds and the workspace, ``(C,)``
    bool."""
    T_base_flange, reference = scene_mount_poses(T_scene_mount, guesses.setup), guesses.T_base_flange_reference
    shift = np.linalg.norm(T_base_flange[:, :3, 3] - reference[:3, 3], axis=1)
    turn = turn_deg(T_base_flange, reference)
    ok = (shift <= bounds.max_translation_mm * (1 + 1e-9)) & (turn <= bounds.max_rotation_deg * (1 + 1e-9))
    if bounds.workspace_mm is not None:
        t = T_base_flange[:, :3, 3]
        ok &= np.all((t >= bounds.workspace_mm[:, 0]) & (t <= bounds.workspace_mm[:, 1]), axis=1)
    return ok


def in_view(T_scene_mount: np.ndarray, scenarios: list[Guesses], margin_px: float) -> np.ndarray:
    """Which mount poses ``(C, 4, 4)`` see every point inside the image with the margin, well in front of the
    camera, in every scenario, ``(C,)`` bool."""
    ok = np.ones(len(T_scene_mount), dtype=bool)
    for guesses in scenarios:
        width, height = guesses.image_size
        uv, depth = guesses.observe(T_scene_mount)
        with np.errstate(invalid="ignore"):
            inside = ((uv[..., 0] >= margin_px - 0.5) & (uv[..., 0] <= width - 0.5 - margin_px)
                      & (uv[..., 1] >= margin_px - 0.5) & (uv[..., 1] <= height - 0.5 - margin_px))
        ok &= np.all(inside & (depth > MIN_DEPTH_SHARE * guesses.points_camera[:, 2]), axis=1)
    return ok


def _unit_vectors(rng: np.random.Generator, n: int) -> np.ndarray:
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def clip_shift(T_scene_mount: np.ndarray, guesses: Guesses, limit_mm: float) -> np.ndarray:
    """The mount poses with the flange's displacement from the reference shortened to at most ``limit_mm``."""
    T_base_flange, reference = scene_mount_poses(T_scene_mount, guesses.setup), guesses.T_base_flange_reference
    shift = T_base_flange[:, :3, 3] - reference[:3, 3]
    length = np.linalg.norm(shift, axis=1, keepdims=True)
    out = T_base_flange.copy()
    out[:, :3, 3] = reference[:3, 3] + shift * np.minimum(1.0, limit_mm / np.maximum(length, 1e-12))
    return scene_mount_poses(out, guesses.setup)


def translation_candidates(guesses: Guesses, bounds: Bounds, rng: np.random.Generator, n: int) -> np.ndarray:
    """``n`` pure translations from the reference (orientation kept), ``(n, 4, 4)``."""
    reference = guesses.T_scene_mount_reference
    shifts = _unit_vectors(rng, n) * bounds.max_translation_mm * rng.uniform(MIN_SHIFT_SHARE, 1.0, (n, 1))
    return make_transform(np.broadcast_to(reference[:3, :3], (n, 3, 3)), reference[:3, 3] + shifts)


def rotating_candidates(guesses: Guesses, bounds: Bounds, rng: np.random.Generator, n: int) -> np.ndarray:
    """``n`` rotations about pivots between the camera and the scene, plus a shift, ``(n, 4, 4)``."""
    reference = guesses.T_scene_mount_reference
    camera = guesses.T_scene_camera_reference[:3, 3]
    centre = guesses.points_scene.mean(axis=0)
    angles = np.radians(bounds.max_rotation_deg * rng.uniform(MIN_TURN_SHARE, 1.0, n))
    turns = Rotation.from_rotvec(_unit_vectors(rng, n) * angles[:, None]).as_matrix()
    pivots = camera + rng.uniform(0.0, 1.1, (n, 1)) * (centre - camera)
    about = make_transform(turns, pivots - np.einsum("nij,nj->ni", turns, pivots))
    poses = about @ reference
    poses[:, :3, 3] += _unit_vectors(rng, n) * rng.uniform(0, 0.5, (n, 1)) * bounds.max_translation_mm
    return clip_shift(poses, guesses, bounds.max_translation_mm)


def perturb(T_scene_mount: np.ndarray, rng: np.random.Generator, step_deg: float, step_mm: float, *,
            rotate: bool) -> np.ndarray:
    """Random neighbours of mount poses ``(C, 4, 4)``: turned by up to ``step_deg`` (when ``rotate``) and shifted
    by up to ``step_mm``."""
    C = len(T_scene_mount)
    out = np.array(T_scene_mount, dtype=float)
    if rotate:
        turns = Rotation.from_rotvec(_unit_vectors(rng, C) * np.radians(step_deg) * rng.uniform(0, 1, (C, 1)))
        out[:, :3, :3] = turns.as_matrix() @ out[:, :3, :3]
    out[:, :3, 3] += _unit_vectors(rng, C) * step_mm * rng.uniform(0, 1, (C, 1))
    return out


def feasible(T_scene_mount: np.ndarray, guesses: Guesses, scenarios: list[Guesses], bounds: Bounds) -> np.ndarray:
    """Which mount poses ``(C, 4, 4)`` a plan may use, ``(C,)`` bool."""
    ok = within_bounds(T_scene_mount, guesses, bounds)
    ok[ok] = in_view(T_scene_mount[ok], scenarios, bounds.margin_px)
    return ok


def reference_problems(guesses: Guesses) -> list[str]:
    """Why the reference pose itself does not see the guessed points (empty when it does)."""
    uv = guesses.project(guesses.T_scene_mount_reference[None])[0]
    width, height = guesses.image_size
    problems = []
    for k, (u, v) in enumerate(uv):
        if not (np.isfinite(u) and -0.5 <= u <= width - 0.5 and -0.5 <= v <= height - 0.5):
            problems.append(f"point {k} projects to ({u:.0f}, {v:.0f}), outside the {width} x {height} image")
    return problems
