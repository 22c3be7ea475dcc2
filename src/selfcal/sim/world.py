"""Simulated eye-in-hand worlds written the way a robot reports them: absolute flange poses.

A :class:`World` is the truth (intrinsics, camera mount, scene points in the base frame, flange poses).
Its image points come from a forward model of its own,

    p_camera = inv(T_base_flange @ T_flange_camera) @ p_base,    (u, v) = K p_camera / z,

that shares no code with the solvers' equations, so that a sign or frame mistake in the solvers' motion
conversion cannot cancel out. Every generator takes an explicit ``numpy.random.Generator``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from selfcal.errors import InputError
from selfcal.geometry import invert_transform, make_transform
from selfcal.session import Session, Setup
from selfcal.units import mm_to_length


@dataclass(frozen=True)
class World:
    """The truth of a simulated session.

    Attributes
    ----------
    K : numpy.ndarray, shape (3, 3)
    T_flange_camera : numpy.ndarray, shape (4, 4)
        Camera pose in the flange frame, millimetres.
    points_base : numpy.ndarray, shape (N, 3)
        Scene points in the base frame, millimetres.
    T_base_flange : numpy.ndarray, shape (S, 4, 4)
        True flange poses, millimetres.
    names : tuple of str
        Station names; the first is the reference.
    kinds : tuple of str
        The motion each station was generated as (``reference``, ``translation``, ``rotation``,
        ``general``).
    image_size : tuple of int
        ``(width, height)``.
    distortion : dict of str to float
        Lens distortion, OpenCV's ``k1, k2, p1, p2`` (absent ones are 0).
    notes : dict
        Free-form facts about how the world was made (for truth files).
    """

    K: np.ndarray
    T_flange_camera: np.ndarray
    points_base: np.ndarray
    T_base_flange: np.ndarray
    names: tuple[str, ...]
    kinds: tuple[str, ...]
    image_size: tuple[int, int] = (1000, 1000)
    distortion: dict = field(default_factory=dict)
    notes: dict = field(default_factory=dict)

    setup = Setup.EYE_IN_HAND

    @property
    def T_mount_camera(self) -> np.ndarray:
        """The camera in the frame it is fixed in (:class:`~selfcal.session.Setup`): ``T_flange_camera``."""
        return self.T_flange_camera

    @property
    def points_scene(self) -> np.ndarray:
        """The points in the frame they are fixed in: ``points_base``."""
        return self.points_base

    @property
    def T_scene_camera(self) -> np.ndarray:
        """The camera at every station in the points' frame, ``(S, 4, 4)``: ``T_base_camera``."""
        return self.T_base_flange @ self.T_flange_camera

    def points_camera(self) -> np.ndarray:
        """Scene points in each station's camera frame, ``(S, N, 3)`` millimetres."""
        T_base_camera = self.T_base_flange @ self.T_flange_camera
        T_camera_base = np.linalg.inv(T_base_camera)
        homogeneous = np.concatenate([self.points_base, np.ones((len(self.points_base), 1))], axis=1)
        return np.einsum("sij,nj->sni", T_camera_base, homogeneous)[..., :3]

    def project(self) -> np.ndarray:
        """Noise-free image points, ``(S, N, 2)`` pixels."""
        return pixels_of(self.K, self.distortion, self.points_camera())

    def to_session(self, *, rng: np.random.Generator | None = None, image_noise_px: float = 0.0,
                   motion_noise_mm: float = 0.0, rotation_noise_deg: float = 0.0,
                   length_unit: str = "mm") -> Session:
        """Observe the world as a session.

        Parameters
        ----------
        rng : numpy.random.Generator, optional
            Needed when any noise is non-zero.
        image_noise_px : float
            Standard deviation of Gaussian noise on each image coordinate.
        motion_noise_mm : float
            Standard deviation of Gaussian noise on each coordinate of every recorded flange position
            (the reference included): the controller's reading, not the true pose, is written.
        rotation_noise_deg : float
            Standard deviation of a random rotation (about a Gaussian rotation vector, per axis) applied
            to every recorded flange orientation.
        length_unit : str
            ``"mm"`` or ``"m"`` for the written poses.
        """
        points, poses = noisy_observations(self, 1, rng, image_noise_px=image_noise_px,
                                           motion_noise_mm=motion_noise_mm, rotation_noise_deg=rotation_noise_deg)
        return self.session_of(points[0], poses[0], length_unit=length_unit)

    def session_of(self, points_px: np.ndarray, T_base_flange_mm: np.ndarray, *, length_unit: str = "mm",
                   images: list[str] | None = None) -> Session:
        """A session of this world's stations with the given observations ``(S, N, 2)`` and recorded poses
        ``(S, 4, 4)`` in millimetres (written in ``length_unit``)."""
        poses = np.array(T_base_flange_mm, dtype=float)
        poses[:, :3, 3] *= mm_to_length(1.0, length_unit)
        return Session.from_arrays(poses, points_px, length_unit=length_unit, image_size=self.image_size,
                                   names=list(self.names), images=images)


