"""What the planner knows before the robot moves: guesses of the camera, its mount and the scene.

The scene points are guessed in the camera frame at the reference flange pose (what a user reads off the
reference image and a tape measure); with the mount guess they become points of the scene frame, where they are
fixed (the base frame eye-in-hand, the flange frame eye-to-hand: :class:`~selfcal.session.Setup`). The planner
places the mount in the scene frame (``T_scene_mount``, :func:`~selfcal.session.scene_mount_poses`); the robot's
poses and its bounds are the recorded flange poses. Lengths are millimetres.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.spatial.transform import Rotation

from selfcal.camera import Distortion, project
from selfcal.errors import InputError
from selfcal.geometry import invert_transform, make_transform
from selfcal.session import Setup, scene_mount_poses

#: How wrong the guesses may be for a plan still to keep every point in view (issue 13): the focal length by
#: this factor, the mount's rotation by this angle, the points' depths by this factor.
FOCAL_ERROR = 0.10
MOUNT_ERROR_DEG = 5.0
DEPTH_ERROR = 0.20


@dataclass(frozen=True)
class Guesses:
    """The planner's picture of the cell.

    Attributes
    ----------
    K : numpy.ndarray, shape (3, 3)
        Guessed intrinsics (skew 0).
    image_size : tuple of int
        ``(width, height)`` pixels.
    T_mount_camera : numpy.ndarray, shape (4, 4)
        Guessed mount, millimetres: ``T_flange_camera``, or ``T_base_camera`` eye-to-hand.
    points_camera : numpy.ndarray, shape (N, 3)
        Guessed points in the camera frame at the reference pose, millimetres (z > 0).
    T_base_flange_reference : numpy.ndarray, shape (4, 4)
        The robot's reference flange pose, millimetres.
    distortion : Distortion
        Guessed lens distortion (default none).
    setup : Setup
        Where the camera is mounted.
    """

    K: np.ndarray
    image_size: tuple[int, int]
    T_mount_camera: np.ndarray
    points_camera: np.ndarray
    T_base_flange_reference: np.ndarray
    distortion: Distortion = Distortion()
    setup: Setup = Setup.EYE_IN_HAND

    def __post_init__(self):
        points = np.asarray(self.points_camera, dtype=float)
        if points.ndim != 2 or points.shape[1] != 3 or len(points) < 2:
            raise InputError(f"--points-camera: give at least two points as X,Y,Z;X,Y,Z, got {points.shape[0]}")
        if not np.all(np.isfinite(points)) or np.any(points[:, 2] <= 0):
            raise InputError("--points-camera: every point needs a finite position in front of the camera (Z > 0)")
        object.__setattr__(self, "points_camera", points)
        object.__setattr__(self, "setup", Setup(self.setup))

    @property
    def T_scene_mount_reference(self) -> np.ndarray:
        """The mount in the scene frame at the reference pose."""
        return scene_mount_poses(self.T_base_flange_reference, self.setup)

    @property
    def T_scene_camera_reference(self) -> np.ndarray:
        return self.T_scene_mount_reference @ self.T_mount_camera

    @property
    def points_scene(self) -> np.ndarray:
        """The guessed points in the scene frame ``(N, 3)``."""
        T = self.T_scene_camera_reference
        return self.points_camera @ T[:3, :3].T + T[:3, 3]

    def observe(self, T_scene_mount: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixels ``(..., N, 2)`` (NaN behind the camera) and depths ``(..., N)`` of the points seen with the
        mount at ``T_scene_mount (..., 4, 4)``."""
        T_camera_scene = invert_transform(np.asarray(T_scene_mount) @ self.T_mount_camera)
        points = self.points_scene
        depths = np.einsum("...j,nj->...n", T_camera_scene[..., 2, :3], points) + T_camera_scene[..., 2, 3][..., None]
        return project(self.K, self.distortion, T_camera_scene, points), depths

    def project(self, T_scene_mount: np.ndarray) -> np.ndarray:
        """Pixels ``(..., N, 2)`` of the points seen with the mount at ``T_scene_mount (..., 4, 4)``; NaN behind
        the camera."""
        return self.observe(T_scene_mount)[0]

    def perturbed(self, focal_factor: float = 1.0, mount_rotvec_deg=(0.0, 0.0, 0.0),
                  depth_factor: float = 1.0) -> Guesses:
        """The guesses with the focal lengths scaled, the mount turned (about the camera axes) and the points
        moved along their rays."""
        K = self.K.copy()
        K[0, 0] *= focal_factor
        K[1, 1] *= focal_factor
        turn = Rotation.from_rotvec(mount_rotvec_deg, degrees=True).as_matrix()
        T = self.T_mount_camera @ make_transform(turn, np.zeros(3))
        return replace(self, K=K, T_mount_camera=T, points_camera=self.points_camera * depth_factor)

    def scenarios(self) -> list[Guesses]:
        """These guesses and the ways they may be wrong that a plan must survive: every combination of the
        focal length and the depths at their error bounds with the mount turned by :data:`MOUNT_ERROR_DEG`
        about 14 directions (the camera axes and the diagonals)."""
        axes = np.concatenate([np.eye(3), -np.eye(3), np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T
                               / np.sqrt(3)])
        out = [self]
        for focal in (1 - FOCAL_ERROR, 1 + FOCAL_ERROR):
            for depth in (1 - DEPTH_ERROR, 1 + DEPTH_ERROR):
                out += [self.perturbed(focal, MOUNT_ERROR_DEG * axis, depth) for axis in axes]
        return out
