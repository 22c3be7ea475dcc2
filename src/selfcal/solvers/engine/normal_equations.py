"""Normal equations for Levenberg-Marquardt and for covariances: dense, or by blocks with the points
eliminated (the Schur complement), so that time and memory grow linearly with the points.

Every system is column-equilibrated first (each unknown scaled so that its diagonal entry of ``J^T J`` is 1),
as :func:`selfcal.solvers.engine.lm.levenberg_marquardt` expects: the damped system it solves is
``(A + damping diag(diag(A) + 1e-12)) step = -g`` in scaled unknowns.
"""

from __future__ import annotations

import numpy as np

from selfcal.solvers.engine.model import NormalBlocks, ReprojectionModel

#: Reciprocal condition number of a column-scaled normal matrix below which a covariance is undetermined.
SINGULAR_RCOND = 1e-14
#: Systems of at most this many unknowns are solved with numpy's Cholesky test and LU solve, larger ones with
#: LAPACK's Cholesky factorisation (scipy's): numpy's is as fast as scipy's cho_factor and cho_solve up to here
#: (0.1 ms at 80 unknowns, one thread), and importing scipy.linalg costs a small session's ``selfcal solve`` a
#: third of its start (docs/benchmarks.md, the CLI start).
NUMPY_SOLVE_MAX = 80


