"""The Fisher information that each candidate station adds, and the design criterion on the bound.

The calibration parameters and the scene points (the :class:`~selfcal.solvers.engine.model.ReprojectionModel`
layout, ``n = n_calibration + 3 N``) are shared by all stations, so a design's information is the sum of
its stations' ``(n, n)`` blocks. With robot noise every station also has its own pose correction with a
Gaussian prior; it is eliminated station by station (a Schur complement), so the sum still holds. The
Cramér-Rao covariance of the calibration is the calibration block of the inverse of that sum.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from selfcal.errors import InputError
from selfcal.planning.guesses import Guesses
from selfcal.session import scene_mount_poses
from selfcal.solvers.engine.model import ModelSpec, Observations, ReprojectionModel
from selfcal.solvers.engine.uncertainty import reporting_names

#: Added to the unit diagonal of the column-scaled information so that a design which leaves a parameter
#: undetermined gets a huge variance instead of a failed inversion.
RIDGE = 1e-10


def station_information(guesses: Guesses, T_scene_mount: np.ndarray, spec: ModelSpec,
                        visible: np.ndarray | None = None) -> np.ndarray:
    """Each station's Fisher information about the calibration and the points, ``(C, n, n)``.

    Parameters
    ----------
    guesses : Guesses
        The truth the information is evaluated at.
    T_scene_mount : numpy.ndarray, shape (C, 4, 4)
        The stations' mount poses in the scene frame, millimetres.
    spec : ModelSpec
        Free parameters and noise (robot noise in millimetres and radians); its setup is the guesses'.
    visible : numpy.ndarray of bool, shape (C, N), optional
        Which points each station sees (default: all).
    """
    C, N = len(T_scene_mount), len(guesses.points_camera)
    visible = np.ones((C, N), dtype=bool) if visible is None else np.asarray(visible, dtype=bool)
    station, point = np.divmod(np.arange(C * N), N)
    observations = Observations(station, point, np.zeros((C * N, 2)), scene_mount_poses(T_scene_mount, guesses.setup),
                                N)
    model = ReprojectionModel(replace(spec, setup=guesses.setup), observations, guesses.T_mount_camera[:3, :3])
    x = model.pack(guesses.K, guesses.distortion, guesses.T_mount_camera, guesses.points_scene)
    blocks = model.jacobian_blocks(x)
    n_cal = model.n_calibration
    rows = np.zeros((C * N, 2, n_cal + 3 * N))
    rows[:, :, :n_cal] = blocks.calibration
    rows[np.arange(C * N)[:, None], :, n_cal + 3 * point[:, None] + np.arange(3)] = np.swapaxes(blocks.point, 1, 2)
    rows *= visible.reshape(-1)[:, None, None]
    A = rows.reshape(C, 2 * N, -1)  # whitened rows of every station
    if blocks.pose is not None:
        # eliminating the pose correction leaves A^T (I + J_p P^-1 J_p^T)^-1 A
        J_pose = (blocks.pose * visible.reshape(-1)[:, None, None]).reshape(C, 2 * N, 6)
        middle = np.eye(2 * N) + (J_pose / blocks.prior ** 2) @ np.swapaxes(J_pose, 1, 2)
        return np.swapaxes(A, 1, 2) @ np.linalg.solve(middle, A)
    return np.swapaxes(A, 1, 2) @ A


def _scaled_inverse(matrix: np.ndarray) -> np.ndarray:
    """The inverse of symmetric ``(..., m, m)`` after scaling to a unit diagonal, with :data:`RIDGE` added."""
    scale = 1.0 / np.sqrt(np.maximum(np.diagonal(matrix, axis1=-2, axis2=-1), 1e-300))
    scaled = matrix * scale[..., :, None] * scale[..., None, :] + RIDGE * np.eye(matrix.shape[-1])
    return np.linalg.inv(scaled) * scale[..., :, None] * scale[..., None, :]


def calibration_covariances(information: np.ndarray, n_calibration: int, *, points_coupled: bool = True) -> np.ndarray:
    """The calibration block of the inverse of each information matrix ``(..., n, n)``, ``(..., c, c)``
    (model units: radians for the rotation).

    With ``points_coupled=False`` (exact robot poses: no two points share a row, so the point-point blocks off
    the diagonal are zero) the points are eliminated 3 x 3 block by block before the ``c x c`` inverse, which
    is exact and much faster with many points.
    """
    c = n_calibration
    if points_coupled:
        return _scaled_inverse(information)[..., :c, :c]
    N = (information.shape[-1] - c) // 3
    index = c + 3 * np.arange(N)[:, None] + np.arange(3)  # (N, 3)
    V = information[..., index[:, :, None], index[:, None, :]]  # (..., N, 3, 3)
    W = np.moveaxis(information[..., :c, index], -3, -2)  # (..., N, c, 3)
    reduced = information[..., :c, :c] - (W @ _scaled_inverse(V) @ np.swapaxes(W, -1, -2)).sum(axis=-3)
    return _scaled_inverse(reduced)


#: Default accuracy the criterion weighs the parameters by: what each parameter's standard error is divided by.
DEFAULT_TARGET = "rot=0.05deg,t=1mm,fu=0.2%,fv=0.2%,u0=2px,v0=2px"
_TARGET_UNITS = {"rot": ("deg",), "t": ("mm", "m"), "fu": ("px", "%"), "fv": ("px", "%"), "u0": ("px", "%"),
                 "v0": ("px", "%")}


#: The standard errors a target may ask for, in its units (degrees, millimetres, pixels, percent).
TARGET_RANGE = (1e-9, 1e6)


@dataclass(frozen=True)
class Target:
    """Standard errors a plan aims at, by quantity: ``rot`` (the hand-eye rotation angle's RMS, degrees),
    ``t`` (the hand-eye translation's RMS, millimetres), ``fu``, ``fv``, ``u0``, ``v0`` (pixels)."""

    std: dict

    @classmethod
    def parse(cls, text: str, fu_px: float) -> Target:
        """``rot=0.05deg,t=1mm,fu=0.2%`` (``%`` of the guessed fu; ``m`` for metres)."""
        std = {}
        for item in (part.strip() for part in text.split(",") if part.strip()):
            key, sep, value = item.partition("=")
            key = key.strip()
            if not sep or key not in _TARGET_UNITS:
                raise InputError(f"--target-std: {item!r} is not QUANTITY=VALUE with QUANTITY one of "
                                 f"{', '.join(_TARGET_UNITS)} (for example {DEFAULT_TARGET})")
            unit = next((u for u in sorted(_TARGET_UNITS[key], key=len, reverse=True) if value.endswith(u)), None)
            if unit is None:
                raise InputError(f"--target-std: {item!r} needs a unit: {' or '.join(_TARGET_UNITS[key])}")
            try:
                number = float(value[: -len(unit)])
            except ValueError:
                raise InputError(f"--target-std: {item!r}: {value[:-len(unit)]!r} is not a number") from None
            if not TARGET_RANGE[0] <= number <= TARGET_RANGE[1]:
                raise InputError(f"--target-std: {item!r}: the standard error must be between {TARGET_RANGE[0]:g} and "
                                 f"{TARGET_RANGE[1]:g}")
            if key in std:
                raise InputError(f"--target-std: {key} is given twice; give each quantity once")
            std[key] = float(number * {"%": fu_px / 100, "m": 1000.0}.get(unit, 1.0))
        if not std:
            raise InputError(f"--target-std: no quantity given (for example {DEFAULT_TARGET})")
        return cls(std)

    def weights(self, spec: ModelSpec) -> np.ndarray:
        """Weights ``(c,)`` of the calibration variances (model units) whose sum is the criterion:
        ``sum (std / target)^2`` over the target's quantities."""
        names = spec.calibration_names
        w = np.zeros(len(names))
        for key, std in self.std.items():
            if key == "rot":
                index, factor = [names.index(f"rotation_{a}") for a in "xyz"], np.degrees(1.0) ** 2
            elif key == "t":
                index, factor = [names.index(f"translation_{a}") for a in "xyz"], 1.0
            else:
                index, factor = [names.index(key)], 1.0
            w[index] = factor / std ** 2
        return w

    @staticmethod
    def reported_name(key: str) -> str:
        """The name under which :func:`reported_std` gives a target quantity."""
        return {"rot": "rotation_deg", "t": "translation"}.get(key, key)

    def reached(self, std: dict) -> dict:
        """The reached standard error of each target quantity (the units of :attr:`std`)."""
        return {key: std[self.reported_name(key)] for key in self.std}


def reported_std(covariance: np.ndarray, spec: ModelSpec) -> dict:
    """Standard errors by reported name (rotations in degrees), with ``rotation_deg`` and ``translation``
    (RMS of the angle and of the length)."""
    names = reporting_names(spec)
    variance = np.diag(covariance).copy()
    rotation = [i for i, n in enumerate(names) if n.startswith("rotation_")]
    variance[rotation] *= np.degrees(1.0) ** 2
    std = dict(zip(names, np.sqrt(np.clip(variance, 0, None)).tolist()))
    std["rotation_deg"] = float(np.sqrt(variance[rotation].sum()))
    std["translation"] = float(np.sqrt(variance[[i for i, n in enumerate(names) if n.startswith("translation_")]].sum()))
    return std
