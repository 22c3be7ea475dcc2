"""Does a stored calibration still predict a new session (``selfcal validate --calibration``)?

Two fits of the new session keep the stored intrinsics and lens: one with the stored hand-eye transform (the points
alone free), one with the hand-eye transform free too. The change ``d`` between the free fit's hand-eye transform
and the stored one is tested against what the two calibrations' own errors make of it (a Wald test, ``d^T C^-1 d``
against a chi-square of 6 degrees of freedom): ``C`` is the free fit's covariance (scaled by the new session's
residuals) plus the stored calibration's, carried through the intrinsics it keeps: fixed at the stored values, their
error moves the free fit's hand-eye transform by ``A (K_stored - K_true)``, ``A`` the new session's sensitivity,
correlated with the stored hand-eye transform's own error. The camera has moved on its mount when ``p <``
:data:`ALPHA`; the change then comes with its standard error. Beside the test, the stored calibration's held-out prediction of the session (the points located from
the other stations, :mod:`.crossval`) against the error the stored calibration expected at a new pose: it no longer
predicts when that is :data:`WORSE` times larger. A third fit frees the intrinsics and lens too: when they come out
significantly away from the stored ones (the same test on their change, at :data:`ALPHA`), the lens or the camera changed (focus,
zoom, a new camera), and the hand-eye change of the fit that keeps them is not a move alone.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.special import chdtrc  # the chi-square survival function, without scipy.stats (0.5 s to import)

from selfcal.errors import DegenerateError, InputError
from selfcal.geometry import log_so3
from selfcal.fit_report import Prediction, StartKind, StartReport
from selfcal.noise import NoiseModel
from selfcal.result import Calibration
from selfcal.session import Session
from selfcal.solvers.engine.model import Fixed, ModelSpec, Observations, ReprojectionModel
from selfcal.solvers.engine.normal_equations import reprojection_normal
from selfcal.solvers.engine.triangulation import triangulate_points
from selfcal.solvers.refined.crossval import cross_validate
from selfcal.solvers.refined.fit import Fit, Start, check_redundancy, lm
from selfcal.units import LENGTH_UNITS_IN_MM, length_to_mm

#: The chance of calling a still camera moved.
ALPHA = 0.01
#: A stored calibration no longer predicts a session whose held-out error is this many times what it expected.
WORSE = 1.5


@dataclass(frozen=True)
class DriftCheck:
    """What :func:`check_drift` found.

    Attributes
    ----------
    prediction : Prediction or None
        The stored calibration's held-out prediction of the session.
    expected_px : float or None
        The held-out error the stored calibration expected at a new pose (its own cross-validation).
    statistic, p_value : float
        The test of a moved camera (chi-square, 6 degrees of freedom).
    moved : bool
        ``p_value < ALPHA``.
    lens_changed, lens_p_value, focal_change
        The test of changed intrinsics (the session fitted with the intrinsics and lens free as well, their change
        from the stored ones against both calibrations' covariances, a chi-square with as many degrees of freedom
        as the lens has parameters): ``lens_p_value < ALPHA``; and the relative change of fu that fit finds (a
        focus or zoom change, a new camera). A changed lens also moves the hand-eye transform of the fit that keeps
        it.
    predicts : bool
        Whether the stored calibration still predicts the session: not moved, the lens not changed, and its
        held-out error at most :data:`WORSE` times the expected.
    translation_mm, translation_mm_std, rotation_deg, rotation_deg_std : float
        The change of the hand-eye transform the free fit finds, and its standard errors.
    T_mount_camera : numpy.ndarray, shape (4, 4)
        The free fit's hand-eye transform, in the session's length unit.
    """

    prediction: Prediction | None
    expected_px: float | None
    statistic: float
    p_value: float
    moved: bool
    lens_changed: bool
    lens_p_value: float
    focal_change: float
    predicts: bool
    translation_mm: float
    translation_mm_std: float
    rotation_deg: float
    rotation_deg_std: float
    T_mount_camera: np.ndarray


def _along(vector: np.ndarray, covariance: np.ndarray) -> float:
    """The standard error of a vector's length (its covariance projected on its direction)."""
    length = np.linalg.norm(vector)
    if length == 0:
        return float(np.sqrt(np.trace(covariance)))
    direction = vector / length
    return float(np.sqrt(max(direction @ covariance @ direction, 0.0)))


def _lens_test(calibration: Calibration, recalibrated: Fit, K: np.ndarray, lens, T: np.ndarray,
               variance: float) -> float:
    """The p-value of the intrinsics and lens of ``recalibrated`` (the session fitted with them free) against the
    stored ones, by their two covariances (a Wald test, as for the hand-eye change)."""
    model, x = recalibrated.model, recalibrated.x
    n_lens = model.n_calibration - 6
    d = x[:n_lens] - model.pack(K, lens, T, model.points(x))[:n_lens]
    C = variance * reprojection_normal(model, x).camera_covariance()[0][:n_lens, :n_lens]
    stored = calibration.uncertainty
    if stored is not None and np.all(np.isfinite(stored.covariance)):
        order = [stored.names.index(name) for name in model.spec.calibration_names[:n_lens]]
        C = C + stored.covariance[np.ix_(order, order)]
    return float(chdtrc(n_lens, float(d @ np.linalg.solve(C, d))))