def spd_solve(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``A^-1 b`` for a symmetric positive definite ``A (n, n)`` and ``b (n,)`` or ``(n, k)``;
    ``numpy.linalg.LinAlgError`` when ``A`` is not positive definite, ``ValueError`` when it holds NaN or
    infinity (both as scipy's ``cho_factor``). A NaN or infinite ``b`` gives NaN (Levenberg-Marquardt refuses
    the step by its cost), as numpy's solve does; scipy's ``cho_solve`` would raise."""
    if not np.all(np.isfinite(A)):  # as scipy's check_finite: numpy's Cholesky and LAPACK pass NaN through
        raise ValueError("the system holds infinite or NaN numbers")
    if len(A) <= NUMPY_SOLVE_MAX:
        np.linalg.cholesky(A)  # LinAlgError unless positive definite
        return np.linalg.solve(A, b)
    # LAPACK's Cholesky factorisation and solve, which scipy's cho_factor and cho_solve call, without their
    # checks and copies: the same numbers in less than half the time at 90 unknowns (13 stations' poses)
    from scipy.linalg.lapack import dpotrf, dpotrs

    factor, info = dpotrf(A, lower=False, clean=False)
    if info != 0:
        raise np.linalg.LinAlgError(f"the system is not positive definite (leading minor {info})")
    return dpotrs(factor, b, lower=False)[0]


def safe_scale(diagonal: np.ndarray) -> np.ndarray:
    """Column scales ``sqrt(diagonal)`` of a normal matrix, 1 where the diagonal is 0 (an unknown nothing sees)."""
    scale = np.sqrt(np.clip(diagonal, 0.0, None))
    scale[scale == 0] = 1.0
    return scale


class DenseNormal:
    """``J^T J`` and ``J^T r`` of a dense Jacobian ``J (m, n)`` and residuals ``r (m,)``."""

    def __init__(self, J: np.ndarray, r: np.ndarray):
        self.scale = safe_scale(np.einsum("ij,ij->j", J, J))
        Js = J / self.scale
        self.A = Js.T @ Js
        self.gradient = Js.T @ r

    def solve(self, damping: float) -> np.ndarray:
        """The scaled step of the damped system; ``LinAlgError`` when it is not positive definite."""
        return -spd_solve(self.A + damping * np.diag(np.diag(self.A) + 1e-12), self.gradient)

    def quadratic(self, step: np.ndarray) -> float:
        """``step^T A step`` for a scaled step."""
        return float(step @ (self.A @ step))


class BlockNormal:
    """The normal equations of the reprojection model by blocks (:class:`NormalBlocks`), in the order of the
    parameter vector ``x`` on the outside and solved with each point's 3 x 3 block eliminated.

    Parameters
    ----------
    blocks : NormalBlocks
    camera_index : numpy.ndarray of int, shape (C,)
        Where the camera side's unknowns stand in ``x``.
    point_index : numpy.ndarray of int, shape (N, 3)
        Where each point's unknowns stand in ``x``.
    """

    def __init__(self, blocks: NormalBlocks, camera_index: np.ndarray, point_index: np.ndarray):
        self.blocks = blocks
        self.camera_index, self.point_index = camera_index, point_index
        self.size = len(camera_index) + point_index.size
        scale_c = safe_scale(np.diag(blocks.U))
        scale_p = safe_scale(np.einsum("nii->ni", blocks.V))
        self.U = blocks.U / np.outer(scale_c, scale_c)
        self.W = blocks.W / (scale_c[None, :, None] * scale_p[:, None, :])
        self.V = blocks.V / (scale_p[:, :, None] * scale_p[:, None, :])
        self.g_c, self.g_p = blocks.g_camera / scale_c, blocks.g_point / scale_p
        self.W_flat = self.W.transpose(1, 0, 2).reshape(len(scale_c), 3 * len(scale_p))  # (C, 3 N): side by side
        self.scale_c, self.scale_p = scale_c, scale_p
        self.scale = self._to_x(scale_c, scale_p)
        self.gradient = self._to_x(self.g_c, self.g_p)
        self._camera_covariance: tuple[np.ndarray, float] | None = None

    def _to_x(self, camera: np.ndarray, points: np.ndarray) -> np.ndarray:
        out = np.empty(self.size)
        out[self.camera_index] = camera
        out[self.point_index.ravel()] = points.ravel()
        return out

    def _from_x(self, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return v[self.camera_index], v[self.point_index]

    def _reduce(self, U: np.ndarray, V: np.ndarray):
        """Each point's inverse block, ``W V^-1`` flattened ``(C, 3 N)``, and the Schur complement
        ``U - sum_k W_k V_k^-1 W_k^T``."""
        np.linalg.cholesky(V)  # LinAlgError unless every point block is positive definite
        V_inv = np.linalg.inv(V)
        WV = (self.W @ V_inv).transpose(1, 0, 2).reshape(len(U), self.W_flat.shape[1])
        return V_inv, WV, U - WV @ self.W_flat.T

    def solve(self, damping: float) -> np.ndarray:
        """The scaled step of the damped system (points eliminated); ``LinAlgError`` when it is not positive
        definite."""
        U = self.U + damping * np.diag(np.diag(self.U) + 1e-12)
        V = self.V + damping * (np.einsum("nii->ni", self.V) + 1e-12)[:, :, None] * np.eye(3)
        V_inv, WV, S = self._reduce(U, V)
        step_c = spd_solve(S, -self.g_c + WV @ self.g_p.ravel()) if len(S) else np.zeros(0)
        step_p = -np.einsum("nij,nj->ni", V_inv, self.g_p + (self.W_flat.T @ step_c).reshape(-1, 3))
        return self._to_x(step_c, step_p)

    def quadratic(self, step: np.ndarray) -> float:
        """``step^T A step`` for a scaled step."""
        c, p = self._from_x(step)
        return float(c @ self.U @ c + 2 * c @ (self.W_flat @ p.ravel()) + np.einsum("ni,nij,nj->", p, self.V, p))

    def camera_covariance(self) -> tuple[np.ndarray, float]:
        """The inverse of the normal matrix on the camera side, ``(C, C)`` unscaled, and the condition number
        of the column-scaled reduced (camera) system; NaN and infinity when the data do not determine every
        parameter. Computed once (the standard errors and the variance components both read it)."""
        if self._camera_covariance is None:
            self._camera_covariance = self._invert_camera_side()
        return self._camera_covariance

    def camera_variances(self) -> np.ndarray:
        """The diagonal of :meth:`camera_covariance` by a Cholesky factorisation, without the condition
        number (several times faster); NaN when the system is not positive definite."""
        try:
            _, _, S = self._reduce(self.U, self.V)
            inverse = spd_solve(S, np.eye(len(S)))
        except np.linalg.LinAlgError:
            return np.full(len(self.camera_index), np.nan)
        return np.diagonal(inverse) / self.scale_c ** 2

    def _invert_camera_side(self) -> tuple[np.ndarray, float]:
        C = len(self.camera_index)
        point_eigenvalues = np.linalg.eigvalsh(self.V)
        if point_eigenvalues.size and np.any(point_eigenvalues[:, 0] <= SINGULAR_RCOND * point_eigenvalues[:, -1]):
            return np.full((C, C), np.nan), float("inf")
        if C == 0:  # everything but the points held fixed
            return np.zeros((0, 0)), 1.0
        _, _, S = self._reduce(self.U, self.V)
        eigenvalues, vectors = np.linalg.eigh(S)
        if eigenvalues[0] <= SINGULAR_RCOND * eigenvalues[-1]:
            return np.full((C, C), np.nan), float("inf")
        rows = (vectors / np.sqrt(eigenvalues)) / self.scale_c[:, None]
        return rows @ rows.T, float(eigenvalues[-1] / eigenvalues[0])


def reprojection_normal(model: ReprojectionModel, x: np.ndarray, weights: np.ndarray | None = None,
                        residuals: np.ndarray | None = None) -> BlockNormal:
    """The block normal equations of ``model`` at ``x``, with residual ``weights`` (default 1); ``residuals``
    are the model's at ``x`` when the caller has them already."""
    return block_normal(model, model.normal_blocks(x, weights, residuals))


def block_normal(model: ReprojectionModel, blocks: NormalBlocks) -> BlockNormal:
    """:class:`BlockNormal` of ``blocks`` laid out as ``model``'s parameter vector."""
    point_index = model.s_points.start + np.arange(3 * model.obs.n_points).reshape(-1, 3)
    return BlockNormal(blocks, model.camera_side(), point_index)
