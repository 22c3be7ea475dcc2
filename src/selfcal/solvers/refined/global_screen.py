"""The global search's screening pre-fit, batched over its candidates.

:mod:`selfcal.solvers.refined.global_start` screens up to a hundred starts with a few Levenberg-Marquardt
iterations each on a small model: poses taken as exact, no distortion, no skew, unit pixel noise. One at a time
through :class:`~selfcal.solvers.engine.model.ReprojectionModel`, each iteration costs about a millisecond of
Python overhead on a few dozen observations; here every candidate iterates at once on arrays ``(B, ...)``, the
same algorithm as :func:`~selfcal.solvers.engine.lm.levenberg_marquardt` (column-scaled normal equations with
each point's 3 x 3 block eliminated, Marquardt's damping and its update, the same stopping rules) on the same
model: the mount rotation ``R = R0 exp(omega)``, the points in the scene frame.

For an observation of point ``X`` at a station whose mount sees the scene as ``T_mount_scene = (A, b)``, the
camera-frame point is ``c = R^T (A X + b - t)`` and the pixel ``(fu c_x / c_z + u0, fv c_y / c_z + v0)``; with
``G = d(u, v) / dc``: ``d/d omega = G [c]_x J_l(-omega)`` (the left Jacobian of SO(3)), ``d/dt = -G R^T``,
``d/dX = G R^T A``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from selfcal.geometry import exp_so3, left_jacobian, skew_matrix
from selfcal.solvers.engine.model import Observations
from selfcal.solvers.engine.normal_equations import safe_scale

#: Damping beyond which a candidate's step is given up (as in the one-at-a-time solver).
MAX_DAMPING = 1e12


@dataclass
class _State:
    """Candidates' parameters: intrinsics ``(B, 4)`` (fu, fv, u0, v0), the rotation vector ``omega (B, 3)`` of
    ``R_mount_camera = R0 exp(omega)`` with ``R0 (B, 3, 3)`` the start's, ``t (B, 3)``, points ``(B, N, 3)``."""

    intrinsics: np.ndarray
    omega: np.ndarray
    t: np.ndarray
    X: np.ndarray
    R0: np.ndarray

    def __getitem__(self, index: np.ndarray) -> _State:
        return _State(self.intrinsics[index], self.omega[index], self.t[index], self.X[index], self.R0[index])

    def __setitem__(self, index: np.ndarray, other: _State) -> None:
        self.intrinsics[index], self.omega[index], self.t[index], self.X[index] = (
            other.intrinsics, other.omega, other.t, other.X)

    def moved(self, step_c: np.ndarray, step_p: np.ndarray) -> _State:
        """The state after the unscaled steps ``(B, 10)`` and ``(B, N, 3)``."""
        return _State(self.intrinsics + step_c[:, :4], self.omega + step_c[:, 4:7], self.t + step_c[:, 7:],
                      self.X + step_p, self.R0)

    def flat(self) -> np.ndarray:
        """The parameters side by side, ``(B, 10 + 3 N)``."""
        return np.concatenate([self.intrinsics, self.omega, self.t, self.X.reshape(len(self.t), -1)], axis=1)


class _Observations:
    """The observations ``(M,)`` and, per observation, its station's ``T_mount_scene`` rotation and translation."""

    def __init__(self, T_mount_scene: np.ndarray, station: np.ndarray, point: np.ndarray, uv: np.ndarray,
                 n_points: int):
        self.A, self.b = T_mount_scene[station, :3, :3], T_mount_scene[station, :3, 3]
        self.point, self.uv = point, uv
        self.by_point = np.zeros((len(point), n_points))
        self.by_point[np.arange(len(point)), point] = 1.0

    def residuals(self, state: _State):
        """Pixel residuals ``(B, M, 2)`` and what the Jacobian needs: the camera-frame points ``(B, M, 3)`` and
        the normalised coordinates ``(B, M, 2)``."""
        p_mount = np.einsum("mij,bmj->bmi", self.A, state.X[:, self.point]) + self.b
        R_camera_mount = exp_so3(-state.omega) @ np.swapaxes(state.R0, 1, 2)
        c = np.einsum("bij,bmj->bmi", R_camera_mount, p_mount - state.t[:, None])
        xy = c[..., :2] / c[..., 2:]
        f, centre = state.intrinsics[:, None, :2], state.intrinsics[:, None, 2:]
        return f * xy + centre - self.uv, c, xy

    def normal(self, state: _State, r: np.ndarray, c: np.ndarray, xy: np.ndarray):
        """The normal equations by blocks: ``U (B, 10, 10)``, ``W (B, N, 10, 3)``, ``V (B, N, 3, 3)``, gradients
        ``(B, 10)`` and ``(B, N, 3)``."""
        B, M = r.shape[:2]
        fu, fv = state.intrinsics[:, None, 0], state.intrinsics[:, None, 1]
        z = c[..., 2]
        G = np.zeros((B, M, 2, 3))
        G[..., 0, 0], G[..., 0, 2] = fu / z, -fu * xy[..., 0] / z
        G[..., 1, 1], G[..., 1, 2] = fv / z, -fv * xy[..., 1] / z
        J = np.zeros((B, M, 2, 10))
        J[..., 0, 0], J[..., 1, 1], J[..., 0, 2], J[..., 1, 3] = xy[..., 0], xy[..., 1], 1.0, 1.0
        J[..., 4:7] = G @ (skew_matrix(c) @ left_jacobian(-state.omega)[:, None])
        GR = G @ (exp_so3(-state.omega) @ np.swapaxes(state.R0, 1, 2))[:, None]  # d(u, v) / d(p_mount)
        J[..., 7:] = -GR
        J_point = GR @ self.A
        J_flat = J.reshape(B, 2 * M, 10)
        U = np.swapaxes(J_flat, 1, 2) @ J_flat
        g_c = (np.swapaxes(J_flat, 1, 2) @ r.reshape(B, 2 * M, 1))[..., 0]
        J_point_T = np.swapaxes(J_point, 2, 3)
        per_observation = np.concatenate([(np.swapaxes(J, 2, 3) @ J_point).reshape(B, M, 30),
                                          (J_point_T @ J_point).reshape(B, M, 9),
                                          (J_point_T @ r[..., None]).reshape(B, M, 3)], axis=2)
        by_point = self.by_point.T @ per_observation  # (B, N, 42): each point's sums
        N = by_point.shape[1]
        return (U, by_point[..., :30].reshape(B, N, 10, 3), by_point[..., 30:39].reshape(B, N, 3, 3), g_c,
                by_point[..., 39:])


