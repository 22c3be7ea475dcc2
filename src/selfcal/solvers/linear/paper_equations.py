"""The linear equations of Sun et al. (2017), written once, over a leading batch axis.

Notation of the paper: ``M = K Rm`` with rows ``m_1, m_2, m_3``; ``M' = M / z_01``; (Rm, pm) is
``T_camera_flange``; image points are homogeneous ``m = (u, v, 1)``. Motions ``(R_j, b_j)`` are
``T_flangej_flangeref`` (see :mod:`selfcal.motions`).

Every function takes a batch of ``B`` sessions of one structure (the same stations in the same roles). The
methods ``sun2017`` and ``linear`` call them with ``B = 1`` and drop the equations of points not seen (NaN
rows); the Monte-Carlo experiments call them with thousands of noisy trials at once
(:func:`solve_sun2017_batch`, :func:`solve_linear_batch`).
"""

from __future__ import annotations

import numpy as np

from selfcal.errors import DegenerateError
from selfcal.geometry import invert_transform, make_transform

#: Condition number (after column equilibration) above which a linear system is treated as singular.
SINGULAR_CONDITION = 1e10


# -- least squares --------------------------------------------------------------------------------------

def lstsq_batch(A: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """Least squares of stacked systems ``A (B, m, n)``, ``rhs (B, m)`` after column scaling (batched QR).

    Column scaling leaves the least-squares solution unchanged; it only stops columns of very different
    magnitude (pixels times millimetres beside plain millimetres) from spoiling the conditioning.
    """
    scale = np.linalg.norm(A, axis=1)
    scale[scale == 0] = 1.0
    Q, R = np.linalg.qr(A / scale[:, None, :])
    x = np.linalg.solve(R, np.einsum("bmn,bm->bn", Q, rhs)[..., None])[..., 0]
    return x / scale


def solve_system(A: np.ndarray, rhs: np.ndarray, *, what: str) -> np.ndarray:
    """Solve one system ``min |A x - rhs|`` (``A (m, n)``) after column scaling, refusing singular ones.

    One system goes through the SVD (``numpy.linalg.lstsq``), whose singular values give the condition
    number the refusal needs; a batch goes through :func:`lstsq_batch`. Both scale the columns first.

    Raises
    ------
    DegenerateError
        If there are fewer equations than unknowns, an unknown appears in no equation, or the column-scaled
        system's condition number exceeds :data:`SINGULAR_CONDITION`; ``what`` names the system.
    """
    m, n = A.shape
    if m < n:
        raise DegenerateError(f"{what}: {m} equations for {n} unknowns; more stations or points are needed")
    scale = np.linalg.norm(A, axis=0)
    if np.any(scale == 0):
        raise DegenerateError(f"{what}: an unknown appears in no equation")
    x, _, _, singular = np.linalg.lstsq(A / scale, rhs, rcond=None)
    condition = float(singular[0] / singular[-1]) if singular[-1] > 0 else np.inf
    if not np.isfinite(condition) or condition > SINGULAR_CONDITION:
        raise DegenerateError(f"{what}: the equations are singular (condition number {condition:.3g})")
    return x / scale


def seen_rows(A: np.ndarray, rhs: np.ndarray, width: int) -> tuple[np.ndarray, np.ndarray]:
    """The equations of one batch entry whose inputs are all finite, as ``(E, width)`` and ``(E,)``."""
    A, rhs = A.reshape(-1, width), rhs.reshape(-1)
    keep = np.all(np.isfinite(A), axis=1) & np.isfinite(rhs)
    return A[keep], rhs[keep]


# -- eq. (12)-(17): the translations ------------------------------------------------------------------

def translation_system(b: np.ndarray, points_ref: np.ndarray, points: np.ndarray, *,
                       depth_ratios: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (12)-(13): linear equations in ``M'`` (row-major, 9 unknowns) from pure translations.

    For translation ``i`` and point ``k``, eq. (10)-(11) divided by ``z_01`` give

        m'_1 b_i - u_ik m'_3 b_i = rho_k (u_ik - u_0k)
        m'_2 b_i - v_ik m'_3 b_i = rho_k (v_ik - v_0k)

    where ``rho_k = z_0k / z_01`` is 1 under the paper's equal-depth assumption (method ``sun2017``). With
    ``depth_ratios`` (method ``linear``) point 0 is the anchor (``rho_0 = 1``) and every other ``rho_k`` is an
    unknown after ``M'``, so the system stays linear and exact for any depths.

    Parameters
    ----------
    b : numpy.ndarray, shape (B, T, 3)
        The translations ``b_i``.
    points_ref : numpy.ndarray, shape (B, N, 2)
        ``(u_0k, v_0k)`` at the reference station.
    points : numpy.ndarray, shape (B, T, N, 2)
        ``(u_ik, v_ik)`` after each translation; a point not seen (NaN) makes its two rows NaN.
    depth_ratios : bool

    Returns
    -------
    A : numpy.ndarray, shape (B, 2 T N, 9) or (B, 2 T N, 9 + N - 1)
        Rows ordered by translation, then point, then (u, v).
    rhs : numpy.ndarray, shape (B, 2 T N)
    """
    B, T, N, _ = points.shape
    zero = np.zeros((B, T, N, 3))
    bb = np.broadcast_to(b[:, :, None, :], (B, T, N, 3))
    u, v = points[..., 0:1], points[..., 1:2]
    rows = np.stack([np.concatenate([bb, zero, -u * bb], axis=-1),
                     np.concatenate([zero, bb, -v * bb], axis=-1)], axis=3)  # (B, T, N, 2, 9)
    difference = points - points_ref[:, None]  # (B, T, N, 2)
    if not depth_ratios:
        return rows.reshape(B, -1, 9), difference.reshape(B, -1)
    A = np.zeros((B, T, N, 2, 9 + N - 1))
    A[..., :9] = rows
    rhs = np.zeros((B, T, N, 2))
    rhs[:, :, 0] = difference[:, :, 0]
    for k in range(1, N):
        A[:, :, k, :, 9 + k - 1] = -difference[:, :, k]
    return A.reshape(B, -1, 9 + N - 1), rhs.reshape(B, -1)


def decompose_projection_batch(M_prime: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eq. (16)-(17) over a batch: split ``M' (B, 3, 3) = K Rm / z_01`` into ``z_01 (B,)``, ``K (B, 3, 3)``
    and ``Rm (B, 3, 3)`` (a proper rotation by construction). Degenerate entries give NaN or infinities."""
    with np.errstate(divide="ignore", invalid="ignore"):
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


def decompose_projection(M_prime: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """:func:`decompose_projection_batch` for one ``M' (3, 3)``, refusing what it cannot split.

    Raises
    ------
    DegenerateError
        If ``M'`` has no usable third row or gives a negative focal length (inconsistent input).
    """
    norm3 = np.linalg.norm(M_prime[2])
    if not np.isfinite(norm3) or norm3 == 0:
        raise DegenerateError("the translations determine no depth (m'_3 = 0): at least one translation "
                              "must move the camera along its optical axis")
    z01, K, R_camera_flange = (a[0] for a in decompose_projection_batch(M_prime[None]))
    if K[1, 1] == 0:
        raise DegenerateError("the translations determine no vertical focal length (m_2 parallel to m_3)")
    if K[0, 0] <= 0:
        raise DegenerateError(
            f"the translation equations give a negative focal length (fu = {K[0, 0]:.4g}): the image points do "
            "not match the robot motions; check the pose convention, the units and the point order")
    return float(z01), K, R_camera_flange


# -- eq. (22)-(23): the hand-eye translation ------------------------------------------------------------

def mount_translation_system(K: np.ndarray, R_camera_flange: np.ndarray, motions_R: np.ndarray,
                             motions_b: np.ndarray, points_ref: np.ndarray, points: np.ndarray,
                             depths_ref: np.ndarray):
    """Eq. (22)-(23): linear equations in ``pm``, with the depths after each motion eliminated.

    For a motion ``(R_j, b_j)`` (``b_j = 0`` for a pure rotation, eq. 22) and a point ``k`` seen at the
    reference with depth ``z_0k`` and at station ``j``:

        K (A_j - I) pm + z_jk m_jk = z_0k K A_j K^-1 m_0k + K Rm b_j,    A_j = Rm R_j Rm^T

    Each unknown depth ``z_jk`` appears in its own three equations only, so it is eliminated exactly by
    projecting them on the plane orthogonal to ``m_jk`` (``P = I - m m^T / m^T m``): the least-squares
    ``pm`` is the same as with the depths kept as unknowns, and the system has three unknowns.

    Parameters
    ----------
    K, R_camera_flange : numpy.ndarray, shape (B, 3, 3)
    motions_R : numpy.ndarray, shape (B, J, 3, 3)
    motions_b : numpy.ndarray, shape (B, J, 3)
    points_ref : numpy.ndarray, shape (B, N, 2)
    points : numpy.ndarray, shape (B, J, N, 2)
        Points at each motion's station; NaN where not seen (their equations are NaN).
    depths_ref : numpy.ndarray, shape (B, N)
        ``z_0k``: depths at the reference (all ``z_01`` under the equal-depth assumption).

    Returns
    -------
    A : numpy.ndarray, shape (B, J, N, 3, 3)
        The projected equations ``P_jk K (A_j - I)``.
    rhs : numpy.ndarray, shape (B, J, N, 3)
    unprojected : tuple
        ``C (B, J, 3, 3)``, the right sides ``r (B, J, N, 3)`` and ``m_jk (B, J, N, 3)`` before projection,
        for :func:`depths_after_motion`.
    """
    B, J, N, _ = points.shape
    K_inv = np.linalg.inv(K)
    A_j = R_camera_flange[:, None] @ motions_R @ np.swapaxes(R_camera_flange, 1, 2)[:, None]  # (B, J, 3, 3)
    C = K[:, None] @ (A_j - np.eye(3))  # (B, J, 3, 3)
    m0 = np.concatenate([points_ref, np.ones((B, N, 1))], axis=-1)  # (B, N, 3)
    m = np.concatenate([points, np.ones((B, J, N, 1))], axis=-1)  # (B, J, N, 3)
    KAK = K[:, None] @ A_j @ K_inv[:, None]  # (B, J, 3, 3)
    r = depths_ref[:, None, :, None] * np.einsum("bjik,bnk->bjni", KAK, m0) + \
        np.einsum("bik,bjk->bji", K @ R_camera_flange, motions_b)[:, :, None, :]
    P = np.eye(3) - m[..., :, None] * m[..., None, :] / np.sum(m * m, axis=-1)[..., None, None]  # (B, J, N, 3, 3)
    A = P @ C[:, :, None]
    rhs = np.einsum("bjnik,bjnk->bjni", P, r)
    return A, rhs, (C, r, m)


def depths_after_motion(pm: np.ndarray, unprojected) -> np.ndarray:
    """The depths ``z_jk (B, J, N)`` that eq. (22)-(23) give for the hand-eye translation ``pm (B, 3)``."""
    C, r, m = unprojected
    return np.sum(m * (r - np.einsum("bjik,bk->bji", C, pm)[:, :, None]), axis=-1) / np.sum(m * m, axis=-1)


def solve_mount_translation(K: np.ndarray, R_camera_flange: np.ndarray, motions: list[tuple],
                            points_ref: np.ndarray, points: np.ndarray,
                            depths_ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (22)-(23) for one session, in least squares over the (motion, point) pairs seen.

    Parameters
    ----------
    K, R_camera_flange : numpy.ndarray, shape (3, 3)
    motions : list of (R_j (3, 3), b_j (3,))
    points_ref : numpy.ndarray, shape (N, 2)
    points : numpy.ndarray, shape (J, N, 2)
    depths_ref : numpy.ndarray, shape (N,)

    Returns
    -------
    pm : numpy.ndarray, shape (3,)
    depths : numpy.ndarray, shape (J, N)
        ``z_jk``, NaN for pairs not seen.
    """
    motions_R = np.array([R for R, _ in motions])[None]
    motions_b = np.array([b for _, b in motions])[None]
    A, rhs, unprojected = mount_translation_system(K[None], R_camera_flange[None], motions_R, motions_b,
                                                   points_ref[None], points[None], depths_ref[None])
    A, rhs = seen_rows(A, rhs, 3)
    if not len(A):
        raise DegenerateError("no point is seen both at the reference and after a rotation")
    pm = solve_system(A, rhs, what="hand-eye translation (eq. 22-23)")
    return pm, depths_after_motion(pm[None], unprojected)[0]


# -- the methods over a batch ---------------------------------------------------------------------------

def pixel_normalisation(image_size: tuple[int, int]) -> np.ndarray:
    """The 3x3 ``N`` mapping pixels to normalised coordinates: image centre to 0, half the larger side to 1."""
    width, height = image_size
    scale = max(width, height) / 2.0
    return np.array([[1 / scale, 0, -(width - 1) / 2 / scale], [0, 1 / scale, -(height - 1) / 2 / scale],
                     [0, 0, 1]])


def apply_normalisation(N: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Normalise pixel positions ``(..., 2)`` (NaN stays NaN)."""
    return points * np.diag(N)[:2] + N[:2, 2]


def _T_flange_camera(R_camera_flange: np.ndarray, pm: np.ndarray) -> np.ndarray:
    return invert_transform(make_transform(R_camera_flange, pm))


def solve_sun2017_batch(b, points_ref, points_t, motions_R, motions_b, points_r):
    """The paper's method over a batch (every point seen at every station).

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
    B = len(b)
    A, rhs = translation_system(b, points_ref, points_t)
    z01, K, R_camera_flange = decompose_projection_batch(lstsq_batch(A, rhs).reshape(B, 3, 3))
    depths = np.repeat(z01[:, None], points_ref.shape[1], axis=1)
    A, rhs, _ = mount_translation_system(K, R_camera_flange, motions_R, motions_b, points_ref, points_r, depths)
    pm = lstsq_batch(A.reshape(B, -1, 3), rhs.reshape(B, -1))
    return K, _T_flange_camera(R_camera_flange, pm)


def solve_linear_batch(b, points_ref, points_t, motions_R, motions_b, points_r, image_size):
    """Method ``linear`` over a batch (arguments as :func:`solve_sun2017_batch`; point 0 is the anchor)."""
    N_norm = pixel_normalisation(image_size)
    points_ref = apply_normalisation(N_norm, points_ref)
    points_t = apply_normalisation(N_norm, points_t)
    points_r = apply_normalisation(N_norm, points_r)
    B = len(b)
    A, rhs = translation_system(b, points_ref, points_t, depth_ratios=True)
    x = lstsq_batch(A, rhs)
    z0, K_n, R_camera_flange = decompose_projection_batch(x[:, :9].reshape(B, 3, 3))
    depths = np.concatenate([z0[:, None], x[:, 9:] * z0[:, None]], axis=1)
    A, rhs, _ = mount_translation_system(K_n, R_camera_flange, motions_R, motions_b, points_ref, points_r, depths)
    pm = lstsq_batch(A.reshape(B, -1, 3), rhs.reshape(B, -1))
    K = np.linalg.solve(N_norm, K_n)
    return K / K[:, 2:3, 2:3], _T_flange_camera(R_camera_flange, pm)


def batch_inputs(plans, points: np.ndarray):
    """The batched solvers' inputs from motion plans of one structure and points ``(B, S, N, 2)``.

    Parameters
    ----------
    plans : list of MotionPlan
        One per batch entry (:meth:`selfcal.motions.MotionPlan.of`), or one for every entry.
    points : numpy.ndarray, shape (B, S, N, 2)
    """
    plans = list(plans) * (len(points) if len(plans) == 1 else 1)
    ref = np.stack([p[plan.reference_index] for plan, p in zip(plans, points)])
    b = np.stack([[m.b for m in plan.translations] for plan in plans])
    points_t = np.stack([p[[m.index for m in plan.translations]] for plan, p in zip(plans, points)])
    motions_R = np.stack([[m.R for m in plan.rotating] for plan in plans])
    motions_b = np.stack([[m.b_for_mount for m in plan.rotating] for plan in plans])
    points_r = np.stack([p[[m.index for m in plan.rotating]] for plan, p in zip(plans, points)])
    return b, ref, points_t, motions_R, motions_b, points_r


def planned_inputs(kinds, points: np.ndarray, poses: np.ndarray):
    """Batched solver inputs from points ``(B, S, N, 2)`` and poses ``(B, S, 4, 4)`` with the station roles a
    simulation planned (``kinds``, ``reference`` among them), as the paper simulates: translations keep the
    role even when noise turns them slightly, pure rotations get ``b = 0``."""
    kinds = list(kinds)
    ref = kinds.index("reference")
    T_flange_flangeref = invert_transform(poses) @ poses[:, ref:ref + 1]  # (B, S, 4, 4)
    t = [i for i, k in enumerate(kinds) if k == "translation"]
    r = [i for i, k in enumerate(kinds) if k in ("rotation", "general")]
    translations, rotating = T_flange_flangeref[:, t], T_flange_flangeref[:, r]
    motions_b = rotating[..., :3, 3].copy()
    motions_b[:, [j for j, i in enumerate(r) if kinds[i] == "rotation"]] = 0.0
    return (translations[..., :3, 3], points[:, ref], points[:, t], rotating[..., :3, :3], motions_b, points[:, r])
