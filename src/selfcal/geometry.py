"""Rigid transforms and the pose conventions that robot controllers write.

Every transform is a 4x4 homogeneous matrix named ``T_<to>_<from>``: ``p_to = T_to_from @ p_from``, so
compositions cancel (``T_base_camera = T_base_flange @ T_flange_camera``). Stacks are ``(N, 4, 4)``.
The conversions between rotation matrices, rotation vectors and quaternions are written here, vectorised (the
same formulas as :mod:`scipy.spatial.transform`, which ``tests/core/test_geometry.py`` checks them against):
importing scipy.spatial takes 0.45 s, longer than the import of everything else ``selfcal solve`` needs
(docs/benchmarks.md, the CLI start). Euler angles still go through scipy, imported where they are used.
``docs/conventions.md`` maps each pose convention to the vendors and tools that use it.
"""

from __future__ import annotations

import math
import re
import warnings
from dataclasses import dataclass

import numpy as np

from selfcal.errors import InputError, InputWarning

#: Vendor pose formats and the generic convention each one is (see docs/conventions.md for sources).
VENDOR_ALIASES: dict[str, str] = {
    "kuka_abc": "xyz_euler_ZYX",  # X Y Z A B C, R = Rz(A) Ry(B) Rx(C)
    "fanuc_wpr": "xyz_euler_xyz",  # X Y Z W P R, R = Rz(R) Ry(P) Rx(W)
    "abb_quat": "xyz_quat_wxyz",  # x y z q1 q2 q3 q4, q1 the scalar part
    "ur_rotvec": "xyz_rotvec",  # x y z rx ry rz, rotation vector (axis times angle)
}

#: Conventions without parameters; ``xyz_euler_<seq>`` adds any scipy Euler sequence.
BASIC_CONVENTIONS: tuple[str, ...] = ("matrix", "xyz_quat_wxyz", "xyz_quat_xyzw", "xyz_rotvec")

#: How far a quaternion's norm may be from 1 (printed quaternions are rounded) before it is refused.
QUATERNION_NORM_TOLERANCE = 1e-3

#: How far ``R.T @ R`` may be from the identity for a written rotation matrix to be taken as it is; beyond it (a
#: matrix printed with five or six digits) it is replaced by the nearest rotation, with a warning.
MATRIX_ORTHONORMALITY_TOLERANCE = 1e-5
#: Beyond this a written rotation matrix is refused: not a rounded rotation but a wrong one.
MATRIX_REPAIR_TOLERANCE = 1e-2

#: The modifier ending a convention name when the poses are written the other way round, ``T_flange_base``.
INVERSE_SUFFIX = ":inverse"

#: Largest magnitude accepted in a pose's rotation part (an angle in degrees or radians, a quaternion).
MAX_POSE_ANGLE = 1e6

_EULER_PATTERN = re.compile(r"^xyz_euler_([xyzXYZ]{3})$")


@dataclass(frozen=True)
class PoseConvention:
    """How one pose is written as a flat list of numbers.

    Attributes
    ----------
    name : str
        The name as written in the file (a vendor alias stays an alias).
    kind : str
        ``"matrix"``, ``"quat_wxyz"``, ``"quat_xyzw"``, ``"rotvec"`` or ``"euler"``.
    euler_seq : str or None
        The scipy Euler sequence for ``kind == "euler"`` (uppercase: rotating axes; lowercase: fixed axes).
    inverse : bool
        The numbers are the inverse pose, ``T_flange_base`` (the name ends in ``:inverse``).
    """

    name: str
    kind: str
    euler_seq: str | None = None
    inverse: bool = False

    @property
    def size(self) -> int:
        """Number of values in one pose."""
        return {"matrix": 16, "quat_wxyz": 7, "quat_xyzw": 7}.get(self.kind, 6)

    @property
    def uses_angle_unit(self) -> bool:
        """Whether the file's angle unit applies to this convention's values."""
        return self.kind in ("rotvec", "euler")


