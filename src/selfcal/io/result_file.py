"""``selfcal-result/1``: a calibration as JSON (the simulator's truth files are :mod:`selfcal.sim.truth_file`).

A result::

    {"format": "selfcal-result/1", "method": "sun2017", "session": "path",
     "units": {"length": "mm", "angle": "deg"},
     "intrinsics": {"fu": ..., "fv": ..., "skew": ..., "u0": ..., "v0": ...},
     "K": [[...], [...], [0, 0, 1]],
     "T_flange_camera": 4x4, p_flange = T_flange_camera @ p_camera,
     "T_camera_flange": 4x4, the paper's (Rm, pm),
     "stations": {"reference": "s0", "translations": [...], "rotations": [...], "general": [...],
                  "repeats": [...]},
     "distortion": {"model": "k1", "k1": ..., "k2": 0, "p1": 0, "p2": 0},   # OpenCV's coefficients
     "std_errors": {"fu": ..., ..., "rotation_x_deg": ..., "translation_x": ...} or null,
     "covariance": {"parameters": [...], "matrix": [[...]]} or null,
     "residuals": {"rms_px": ..., "max_px": ..., "count": ..., "per_station": {...}, "per_point": {...}},
     "verdict": "good" | "poor" | "failed", "verdict_reasons": [...],
     "downweighted": [{"station": ..., "point": ..., "residual_px": ..., "weight": ...}],
     "points_base": {"<point>": [x, y, z]}, "fit": {...},
     "warnings": [...]}

Lengths are in the session's length unit, which ``units`` repeats; angles anywhere in the file are degrees.
The hand-eye standard errors are about the camera frame's axes (``rotation_*_deg``) and along the flange
frame's axes (``translation_*``, the camera position in the flange frame). A quantity that the data do not
determine is ``null``, never NaN.
"""

from __future__ import annotations

import numpy as np

from selfcal.result import Calibration

RESULT_FORMAT = "selfcal-result/1"


def matrix_to_list(a: np.ndarray) -> list:
    """A matrix as nested lists of floats, for JSON."""
    return np.asarray(a, dtype=float).tolist()


def _finite(value):
    """Replace NaN and infinities by None, recursively (JSON has no NaN)."""
    if isinstance(value, float):
        return value if np.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    return value


def result_to_dict(calibration: Calibration, *, session: str, point_names=None) -> dict:
    """The ``selfcal-result/1`` object of a calibration of the session file ``session``."""
    uncertainty = calibration.uncertainty
    residuals = calibration.residuals
    points = {}
    if calibration.points_base is not None:
        names = point_names or [str(k) for k in range(len(calibration.points_base))]
        points = {name: p.tolist() for name, p in zip(names, calibration.points_base) if np.all(np.isfinite(p))}
    return _finite({
        "format": RESULT_FORMAT,
        "method": calibration.method,
        "session": session,
        "units": {"length": calibration.length_unit, "angle": "deg"},
        "intrinsics": calibration.intrinsics.as_dict(),
        "K": matrix_to_list(calibration.K),
        "T_flange_camera": matrix_to_list(calibration.T_flange_camera),
        "T_camera_flange": matrix_to_list(calibration.T_camera_flange),
        "stations": {"reference": calibration.reference,
                     **{group: list(names) for group, names in calibration.motion_groups.items()}},
        "distortion": {"model": str(calibration.distortion.model),
                       **dict(zip(("k1", "k2", "p1", "p2"), calibration.distortion.vector.tolist()))},
        "std_errors": None if uncertainty is None else uncertainty.std,
        "covariance": None if uncertainty is None else {"parameters": list(uncertainty.names),
                                                        "matrix": matrix_to_list(uncertainty.covariance)},
        "residuals": None if residuals is None else {
            "rms_px": residuals.rms_px, "max_px": residuals.max_px, "count": residuals.count,
            "per_station": residuals.per_station, "per_point": residuals.per_point},
        "verdict": None if calibration.verdict is None else str(calibration.verdict),
        "verdict_reasons": list(calibration.verdict_reasons),
        "downweighted": [d.as_dict() for d in calibration.downweighted],
        "points_base": points,
        "fit": {} if calibration.fit is None else calibration.fit.as_dict(),
        "warnings": [w.message for w in calibration.warnings],
    })
