"""Simulated eye-to-hand worlds: a camera fixed in the cell, marks on the gripper moving with the flange.

A :class:`FixedCameraWorld` is the truth (intrinsics, ``T_base_camera``, the marks in the flange frame, the
flange poses). Its image points come from a forward model of its own,

    p_camera = inv(T_base_camera) @ T_base_flange @ p_flange,    (u, v) = K p_camera / z,

written in the eye-to-hand form, not through the mount and scene frames the solvers use, so that a mistake in
that mapping cannot cancel out.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from selfcal.errors import InputError
from selfcal.geometry import invert_transform, make_transform
from selfcal.session import Session, Setup
from selfcal.sim.world import noisy_observations, pixels_of, points_in_view, random_unit
from selfcal.units import mm_to_length


@dataclass(frozen=True)
class FixedCameraWorld:
    """The truth of a simulated eye-to-hand session (millimetres).

    Attributes
    ----------
    K : numpy.ndarray, shape (3, 3)
    T_base_camera : numpy.ndarray, shape (4, 4)
        The fixed camera's pose in the robot base frame.
    points_flange : numpy.ndarray, shape (N, 3)
        The marks on the gripper, in the flange frame.
    T_base_flange : numpy.ndarray, shape (S, 4, 4)
        True flange poses.
    names, kinds : tuple of str
        Station names (the first is the reference) and the motion each was generated as (``reference``,
        ``translation``, ``rotation`` about the flange origin, ``base-rotation`` about the base origin,
        ``general``).
    image_size : tuple of int
    distortion : dict of str to float
        OpenCV's ``k1, k2, p1, p2``.
    """

    K: np.ndarray
    T_base_camera: np.ndarray
    points_flange: np.ndarray
    T_base_flange: np.ndarray
    names: tuple[str, ...]
    kinds: tuple[str, ...]
    image_size: tuple[int, int] = (1000, 1000)
    distortion: dict = field(default_factory=dict)

    setup = Setup.EYE_TO_HAND

    @property
    def T_mount_camera(self) -> np.ndarray:
        """The camera in the frame it is fixed in (:class:`~selfcal.session.Setup`): ``T_base_camera``."""
        return self.T_base_camera

    @property
    def points_scene(self) -> np.ndarray:
        """The points in the frame they are fixed in: ``points_flange``."""
        return self.points_flange

    @property
    def T_scene_camera(self) -> np.ndarray:
        """The camera at every station in the marks' frame, ``(S, 4, 4)``: ``T_flange_camera = inv(T_base_flange)
        @ T_base_camera``."""
        return invert_transform(self.T_base_flange) @ self.T_base_camera

    def points_camera(self) -> np.ndarray:
        """The marks in the camera frame at every station, ``(S, N, 3)``."""
        T_camera_flange = np.linalg.inv(self.T_base_camera) @ self.T_base_flange
        homogeneous = np.concatenate([self.points_flange, np.ones((len(self.points_flange), 1))], axis=1)
        return np.einsum("sij,nj->sni", T_camera_flange, homogeneous)[..., :3]

    def project(self) -> np.ndarray:
        """Noise-free image points, ``(S, N, 2)`` pixels."""
        return pixels_of(self.K, self.distortion, self.points_camera())

    def to_session(self, *, rng: np.random.Generator | None = None, image_noise_px: float = 0.0,
                   motion_noise_mm: float = 0.0, rotation_noise_deg: float = 0.0, length_unit: str = "mm") -> Session:
        """Observe the world as an eye-to-hand session, with the noise of
        :func:`~selfcal.sim.world.noisy_observations` (on the image points and on the recorded flange poses:
        position in the base frame, rotation in the flange frame)."""
        points, poses = noisy_observations(self, 1, rng, image_noise_px=image_noise_px,
                                           motion_noise_mm=motion_noise_mm, rotation_noise_deg=rotation_noise_deg)
        return self.session_of(points[0], poses[0], length_unit=length_unit)

    def session_of(self, points_px: np.ndarray, T_base_flange_mm: np.ndarray, *, length_unit: str = "mm",
                   images: list[str] | None = None) -> Session:
        """An eye-to-hand session of this world's stations with the given observations ``(S, N, 2)`` and recorded
        poses ``(S, 4, 4)`` in millimetres (written in ``length_unit``)."""
        poses = np.array(T_base_flange_mm, dtype=float)
        poses[:, :3, 3] *= mm_to_length(1.0, length_unit)
        return Session.from_arrays(poses, points_px, length_unit=length_unit, image_size=self.image_size,
                                   names=list(self.names), images=images, setup=Setup.EYE_TO_HAND)


def random_fixed_camera_world(rng: np.random.Generator, *, n_points: int = 3, n_translations: int = 3,
                              n_rotations: int = 0, n_base_rotations: int = 0, n_general: int = 4,
                              depth_spread: float = 0.3, skew: bool = True, image_size: tuple[int, int] = (1000, 1000),
                              distortion: dict | None = None, translation_mm: tuple[float, float] = (50.0, 150.0),
                              turn_deg: tuple[float, float] = (10.0, 30.0), max_tries: int = 100) -> FixedCameraWorld:
    """A random eye-to-hand world: a camera 1-2.5 m from the base looking at the gripper, marks on the gripper.

    Parameters
    ----------
    rng : numpy.random.Generator
    n_points : int
        Marks on the gripper (at least 2).
    n_translations, n_rotations, n_base_rotations, n_general : int
        Pure translations of the flange; rotations of the flange about its own origin (a general motion of
        the mirrored session); rotations about the robot base's origin (the mirrored session's pure
        rotations, which ``sun2017`` needs); rotations about the marks' centre with a shift.
    depth_spread : float
        Relative spread of the marks' depths in the reference view (0: the paper's equal depths).
    skew : bool
    image_size : tuple of int
    distortion : dict, optional
    translation_mm, turn_deg : tuple of float
        Ranges of the translations' lengths and of the general motions' angles.
    max_tries : int
        Worlds that put a mark behind the camera, or out of the image, are drawn again.
    """
    width, height = image_size
    for _ in range(max_tries):
        fu = rng.uniform(800.0, 2000.0)
        K = np.array([[fu, rng.uniform(-2.0, 2.0) if skew else 0.0, width / 2 + rng.uniform(-60, 60)],
                      [0.0, fu * rng.uniform(0.9, 1.1), height / 2 + rng.uniform(-60, 60)], [0.0, 0.0, 1.0]])
        target = np.array([rng.uniform(400, 900), rng.uniform(-400, 400), rng.uniform(100, 700)])
        away = random_unit(rng)
        away[2] = abs(away[2]) + 0.5  # the camera looks down at the gripper, from above the floor
        camera = target + away / np.linalg.norm(away) * rng.uniform(800.0, 1600.0)
        forward = (target - camera) / np.linalg.norm(target - camera)
        right = np.cross(forward, random_unit(rng))
        right /= np.linalg.norm(right)
        T_base_camera = make_transform(np.column_stack([right, np.cross(forward, right), forward]), camera)
        depth = float(np.linalg.norm(target - camera))
        depths = depth * (1.0 + np.concatenate([[0.0], rng.uniform(-depth_spread, depth_spread, n_points - 1)]))
        depths = np.clip(depths, depth - 150.0, depth + 150.0)  # marks within a gripper's reach of each other
        pixels = np.column_stack([rng.uniform(0.3 * width, 0.7 * width, n_points),
                                  rng.uniform(0.3 * height, 0.7 * height, n_points)])
        marks_base = points_in_view(K, T_base_camera, pixels, depths)
        centre = marks_base.mean(axis=0)
        T_base_flange_0 = make_transform(Rotation.random(random_state=rng).as_matrix(),
                                         centre + random_unit(rng) * rng.uniform(50.0, 150.0))
        points_flange = (marks_base - T_base_flange_0[:3, 3]) @ T_base_flange_0[:3, :3]

        poses, kinds = [T_base_flange_0], ["reference"]
        for _ in range(n_translations):
            step = random_unit(rng) * rng.uniform(*translation_mm)
            poses.append(make_transform(T_base_flange_0[:3, :3], T_base_flange_0[:3, 3] + step))
            kinds.append("translation")

        def turn(low: float, high: float) -> np.ndarray:
            return Rotation.from_rotvec(random_unit(rng) * np.radians(rng.uniform(low, high))).as_matrix()

        for _ in range(n_rotations):
            poses.append(make_transform(T_base_flange_0[:3, :3] @ turn(5.0, 15.0), T_base_flange_0[:3, 3]))
            kinds.append("rotation")
        for _ in range(n_base_rotations):  # about an axis through the base origin
            poses.append(make_transform(turn(2.0, 6.0), np.zeros(3)) @ T_base_flange_0)
            kinds.append("base-rotation")
        for _ in range(n_general):
            R = turn(*turn_deg)
            about = make_transform(R, centre - R @ centre)
            poses.append(make_transform(np.eye(3), random_unit(rng) * rng.uniform(0.0, 100.0)) @ about
                         @ T_base_flange_0)
            kinds.append("general")
        world = FixedCameraWorld(K=K, T_base_camera=T_base_camera, points_flange=points_flange,
                                 T_base_flange=np.array(poses), names=tuple(f"s{i}" for i in range(len(poses))),
                                 kinds=tuple(kinds), image_size=image_size, distortion=dict(distortion or {}))
        uv = world.project()
        inside = (uv[..., 0] > 0) & (uv[..., 0] < width) & (uv[..., 1] > 0) & (uv[..., 1] < height)
        if np.all(world.points_camera()[..., 2] > 0.3 * depth) and inside.all():
            return world
    raise InputError(f"could not draw an eye-to-hand world with every mark in view in {max_tries} tries")


def gripper_world(*, seed: int = 3) -> FixedCameraWorld:
    """The eye-to-hand scene of ``selfcal simulate --setup eye-to-hand``: eight marks on a gripper within
    +-150 mm of each other in depth, seen from above by a camera about 1.2 m away; eight pure translations of 200-400 mm,
    three rotations of the flange about its origin and nine turns of 20-40 deg about the marks' centre with a
    shift (drawn once from ``seed``)."""
    world = random_fixed_camera_world(np.random.default_rng(seed), n_points=8, n_translations=8, n_rotations=3,
                                      n_general=9, depth_spread=0.1, skew=False, translation_mm=(200.0, 400.0),
                                      turn_deg=(20.0, 40.0), max_tries=1000)
    names = ("ref", *[f"t{i}" for i in range(1, 9)], *[f"r{i}" for i in range(1, 4)], *[f"g{i}" for i in range(1, 10)])
    return FixedCameraWorld(K=world.K, T_base_camera=world.T_base_camera, points_flange=world.points_flange,
                            T_base_flange=world.T_base_flange, names=names, kinds=world.kinds,
                            image_size=world.image_size)