def _change_covariance(calibration: Calibration, session: Session, observations: Observations, K: np.ndarray,
                       lens, T: np.ndarray, T_now: np.ndarray, points: np.ndarray, variance: float) -> np.ndarray:
    """The covariance ``(6, 6)`` of the change ``d`` (rotation in radians about the camera axes, translation in the
    session's unit) between the free fit and the stored calibration, as the module docstring builds it."""
    skew = calibration.uncertainty is not None and "skew" in calibration.uncertainty.names
    spec = ModelSpec(skew=skew, distortion=lens.model, setup=session.setup)  # everything free: the sensitivities
    model = ReprojectionModel(spec, observations, T[:3, :3])
    normal = reprojection_normal(model, model.pack(K, lens, T_now, points))
    full = normal.camera_covariance()[0][:model.n_calibration, :model.n_calibration]
    n_lens = model.n_calibration - 6
    lens_block, mixed, mount_block = full[:n_lens, :n_lens], full[n_lens:, :n_lens], full[n_lens:, n_lens:]
    A = mixed @ np.linalg.inv(lens_block)  # the mount's response to an error of the fixed lens
    C = variance * (mount_block - A @ mixed.T)  # the free fit's own covariance
    stored = calibration.uncertainty
    if stored is not None and np.all(np.isfinite(stored.covariance)):
        scale = LENGTH_UNITS_IN_MM[calibration.length_unit] / LENGTH_UNITS_IN_MM[session.length_unit]
        units = {n: np.radians(1.0) if n.endswith("_deg") else scale if n.startswith("translation") else 1.0
                 for n in stored.names}
        order = [stored.names.index(f"{n}_deg" if n.startswith("rotation") else n) for n in spec.calibration_names]
        factor = np.array([units[stored.names[i]] for i in order])
        Sigma = stored.covariance[np.ix_(order, order)] * np.outer(factor, factor)
        B = np.hstack([A, -np.eye(6)])
        C = C + B @ Sigma @ B.T
    return C


def check_drift(calibration: Calibration, session: Session, *, pixel_noise_px: float = 1.0) -> DriftCheck:
    """Test whether ``calibration`` (a stored result) still predicts ``session`` (the module docstring).

    Raises
    ------
    InputError
        A result of the other setup.
    DegenerateError
        When the session cannot determine the test (too few points seen twice, too few observations).
    """
    if calibration.setup != session.setup:
        raise InputError(f"the calibration is {calibration.setup}, the session {session.setup}: check a calibration "
                         "against a session of its own setup")
    T = calibration.T_mount_camera.copy()
    T[:3, 3] *= LENGTH_UNITS_IN_MM[calibration.length_unit] / LENGTH_UNITS_IN_MM[session.length_unit]
    K, lens = calibration.K, calibration.distortion
    points = triangulate_points(K, lens.vector, session.T_scene_mount @ T, session.points_px)
    used = np.all(np.isfinite(points), axis=1)
    if used.sum() < 2:
        raise DegenerateError("fewer than two points are seen at two stations: nothing to check the calibration on")
    observations = Observations.from_points(session.points_px[:, used], session.T_base_flange)
    noise = NoiseModel(pixel_noise_px)
    fits = []
    skew = calibration.uncertainty is not None and "skew" in calibration.uncertainty.names
    for free_lens, free_mount in ((False, False), (False, True), (True, True)):
        spec = ModelSpec(skew=skew, distortion=lens.model, pixel_noise_px=pixel_noise_px, setup=session.setup,
                         free_lens=free_lens, free_mount=free_mount)
        model = ReprojectionModel(spec, observations, T[:3, :3], Fixed(K, lens, T))
        check_redundancy(model)
        x0 = model.pack(K, lens, T, points[used] if not fits else fits[0].model.points(fits[0].x))
        start = Start(K, lens, T, (), StartReport(StartKind.PRIOR))
        fits.append(Fit(model, lm(model, x0, noise, 1e-10), used, noise, start, ()))
    kept, free, recalibrated = fits
    dof = 2 * observations.station.size - free.model.size
    variance = 2 * free.result.cost / dof
    lens_p_value = _lens_test(calibration, recalibrated, K, lens, T, 2 * recalibrated.result.cost / (
        2 * observations.station.size - recalibrated.model.size))
    K_now = recalibrated.model.K(recalibrated.x)
    T_now = free.model.T_mount_camera(free.x)
    d = np.concatenate([free.x[free.model.s_rotation], T_now[:3, 3] - T[:3, 3]])  # rad about the camera axes, length
    C = _change_covariance(calibration, session, observations, K, lens, T, T_now, free.model.points(free.x), variance)
    statistic = float(d @ np.linalg.solve(C, d))
    p_value = float(chdtrc(6, statistic))
    scale = np.r_[np.full(3, np.degrees(1.0)), np.ones(3)]
    covariance = C * np.outer(scale, scale)  # deg, length
    change = T_now[:3, 3] - T[:3, 3]
    turn = np.degrees(log_so3(T[:3, :3].T @ T_now[:3, :3]))  # about the camera axes
    prediction = cross_validate(kept, session)
    expected = None if calibration.prediction is None else calibration.prediction.rms_px
    moved, lens_changed = p_value < ALPHA, lens_p_value < ALPHA
    worse = prediction is not None and expected is not None and prediction.rms_px > WORSE * expected
    return DriftCheck(
        prediction=prediction, expected_px=expected, statistic=statistic, p_value=p_value, moved=moved,
        lens_changed=lens_changed, lens_p_value=lens_p_value, focal_change=float(K_now[0, 0] / K[0, 0] - 1),
        predicts=not (moved or lens_changed or worse), translation_mm=float(length_to_mm(np.linalg.norm(change), session.length_unit)),
        translation_mm_std=float(length_to_mm(_along(change, covariance[3:, 3:]), session.length_unit)),
        rotation_deg=float(np.linalg.norm(turn)), rotation_deg_std=_along(turn, covariance[:3, :3]),
        T_mount_camera=T_now)
