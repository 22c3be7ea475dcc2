"""Covariances of calibration parameters: from a fit's Jacobian, and the Cramér-Rao bound of a geometry.

The covariance type, :class:`~selfcal.result.Uncertainty`, is a result record. Reported parameters are the
calibration parameters of :class:`~selfcal.solvers.engine.model.ModelSpec` with
the hand-eye rotation in degrees (``rotation_x_deg`` ... about the axes of the camera frame:
``R_mount_camera_true = R_mount_camera_est @ exp(omega)``) and the hand-eye translation
(``translation_x`` ...: the camera's position in the mount frame, the flange's or, eye-to-hand, the base's, in
the session's length unit).
The scene points (and pose corrections) are nuisance parameters: their uncertainty is propagated, not
reported.
"""

from __future__ import annotations

import numpy as np

from selfcal.camera import Distortion, DistortionModel
from selfcal.result import Uncertainty
from selfcal.session import Setup
from selfcal.solvers.engine.model import ModelSpec, Observations, ReprojectionModel
from selfcal.solvers.engine.normal_equations import BlockNormal, reprojection_normal



def reporting_names(spec: ModelSpec) -> tuple[str, ...]:
    """Calibration parameter names with units where they are not pixels or lengths."""
    return tuple(f"{n}_deg" if n.startswith("rotation_") else n for n in spec.calibration_names)


def calibration_covariance(normal: BlockNormal, model: ReprojectionModel, variance_factor: float = 1.0) -> Uncertainty:
    """The covariance ``variance_factor * inv(J^T J)`` restricted to the calibration parameters.

    It comes from the reduced (camera) system of the block normal equations, the points eliminated: exact,
    and linear in the number of points.

    Parameters
    ----------
    normal : BlockNormal
        The normal equations of the whitened (and, for a robust loss, weighted) residuals at the estimate.
    model : ReprojectionModel
    variance_factor : float
        A-posteriori variance factor (1 for the Cramér-Rao bound; residual sum of squares over degrees of
        freedom for a fit).

    Returns
    -------
    Uncertainty
        Entries are NaN when the data do not determine every parameter (condition reported as infinity);
        ``condition`` is that of the column-scaled reduced system.
    """
    n_cal = model.n_calibration
    camera, condition = normal.camera_covariance()
    covariance = variance_factor * camera[:n_cal, :n_cal]
    to_report = np.ones(n_cal)
    to_report[model.s_rotation] = np.degrees(1.0)
    return Uncertainty(reporting_names(model.spec), covariance * np.outer(to_report, to_report), condition)


def cramer_rao_bound(K: np.ndarray, T_mount_camera: np.ndarray, points_scene: np.ndarray,
                     T_base_flange: np.ndarray, *, pixel_noise_px: float, visible: np.ndarray | None = None,
                     skew: bool = True, distortion_model: DistortionModel | str = DistortionModel.NONE,
                     distortion: Distortion | dict | None = None,
                     robot_noise: tuple[float, float] | None = None, setup: Setup = Setup.EYE_IN_HAND) -> Uncertainty:
    """The Cramér-Rao lower bound on the calibration parameters for one session geometry.

    Parameters
    ----------
    K : numpy.ndarray, shape (3, 3)
        True intrinsics.
    T_mount_camera : numpy.ndarray, shape (4, 4)
        True hand-eye transform: ``T_flange_camera`` (eye-in-hand) or ``T_base_camera`` (eye-to-hand).
    points_scene : numpy.ndarray, shape (N, 3)
        True points in the frame they are fixed in (the base frame eye-in-hand, the flange frame eye-to-hand).
    T_base_flange : numpy.ndarray, shape (S, 4, 4)
        The recorded flange poses of the stations.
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
    setup : Setup
        Where the camera is mounted.

    Returns
    -------
    Uncertainty
        The inverse Fisher information, restricted to the calibration parameters (the points, and the
        poses with robot noise, are nuisance parameters).
    """
    S, N = len(T_base_flange), len(points_scene)
    visible = np.ones((S, N), dtype=bool) if visible is None else np.asarray(visible, dtype=bool)
    station, point = np.nonzero(visible)
    observations = Observations(station, point, np.zeros((len(station), 2)), np.asarray(T_base_flange), N)
    spec = ModelSpec(skew=skew, distortion=distortion_model, pixel_noise_px=pixel_noise_px,
                     robot_noise=robot_noise, setup=setup)
    model = ReprojectionModel(spec, observations, T_mount_camera[:3, :3])
    if not isinstance(distortion, Distortion):
        distortion = Distortion.from_dict(distortion, DistortionModel.K1K2P1P2)
    x = model.pack(K, distortion, T_mount_camera, points_scene)
    return calibration_covariance(reprojection_normal(model, x), model)
