"""``selfcal-truth/1``: the truth of a simulated world as JSON, and the simulation's files on disk."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from selfcal.camera import Intrinsics
from selfcal.errors import InputError
from selfcal.geometry import invert_transform
from selfcal.plain import matrix_to_list
from selfcal.io.session_file import write_session
from selfcal.io.structured import read_structured_file, write_structured_file
from selfcal.session import Session, Setup
from selfcal.sim.fixed_camera import FixedCameraWorld
from selfcal.sim.world import World, noisy_observations
from selfcal.units import mm_to_length

TRUTH_FORMAT = "selfcal-truth/1"


def truth_to_dict(world: World | FixedCameraWorld, *, length_unit: str = "mm", extra: dict | None = None) -> dict:
    """The ``selfcal-truth/1`` object of a simulated world, lengths in ``length_unit``: ``T_flange_camera``
    and ``points_base`` for eye-in-hand, ``T_base_camera`` and ``points_flange`` (with ``setup: eye-to-hand``)
    for a fixed camera."""
    scale = mm_to_length(1.0, length_unit)
    fixed = isinstance(world, FixedCameraWorld)
    mount, frame = ("base", "flange") if fixed else ("flange", "base")
    T_mount_camera = (world.T_base_camera if fixed else world.T_flange_camera).copy()
    T_mount_camera[:3, 3] *= scale
    points = world.points_flange if fixed else world.points_base
    return {
        "format": TRUTH_FORMAT,
        **({"setup": str(Setup.EYE_TO_HAND)} if fixed else {}),
        "units": {"length": length_unit, "angle": "deg"},
        "intrinsics": Intrinsics.from_K(world.K).as_dict(),
        "K": matrix_to_list(world.K),
        f"T_{mount}_camera": matrix_to_list(T_mount_camera),
        f"T_camera_{mount}": matrix_to_list(invert_transform(T_mount_camera)),
        f"points_{frame}": matrix_to_list(points * scale),
        "stations": {name: kind for name, kind in zip(world.names, world.kinds)},
        **getattr(world, "notes", {}),
        **(extra or {}),
    }


def load_truth(path) -> dict:
    """Read a ``selfcal-truth/1`` file; matrices come back as arrays."""
    data = read_structured_file(path)
    if not isinstance(data, dict) or data.get("format") != TRUTH_FORMAT:
        raise InputError(f"{path}: not a {TRUTH_FORMAT} file")
    for key in ("K", "T_flange_camera", "T_camera_flange", "points_base", "T_base_camera", "T_camera_base",
                "points_flange"):
        if key in data:
            data[key] = np.asarray(data[key], dtype=float)
    return data


def write_simulation(world: World | FixedCameraWorld, out: Path, truth: Path, *, rng: np.random.Generator, image_noise_px: float = 0.0,
                     motion_noise_mm: float = 0.0, length_unit: str = "mm", pose_convention: str = "xyz_quat_wxyz",
                     angle_unit: str = "deg", seed: int | None = None, images: list[str] | None = None,
                     plan: dict | None = None) -> Session:
    """Observe ``world`` once (:meth:`World.to_session`) and write the session file and its truth file.

    Parameters
    ----------
    world : World or FixedCameraWorld
    out, truth : pathlib.Path
        The session file and the truth file to write.
    rng : numpy.random.Generator
    image_noise_px, motion_noise_mm : float
        Noise of the observation.
    length_unit, pose_convention, angle_unit : str
        How the session file writes the poses.
    seed : int, optional
        Recorded in the truth file.
    images : list of str, optional
        An image file per station, relative to ``out``.
    plan : dict, optional
        The ``plan`` block of the plan file the world came from, kept in the session.
    """
    points, poses = (a[0] for a in noisy_observations(world, 1, rng, image_noise_px=image_noise_px,
                                                         motion_noise_mm=motion_noise_mm))
    session = world.session_of(points, poses, length_unit=length_unit, images=images)
    write_session(session, out, pose_convention=pose_convention, angle_unit=angle_unit, plan=plan)
    write_structured_file(truth_to_dict(world, length_unit=length_unit, extra={
        "session": Path(out).name, "image_noise_px": image_noise_px, "motion_noise_mm": motion_noise_mm,
        "seed": seed}), truth)
    return session
