"""The outlier test of a refined fit: Baarda's data snooping on every observation.

For every observation (a point at a station, two coordinates) the test statistic is
``T = r^T Q^-1 r / s^2``: ``r`` its whitened residual, ``Q = I - J_m N^-1 J_m^T`` its residuals' cofactor block
(``N`` the normal matrix, the points and the pose corrections included: an observation the fit leans on has
a small residual for its size, and ``Q`` scales it back), ``s^2`` a robust scale, the median of the
statistics over that of a chi-square with 2 degrees of freedom (so that the wrong observations do not
inflate it). Under no outlier each ``T`` is chi-square(2); the critical value keeps the chance of any false
alarm in a session at :data:`FALSE_ALARM` (Bonferroni over the observations). An observation fails when its
``T`` exceeds it and its estimated error ``|Q^-1 r|`` is at least :data:`MIN_ERROR_PX` and
:data:`MIN_ERROR_SIGMAS` times the image noise ``s`` implies.

The screening that acts on the test is :mod:`selfcal.solvers.refined.screening`.
"""

from __future__ import annotations

import numpy as np

from selfcal.fit_report import Outlier
from selfcal.session import Session
from selfcal.solvers.engine.model import ReprojectionModel
from selfcal.solvers.engine.normal_equations import BlockNormal

#: Chance of at least one false alarm in a clean session.
FALSE_ALARM = 0.005
#: Observations whose redundancy (of 2) is below this are not tested: the fit absorbs them whatever they are.
MIN_REDUNDANCY = 0.05
#: The test is skipped when observations x camera-side unknowns^2 exceeds this (its cost).
MAX_WORK = 2e9
#: An observation is left out only when its estimated error is at least this large (pixels): detectors' heavy
#: tails at a few noise sigmas are not wrong correspondences, and leaving them out changes little.
MIN_ERROR_PX = 1.0
#: ... and at least this many times the image noise the residuals show (a heavy-tailed detector's tail is not
#: a wrong correspondence either).
MIN_ERROR_SIGMAS = 5.0
#: Median of a chi-square with 2 degrees of freedom.
CHI2_2_MEDIAN = 2 * np.log(2)


def material_error_px(noise_px: float) -> float:
    """The smallest estimated error that counts as a wrong observation, for a bulk image noise ``noise_px``."""
    return max(MIN_ERROR_PX, MIN_ERROR_SIGMAS * noise_px)


def critical_value(n_tests: int) -> float:
    """The chi-square(2) quantile that one of ``n_tests`` exceeds with probability :data:`FALSE_ALARM`."""
    return float(-2 * np.log(FALSE_ALARM / max(n_tests, 1)))


def observation_tests(model: ReprojectionModel, x: np.ndarray,
                      normal: BlockNormal) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """``r^T Q^-1 r`` (whitened, without the scale), the estimated error ``|Q^-1 r|`` in pixels and the
    redundancy ``trace Q`` of every observation, ``(M,)`` each (NaN where not testable); None when the normal
    matrix is singular or the test too costly."""
    obs = model.obs
    M, C = obs.station.size, len(normal.camera_index)
    if M * C * C > MAX_WORK:
        return None
    covariance, condition = normal.camera_covariance()
    if not np.isfinite(condition):
        return None
    blocks = model.jacobian_blocks(x)
    camera = np.zeros((M, 2, C))
    camera[:, :, : model.n_calibration] = blocks.calibration
    if blocks.pose is not None:
        columns = model.n_calibration + 6 * obs.station[:, None] + np.arange(6)
        camera[np.arange(M)[:, None], :, columns] = np.swapaxes(blocks.pose, 1, 2)
    V_inverse = np.linalg.inv(normal.blocks.V)[obs.point]  # (M, 3, 3), unscaled
    P = blocks.point @ V_inverse  # J_p V^-1
    G = camera - P @ np.swapaxes(normal.blocks.W[obs.point], 1, 2)  # J_c - J_p V^-1 W^T
    hat = np.einsum("mic,mjc->mij", G @ covariance, G) + P @ np.swapaxes(blocks.point, 1, 2)
    Q = np.eye(2) - hat
    redundancy = np.trace(Q, axis1=1, axis2=2)
    r = model.residuals(x)[: 2 * M].reshape(M, 2)
    statistic, error_px = np.full(M, np.nan), np.full(M, np.nan)
    testable = redundancy > MIN_REDUNDANCY
    if testable.any():
        error = np.linalg.solve(Q[testable] + 1e-12 * np.eye(2), r[testable][..., None])[..., 0]
        statistic[testable] = np.einsum("mi,mi->m", r[testable], error)
        error_px[testable] = np.linalg.norm(error, axis=1) * model.spec.pixel_noise_px
    return statistic, error_px, redundancy


def suspects(model: ReprojectionModel, x: np.ndarray, normal: BlockNormal, session: Session,
             point_index: np.ndarray) -> tuple[Outlier, ...]:
    """The observations whose test exceeds the critical value and whose estimated error is material (the
    module docstring), worst first (``point_index``: each observation's point in the session)."""
    tests = observation_tests(model, x, normal)
    if tests is None:
        return ()
    statistic, error_px, _ = tests
    tested = np.isfinite(statistic)
    if tested.sum() < 10:
        return ()
    scale = max(np.median(statistic[tested]) / CHI2_2_MEDIAN, 1e-12)
    critical = critical_value(int(tested.sum()))
    normalised = np.where(tested, statistic / scale, -np.inf)
    material = material_error_px(float(np.sqrt(scale) * model.spec.pixel_noise_px))
    obs = model.obs
    return tuple(Outlier(session.names[obs.station[m]], session.point_names[point_index[m]],
                         float(error_px[m]), float(normalised[m]), critical)
                 for m in np.argsort(-normalised) if normalised[m] > critical and error_px[m] >= material)
