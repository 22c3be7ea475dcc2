"""Covariances of calibration parameters: from a fit's Jacobian, and the Cramér-Rao bound of a geometry.

The covariance type, :class:`~selfcal.result.Uncertainty`, is a result record. Reported parameters are the
calibration parameters of :class:`~selfcal.solvers.model.ModelSpec` with
the hand-eye rotation in degrees (``rotation_x_deg`` ... about the axes of the camera frame:
``R_flange_camera_true = R_flange_camera_est @ exp(omega)``) and the hand-eye translation
(``translation_x`` ...: the camera's position in the flange frame, in the session's length unit).
The scene points (and pose corrections) are nuisance parameters: their uncertainty is propagated, not
reported.
"""

from __future__ import annotations

import numpy as np

from selfcal.camera import Distortion, DistortionModel
from selfcal.result import Uncertainty
from selfcal.solvers.model import ModelSpec, Observations, ReprojectionModel

#: Reciprocal condition number of the column-scaled normal matrix below which a covariance is undetermined.
SINGULAR_RCOND = 1e-14


def reporting_names(spec: ModelSpec) -> tuple[str, ...]:
    """Calibration parameter names with units where they are not pixels or lengths."""
    return tuple(f"{n}_deg" if n.startswith("rotation_") else n for n in spec.calibration_names)


def calibration_covariance(J: np.ndarray, model: ReprojectionModel, variance_factor: float = 1.0) -> Uncertainty:
    """The covariance ``variance_factor * inv(J^T J)`` restricted to the calibration parameters.

    Parameters
    ----------
    J : numpy.ndarray, shape (m, n)
        Jacobian of the whitened residuals.
    model : ReprojectionModel
    variance_factor : float
        A-posteriori variance factor (1 for the Cramér-Rao bound; residual sum of squares over degrees of
        freedom for a fit).

    Returns
    -------
    Uncertainty
        Entries are NaN when the normal matrix is singular (condition reported as infinity).
    """
    scale = np.linalg.norm(J, axis=0)
    scale[scale == 0] = 1.0
    Js = J / scale
    eigenvalues, V = np.linalg.eigh(Js.T @ Js)  # the normal matrix: one BLAS-3 product, then n x n
    n_cal = model.n_calibration
    names = reporting_names(model.spec)
    if eigenvalues[0] <= SINGULAR_RCOND * eigenvalues[-1]:
        return Uncertainty(names, np.full((n_cal, n_cal), np.nan), float("inf"))
    inverse_rows = (V[:n_cal] / np.sqrt(eigenvalues)) / scale[:n_cal, None]  # rows of V L^-1/2
    covariance = variance_factor * inverse_rows @ inverse_rows.T
    to_report = np.ones(n_cal)
    to_report[model.s_rotation] = np.degrees(1.0)
    covariance = covariance * np.outer(to_report, to_report)
    return Uncertainty(names, covariance, float(eigenvalues[-1] / eigenvalues[0]))


def cramer_rao_bound(K: np.ndarray, T_flange_camera: np.ndarray, points_base: np.ndarray,
                     T_base_flange: np.ndarray, *, pixel_noise_px: float, visible: np.ndarray | None = None,
                     skew: bool = True, distortion_model: DistortionModel | str = DistortionModel.NONE,
                     distortion: Distortion | dict | None = None,
                     robot_noise: tuple[float, float] | None = None) -> Uncertainty:
    """The Cramér-Rao lower bound on the calibration parameters for one session geometry.

    Parameters
    ----------
    K : numpy.ndarray, shape (3, 3)
        True intrinsics.
    T_flange_camera : numpy.ndarray, shape (4, 4)
        True hand-eye transform.
    points_base : numpy.ndarray, shape (N, 3)
        True scene points in the base frame.
    T_base_flange : numpy.ndarray, shape (S, 4, 4)
        Flange poses of the stations.
    pixel_noise_px : float
        Standard deviation of independent Gaussian noise on each image coordinate.
    visible : numpy.ndarray of bool, shape (S, N), optional
        Which points are observed where (default: all).
    skew : bool
        Whether the skew is a free parameter.
    distortion_model : DistortionModel or str
        Which distortion coefficients are free; ``distortion`` gives their true values (a
        :class:`~selfcal.camera.Distortion` or named coefficients).
    robot_noise : tuple of float, optional
        ``(position sigma, rotation sigma in radians)`` of each recorded flange pose.

    Returns
    -------
    Uncertainty
        The inverse Fisher information, restricted to the calibration parameters (the points, and the
        poses with robot noise, are nuisance parameters).
    """
    S, N = len(T_base_flange), len(points_base)
    visible = np.ones((S, N), dtype=bool) if visible is None else np.asarray(visible, dtype=bool)
    station, point = np.nonzero(visible)
    observations = Observations(station, point, np.zeros((len(station), 2)), np.asarray(T_base_flange), N)
    spec = ModelSpec(skew=skew, distortion=distortion_model, pixel_noise_px=pixel_noise_px,
                     robot_noise=robot_noise)
    model = ReprojectionModel(spec, observations, T_flange_camera[:3, :3])
    if not isinstance(distortion, Distortion):
        distortion = Distortion.from_dict(distortion, DistortionModel.K1K2P1P2)
    x = model.pack(K, distortion, T_flange_camera, points_base)
    return calibration_covariance(model.jacobian(x), model)
