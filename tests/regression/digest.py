"""What a regression case pins, and how closely.

A case's record (what a command printed or wrote) is reduced to its *digest*: for a calibration the estimates,
their standard errors, the verdict, the warnings' kinds, the residuals, the points and the automatic choices;
for an extraction the image points; for an experiment its table. Two digests are compared

* estimates (intrinsics, distortion coefficients, the hand-eye rotation and translation) within a share of
  their own standard error (:data:`SIGMAS`), or, for the linear methods, which report none, relatively;
* standard errors and other numbers relatively (:data:`RELATIVE`);
* an experiment's statistics within a share of the Cramér-Rao bound beside them;
* words exactly, messages with their numbers masked (the numbers are pinned where they are computed).

So a golden catches a change of behaviour (an estimate that moves by a thousandth of its standard error is not
noise: arithmetic moves it by about a millionth) and passes on another numpy, scipy, BLAS or OpenCV, whose
arithmetic moves the last digits (measured on two builds: at most 1e-8 relative on estimates).
"""

from __future__ import annotations

import math
import re

import numpy as np
from scipy.spatial.transform import Rotation

from selfcal.result import Calibration


#: Estimates agree within this share of their standard error, standard errors and other numbers within
#: this relative difference, plus an absolute floor for round-off around zero.
SIGMAS, RELATIVE, ABSOLUTE = 1e-3, 1e-4, 1e-9
#: Cases whose numbers pass through many robust fits (``--loss huber|cauchy``, extract's Huber rough
#: calibrations that place the template tracker's search windows) or are statistics over hundreds of
#: refinements of the paper's ill-conditioned two-point scene: a fit stops when the cost changes by less than
#: ``ftol`` relative, which fixes the parameters only to about its square root.
LOOSE_CASES = {"rich-refined-huber", "rich-refined-cauchy", "extract-template", "experiment-image-noise",
               "experiment-vs-opencv"}
LOOSE_SIGMAS, LOOSE_RELATIVE = 5e-2, 1e-3
#: Pixel positions of an extraction agree within this (pixels).
PIXELS = 1e-4
LOOSE_PIXELS = 1e-2
#: Cases on rendered images. The renderer's float32 arithmetic rounds a gray level the other way at about
#: 0.007 % of the pixels on another numpy build (measured: numpy 1.26 against 2.4, the same OpenCV), which
#: moves a circle's centre by up to 0.12 px and the calibration by up to 0.8 of its standard errors: a new
#: draw of the image noise, in effect. These pin the tracking (every point found where it was, the same nulls)
#: and the calibration to the measurement's own uncertainty.
RENDERED_CASES = {"extract-circles", "extract-template"}
RENDERED_SIGMAS, RENDERED_RELATIVE, RENDERED_PIXELS = 2.0, 5e-2, 0.25

_NUMBER = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)(e[-+]?\d+)?")


def masked(text: str) -> str:
    """A message with every number replaced by ``#``."""
    return _NUMBER.sub("#", text)


def _plain(values):
    return [None if v is None or not math.isfinite(v) else float(v) for v in values]


def calibration_digest(result: dict) -> dict:
    """The pinned quantities of a ``selfcal-result/1`` object."""
    c = Calibration.from_dict(result)
    fit = c.fit
    digest = {
        "method": str(c.method), "setup": str(c.setup), "length_unit": c.length_unit,
        "verdict": None if c.verdict is None else str(c.verdict),
        "verdict_reasons": [masked(r) for r in c.verdict_reasons],
        "warnings": [[str(w.kind), masked(w.message)] for w in c.warnings],
        "distortion_model": str(c.distortion.model),
        "estimates": {**c.intrinsics.as_dict(), **c.distortion.as_dict(),
                      "rotation_deg": Rotation.from_matrix(c.T_mount_camera[:3, :3]).as_rotvec(degrees=True).tolist(),
                      "translation": c.T_mount_camera[:3, 3].tolist()},
        "std_errors": None if c.uncertainty is None else c.uncertainty.std,
        "residuals": None if c.residuals is None else {"rms_px": c.residuals.rms_px, "max_px": c.residuals.max_px,
                                                       "count": c.residuals.count},
        "points": None if c.points_scene is None else [_plain(p) for p in c.points_scene],
        "downweighted": [[d.station, d.point] for d in c.downweighted],
    }
    if fit is not None:
        digest["fit"] = {"converged": fit.converged, "dof": fit.dof, "noise_estimate_px": fit.noise_estimate_px,
                         "distortion": str(fit.distortion), "start": str(fit.start.kind),
                         "noise_estimates": None if fit.noise is None else
                         {k: getattr(fit.noise, k) for k in ("pixel_px", "position_mm", "rotation_deg")},
                         "outliers": [[o.station, o.point] for o in fit.outliers]}
    return digest


def solve_digest(record: dict) -> dict:
    out = {"exit": record["exit"], "error": masked(record["error"])}
    if "result" in record:
        out["result"] = calibration_digest(record["result"])
    return out


def digest(name: str, record):
    """The digest of case ``name``'s record (see the module docstring)."""
    if name.startswith("experiment-"):
        return record  # the table as it is: rows of strings, compared against their bound
    if isinstance(record, list):  # extract's printed lines
        return [masked(line) for line in record]
    if name.startswith("extract-"):
        out = {"exit": record["exit"], "output": [masked(line) for line in record["output"]],
               "error": masked(record["error"])}
        if "points_px" in record:
            out.update(reference=record["reference"], points_px=record["points_px"], solve=solve_digest(record["solve"]))
        return out
    return solve_digest(record)


