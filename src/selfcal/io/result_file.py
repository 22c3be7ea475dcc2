"""``selfcal-result/1``: a calibration as a self-contained JSON file (the simulator's truth files are
:mod:`selfcal.sim.truth_file`).

A result::

    {"format": "selfcal-result/1", "selfcal_version": "0.2.0",
     "session": "path", "session_sha256": "hex digest of the session file" or null,
     "method": "refined", "units": {"length": "mm", "angle": "deg"},
     "image_size": [width, height],
     "intrinsics": {"fu": ..., "fv": ..., "skew": ..., "u0": ..., "v0": ...},
     "K": [[...], [...], [0, 0, 1]],
     "T_flange_camera": 4x4, p_flange = T_flange_camera @ p_camera,
     "T_camera_flange": 4x4, the paper's (Rm, pm),
     "T_flange_camera_xyz_quat_xyzw": {"translation": [x, y, z], "quaternion_xyzw": [x, y, z, w]},
     "stations": {"reference": "s0", "translations": [...], "rotations": [...], "general": [...],
                  "repeats": [...]},
     "distortion": {"model": "k1", "k1": ..., "k2": 0, "p1": 0, "p2": 0,
                    "opencv": [k1, k2, p1, p2, k3]},     # OpenCV's distCoeffs; k3 is always 0
     "std_errors": {"fu": ..., ..., "rotation_x_deg": ..., "translation_x": ...} or null,
     "covariance": {"parameters": [...], "matrix": [[...]], "condition": ...} or null,
     "residuals": {"rms_px": ..., "max_px": ..., "count": ..., "per_station": {...}, "per_point": {...}},
     "verdict": "good" | "poor" | "failed", "verdict_reasons": [...],
     "downweighted": [{"station": ..., "point": ..., "residual_px": ..., "weight": ...}],
     "point_names": [...], "points_base": {"<point>": [x, y, z]},
     "fit": {...},                 # method refined: selfcal.fit_report.FitReport, one block per stage
     "warnings": ["message", ...], "warning_kinds": ["outlier", ...]}

Lengths are in the session's length unit, which ``units`` repeats; angles anywhere in the file are degrees.
The hand-eye standard errors are about the camera frame's axes (``rotation_*_deg``) and along the flange
frame's axes (``translation_*``, the camera position in the flange frame). A quantity that the data do not
determine is ``null``, never NaN. Files of selfcal 0.1 (without image size, version, checksum, quaternion or
warning kinds) still load.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import replace
from pathlib import Path

import numpy as np

from selfcal._version import __version__
from selfcal.errors import InputError
from selfcal.io.output import write_text
from selfcal.io.structured import read_structured_file
from selfcal.records import RecordError
from selfcal.plain import number_problem
from selfcal.camera import MAX_PIXELS, DistortionModel
from selfcal.result import Calibration, Method, Verdict
from selfcal.session import Setup
from selfcal.units import LENGTH_UNITS_IN_MM

RESULT_FORMAT = "selfcal-result/1"
#: Distortion coefficients beyond this are no lens's.
MAX_DISTORTION = 1e6
#: The fields whose value is one of a list of names, and the names.
CHOICES = {"method": [m.value for m in Method], "setup": [v.value for v in Setup],
           "verdict": [v.value for v in Verdict]}
#: The hand-eye parameters every covariance holds.
HAND_EYE = (*(f"rotation_{a}_deg" for a in "xyz"), *(f"translation_{a}" for a in "xyz"))


def file_sha256(path: str | Path) -> str | None:
    """The SHA-256 of a file's bytes, or None when it cannot be read."""
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError:
        return None


def result_to_dict(calibration: Calibration, *, session: str | None = None) -> dict:
    """The ``selfcal-result/1`` object of a calibration of the session file ``session`` (default: the file
    the calibration's session was read from)."""
    session = session if session is not None else calibration.session_source
    return {"format": RESULT_FORMAT, "selfcal_version": __version__, "session": session,
            "session_sha256": None if session is None else file_sha256(session), **calibration.to_dict()}


def save_result(calibration: Calibration, path: str | Path, *, session: str | None = None) -> None:
    """Write a ``selfcal-result/1`` JSON file (what ``selfcal solve --json`` prints, indented)."""
    write_text(path, json.dumps(result_to_dict(calibration, session=session), indent=1) + "\n")