def pixels_of(K: np.ndarray, distortion: dict, p_camera: np.ndarray) -> np.ndarray:
    """The simulators' own pinhole and OpenCV distortion (``k1, k2, p1, p2`` by name, absent ones 0): pixels
    ``(..., 2)`` of camera-frame points ``(..., 3)``, written apart from :func:`selfcal.camera.project`."""
    x, y = p_camera[..., 0] / p_camera[..., 2], p_camera[..., 1] / p_camera[..., 2]
    k1, k2, p1, p2 = (distortion.get(name, 0.0) for name in ("k1", "k2", "p1", "p2"))
    r2 = x * x + y * y
    radial = 1 + k1 * r2 + k2 * r2 * r2
    x, y = (x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x),
            y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y)
    return np.stack([K[0, 0] * x + K[0, 1] * y + K[0, 2], K[1, 1] * y + K[1, 2]], axis=-1)


def noisy_observations(world: World, trials: int, rng: np.random.Generator | None, *, image_noise_px: float = 0.0,
                       motion_noise_mm: float = 0.0, rotation_noise_deg: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Noisy observations of ``world`` (a :class:`World` or a fixed-camera world) for ``trials`` trials (see
    :meth:`World.to_session` for the noise).

    Returns
    -------
    points : numpy.ndarray, shape (B, S, N, 2)
    poses : numpy.ndarray, shape (B, S, 4, 4)
        The recorded flange poses, millimetres.
    """
    if (image_noise_px or motion_noise_mm or rotation_noise_deg) and rng is None:
        raise InputError("noise needs an explicit numpy.random.Generator")
    observed = world.project()
    S, N = observed.shape[:2]
    points = np.broadcast_to(observed, (trials, S, N, 2)).copy()
    if image_noise_px:
        points += rng.normal(0.0, image_noise_px, points.shape)
    poses = np.broadcast_to(world.T_base_flange, (trials, S, 4, 4)).copy()
    if motion_noise_mm:
        poses[..., :3, 3] += rng.normal(0.0, motion_noise_mm, (trials, S, 3))
    if rotation_noise_deg:
        turn = Rotation.from_rotvec(rng.normal(0.0, rotation_noise_deg, (trials * S, 3)), degrees=True).as_matrix()
        poses[..., :3, :3] = poses[..., :3, :3] @ turn.reshape(trials, S, 3, 3)
    return points, poses


def points_in_view(K: np.ndarray, T_base_camera: np.ndarray, pixels: np.ndarray, depths: np.ndarray) -> np.ndarray:
    """Base-frame points ``(N, 3)`` seen at ``pixels (N, 2)`` at ``depths (N,)`` by a camera at
    ``T_base_camera`` (no distortion)."""
    rays = np.linalg.solve(K, np.column_stack([pixels, np.ones(len(pixels))]).T).T
    points_camera = rays * np.asarray(depths)[:, None]
    return points_camera @ T_base_camera[:3, :3].T + T_base_camera[:3, 3]


def general_motion(T_base_camera: np.ndarray, T_flange_camera: np.ndarray, turn: np.ndarray, about: np.ndarray,
                   shift: np.ndarray) -> np.ndarray:
    """The flange pose ``T_base_flange`` that turns the camera at ``T_base_camera`` by ``turn (3, 3)`` (base
    frame) about the point ``about (3,)``, then shifts it by ``shift (3,)``: a motion that keeps a scene
    near ``about`` in view."""
    about_point = make_transform(turn, about - turn @ about)
    return make_transform(np.eye(3), shift) @ about_point @ T_base_camera @ invert_transform(T_flange_camera)


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    """A uniformly random rotation matrix (3, 3)."""
    return Rotation.random(random_state=rng).as_matrix()


def random_unit(rng: np.random.Generator, n: int | None = None) -> np.ndarray:
    """Uniformly random unit vectors, ``(3,)`` or ``(n, 3)``."""
    v = rng.normal(size=(3,) if n is None else (n, 3))
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def random_world(rng: np.random.Generator, *, n_points: int = 2, n_translations: int = 3,
                 n_rotations: int = 2, n_general: int = 0, depth_spread: float = 0.0,
                 skew: bool = True, image_size: tuple[int, int] = (1000, 1000),
                 distortion: dict | None = None, max_tries: int = 100) -> World:
    """A random world: intrinsics, mount, base pose, points and motion directions all random.

    Parameters
    ----------
    rng : numpy.random.Generator
    n_points : int
        Scene points (at least 2).
    n_translations, n_rotations, n_general : int
        Pure translations, pure rotations about the flange origin, and general motions (a rotation
        about a point near the scene plus a translation).
    depth_spread : float
        Relative spread of the points' depths in the reference view: 0 puts every point at the same
        depth (the paper's assumption); 0.3 draws each depth within +-30 % of the first point's.
    skew : bool
        Whether the camera has a (small) non-zero skew.
    image_size : tuple of int
    distortion : dict, optional
        Lens distortion of the camera (OpenCV's ``k1, k2, p1, p2``).
    max_tries : int
        Worlds that put a point behind the camera at some station are drawn again.
    """
    width, height = image_size
    for _ in range(max_tries):
        fu = rng.uniform(500.0, 2000.0)
        K = np.array([[fu, rng.uniform(-2.0, 2.0) if skew else 0.0, width / 2 + rng.uniform(-60, 60)],
                      [0.0, fu * rng.uniform(0.8, 1.2), height / 2 + rng.uniform(-60, 60)],
                      [0.0, 0.0, 1.0]])
        T_flange_camera = make_transform(random_rotation(rng), random_unit(rng) * rng.uniform(20.0, 150.0))
        T_base_flange_0 = make_transform(random_rotation(rng), rng.uniform(-1000.0, 1000.0, 3))
        T_base_camera_0 = T_base_flange_0 @ T_flange_camera

        depth = rng.uniform(300.0, 1500.0)
        depths = depth * (1.0 + np.concatenate([[0.0], rng.uniform(-depth_spread, depth_spread,
                                                                      n_points - 1)]))
        pixels = np.column_stack([rng.uniform(0.1 * width, 0.9 * width, n_points),
                                  rng.uniform(0.1 * height, 0.9 * height, n_points)])
        points_base = points_in_view(K, T_base_camera_0, pixels, depths)
        centre = points_base.mean(axis=0)

        poses, kinds = [T_base_flange_0], ["reference"]
        for _ in range(n_translations):
            step = random_unit(rng) * rng.uniform(0.05, 0.15) * depth
            poses.append(make_transform(T_base_flange_0[:3, :3], T_base_flange_0[:3, 3] + step))
            kinds.append("translation")
        for _ in range(n_rotations):
            turn = Rotation.from_rotvec(random_unit(rng) * np.radians(rng.uniform(5.0, 20.0))).as_matrix()
            poses.append(make_transform(T_base_flange_0[:3, :3] @ turn, T_base_flange_0[:3, 3]))
            kinds.append("rotation")
        for _ in range(n_general):
            turn = Rotation.from_rotvec(random_unit(rng) * np.radians(rng.uniform(5.0, 25.0))).as_matrix()
            shift = random_unit(rng) * rng.uniform(0.0, 0.1) * depth
            poses.append(general_motion(T_base_camera_0, T_flange_camera, turn, centre, shift))
            kinds.append("general")

        names = tuple(f"s{i}" for i in range(len(poses)))
        world = World(K=K, T_flange_camera=T_flange_camera, points_base=points_base,
                      T_base_flange=np.array(poses), names=names, kinds=tuple(kinds), image_size=image_size,
                      distortion=dict(distortion or {}))
        if np.all(world.points_camera()[..., 2] > 0.1 * depth):
            return world
    raise InputError(f"could not draw a world with every point in front of the camera in {max_tries} tries")

