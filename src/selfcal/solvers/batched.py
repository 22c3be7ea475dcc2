"""Batched (vectorised) linear solvers: many noisy copies of one session structure at once.

Same equations as :mod:`selfcal.solvers.sun2017` and :mod:`selfcal.solvers.linear` (they must agree to
rounding, ``tests/test_batched.py``), written over a leading batch axis so that thousands of Monte-Carlo
trials take seconds. Every trial has the same stations in the same roles and every point seen everywhere;
poses and points may differ between trials.
"""

from __future__ import annotations

import numpy as np

from selfcal.solvers.linear import apply_normalisation, pixel_normalisation


def _lstsq(A: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """Least squares of stacked systems ``A (B, m, n)``, ``rhs (B, m)`` after column scaling (batched QR)."""
    scale = np.linalg.norm(A, axis=1)
    scale[scale == 0] = 1.0
    Q, R = np.linalg.qr(A / scale[:, None, :])
    x = np.linalg.solve(R, np.einsum("bmn,bm->bn", Q, rhs)[..., None])[..., 0]
    return x / scale


def _decompose(M_prime: np.ndarray):
    """Eq. (16)-(17) over a batch: ``M' (B, 3, 3)`` to ``z01 (B,)``, ``K (B, 3, 3)``, ``Rm (B, 3, 3)``."""
    z01 = 1.0 / np.linalg.norm(M_prime[:, 2], axis=1)
    M = M_prime * z01[:, None, None]
    m1, m2, r3 = M[:, 0], M[:, 1], M[:, 2]
    cross = np.cross(m2, r3)
    fv = np.linalg.norm(cross, axis=1)
    r1 = cross / fv[:, None]
    r2 = np.cross(r3, r1)
    K = np.zeros_like(M)
    K[:, 0, 0] = np.einsum("bi,bi->b", m1, r1)
    K[:, 0, 1] = np.einsum("bi,bi->b", m1, r2)
    K[:, 0, 2] = np.einsum("bi,bi->b", m1, r3)
    K[:, 1, 1] = fv
    K[:, 1, 2] = np.einsum("bi,bi->b", m2, r3)
    K[:, 2, 2] = 1.0
    return z01, K, np.stack([r1, r2, r3], axis=1)


def _translation_rows(b: np.ndarray, points_ref: np.ndarray, points: np.ndarray):
    """Eq. (12) rows for every (translation, point): ``A (B, T, N, 2, 9)`` and the pixel differences."""
    B, T, N, _ = points.shape
    zero = np.zeros((B, T, N, 3))
    bb = np.broadcast_to(b[:, :, None, :], (B, T, N, 3))
    u, v = points[..., 0:1], points[..., 1:2]
    row_u = np.concatenate([bb, zero, -u * bb], axis=-1)
    row_v = np.concatenate([zero, bb, -v * bb], axis=-1)
    difference = points - points_ref[:, None]
    return np.stack([row_u, row_v], axis=3), difference


def _mount_translation(K, R_cf, motions_R, motions_b, points_ref, points, depths_ref):
    """Eq. (22)-(23) over a batch with the depths eliminated (see
    :func:`selfcal.solvers.paper_equations.mount_translation_system`): ``pm (B, 3)``."""
    B, J, N, _ = points.shape
    K_inv = np.linalg.inv(K)
    A_j = R_cf[:, None] @ motions_R @ np.swapaxes(R_cf, 1, 2)[:, None]  # (B, J, 3, 3)
    C = K[:, None] @ (A_j - np.eye(3))  # (B, J, 3, 3)
    m0 = np.concatenate([points_ref, np.ones((B, N, 1))], axis=-1)  # (B, N, 3)
    m = np.concatenate([points, np.ones((B, J, N, 1))], axis=-1)  # (B, J, N, 3)
    KAK = K[:, None] @ A_j @ K_inv[:, None]  # (B, J, 3, 3)
    rhs = depths_ref[:, None, :, None] * np.einsum("bjik,bnk->bjni", KAK, m0) + \
        np.einsum("bik,bjk->bji", K @ R_cf, motions_b)[:, :, None, :]
    P = np.eye(3) - m[..., :, None] * m[..., None, :] / np.sum(m * m, axis=-1)[..., None, None]  # (B, J, N, 3, 3)
    A = (P @ C[:, :, None]).reshape(B, 3 * J * N, 3)
    r = np.einsum("bjnik,bjnk->bjni", P, rhs).reshape(B, 3 * J * N)
    return _lstsq(A, r)


def _finish(K, R_cf, pm):
    T_camera_flange = np.zeros((len(K), 4, 4))
    T_camera_flange[:, :3, :3] = R_cf
    T_camera_flange[:, :3, 3] = pm
    T_camera_flange[:, 3, 3] = 1.0
    return K, np.linalg.inv(T_camera_flange)


def solve_sun2017_batch(b, points_ref, points_t, motions_R, motions_b, points_r):
    """The paper's method over a batch.

    Parameters
    ----------
    b : numpy.ndarray, shape (B, T, 3)
        Pure translations.
    points_ref : numpy.ndarray, shape (B, N, 2)
    points_t : numpy.ndarray, shape (B, T, N, 2)
        Points after each translation.
    motions_R, motions_b : numpy.ndarray, shapes (B, J, 3, 3) and (B, J, 3)
        Rotating motions (``b = 0`` for pure rotations).
    points_r : numpy.ndarray, shape (B, J, N, 2)

    Returns
    -------
    K : numpy.ndarray, shape (B, 3, 3)
    T_flange_camera : numpy.ndarray, shape (B, 4, 4)
    """
    rows, difference = _translation_rows(b, points_ref, points_t)
    B = len(b)
    x = _lstsq(rows.reshape(B, -1, 9), difference.reshape(B, -1))
    z01, K, R_cf = _decompose(x.reshape(B, 3, 3))
    depths = np.repeat(z01[:, None], points_ref.shape[1], axis=1)
    return _finish(K, R_cf, _mount_translation(K, R_cf, motions_R, motions_b, points_ref, points_r, depths))


def solve_linear_batch(b, points_ref, points_t, motions_R, motions_b, points_r, image_size):
    """Method ``linear`` over a batch (arguments as :func:`solve_sun2017_batch`; point 0 is the anchor)."""
    N_norm = pixel_normalisation(image_size)
    points_ref = apply_normalisation(N_norm, points_ref)
    points_t = apply_normalisation(N_norm, points_t)
    points_r = apply_normalisation(N_norm, points_r)
    rows, difference = _translation_rows(b, points_ref, points_t)  # (B, T, N, 2, 9), (B, T, N, 2)
    B, T, N = points_t.shape[:3]
    A = np.zeros((B, T, N, 2, 9 + N - 1))
    A[..., :9] = rows
    rhs = np.zeros((B, T, N, 2))
    rhs[:, :, 0] = difference[:, :, 0]
    for k in range(1, N):
        A[:, :, k, :, 9 + k - 1] = -difference[:, :, k]
    x = _lstsq(A.reshape(B, -1, 9 + N - 1), rhs.reshape(B, -1))
    z0, K_n, R_cf = _decompose(x[:, :9].reshape(B, 3, 3))
    depths = np.concatenate([z0[:, None], x[:, 9:] * z0[:, None]], axis=1)
    pm = _mount_translation(K_n, R_cf, motions_R, motions_b, points_ref, points_r, depths)
    K = np.linalg.solve(N_norm, K_n)
    return _finish(K / K[:, 2:3, 2:3], R_cf, pm)


def batch_inputs(sessions, motions):
    """Stack the inputs of the batched solvers from sessions of one structure.

    Parameters
    ----------
    sessions : list of Session
    motions : list of list of Motion
        :func:`selfcal.motions.classify_motions` of each session.
    """
    translations = [[m for m in ms if m.kind == "translation"] for ms in motions]
    rotating = [[m for m in ms if m.kind in ("rotation", "general")] for ms in motions]
    points = np.stack([s.points_px for s in sessions])
    ref = np.stack([p[s.reference_index] for s, p in zip(sessions, points)])
    b = np.stack([[m.b for m in ts] for ts in translations])
    points_t = np.stack([points[i, [m.index for m in ts]] for i, ts in enumerate(translations)])
    motions_R = np.stack([[m.R for m in rs] for rs in rotating])
    motions_b = np.stack([[np.zeros(3) if m.kind == "rotation" else m.b for m in rs] for rs in rotating])
    points_r = np.stack([points[i, [m.index for m in rs]] for i, rs in enumerate(rotating)])
    return b, ref, points_t, motions_R, motions_b, points_r


def noisy_batch(world, trials: int, rng: np.random.Generator, *, image_noise_px: float = 0.0,
                motion_noise_mm: float = 0.0, rotation_noise_deg: float = 0.0):
    """Noisy observations of ``world`` for ``trials`` trials, as :meth:`World.to_session` makes them.

    Returns the points ``(B, S, N, 2)`` and the recorded poses ``(B, S, 4, 4)``.
    """
    from scipy.spatial.transform import Rotation

    S, N = len(world.names), len(world.points_base)
    points = np.broadcast_to(world.project(), (trials, S, N, 2)).copy()
    if image_noise_px:
        points += rng.normal(0.0, image_noise_px, points.shape)
    poses = np.broadcast_to(world.T_base_flange, (trials, S, 4, 4)).copy()
    if motion_noise_mm:
        poses[..., :3, 3] += rng.normal(0.0, motion_noise_mm, (trials, S, 3))
    if rotation_noise_deg:
        turn = Rotation.from_rotvec(rng.normal(0.0, rotation_noise_deg, (trials * S, 3)), degrees=True).as_matrix()
        poses[..., :3, :3] = poses[..., :3, :3] @ turn.reshape(trials, S, 3, 3)
    return points, poses


def inputs_from_arrays(kinds, points: np.ndarray, poses: np.ndarray):
    """Batched solver inputs from points ``(B, S, N, 2)`` and poses ``(B, S, 4, 4)``; ``kinds`` names each
    station's motion (``reference`` first, as the world generated it)."""
    kinds = list(kinds)
    ref = kinds.index("reference")
    T_rel = np.linalg.inv(poses) @ poses[:, ref:ref + 1]  # T_flangej_flange0, (B, S, 4, 4)
    t = [i for i, k in enumerate(kinds) if k == "translation"]
    r = [i for i, k in enumerate(kinds) if k in ("rotation", "general")]
    translations, rotating = T_rel[:, t], T_rel[:, r]
    motions_b = rotating[..., :3, 3].copy()
    motions_b[:, [j for j, i in enumerate(r) if kinds[i] == "rotation"]] = 0.0
    return (translations[..., :3, 3], points[:, ref], points[:, t], rotating[..., :3, :3], motions_b, points[:, r])