def result_from_dict(data: object, *, source: str = "<result>") -> Calibration:
    """Validate parsed result content (see :func:`load_result`)."""
    if not isinstance(data, dict) or data.get("format") != RESULT_FORMAT:
        found = data.get("format") if isinstance(data, dict) else type(data).__name__
        raise InputError(f"{source}: not a {RESULT_FORMAT} file (format {found!r}); write one with "
                         "'selfcal solve SESSION --json > result.json'")
    problem = _type_problem(data)
    oversized = number_problem(data)
    if problem is None and oversized is not None:
        problem = (oversized, "a number a float can hold")
    if problem is not None:
        raise InputError(f"{source}: a {RESULT_FORMAT} file, but its field {problem[0]!r} must be {problem[1]}; "
                         "write it anew with 'selfcal solve SESSION --json'")
    try:
        calibration = Calibration.from_dict(data)
    except RecordError as error:
        raise InputError(f"{source}: a {RESULT_FORMAT} file, but its field {error.args[0]!r} must be {error.args[1]}; "
                         "write it anew with 'selfcal solve SESSION --json'") from None
    except (KeyError, TypeError, ValueError, IndexError, AttributeError, OverflowError) as error:
        field = error.args[0] if isinstance(error, KeyError) and error.args else str(error)[:120]
        raise InputError(f"{source}: a {RESULT_FORMAT} file, but its field {field!r} is missing or malformed; "
                         "write it anew with 'selfcal solve SESSION --json'") from None
    problem = result_problem(calibration)
    if problem is None and not isinstance(data.get("session"), (str, type(None))):
        problem = ("session", "a path or null")
    if problem is not None:
        raise InputError(f"{source}: a {RESULT_FORMAT} file, but its field {problem[0]!r} must be {problem[1]}; "
                         "write it anew with 'selfcal solve SESSION --json'")
    return replace(calibration, session_source=data.get("session"))