def _scaled(U, W, V, g_c, g_p):
    """The column-scaled system (each unknown's diagonal entry 1) and its scales ``(B, 10)``, ``(B, N, 3)``."""
    s_c = safe_scale(np.einsum("bii->bi", U))
    s_p = safe_scale(np.einsum("bnii->bni", V))
    return (U / (s_c[:, :, None] * s_c[:, None, :]), W / (s_c[:, None, :, None] * s_p[:, :, None, :]),
            V / (s_p[..., :, None] * s_p[..., None, :]), g_c / s_c, g_p / s_p, s_c, s_p)


def _damped_steps(U, W, V, g_c, g_p, damping):
    """The scaled steps ``(B, 10)``, ``(B, N, 3)`` of the damped, column-scaled system (:func:`_scaled`) with the
    points eliminated, and the decrease of the cost the linear model predicts ``(B,)``; NaN steps for a candidate
    whose damped system is singular."""
    U_d = U + damping[:, None, None] * (np.einsum("bii->bi", U) + 1e-12)[:, :, None] * np.eye(U.shape[-1])
    V_d = V + damping[:, None, None, None] * (np.einsum("bnii->bni", V) + 1e-12)[..., None] * np.eye(3)
    with np.errstate(all="ignore"):
        V_inv = _inverse(V_d)
        WV = W @ V_inv  # (B, N, 10, 3)
        S = U_d - np.einsum("bnij,bnkj->bik", WV, W)
        rhs = -g_c + np.einsum("bnij,bnj->bi", WV, g_p)
        step_c = _solve(S, rhs)
        step_p = -np.einsum("bnij,bnj->bni", V_inv, g_p + np.einsum("bnij,bi->bnj", W, step_c))
    quadratic = (np.einsum("bi,bij,bj->b", step_c, U, step_c) + 2 * np.einsum("bi,bnij,bnj->b", step_c, W, step_p)
                 + np.einsum("bni,bnij,bnj->b", step_p, V, step_p))
    predicted = -(np.einsum("bi,bi->b", g_c, step_c) + np.einsum("bni,bni->b", g_p, step_p)) - 0.5 * quadratic
    return step_c, step_p, predicted


def _inverse(A: np.ndarray) -> np.ndarray:
    """Inverses of a stack of matrices; NaN for a singular one (numpy refuses the whole stack for one)."""
    try:
        return np.linalg.inv(A)
    except np.linalg.LinAlgError:
        out = np.full_like(A, np.nan)
        flat, result = A.reshape(-1, *A.shape[-2:]), out.reshape(-1, *A.shape[-2:])
        for i, a in enumerate(flat):
            try:
                result[i] = np.linalg.inv(a)
            except np.linalg.LinAlgError:
                pass
        return out