def parse_pose_convention(name: str) -> PoseConvention:
    """Parse a ``pose_convention`` name.

    Parameters
    ----------
    name : str
        ``matrix``, ``xyz_quat_wxyz``, ``xyz_quat_xyzw``, ``xyz_rotvec``, ``xyz_euler_<seq>`` or a
        vendor alias (``kuka_abc``, ``fanuc_wpr``, ``abb_quat``, ``ur_rotvec``), optionally followed by
        ``:inverse`` when the poses are written as ``T_flange_base``.

    Raises
    ------
    InputError
        If the name is not one of these.
    """
    if not isinstance(name, str):
        raise InputError(f"pose convention must be a string, got {name!r}")
    base = name[:-len(INVERSE_SUFFIX)] if name.endswith(INVERSE_SUFFIX) else name
    inverse = base != name
    generic = VENDOR_ALIASES.get(base, base)
    if generic == "matrix":
        return PoseConvention(name, "matrix", inverse=inverse)
    if generic in ("xyz_quat_wxyz", "xyz_quat_xyzw"):
        return PoseConvention(name, generic[4:], inverse=inverse)
    if generic == "xyz_rotvec":
        return PoseConvention(name, "rotvec", inverse=inverse)
    match = _EULER_PATTERN.match(generic)
    if match:
        seq = match.group(1)
        if not (seq.islower() or seq.isupper()) or seq[0] == seq[1] or seq[1] == seq[2]:
            raise InputError(
                f"pose convention {name!r}: Euler sequence {seq!r} must be three axes, all lowercase "
                "(fixed axes) or all uppercase (rotating axes), with no axis twice in a row"
            )
        return PoseConvention(name, "euler", seq, inverse)
    known = ", ".join([*BASIC_CONVENTIONS, "xyz_euler_<seq>", *VENDOR_ALIASES])
    raise InputError(f"unknown pose convention {name!r}; use one of: {known} (each optionally followed by "
                     f"{INVERSE_SUFFIX} for poses written as T_flange_base)")


