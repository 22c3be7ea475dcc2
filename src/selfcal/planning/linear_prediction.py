"""What the paper's linear method will reach with a plan: its covariance, linearised.

``sun2017`` is not efficient (it solves its equations one after the other and with the equal-depth
assumption), so the Cramér-Rao bound flatters it. Its covariance to first order is ``sigma^2 J J^T`` with
``J`` the derivative of its estimate with respect to the image points, taken here by finite differences
through the batched solver on noise-free points (one batch for many plans at once).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from selfcal.planning.guesses import Guesses
from selfcal.solvers.linear.paper_equations import planned_inputs, solve_sun2017_batch

#: Step of the finite differences, pixels.
STEP_PX = 1e-3
#: Parameter order of the covariances: the model's with a free skew.
NAMES = ("fu", "fv", "skew", "u0", "v0", "rotation_x", "rotation_y", "rotation_z", "translation_x",
         "translation_y", "translation_z")


def _estimates(guesses: Guesses, kinds: list[str], points: np.ndarray, poses: np.ndarray) -> np.ndarray:
    with np.errstate(all="ignore"):
        K, T = solve_sun2017_batch(*planned_inputs(kinds, points, poses))
    R0 = guesses.T_mount_camera[:3, :3]
    rotation = Rotation.from_matrix(np.einsum("ji,bjk->bik", R0, T[:, :3, :3])).as_rotvec()
    return np.concatenate([K[:, [0, 1, 0, 0, 1], [0, 1, 1, 2, 2]], rotation, T[:, :3, 3]], axis=1)


def sun2017_covariances(guesses: Guesses, T_scene_mount: np.ndarray, kinds: list[str],
                        pixel_noise_px: float) -> np.ndarray:
    """The linearised covariance of ``sun2017`` for each plan, ``(B, 11, 11)`` in :data:`NAMES` order
    (rotation in radians about the camera axes, translation in millimetres).

    Parameters
    ----------
    guesses : Guesses
    T_scene_mount : numpy.ndarray, shape (B, S, 4, 4)
        Plans (the mount's poses in the scene frame) of one structure: the same ``kinds`` (``reference``, ``translation``, ``rotation`` for a
        pure rotation, ``general``) station by station.
    kinds : list of str
    pixel_noise_px : float
    """
    B, S = T_scene_mount.shape[:2]
    uv = guesses.project(T_scene_mount)  # (B, S, N, 2)
    P = uv[0].size
    points = np.repeat(uv[:, None], P + 1, axis=1).reshape(B, P + 1, P)
    points[:, 1:] += STEP_PX * np.eye(P)
    poses = np.repeat(T_scene_mount[:, None], P + 1, axis=1).reshape(B * (P + 1), S, 4, 4)
    values = _estimates(guesses, kinds, points.reshape(B * (P + 1), *uv.shape[1:]), poses).reshape(B, P + 1, -1)
    J = (values[:, 1:] - values[:, :1]) / STEP_PX  # (B, P, 11)
    covariance = pixel_noise_px ** 2 * np.swapaxes(J, 1, 2) @ J
    covariance[~np.all(np.isfinite(covariance), axis=(1, 2))] = np.inf
    return covariance
