"""Pinhole camera intrinsics, lens distortion and the one projection of base-frame points to pixels.

Pixels are ``(u, v)`` = (column, row) with the origin at the centre of the top-left pixel (OpenCV's
convention). The camera frame has x to the right, y down and z forward along the optical axis.
"""

from __future__ import annotations

from dataclasses import dataclass
from selfcal._compat import StrEnum

import numpy as np

from selfcal.errors import parse_choice


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics in pixels: ``K = [[fu, skew, u0], [0, fv, v0], [0, 0, 1]]`` (the paper's eq. 2)."""

    fu: float
    fv: float
    skew: float
    u0: float
    v0: float

    @property
    def K(self) -> np.ndarray:
        """The 3x3 camera matrix."""
        return np.array([[self.fu, self.skew, self.u0], [0.0, self.fv, self.v0], [0.0, 0.0, 1.0]])

    @classmethod
    def from_K(cls, K: np.ndarray) -> Intrinsics:
        """Read the five parameters from an upper-triangular 3x3 ``K`` with ``K[2, 2] = 1``."""
        K = np.asarray(K, dtype=float)
        return cls(fu=float(K[0, 0]), fv=float(K[1, 1]), skew=float(K[0, 1]), u0=float(K[0, 2]), v0=float(K[1, 2]))

    def as_dict(self) -> dict[str, float]:
        """The parameters by name, as plain floats."""
        return {name: float(getattr(self, name)) for name in ("fu", "fv", "skew", "u0", "v0")}


class DistortionModel(StrEnum):
    """Which of OpenCV's lens distortion coefficients a calibration estimates."""

    NONE = "none"
    K1 = "k1"
    K1K2 = "k1k2"
    K1K2P1P2 = "k1k2p1p2"

    @property
    def names(self) -> tuple[str, ...]:
        """The free coefficients, in OpenCV's order: the model's name read two letters at a time."""
        return () if self == DistortionModel.NONE else tuple(self.value[i:i + 2] for i in range(0, len(self.value), 2))

    @classmethod
    def parse(cls, value: str) -> DistortionModel:
        """The model named ``value``; an :class:`InputError` naming the choices otherwise."""
        return parse_choice(cls, value, "distortion model")


#: OpenCV's first four distortion coefficients, in its order.
COEFFICIENT_NAMES = ("k1", "k2", "p1", "p2")
#: No camera has a focal length, principal point or image side beyond this many pixels: a larger number is a
#: mistake (or an attack), refused where it is read.
MAX_PIXELS = 1e7


@dataclass(frozen=True)
class Distortion:
    """A lens distortion: its model and coefficients (OpenCV's radial-tangential model, ``k3 = 0``).

    Attributes
    ----------
    model : DistortionModel
        Which coefficients were free; the others are 0.
    k1, k2, p1, p2 : float
    """

    model: DistortionModel = DistortionModel.NONE
    k1: float = 0.0
    k2: float = 0.0
    p1: float = 0.0
    p2: float = 0.0

    @classmethod
    def from_dict(cls, coefficients: dict[str, float] | None, model: DistortionModel | str | None = None) -> Distortion:
        """From named coefficients (missing ones are 0); the model defaults to the one that names them all."""
        coefficients = dict(coefficients or {})
        if model is None:
            model = next((m for m in DistortionModel if set(coefficients) <= set(m.names)), None)
            if model is None:
                raise ValueError(f"distortion coefficients {sorted(map(str, coefficients))}: the coefficients are "
                                 f"{', '.join(COEFFICIENT_NAMES)}")
        return cls(DistortionModel(model), **{n: float(coefficients.get(n, 0.0)) for n in COEFFICIENT_NAMES})

    @property
    def vector(self) -> np.ndarray:
        """OpenCV's ``[k1, k2, p1, p2]``, shape (4,)."""
        return np.array([self.k1, self.k2, self.p1, self.p2])

    def as_dict(self) -> dict[str, float]:
        """The model's free coefficients by name (empty for ``none``)."""
        return {name: float(getattr(self, name)) for name in self.model.names}


def distortion_vector(distortion: Distortion | dict[str, float] | None) -> np.ndarray:
    """OpenCV's ``[k1, k2, p1, p2]`` from a :class:`Distortion` or named coefficients (missing ones are 0)."""
    if isinstance(distortion, Distortion):
        return distortion.vector
    distortion = distortion or {}
    return np.array([float(distortion.get(name, 0.0)) for name in COEFFICIENT_NAMES])


def project(K: np.ndarray, distortion: Distortion | np.ndarray | None, T_camera_base: np.ndarray,
            points_base: np.ndarray, *, behind: str = "nan") -> np.ndarray:
    """Pixels of base-frame points seen by cameras at ``T_camera_base``: the one projection of selfcal.

    ``p_camera = T_camera_base @ p_base``, ``(x, y) = p_camera[:2] / z``, OpenCV's distortion, then ``K``.
    The simulator keeps an independent copy (:meth:`selfcal.sim.world.World.project`) on purpose.

    Parameters
    ----------
    K : numpy.ndarray, shape (3, 3)
    distortion : Distortion or numpy.ndarray of shape (4,) or None
    T_camera_base : numpy.ndarray, shape (..., 4, 4)
    points_base : numpy.ndarray, shape (N, 3)
    behind : {"nan", "project"}
        What a point on or behind a camera's image plane gives: NaN (it cannot be seen), or the pixel the
        formula gives all the same (a residual that tells how wrong a calibration is).

    Returns
    -------
    numpy.ndarray, shape (..., N, 2)
    """
    if isinstance(distortion, Distortion):
        coefficients = distortion.vector
    else:
        coefficients = np.zeros(4) if distortion is None else np.asarray(distortion, dtype=float)
    T_camera_base = np.asarray(T_camera_base, dtype=float)
    p = np.einsum("...ij,nj->...ni", T_camera_base[..., :3, :3], points_base) + T_camera_base[..., None, :3, 3]
    with np.errstate(invalid="ignore", divide="ignore"):
        xy = p[..., :2] / p[..., 2:3]
    pixels = normalized_to_pixels(K, distort_normalized(xy, coefficients))
    if behind == "nan":
        pixels[~(p[..., 2] > 0)] = np.nan
    return pixels


def _radial(xy: np.ndarray, k1: float, k2: float):
    """``x, y, r^2`` and the radial factor ``1 + k1 r^2 + k2 r^4`` of normalised coordinates ``(..., 2)``."""
    x, y = xy[..., 0], xy[..., 1]
    r2 = x * x + y * y
    return x, y, r2, 1.0 + k1 * r2 + k2 * r2 * r2


def distort_normalized(xy: np.ndarray, coefficients: np.ndarray) -> np.ndarray:
    """Apply OpenCV's radial-tangential model to normalised image coordinates ``(..., 2)``.

    ``coefficients`` is ``[k1, k2, p1, p2]``:
    ``x_d = x (1 + k1 r^2 + k2 r^4) + 2 p1 x y + p2 (r^2 + 2 x^2)``, and likewise for ``y`` with ``p1``
    and ``p2`` exchanged.
    """
    k1, k2, p1, p2 = coefficients
    x, y, r2, radial = _radial(xy, k1, k2)
    xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
    yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
    return np.stack([xd, yd], axis=-1)


def pixels_to_normalized(K: np.ndarray, pixels: np.ndarray) -> np.ndarray:
    """Normalised image coordinates ``(..., 2)`` of pixels ``(..., 2)`` (inverse of ``K``, no distortion)."""
    fu, skew, u0 = K[0]
    fv, v0 = K[1, 1], K[1, 2]
    y = (pixels[..., 1] - v0) / fv
    x = (pixels[..., 0] - u0 - skew * y) / fu
    return np.stack([x, y], axis=-1)


def normalized_to_pixels(K: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Pixels ``(..., 2)`` of normalised image coordinates ``(..., 2)``."""
    x, y = xy[..., 0], xy[..., 1]
    return np.stack([K[0, 0] * x + K[0, 1] * y + K[0, 2], K[1, 1] * y + K[1, 2]], axis=-1)


def distortion_jacobian(xy: np.ndarray, coefficients: np.ndarray) -> np.ndarray:
    """``d(x_d, y_d) / d(x, y)`` of :func:`distort_normalized`, shape ``(..., 2, 2)``."""
    k1, k2, p1, p2 = coefficients
    x, y, r2, radial = _radial(xy, k1, k2)
    dr = k1 + 2.0 * k2 * r2
    J = np.empty(xy.shape[:-1] + (2, 2))
    J[..., 0, 0] = radial + 2 * x * x * dr + 2 * p1 * y + 6 * p2 * x
    J[..., 0, 1] = 2 * x * y * dr + 2 * p1 * x + 2 * p2 * y
    J[..., 1, 0] = J[..., 0, 1]
    J[..., 1, 1] = radial + 2 * y * y * dr + 6 * p1 * y + 2 * p2 * x
    return J


def undistort_normalized(distorted: np.ndarray, coefficients: np.ndarray, iterations: int = 20,
                         tolerance: float = 1e-12) -> np.ndarray:
    """Invert :func:`distort_normalized` by Newton's method; NaN where the lens model has no inverse
    (beyond the radius where strong barrel distortion folds back)."""
    distorted = np.asarray(distorted, dtype=float)
    if not np.any(coefficients):
        return distorted.copy()
    flat = distorted.reshape(-1, 2)
    xy = flat.copy()
    active = np.flatnonzero(np.all(np.isfinite(flat), axis=1))
    for _ in range(iterations):
        if active.size == 0:
            break
        current = xy[active]
        residual = distort_normalized(current, coefficients) - flat[active]
        J = distortion_jacobian(current, coefficients)
        det = J[:, 0, 0] * J[:, 1, 1] - J[:, 0, 1] * J[:, 1, 0]
        with np.errstate(divide="ignore", invalid="ignore"):
            current[:, 0] -= (J[:, 1, 1] * residual[:, 0] - J[:, 0, 1] * residual[:, 1]) / det
            current[:, 1] -= (J[:, 0, 0] * residual[:, 1] - J[:, 1, 0] * residual[:, 0]) / det
        xy[active] = current
        active = active[~(np.abs(residual).max(axis=1) <= tolerance)]
    with np.errstate(invalid="ignore"):
        bad = ~(np.abs(distort_normalized(xy, coefficients) - flat).max(axis=-1) < 1e-9)
        bad |= ~(np.linalg.det(distortion_jacobian(xy, coefficients)) > 0)
    xy[bad] = np.nan
    return xy.reshape(distorted.shape)


def undistort_pixels(K: np.ndarray, coefficients: np.ndarray, pixels: np.ndarray) -> np.ndarray:
    """Remove lens distortion from pixels ``(..., 2)``: the pixels an ideal pinhole camera ``K`` would see
    (NaN where the lens model has no inverse)."""
    pixels = np.asarray(pixels, dtype=float)
    if not np.any(coefficients):
        return pixels.copy()
    return normalized_to_pixels(K, undistort_normalized(pixels_to_normalized(K, pixels), coefficients))