def make_transform(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    """Build ``T`` of shape ``(..., 4, 4)`` from ``rotation (..., 3, 3)`` and ``translation (..., 3)``."""
    rotation = np.asarray(rotation, dtype=float)
    translation = np.asarray(translation, dtype=float)
    shape = np.broadcast_shapes(rotation.shape[:-2], translation.shape[:-1])
    T = np.zeros((*shape, 4, 4))
    T[..., :3, :3] = rotation
    T[..., :3, 3] = translation
    T[..., 3, 3] = 1.0
    return T


def invert_transform(T: np.ndarray) -> np.ndarray:
    """Invert rigid transforms ``(..., 4, 4)``: ``T_a_b -> T_b_a``."""
    T = np.asarray(T, dtype=float)
    R_inv = np.swapaxes(T[..., :3, :3], -1, -2)
    return make_transform(R_inv, -np.einsum("...ij,...j->...i", R_inv, T[..., :3, 3]))


def skew_matrix(v: np.ndarray) -> np.ndarray:
    """Cross-product matrices ``[v]_x`` of vectors ``(..., 3)``, shape ``(..., 3, 3)``."""
    v = np.asarray(v, dtype=float)
    out = np.zeros(v.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2] = -v[..., 2], v[..., 1]
    out[..., 1, 0], out[..., 1, 2] = v[..., 2], -v[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -v[..., 1], v[..., 0]
    return out


def left_jacobian(phi: np.ndarray) -> np.ndarray:
    """Left Jacobian of SO(3) at rotation vectors ``(..., 3)``: ``exp(phi + d) ~ exp(J_l d) exp(phi)``."""
    phi = np.asarray(phi, dtype=float)
    theta2 = _squared_angle(phi)
    if math.isfinite(theta2):
        if theta2 < 1e-12:
            return _series(phi, 0.5 - theta2 / 24.0, 1.0 / 6.0 - theta2 / 120.0)
        theta = math.sqrt(theta2)
        return _series(phi, (1.0 - math.cos(theta)) / theta2, (theta - math.sin(theta)) / (theta2 * theta))
    theta = np.linalg.norm(phi, axis=-1)[..., None, None]
    W = skew_matrix(phi)
    small = theta < 1e-6
    safe = np.where(small, 1.0, theta)
    a = np.where(small, 0.5 - theta**2 / 24.0, (1.0 - np.cos(safe)) / safe**2)
    b = np.where(small, 1.0 / 6.0 - theta**2 / 120.0, (safe - np.sin(safe)) / safe**3)
    return np.eye(3) + a * W + b * (W @ W)


def exp_so3(phi: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` of rotation vectors ``(..., 3)`` (Rodrigues' formula)."""
    phi = np.asarray(phi, dtype=float)
    theta2 = _squared_angle(phi)
    if math.isfinite(theta2):
        if theta2 < 1e-8:
            return _series(phi, 1.0 - theta2 / 6.0, 0.5 - theta2 / 24.0)
        theta = math.sqrt(theta2)
        return _series(phi, math.sin(theta) / theta, 2.0 * math.sin(theta / 2) ** 2 / theta2)
    theta = np.linalg.norm(phi, axis=-1)[..., None, None]
    small = theta < 1e-4
    safe = np.where(small, 1.0, theta)
    a = np.where(small, 1.0 - theta**2 / 6.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - theta**2 / 24.0, 2.0 * np.sin(safe / 2) ** 2 / safe**2)  # (1 - cos) / theta^2
    W = skew_matrix(phi)
    return np.eye(3) + a * W + b * (W @ W)


def _squared_angle(phi: np.ndarray) -> float:
    """One rotation vector's squared angle, NaN for a batch: the scalar formulas take one finite vector (math.sin
    refuses infinity where numpy gives NaN, which a divergent trial step needs to be refused by its cost)."""
    if phi.shape != (3,):
        return math.nan
    with np.errstate(over="ignore", invalid="ignore"):
        return float(phi @ phi)


def _series(phi: np.ndarray, a: float, b: float) -> np.ndarray:
    """``I + a [phi]_x + b [phi]_x^2`` of one rotation vector ``(3,)``, in scalars: the batched formula's numpy
    calls cost some ten times more for one vector, and the reprojection model takes the exponential and the
    Jacobian of its hand-eye rotation at every step."""
    x, y, z = (float(v) for v in phi)
    xx, yy, zz, xy, xz, yz = x * x, y * y, z * z, x * y, x * z, y * z
    return np.array([[1.0 - b * (yy + zz), b * xy - a * z, b * xz + a * y],
                     [b * xy + a * z, 1.0 - b * (xx + zz), b * yz - a * x],
                     [b * xz - a * y, b * yz + a * x, 1.0 - b * (xx + yy)]])


def quaternions_xyzw(R: np.ndarray) -> np.ndarray:
    """Unit quaternions ``(..., 4)`` ``(x, y, z, w)``, ``w >= 0``, of rotation matrices ``(..., 3, 3)``.

    Of the four formulas, each one's by the largest of the trace and the diagonal (scipy's choice, stable for
    any rotation, 180 degrees included); a matrix that is not quite a rotation gets the quaternion of a nearby one.
    """
    R = np.asarray(R, dtype=float)
    trace = np.trace(R, axis1=-2, axis2=-1)
    diagonal = np.diagonal(R, axis1=-2, axis2=-1)
    choice = np.argmax(np.concatenate([diagonal, trace[..., None]], axis=-1), axis=-1)
    q = np.empty(R.shape[:-2] + (4,))
    by_trace = choice == 3
    q[by_trace] = np.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1],
                            1.0 + trace], axis=-1)[by_trace]
    for i in range(3):
        j, k = (i + 1) % 3, (i + 2) % 3
        rows = choice == i
        part = np.empty(R.shape[:-2] + (4,))
        part[..., i] = 1.0 - trace + 2.0 * R[..., i, i]
        part[..., j] = R[..., j, i] + R[..., i, j]
        part[..., k] = R[..., k, i] + R[..., i, k]
        part[..., 3] = R[..., k, j] - R[..., j, k]
        q[rows] = part[rows]
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., 3:] < 0, -q, q)


def quaternion_to_matrix(q_xyzw: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` of quaternions ``(..., 4)`` ``(x, y, z, w)`` (normalised first)."""
    q = np.asarray(q_xyzw, dtype=float)
    x, y, z, w = np.moveaxis(q / np.linalg.norm(q, axis=-1, keepdims=True), -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], axis=-1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], axis=-1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], axis=-1),
    ], axis=-2)


def log_so3(R: np.ndarray) -> np.ndarray:
    """Rotation vectors ``(..., 3)`` (radians, angle at most pi) of rotation matrices ``(..., 3, 3)``."""
    q = quaternions_xyzw(R)
    vector, w = q[..., :3], q[..., 3]
    angle = 2.0 * np.arctan2(np.linalg.norm(vector, axis=-1), w)
    small = angle <= 1e-3
    safe = np.where(small, 1.0, angle)
    scale = np.where(small, 2.0 + angle**2 / 12.0 + 7.0 * angle**4 / 2880.0, safe / np.sin(safe / 2))
    return scale[..., None] * vector


def rotation_angle_deg(rotation: np.ndarray) -> float | np.ndarray:
    """Geodesic angle of rotations ``(..., 3, 3)`` in degrees."""
    rotation = np.asarray(rotation, dtype=float)
    q = quaternions_xyzw(rotation)
    angles = np.degrees(2.0 * np.arctan2(np.linalg.norm(q[..., :3], axis=-1), q[..., 3]))
    return float(angles) if rotation.ndim == 2 else angles


def nearest_rotation(matrix: np.ndarray) -> np.ndarray:
    """The rotation ``(3, 3)`` nearest a matrix ``(3, 3)`` of positive determinant (Frobenius norm, by SVD)."""
    U, _, Vt = np.linalg.svd(matrix)
    return U @ np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))]) @ Vt


def rotation_difference_deg(rotation_a: np.ndarray, rotation_b: np.ndarray) -> float:
    """Geodesic angle between two rotations ``(3, 3)`` in degrees."""
    return rotation_angle_deg(np.asarray(rotation_a).T @ np.asarray(rotation_b))


def _checked_rotation_from_matrix(matrix: np.ndarray, repairs: list[float] | None) -> np.ndarray:
    """The rotation block of a written 4x4 pose, made exactly orthonormal (a non-rotation refused)."""
    R = matrix[:3, :3]
    if not np.allclose(matrix[3], [0.0, 0.0, 0.0, 1.0], atol=1e-6):
        raise InputError(f"the last row of a 4x4 pose must be [0, 0, 0, 1], got {matrix[3].tolist()}")
    error = np.abs(R.T @ R - np.eye(3)).max()
    if error > MATRIX_REPAIR_TOLERANCE or np.linalg.det(R) < 0:
        raise InputError(
            f"the upper-left 3x3 block is not a rotation matrix (|R^T R - I| = {error:.2g}, "
            f"det = {np.linalg.det(R):.4g}); write a proper rotation, row-major"
        )
    rotation = nearest_rotation(R)
    if error > MATRIX_ORTHONORMALITY_TOLERANCE:
        change = float(np.abs(rotation - R).max())
        if repairs is None:
            warnings.warn(repaired_rotations_message(1, change), InputWarning, stacklevel=3)
        else:
            repairs.append(change)
    return rotation


def repaired_rotations_message(count: int, largest_change: float) -> str:
    """The warning for ``count`` written rotation matrices replaced by the nearest rotation."""
    return (f"{count} rotation {'matrix' if count == 1 else 'matrices'} not quite orthonormal (printed with few "
            f"digits?) replaced by the nearest rotation; entries changed by up to {largest_change:.2g}")


class RotationRepairs(list):
    """The largest entry changes of the rotation matrices of one file re-orthonormalised (``repairs`` of
    :func:`pose_to_transform`), warned of once."""

    def warn(self, path) -> None:
        """One warning naming ``path``, pointing at the caller of the function that calls this."""
        if self:
            warnings.warn(f"{path}: {repaired_rotations_message(len(self), max(self))}", InputWarning, stacklevel=3)


def _checked_quaternion(q: np.ndarray) -> np.ndarray:
    norm = np.linalg.norm(q)
    if norm == 0.0:
        raise InputError("the quaternion is zero; a rotation needs a unit quaternion")
    if abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
        raise InputError(
            f"the quaternion has norm {norm:.6g}, not 1; check the quaternion order "
            "(xyz_quat_wxyz or xyz_quat_xyzw) and that the numbers are a quaternion"
        )
    return q / norm


def pose_to_transform(values, convention: PoseConvention | str, *, degrees: bool,
                      repairs: list[float] | None = None) -> np.ndarray:
    """Convert one written pose to a 4x4 transform.

    Parameters
    ----------
    values : sequence of float
        The pose as written: ``convention.size`` numbers.
    convention : PoseConvention or str
        How the pose is written.
    degrees : bool
        Whether Euler angles and rotation vectors are in degrees (else radians).
    repairs : list of float, optional
        Where a rotation matrix that is not quite orthonormal (|R^T R - I| between
        :data:`MATRIX_ORTHONORMALITY_TOLERANCE` and :data:`MATRIX_REPAIR_TOLERANCE`) is replaced by the nearest
        rotation, the largest change of an entry is appended here (for one warning per file); without it, each
        such pose warns (:class:`~selfcal.errors.InputWarning`).

    Returns
    -------
    numpy.ndarray, shape (4, 4)
        ``T_base_flange`` (inverted when the convention is ``:inverse``); translation in the unit of ``values``.

    Raises
    ------
    InputError
        On a wrong count, a non-finite number, a non-unit or zero quaternion, or a non-rotation matrix.
    """
    if isinstance(convention, str):
        convention = parse_pose_convention(convention)
    if convention.kind == "matrix" and isinstance(values, (list, tuple)) and len(values) == 4 \
            and all(isinstance(row, (list, tuple)) and len(row) == 4 for row in values):
        values = [v for row in values for v in row]  # a nested 4x4 matrix, row by row
    if isinstance(values, (list, tuple)):
        bad = next((v for v in values if isinstance(v, bool) or not isinstance(v, (int, float, np.number))), None)
        if bad is not None or not values:
            raise InputError(f"a {convention.name} pose is a list of {convention.size} numbers; "
                             f"{bad!r} is not a number (write numbers without quotes)")
    try:
        values = np.asarray(values, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise InputError(f"a pose must be a list of {convention.size} numbers, got {values!r}") from None
    if values.shape != (convention.size,):
        shape = "x".join(map(str, values.shape))
        raise InputError(f"a {convention.name} pose is {convention.size} numbers in one list, got {shape}")
    if not np.all(np.isfinite(values)):
        raise InputError(f"the pose contains NaN or infinity (or a number too large): {values.tolist()}")
    if convention.kind != "matrix" and np.abs(values[3:]).max() > MAX_POSE_ANGLE:
        raise InputError(f"the pose's rotation part {values[3:].tolist()} has a value beyond {MAX_POSE_ANGLE:g}: "
                         "not an angle nor a quaternion; check the pose convention and the angle unit")
    if convention.kind == "matrix":
        matrix = values.reshape(4, 4)
        rotation = _checked_rotation_from_matrix(matrix, repairs)
        translation = matrix[:3, 3]
    else:
        translation = values[:3]
        rest = values[3:]
        if convention.kind in ("quat_wxyz", "quat_xyzw"):
            q = _checked_quaternion(rest)
            rotation = quaternion_to_matrix(np.roll(q, -1) if convention.kind == "quat_wxyz" else q)
        elif convention.kind == "rotvec":
            rotation = exp_so3(np.radians(rest) if degrees else rest)
        else:
            from scipy.spatial.transform import Rotation

            rotation = Rotation.from_euler(convention.euler_seq, rest, degrees=degrees).as_matrix()
    T = make_transform(rotation, translation)
    return invert_transform(T) if convention.inverse else T


def transform_to_pose(T: np.ndarray, convention: PoseConvention | str, *, degrees: bool) -> list[float]:
    """Write a 4x4 transform in a pose convention; the inverse of :func:`pose_to_transform`.

    Quaternions are written with a non-negative scalar part.
    """
    if isinstance(convention, str):
        convention = parse_pose_convention(convention)
    T = np.asarray(T, dtype=float)
    if convention.inverse:
        T = invert_transform(T)
    if convention.kind == "matrix":
        return T.reshape(16).tolist()
    if convention.kind in ("quat_wxyz", "quat_xyzw"):
        rest = quaternion_xyzw(T[:3, :3])
        if convention.kind == "quat_wxyz":
            rest = np.roll(rest, 1)
    elif convention.kind == "rotvec":
        rest = log_so3(T[:3, :3])
        rest = np.degrees(rest) if degrees else rest
    else:
        from scipy.spatial.transform import Rotation

        rest = Rotation.from_matrix(T[:3, :3]).as_euler(convention.euler_seq, degrees=degrees)
    return [*T[:3, 3].tolist(), *np.asarray(rest).tolist()]


def quaternion_xyzw(R: np.ndarray) -> np.ndarray:
    """The unit quaternion ``(x, y, z, w)`` of a rotation matrix ``(3, 3)``, canonical as scipy's
    ``as_quat(canonical=True)``: ``w >= 0``, and at ``w == 0`` the first non-zero component positive."""
    q = quaternions_xyzw(R)
    return -q if q[3] == 0 and q[np.flatnonzero(q)[0]] < 0 else q
