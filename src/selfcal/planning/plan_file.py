"""Plan files: a ``selfcal-session/1`` file whose stations carry the planned flange poses (points still null),
with a ``plan`` block that records how it was made and what it predicts.

::

    plan:
      protocol: free                  # free (for method refined) | sun2017
      pixel_noise_px: 0.5
      robot_noise: null               # or {position: 0.05, rotation_deg: 0.01} (session length unit)
      model: {skew: false, distortion: none}
      bounds: {max_translation: 40, max_rotation_deg: 30, margin_px: 20, workspace: null}
      guesses:                        # the session's length unit
        intrinsics: {fu: 800, fv: 600, u0: 400, v0: 280}
        distortion: {}
        T_flange_camera: [[...], ...]
        points_camera: [[200, 200, 500], ...]   # at the reference station
      kinds: {ref: reference, t1: translation, r1: general, ...}
      predicted_std: {fu: ..., rotation_deg: ..., translation: ...}      # Cramér-Rao, at pixel_noise_px
      predicted_std_sun2017: {...}    # sun2017 protocol: the paper's method, linearised

The ``points_camera`` are relative to the reference station's flange pose, so the reference pose is the
reference station's ``flange_pose``. A plan of an eye-to-hand session (``setup: eye-to-hand``) has
``T_base_camera`` in the place of ``T_flange_camera``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from selfcal.camera import MAX_PIXELS, Distortion
from selfcal.errors import InputError
from selfcal.plain import matrix_to_list, nesting_problem, number_problem
from selfcal.io.result_file import MAX_DISTORTION
from selfcal.io.session_file import session_from_dict, session_to_dict
from selfcal.io.structured import read_structured_file, write_structured_file
from selfcal.planning.guesses import Guesses
from selfcal.session import MAX_REACH_M, Session, Setup
from selfcal.units import length_to_mm, mm_to_length


#: Levels a plan block nests at most (its deepest field, ``plan.guesses.points_camera[i][j]``, is 4 down).
PLAN_NESTING = 8


@dataclass(frozen=True)
class PlanFile:
    """A plan as read back: the session (poses, points maybe null) and its ``plan`` block (None in a plain
    session)."""

    session: Session
    plan: dict | None

    def guesses(self) -> Guesses:
        """The guesses the plan was made with, in millimetres."""
        if self.plan is None or "guesses" not in self.plan:
            mount = " (T_base_camera)" if self.session.setup == Setup.EYE_TO_HAND else ""
            raise InputError(f"{self.session.label()}: not a plan (no 'plan.guesses' block); give the guesses as "
                             f"options (--intrinsics-guess, --mount-guess{mount}, --points-camera)")
        return guesses_from_dict(self.plan["guesses"], self.session, where=f"{self.session.label()}: plan.guesses")


def _float_array(value, shape, where: str) -> np.ndarray:
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise InputError(f"{where}: expected numbers, got {str(value)[:80]!r}") from None
    if (shape[0] is not None and array.shape != shape) or (shape[0] is None and (array.ndim != 2 or array.shape[1] != 3)):
        raise InputError(f"{where}: expected an array of shape {shape}, got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise InputError(f"{where}: NaN or infinity")
    return array


def guesses_from_dict(data: object, session: Session, *, where: str) -> Guesses:
    """The ``plan.guesses`` block of a plan file as :class:`Guesses` in millimetres (the mount is
    ``T_base_camera`` for an eye-to-hand session)."""
    mount = f"T_{session.setup.mount_frame}_camera"
    if not isinstance(data, dict):
        raise InputError(f"{where}: a mapping with intrinsics, {mount} and points_camera")
    try:
        intrinsics = data["intrinsics"]
        K = np.array([[intrinsics["fu"], 0.0, intrinsics["u0"]], [0.0, intrinsics["fv"], intrinsics["v0"]],
                      [0.0, 0.0, 1.0]], dtype=float)
        T = _float_array(data[mount], (4, 4), f"{where}.{mount}")
        points = _float_array(data["points_camera"], (None, 3), f"{where}.points_camera")
        distortion = Distortion.from_dict(data.get("distortion") or {})
    except (KeyError, TypeError, ValueError, OverflowError) as error:
        raise InputError(f"{where}: missing or malformed field ({str(error)[:120]})") from None
    fu, fv, u0, v0 = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    if not (np.all(np.isfinite(K)) and fu > 0 and fv > 0 and max(fu, fv, abs(u0), abs(v0)) <= MAX_PIXELS):
        raise InputError(f"{where}.intrinsics: fu, fv, u0, v0 must be pixels of a camera (fu, fv > 0, at most "
                         f"{MAX_PIXELS:.0e})")
    R = T[:3, :3]
    if not (np.abs(R).max() <= 1.0 + 1e-6 and np.allclose(R.T @ R, np.eye(3), atol=1e-6) and np.linalg.det(R) > 0
            and np.allclose(T[3], [0, 0, 0, 1])):
        raise InputError(f"{where}.{mount}: not a rigid transform (an orthonormal rotation, last row 0 0 0 1)")
    reach = MAX_REACH_M * 1000.0 / length_to_mm(1.0, session.length_unit)
    if np.abs(T[:3, 3]).max() > reach or np.abs(points).max() > reach or not np.all(points[:, 2] > 0):
        raise InputError(f"{where}: the mount and points_camera must lie within {MAX_REACH_M:g} m, every point in "
                         "front of the camera (z > 0)")
    if not np.all(np.abs(distortion.vector) < MAX_DISTORTION):
        raise InputError(f"{where}.distortion: coefficients below {MAX_DISTORTION:g}")
    if session.n_points and len(points) != session.n_points:
        raise InputError(f"{where}.points_camera: {len(points)} points for the session's {session.n_points}")
    return guesses_in_mm(session, K, T, points, distortion)


def _plan_problem(plan: dict) -> str | None:
    """What makes a plan block unreadable (nesting deeper than a plan's, a number that is NaN, infinite or beyond a
    float, kinds that are not a mapping of names to kinds), or None."""
    deep = nesting_problem(plan, PLAN_NESTING, "plan")
    if deep is not None:
        return f"{deep}: nested deeper than a plan block ({PLAN_NESTING} levels)"
    found = number_problem(plan, "plan", finite=True)
    if found is not None:
        return f"{found} is not a finite number"
    kinds = plan.get("kinds", {})
    if not (isinstance(kinds, dict) and all(isinstance(k, str) and isinstance(v, str) for k, v in kinds.items())):
        return "plan.kinds: a mapping of station names to motion kinds"
    return None


def guesses_in_mm(session: Session, K: np.ndarray, T_mount_camera: np.ndarray, points_camera: np.ndarray,
                  distortion: Distortion) -> Guesses:
    """The planner's guesses for ``session``: its camera ``K``, the mount ``T_mount_camera (4, 4)`` and the points
    ``points_camera (N, 3)`` in the reference camera's frame, lengths in the session's unit; the reference pose
    from the session, everything in millimetres."""
    scale = length_to_mm(1.0, session.length_unit)
    T = np.array(T_mount_camera, float)
    T[:3, 3] *= scale
    reference = session.stations[session.reference_index].T_base_flange.copy()
    reference[:3, 3] *= scale
    return Guesses(K=K, image_size=session.image_size, T_mount_camera=T, points_camera=points_camera * scale,
                   T_base_flange_reference=reference, distortion=distortion, setup=session.setup)


def guesses_to_dict(guesses: Guesses, length_unit: str) -> dict:
    """The ``plan.guesses`` block, lengths in ``length_unit`` (the mount named ``T_base_camera`` for
    eye-to-hand)."""
    scale = mm_to_length(1.0, length_unit)
    T = guesses.T_mount_camera.copy()
    T[:3, 3] *= scale
    K = guesses.K
    return {"intrinsics": {"fu": float(K[0, 0]), "fv": float(K[1, 1]), "u0": float(K[0, 2]), "v0": float(K[1, 2])},
            "distortion": guesses.distortion.as_dict(),
            f"T_{guesses.setup.mount_frame}_camera": matrix_to_list(T),
            "points_camera": matrix_to_list(guesses.points_camera * scale)}


def write_plan(session: Session, plan: dict, path: str | Path, *, pose_convention: str, angle_unit: str) -> None:
    """Write a plan file: the session (poses in ``pose_convention``) and the ``plan`` block."""
    data = session_to_dict(session, pose_convention=pose_convention, angle_unit=angle_unit, plan=plan)
    data["comment"] = ("planned by 'selfcal plan': move the robot to each flange_pose, record the image, fill in "
                       "the points (selfcal extract), then selfcal solve")
    write_structured_file(data, path)


def load_plan(path: str | Path) -> PlanFile:
    """Read a plan file (or a plain session: then ``plan`` is None)."""
    data = read_structured_file(path)
    session = session_from_dict(data, source=str(path))
    plan = data.get("plan")
    if plan is not None and not isinstance(plan, dict):
        raise InputError(f"{path}: field 'plan' must be a mapping")
    problem = None if plan is None else _plan_problem(plan)
    if problem is not None:
        raise InputError(f"{path}: {problem}; write the plan anew with 'selfcal plan'")
    return PlanFile(session, plan)