def _is_number(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _type_problem(data: dict) -> tuple[str, str] | None:
    """The first top-level field of a result whose JSON type is wrong, as ``(field, what it must be)``, or None."""
    mount = "T_base_camera" if data.get("setup") == "eye-to-hand" else "T_flange_camera"
    intrinsics = data.get("intrinsics")
    if not isinstance(intrinsics, dict) or not all(_is_number(v) for v in intrinsics.values()):
        return "intrinsics", "a mapping of fu, fv, skew, u0, v0 to numbers"
    matrix = data.get(mount)
    if not (isinstance(matrix, list) and len(matrix) == 4 and all(isinstance(row, list) and len(row) == 4
                                                                  and all(map(_is_number, row)) for row in matrix)):
        return mount, "a 4 x 4 matrix (a list of four rows of four numbers)"
    units = data.get("units")
    if not isinstance(units, dict) or not all(isinstance(v, str) for v in units.values()):
        return "units", "{length: mm|m, angle: deg}"
    for field, kind, what in (("stations", dict, "a mapping of the motion groups to station names"),
                              ("distortion", (dict, type(None)), "a mapping of coefficients to numbers"),
                              ("covariance", (dict, type(None)), "{parameters, matrix, condition} or null"),
                              ("image_size", (list, type(None)), "[width, height]"),
                              ("verdict_reasons", (list, type(None)), "a list of texts"),
                              ("warnings", (list, type(None)), "a list of texts")):
        if not isinstance(data.get(field, None if field != "stations" else {}), kind):
            return field, what
    for field, names in CHOICES.items():
        if field in data and not (data[field] is None and field == "verdict") and data[field] not in names:
            return field, " or ".join(names)
    distortion = data.get("distortion") or {}
    if distortion.get("model", "none") not in [m.value for m in DistortionModel]:
        return "distortion.model", " or ".join(m.value for m in DistortionModel)
    if not all(_is_number(v) or v is None for k, v in distortion.items() if k in ("k1", "k2", "p1", "p2")):
        return "distortion", "a mapping of coefficients to numbers"
    size = data.get("image_size")
    if size is not None and not all(isinstance(v, int) and not isinstance(v, bool) for v in size):
        return "image_size", "[width, height], two positive whole numbers"
    return None


def result_problem(calibration: Calibration) -> tuple[str, str] | None:
    """The first field of a read calibration that no calibration can hold, as ``(field, what it must be)``, or None:
    what every export and the report rely on (finite numbers, a rigid hand-eye transform, positive focal lengths
    and image size, a known unit, shapes that fit one another)."""
    intrinsics = calibration.intrinsics
    values = [intrinsics.fu, intrinsics.fv, intrinsics.skew, intrinsics.u0, intrinsics.v0]
    if not all(isinstance(v, float) and np.isfinite(v) for v in values):
        return "intrinsics", "five finite numbers (fu, fv, skew, u0, v0)"
    if intrinsics.fu <= 0 or intrinsics.fv <= 0:
        return "intrinsics", "positive focal lengths fu and fv"
    if max(map(abs, values)) > MAX_PIXELS:
        return "intrinsics", f"pixels of a camera (at most {MAX_PIXELS:.0e})"
    T = calibration.T_mount_camera
    mount = f"T_{calibration.mount_frame}_camera"
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        return mount, "a 4 x 4 matrix of finite numbers"
    R = T[:3, :3]
    if (np.abs(R).max() > 2 or not np.allclose(T[3], [0, 0, 0, 1])  # a rotation's entries are within [-1, 1]
            or not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0):
        return mount, "a rigid transform (an orthonormal rotation, last row 0 0 0 1)"
    if not isinstance(calibration.length_unit, str) or calibration.length_unit not in LENGTH_UNITS_IN_MM:
        return "units.length", "mm or m"
    if not np.all(np.abs(calibration.distortion.vector) < MAX_DISTORTION):
        return "distortion", f"finite coefficients (below {MAX_DISTORTION:.0e})"
    size = calibration.image_size
    if size is not None and (len(size) != 2 or min(size) <= 0):
        return "image_size", "[width, height], two positive whole numbers"
    uncertainty = calibration.uncertainty
    if uncertainty is not None:
        names = uncertainty.names
        if not all(isinstance(n, str) for n in names) or len(set(names)) != len(names) or not set(HAND_EYE) <= set(names):
            return "covariance", "parameters: unique names, the hand-eye's " + ", ".join(HAND_EYE) + " among them"
        if uncertainty.covariance.shape != (len(names),) * 2:
            return "covariance", "a square matrix with a row per parameter"
    residuals = calibration.residuals
    if residuals is not None:
        values = [residuals.rms_px, residuals.max_px, *residuals.per_station.values(), *residuals.per_point.values()]
        if not all(np.isnan(v) or 0 <= v < MAX_PIXELS for v in values):  # NaN: a station without observations
            return "residuals", f"residuals in pixels (from 0 to {MAX_PIXELS:.0e})"
    prediction = calibration.prediction
    if prediction is not None:
        spread = [prediction.rms_px_std, prediction.distance_mm, *prediction.per_station.values(),
                  *prediction.per_point.values()]
        if not (0 <= prediction.rms_px < MAX_PIXELS and all(np.isnan(v) or 0 <= v < MAX_PIXELS for v in spread)):
            return "prediction", f"held-out residuals in pixels (from 0 to {MAX_PIXELS:.0e})"
    points = calibration.points_scene
    if points is not None and (points.ndim != 2 or points.shape[1] != 3):
        return f"points_{calibration.points_frame}", "a position [x, y, z] per point"
    if not all(isinstance(r, str) for r in calibration.verdict_reasons):
        return "verdict_reasons", "a list of texts"
    return None


def load_result(path: str | Path) -> Calibration:
    """Read a result file (``selfcal solve --json`` output, one object, or :func:`save_result`'s file).

    Raises
    ------
    InputError
        If the file cannot be read or is not a ``selfcal-result/1`` file.
    """
    path = Path(path)
    try:
        data = read_structured_file(path)
    except InputError:
        lines = [line for line in path.read_text(encoding="utf-8", errors="replace").splitlines() if line.strip()] \
            if path.is_file() else []
        if len(lines) > 1 and all(line.lstrip().startswith("{") and line.rstrip().endswith("}") for line in lines):
            raise InputError(f"{path}: holds {len(lines)} results (one per session of 'selfcal solve --json'); "
                             "write one session's result to a file of its own") from None
        raise
    return result_from_dict(data, source=str(path))