class Tolerance:
    """How closely case ``name`` is pinned."""

    def __init__(self, name: str, scale: float = 1.0):
        if name in RENDERED_CASES:
            sigmas, relative, pixels = RENDERED_SIGMAS, RENDERED_RELATIVE, RENDERED_PIXELS
        elif name in LOOSE_CASES:
            sigmas, relative, pixels = LOOSE_SIGMAS, LOOSE_RELATIVE, LOOSE_PIXELS
        else:
            sigmas, relative, pixels = SIGMAS, RELATIVE, PIXELS
        self.sigmas, self.relative, self.pixels = scale * sigmas, scale * relative, scale * pixels

    def close(self, expected: float, actual: float, absolute: float = 0.0) -> bool:
        if math.isnan(expected) and math.isnan(actual):
            return True
        return abs(expected - actual) <= self.relative * max(abs(expected), abs(actual)) + max(absolute, ABSOLUTE)


def differences(name: str, expected, actual, tolerance: Tolerance | None = None) -> list[str]:
    """Where ``actual``'s digest of case ``name`` differs from ``expected``'s beyond the tolerance."""
    tolerance = tolerance or Tolerance(name)
    if name.startswith("experiment-"):
        return _table_differences(name, expected, actual, tolerance)
    return _differences(expected, actual, name, tolerance)


def _differences(expected, actual, where: str, tolerance: Tolerance, pixels: bool = False) -> list[str]:
    """``pixels``: numbers are image positions, pinned absolutely (:data:`PIXELS`)."""
    if isinstance(expected, dict) and isinstance(actual, dict):
        if set(expected) != set(actual):
            return [f"{where}: keys {sorted(set(expected) ^ set(actual))}"]
        if "estimates" in expected and "std_errors" in expected:
            found = _estimate_differences(expected, actual, where, tolerance)
            rest = {k for k in expected if k != "estimates"}
        else:
            found, rest = [], set(expected)
        for key in sorted(rest):
            found += _differences(expected[key], actual[key], f"{where}.{key}", tolerance, key == "points_px")
        return found
    if isinstance(expected, list) and isinstance(actual, list):
        if len(expected) != len(actual):
            return [f"{where}: {len(expected)} items, now {len(actual)}"]
        return [d for i, (e, a) in enumerate(zip(expected, actual))
                for d in _differences(e, a, f"{where}[{i}]", tolerance, pixels)]
    if _is_number(expected) and _is_number(actual):
        close = (abs(expected - actual) <= tolerance.pixels if pixels
                 else tolerance.close(float(expected), float(actual)))
        return [] if close else [f"{where}: {expected!r}, now {actual!r}"]
    return [] if expected == actual else [f"{where}: {expected!r}, now {actual!r}"]


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _estimate_differences(expected: dict, actual: dict, where: str, tolerance: Tolerance) -> list[str]:
    """Estimates within ``tolerance.sigmas`` of the golden standard errors (relatively without them)."""
    e, a, std = expected["estimates"], actual["estimates"], expected["std_errors"] or {}
    found = []
    for name in sorted(set(e) - {"rotation_deg", "translation"}):
        limit = tolerance.sigmas * std[name] if std.get(name) else None
        if not _within(e[name], a[name], limit, tolerance):
            found.append(f"{where}.estimates.{name}: {e[name]!r}, now {a[name]!r}"
                         + (f" ({abs(e[name] - a[name]) / std[name]:.3g} standard errors)" if limit else ""))
    # R_true = R_est exp(omega), omega about the camera axes: the rotation between the two in those axes
    omega = (Rotation.from_rotvec(e["rotation_deg"], degrees=True).inv()
             * Rotation.from_rotvec(a["rotation_deg"], degrees=True)).as_rotvec(degrees=True)
    for axis, value, old, new in zip("xyz", omega, e["translation"], a["translation"]):
        rotation_std, translation_std = std.get(f"rotation_{axis}_deg"), std.get(f"translation_{axis}")
        rotation_limit = tolerance.sigmas * rotation_std if rotation_std else tolerance.relative * 1e-2
        if not abs(value) <= rotation_limit:
            found.append(f"{where}.estimates.rotation about {axis}: moved {value:.3g} deg")
        if not _within(old, new, tolerance.sigmas * translation_std if translation_std else None, tolerance):
            found.append(f"{where}.estimates.translation_{axis}: {old!r}, now {new!r}")
    return found


def _within(old, new, limit, tolerance: Tolerance) -> bool:
    if old is None or new is None:
        return old is None and new is None
    if limit is not None:
        return abs(old - new) <= limit + ABSOLUTE
    return tolerance.close(old, new)


#: Columns of an experiment's table that are statistics of an estimate's error, pinned against its bound.
STATISTICS = ("rms", "mean_abs", "mean_signed", "median", "p95")


def _table_differences(name: str, expected: list, actual: list, tolerance: Tolerance) -> list[str]:
    if len(expected) != len(actual):
        return [f"{name}: {len(expected)} rows, now {len(actual)}"]
    found = []
    for i, (e, a) in enumerate(zip(expected, actual)):
        if set(e) != set(a):
            found.append(f"{name}[{i}]: columns {sorted(set(e) ^ set(a))}")
            continue
        bound = float(e["crlb"]) if e.get("crlb") not in (None, "", "nan") else np.nan
        for column in sorted(e):
            old, new = e[column], a[column]
            try:
                old_value, new_value = float(old), float(new)
            except (TypeError, ValueError):
                if old != new:
                    found.append(f"{name}[{i}].{column}: {old!r}, now {new!r}")
                continue
            if column in STATISTICS and np.isfinite(bound):
                close = abs(old_value - new_value) <= tolerance.sigmas * bound + ABSOLUTE
            else:
                close = tolerance.close(old_value, new_value)
            if not close:
                found.append(f"{name}[{i}].{column}: {old!r}, now {new!r}")
    return found
