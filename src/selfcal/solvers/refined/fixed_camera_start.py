"""Start candidates for a fixed camera (eye-to-hand) without pure translations: an affine resection.

The global start's candidates put the camera at the flange origin of the mirrored session, which for a fixed
camera is the robot base's origin, metres from where it is. But the marks on the gripper are at known places
up to their offsets: ``p_base = t_j + Q_j o_k`` at station ``j`` (``T_base_flange_j = [Q_j, t_j]``), with
``o_k`` mark ``k``'s position in the flange frame. A fixed camera far from the gripper against the gripper's
size is nearly affine, ``x_jk = A p_base + b``, and with the lifted unknowns ``N_k = A ⊗ o_k`` the model

    x_jk = A t_j + b + N_k vec(Q_j)

is linear: each image coordinate is one least-squares problem in ``A``'s row, ``b`` and every mark's
``N_k`` row. The nearest scaled orthonormal rows to ``A`` give the camera's rotation and ``f / depth``; each
field of view of the global start then gives the depth, and the camera is placed so that the marks' centre
projects where it is seen. These candidates are screened with the global start's own.
"""

from __future__ import annotations

import numpy as np

from selfcal.geometry import make_transform

#: Fewest stations at which a mark is seen for it to enter the lifted resection (its ``N_k`` row has 9 unknowns).
MIN_STATIONS_PER_MARK = 10
#: Rounds of the alternating refinement of the affine camera and the marks' offsets.
ALTERNATING_ROUNDS = 60


def affine_resection(T_base_flange: np.ndarray, points_px: np.ndarray):
    """The affine camera of marks on the flange: ``(R_camera_base (3, 3), scale f/depth, centre (3,), pixel (2,))``,
    the marks' mean position in the base frame and its mean pixel; None when the data determine no affine view.

    The lifted linear problem starts it where every mark is seen at :data:`MIN_STATIONS_PER_MARK` stations or more
    and determines its unknowns; then (and also from every offset zero: the marks at the flange origin, for small
    sessions where the lifted problem is barely determined) the camera ``A, b`` and the offsets ``o_k`` are refined
    in turn, each a linear least-squares problem given the other, and the better fit is kept.

    Parameters
    ----------
    T_base_flange : numpy.ndarray, shape (S, 4, 4)
        The recorded flange poses (not inverted).
    points_px : numpy.ndarray, shape (S, N, 2)
        The marks' pixels, NaN where not seen.
    """
    seen = np.all(np.isfinite(points_px), axis=2)
    counts = seen.sum(axis=0)
    marks = np.flatnonzero(counts >= 2)
    if len(marks) == 0:
        return None
    station, column = np.nonzero(seen[:, marks])
    x = points_px[:, marks][station, column]
    t, Q = T_base_flange[station, :3, 3], T_base_flange[station, :3, :3]
    starts = [np.zeros((len(marks), 3))]
    lifted = _lifted_offsets(t, Q, x, column, counts[marks])
    if lifted is not None:
        starts.append(lifted)
    best = None
    for offsets in starts:
        fitted = _alternate(t, Q, x, column, offsets)
        if fitted is not None and (best is None or fitted[0] < best[0]):
            best = fitted
    if best is None:
        return None
    _, A, offsets = best
    U, sigma, Vt = np.linalg.svd(A, full_matrices=False)
    rows = U @ Vt  # the nearest orthonormal rows
    scale = float(sigma.mean())
    if not np.isfinite(scale) or scale <= 0 or sigma[1] < 0.2 * sigma[0]:
        return None  # not a camera: the data do not determine an affine view
    R = np.vstack([rows, np.cross(rows[0], rows[1])])
    centre = (t + np.einsum("mij,mj->mi", Q, offsets[column])).mean(axis=0)
    return R, scale, centre, x.mean(axis=0)


def _lifted_offsets(t, Q, x, column, counts) -> np.ndarray | None:
    """The marks' offsets ``(K, 3)`` from the lifted linear problem ``x = A t + b + N_k vec(Q)``, ``N_k = A ⊗ o_k``;
    None unless every mark is seen at :data:`MIN_STATIONS_PER_MARK` stations and the problem is determined."""
    if counts.min() < MIN_STATIONS_PER_MARK:
        return None
    K = len(counts)
    design = np.zeros((len(t), 4 + 9 * K))
    design[:, :3], design[:, 3] = t - t.mean(axis=0), 1.0
    for k in range(K):
        design[column == k, 4 + 9 * k:13 + 9 * k] = Q[column == k].reshape(-1, 9)
    solution, _, rank, _ = np.linalg.lstsq(design, x, rcond=None)  # (4 + 9K, 2): the u and v problems side by side
    if rank < design.shape[1]:  # lstsq's rank has matrix_rank's tolerance
        return None
    A = solution[:3].T
    # N_k = A ⊗ o_k, so o_k = sum(A * N_k) / |A|^2
    return np.array([(solution[4 + 9 * k:13 + 9 * k].T.reshape(2, 3, 3) * A[:, :, None]).sum(axis=(0, 1))
                     / (A ** 2).sum() for k in range(K)])


def _alternate(t, Q, x, column, offsets):
    """``(RMS px, A (2, 3), offsets (K, 3))`` of the affine model ``x = A (t + Q o_k) + b`` refined in turn from
    ``offsets``; None when a step is singular."""
    offsets = offsets.copy()
    rows_of = [column == k for k in range(len(offsets))]
    Q_of = [Q[rows] for rows in rows_of]
    for _ in range(ALTERNATING_ROUNDS):
        p = t + np.einsum("mij,mj->mi", Q, offsets[column])
        design = np.column_stack([p, np.ones(len(p))])
        solution, _, rank, _ = np.linalg.lstsq(design, x, rcond=None)
        if rank < 4:
            return None
        A, b = solution[:3].T, solution[3]
        rest = x - t @ A.T - b
        for k, (rows, Q_k) in enumerate(zip(rows_of, Q_of)):
            M = np.einsum("ij,mjk->mik", A, Q_k).reshape(-1, 3)  # A Q_j, two rows per observation
            offsets[k] = np.linalg.lstsq(M, rest[rows].ravel(), rcond=None)[0]
    p = t + np.einsum("mij,mj->mi", Q, offsets[column])
    residual = x - p @ A.T - b
    return float(np.sqrt(np.mean(residual ** 2))), A, offsets


def fixed_camera_candidates(T_base_flange: np.ndarray, points_px: np.ndarray,
                            cameras: list[np.ndarray]) -> list[tuple[np.ndarray, np.ndarray]]:
    """``(K, T_base_camera)`` for every camera matrix in ``cameras`` (the global start's fields of view), from
    :func:`affine_resection`; empty when it finds no affine view."""
    resection = affine_resection(T_base_flange, points_px)
    if resection is None:
        return []
    R, scale, centre, pixel = resection
    out = []
    for K in cameras:
        depth = K[0, 0] / scale
        in_camera = np.array([(pixel[0] - K[0, 2]) * depth / K[0, 0], (pixel[1] - K[1, 2]) * depth / K[1, 1], depth])
        out.append((K, make_transform(R.T, centre - R.T @ in_camera)))
    return out
