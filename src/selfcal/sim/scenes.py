"""Named simulated scenes: the paper's, and a richer one that a real plan would use."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from selfcal.geometry import make_transform
from selfcal.sim.paper import K_PAPER, REFERENCE_T_BASE_FLANGE, paper_world
from selfcal.errors import InputError
from selfcal.session import Session, Setup
from selfcal.sim.fixed_camera import FixedCameraWorld
from selfcal.sim.world import World, general_motion, points_in_view
from selfcal.units import length_to_mm

SCENES = ("paper", "rich")
#: The stickers the renderer can draw at each point (:mod:`selfcal.sim.render`).
FEATURES = ("circles", "rings", "crosses")


def rich_world(*, seed: int = 2017) -> World:
    """The paper's camera and mount, with a plan that keeps every point in view.

    Eight points spread over the reference image at depths within +-20 % of 500 mm; six translations of
    30-60 mm in well-spread directions; four general motions that turn the camera by 10-20 deg about a
    point near the scene centre (so the points stay in the image) and shift it by up to 20 mm.
    The layout is drawn once from ``seed``; the default is the scene used in docs/accuracy.md.
    """
    rng = np.random.default_rng(seed)
    base = paper_world()
    T_flange_camera = base.T_flange_camera
    T_base_flange_ref = REFERENCE_T_BASE_FLANGE
    T_base_camera = T_base_flange_ref @ T_flange_camera
    width, height = base.image_size

    pixels = np.column_stack([rng.uniform(0.15, 0.85, 8) * width, rng.uniform(0.15, 0.85, 8) * height])
    depths = 500.0 * rng.uniform(0.8, 1.2, 8)
    points_base = points_in_view(K_PAPER, T_base_camera, pixels, depths)
    centre = points_base.mean(axis=0)

    poses, kinds = [T_base_flange_ref], ["reference"]
    directions = rng.normal(size=(6, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    for direction in directions:
        poses.append(make_transform(T_base_flange_ref[:3, :3],
                                    T_base_flange_ref[:3, 3] + direction * rng.uniform(30.0, 60.0)))
        kinds.append("translation")
    axes = rng.normal(size=(4, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    for axis in axes:
        turn = Rotation.from_rotvec(axis * np.radians(rng.uniform(10.0, 20.0))).as_matrix()
        poses.append(general_motion(T_base_camera, T_flange_camera, turn, centre, rng.uniform(-20.0, 20.0, 3)))
        kinds.append("general")
    names = ("ref", *[f"t{i}" for i in range(1, 7)], *[f"g{i}" for i in range(1, 5)])
    return World(K=K_PAPER.copy(), T_flange_camera=T_flange_camera, points_base=points_base,
                 T_base_flange=np.array(poses), names=names, kinds=tuple(kinds), image_size=base.image_size,
                 notes={"scene": "rich", "seed": seed})


def scene_world(name: str, *, depth_offset_mm: float = 0.0) -> World:
    """A named scene (``paper`` or ``rich``); ``depth_offset_mm`` applies to the paper's P1."""
    if name == "paper":
        return paper_world(depth_offset_mm=depth_offset_mm)
    if name == "rich":
        return rich_world()
    raise InputError(f"unknown scene {name!r}; the scenes are {', '.join(SCENES)}")


def world_of_session(session: Session, K: np.ndarray, T_mount_camera: np.ndarray, points_scene: np.ndarray, *,
                     distortion: dict | None = None, kinds: dict | None = None) -> World | FixedCameraWorld:
    """A world of a session's recorded stations (a fixed camera's for an eye-to-hand session) with the given truth:
    ``T_mount_camera`` and ``points_scene`` (``(N, 3)``) in millimetres, each station's motion kind by name
    (default ``general``). ``selfcal simulate --plan`` makes the world a plan file was made for from its
    guesses."""
    poses = session.T_base_flange.copy()
    poses[:, :3, 3] = length_to_mm(poses[:, :3, 3], session.length_unit)
    kinds = tuple(str((kinds or {}).get(name, "general")) for name in session.names)
    distortion = dict(distortion or {})
    if session.setup == Setup.EYE_TO_HAND:
        return FixedCameraWorld(K=K, T_base_camera=T_mount_camera, points_flange=points_scene, T_base_flange=poses,
                                names=tuple(session.names), kinds=kinds, image_size=session.image_size,
                                distortion=distortion)
    return World(K=K, T_flange_camera=T_mount_camera, points_base=points_scene, T_base_flange=poses,
                 names=tuple(session.names), kinds=kinds, image_size=session.image_size, distortion=distortion,
                 notes={"scene": "plan", "plan": session.label()})
