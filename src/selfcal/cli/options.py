"""Priors from the command line: ``--prior-intrinsics fu,fv,u0,v0`` and ``--prior-mount``.

``--prior-mount`` is either ``CONVENTION:v1,v2,...`` (a ``T_flange_camera`` written in any pose
convention, in the session's units), or the path of a ``selfcal-result/1`` file whose
``T_flange_camera`` (converted to the session's length unit) is used.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from selfcal.errors import InputError
from selfcal.geometry import pose_to_transform
from selfcal.io.session_file import read_structured_file
from selfcal.session import Session
from selfcal.solvers.refine import Prior
from selfcal.units import LENGTH_UNITS_IN_MM


def _numbers(text: str, count: int | None, what: str) -> list[float]:
    try:
        values = [float(v) for v in text.replace(";", ",").split(",") if v.strip()]
    except ValueError:
        raise InputError(f"{what}: {text!r} is not a comma-separated list of numbers") from None
    if count is not None and len(values) != count:
        raise InputError(f"{what}: expected {count} numbers, got {len(values)}")
    if not np.all(np.isfinite(values)):
        raise InputError(f"{what}: NaN or infinity in {text!r}")
    return values


def parse_prior_intrinsics(text: str) -> np.ndarray:
    """``fu,fv,u0,v0`` in pixels to a camera matrix (skew 0)."""
    fu, fv, u0, v0 = _numbers(text, 4, "--prior-intrinsics")
    if fu <= 0 or fv <= 0:
        raise InputError(f"--prior-intrinsics: focal lengths must be positive, got fu={fu}, fv={fv}")
    return np.array([[fu, 0.0, u0], [0.0, fv, v0], [0.0, 0.0, 1.0]])


def parse_prior_mount(text: str, session: Session, angle_unit: str = "deg") -> np.ndarray:
    """A ``T_flange_camera`` from ``CONVENTION:values`` or a result file, in the session's length unit."""
    path = Path(text)
    if path.is_file():
        data = read_structured_file(path)
        if not isinstance(data, dict) or data.get("format") != "selfcal-result/1":
            raise InputError(f"--prior-mount: {path} is not a selfcal-result/1 file")
        T = np.asarray(data["T_flange_camera"], dtype=float)
        unit = data.get("units", {}).get("length")
        if unit not in LENGTH_UNITS_IN_MM:
            raise InputError(f"--prior-mount: {path} names no length unit")
        T[:3, 3] *= LENGTH_UNITS_IN_MM[unit] / LENGTH_UNITS_IN_MM[session.length_unit]
        return T
    convention, sep, values = text.partition(":")
    if not sep:
        raise InputError(f"--prior-mount: {text!r} is neither a result file nor CONVENTION:v1,v2,... "
                         "(for example xyz_rotvec:57.7,-33.9,-42.3,0.1,0.5,90.6)")
    try:
        return pose_to_transform(_numbers(values, None, "--prior-mount"), convention,
                                 degrees=angle_unit == "deg")
    except InputError as error:
        raise InputError(f"--prior-mount: {error}") from None


def parse_prior(session: Session, intrinsics: str | None, mount: str | None,
                angle_unit: str = "deg") -> Prior | None:
    """Both priors, or None when neither is given."""
    if intrinsics is None and mount is None:
        return None
    if intrinsics is None or mount is None:
        raise InputError("give both --prior-intrinsics and --prior-mount to start from a prior")
    return Prior(K=parse_prior_intrinsics(intrinsics), T_flange_camera=parse_prior_mount(mount, session, angle_unit))