def _solve(S: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """``S^-1 rhs`` for stacks ``(B, n, n)`` and ``(B, n)``; NaN for a singular one."""
    try:
        return np.linalg.solve(S, rhs[..., None])[..., 0]
    except np.linalg.LinAlgError:
        return np.einsum("bij,bj->bi", _inverse(S), rhs)


def screen_prefits(T_mount_scene: np.ndarray, observations: Observations, K: np.ndarray, T_mount_camera: np.ndarray,
                   X: np.ndarray, iterations: int, ftol: float = 1e-10, xtol: float = 1e-12, gtol: float = 1e-12):
    """Levenberg-Marquardt of every candidate for at most ``iterations`` accepted steps.

    Parameters
    ----------
    T_mount_scene : numpy.ndarray, shape (S, 4, 4)
        Each station's mount in the frame the points are fixed in, inverted.
    observations : Observations
        The observed pixels, by station and point.
    K : numpy.ndarray, shape (B, 3, 3)
        The candidates' intrinsics (the skew is taken as 0).
    T_mount_camera : numpy.ndarray, shape (B, 4, 4)
    X : numpy.ndarray, shape (B, N, 3)
        The points in the scene frame (triangulated from each candidate).

    Returns
    -------
    rms : numpy.ndarray, shape (B,)
        The RMS pixel residual where each stopped (NaN for a start whose residuals are not finite).
    K, T_mount_camera : numpy.ndarray, shapes (B, 3, 3) and (B, 4, 4)
        Where each stopped.
    """
    K, T_mount_camera = np.asarray(K, dtype=float), np.asarray(T_mount_camera, dtype=float)
    R0 = T_mount_camera[:, :3, :3]
    obs = _Observations(np.asarray(T_mount_scene, dtype=float), observations.station, observations.point,
                        observations.uv, X.shape[1])
    state = _State(K[:, [0, 1, 0, 1], [0, 1, 2, 2]], np.zeros((len(R0), 3)), T_mount_camera[:, :3, 3].copy(),
                   np.array(X, dtype=float), R0)
    with np.errstate(all="ignore"):
        r, c, xy = obs.residuals(state)
    cost = 0.5 * np.sum(r ** 2, axis=(1, 2))
    active = np.isfinite(cost)
    damping = np.full(len(R0), 1e-3)
    for _ in range(iterations):  # each candidate's accepted steps; the candidates still iterating: ``live``
        live = np.flatnonzero(active)
        with np.errstate(all="ignore"):
            U, W, V, g_c, g_p, s_c, s_p = _scaled(*obs.normal(state[live], r[live], c[live], xy[live]))
        gradient = np.maximum(np.max(np.abs(g_c), axis=1), np.max(np.abs(g_p), axis=(1, 2)))
        flat = gradient < gtol * np.maximum(1.0, np.sqrt(2 * cost[live]))
        active[live[flat]] = False
        pending = ~flat
        while pending.any():  # the candidates whose step has not been accepted yet: ``k`` of ``live``
            k = np.flatnonzero(pending)
            b = live[k]
            step_c, step_p, predicted = _damped_steps(U[k], W[k], V[k], g_c[k], g_p[k], damping[b])
            solvable = np.all(np.isfinite(step_c), axis=1) & np.all(np.isfinite(step_p), axis=(1, 2))
            damping[b[~solvable]] *= 10
            with np.errstate(all="ignore"):
                before = state[b]
                trial = before.moved(step_c / s_c[k], step_p / s_p[k])
                r_new, c_new, xy_new = obs.residuals(trial)
                cost_new = 0.5 * np.sum(r_new ** 2, axis=(1, 2))
                accepted = solvable & np.isfinite(cost_new) & (cost_new <= cost[b])
                ratio = np.where(predicted > 0, (cost[b] - cost_new) / np.where(predicted > 0, predicted, 1.0), 0.0)
                size = np.sqrt(np.sum(step_c ** 2, axis=1) + np.sum(step_p ** 2, axis=(1, 2)))
                x_size = np.linalg.norm(before.flat() * np.concatenate([s_c[k], s_p[k].reshape(len(b), -1)], axis=1),
                                        axis=1)
            converged = accepted & ((size < xtol * (x_size + xtol)) | (cost[b] - cost_new <= ftol * cost[b]))
            taken = b[accepted]
            state[taken] = trial[accepted]
            r[taken], c[taken], xy[taken], cost[taken] = r_new[accepted], c_new[accepted], xy_new[accepted], \
                cost_new[accepted]
            update = np.where(ratio > 0, np.maximum(1 / 3, 1 - (2 * ratio - 1) ** 3), 1.0)
            damping[taken] = np.maximum(damping[taken] * update[accepted], 1e-15)
            damping[b[solvable & ~accepted]] *= 4
            # given up only after a step that failed, as in lm.py (an accepted step may leave the damping high)
            stopped = converged | (~accepted & (damping[b] > MAX_DAMPING))
            active[b[stopped]] = False
            pending[k[accepted | stopped]] = False
        if not active.any():
            break
    rms = np.sqrt(cost / len(observations.station))
    fu, fv, u0, v0 = state.intrinsics.T
    K_end = np.zeros_like(K)
    K_end[:, 0, 0], K_end[:, 1, 1], K_end[:, 0, 2], K_end[:, 1, 2], K_end[:, 2, 2] = fu, fv, u0, v0, 1.0
    T_end = np.tile(np.eye(4), (len(R0), 1, 1))
    T_end[:, :3, :3], T_end[:, :3, 3] = R0 @ exp_so3(state.omega), state.t
    return np.where(np.isfinite(rms), rms, np.nan), K_end, T_end
