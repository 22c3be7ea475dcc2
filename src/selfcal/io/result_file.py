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

from selfcal._version import __version__
from selfcal.errors import InputError
from selfcal.io.structured import read_structured_file
from selfcal.records import RecordError
from selfcal.result import Calibration

RESULT_FORMAT = "selfcal-result/1"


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
    path = Path(path)
    try:
        path.write_text(json.dumps(result_to_dict(calibration, session=session), indent=1) + "\n")
    except OSError as error:
        raise InputError(f"{path}: cannot write the result ({error.strerror or error})") from None


def result_from_dict(data: object, *, source: str = "<result>") -> Calibration:
    """Validate parsed result content (see :func:`load_result`)."""
    if not isinstance(data, dict) or data.get("format") != RESULT_FORMAT:
        found = data.get("format") if isinstance(data, dict) else type(data).__name__
        raise InputError(f"{source}: not a {RESULT_FORMAT} file (format {found!r}); write one with "
                         "'selfcal solve SESSION --json > result.json'")
    try:
        calibration = Calibration.from_dict(data)
    except RecordError as error:
        raise InputError(f"{source}: a {RESULT_FORMAT} file, but its field {error.args[0]!r} must be {error.args[1]}; "
                         "write it anew with 'selfcal solve SESSION --json'") from None
    except (KeyError, TypeError, ValueError, IndexError) as error:
        field = error.args[0] if isinstance(error, KeyError) else error
        raise InputError(f"{source}: a {RESULT_FORMAT} file, but its field {field!r} is missing or malformed; "
                         "write it anew with 'selfcal solve SESSION --json'") from None
    return replace(calibration, session_source=data.get("session"))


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
