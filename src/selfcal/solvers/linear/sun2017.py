"""Method ``sun2017``: the linear method of Sun et al. (2017), exactly as published.

1. Every pure translation ``b_i`` and every point give the two equations of eq. (12) under the paper's
   equal-depth assumption (all points at depth ``z_01`` in the reference image); least squares gives
   ``M' = K Rm / z_01`` (eq. 13).
2. Eq. (16)-(17) split ``M'`` into ``z_01``, ``K`` and ``Rm``.
3. Every pure rotation (eq. 22, ``b_j = 0``) and every general motion (eq. 23) give three equations per
   point in ``pm`` and the depths after the motion; least squares gives ``pm``.

The paper uses two points, three translations and two rotations; this implementation uses every point,
translation and rotation the session has, with the same equations. Points must be seen at every station.
"""

from __future__ import annotations

import numpy as np

from selfcal.camera import Intrinsics
from selfcal.errors import InputError
from selfcal.geometry import invert_transform, make_transform
from selfcal.motions import Motion, MotionPlan
from selfcal.result import Calibration, CalibrationWarning, WarningKind
from selfcal.session import Session
from selfcal.solvers.options import Method, Options
from selfcal.solvers.judge.plan import check_linear_plan, session_warnings
from selfcal.solvers.linear.paper_equations import (decompose_projection, seen_rows, solve_mount_translation, solve_system,
                                             translation_system)


def _require_every_point(session: Session, motions: list[Motion]) -> None:
    for motion in motions:
        station = session.stations[motion.index]
        missing = np.flatnonzero(~station.seen())
        if missing.size:
            k = int(missing[0])
            raise InputError(
                f"{session.label()}: station {station.name!r}, field 'points': point {k} "
                f"({session.point_names[k]}) is null, but method sun2017 needs every point at every "
                "station it uses; remove the station or the point, or use a method that allows missing points")


def solve_sun2017(session: Session, plan: MotionPlan, options: Options = Options()) -> Calibration:
    """Calibrate intrinsics and hand-eye transform with the paper's linear method.

    Parameters
    ----------
    session : Session
        At least three non-coplanar pure translations and two rotating motions about different axes,
        relative to the reference station, with every point seen at every station.
    plan : MotionPlan
        The session's motions, classified.
    options : Options
        Not used: the paper's method has no options.

    Returns
    -------
    Calibration

    Raises
    ------
    DegenerateError
        If the motions cannot determine the calibration.
    InputError
        If a point is missing at a station.
    """
    check_linear_plan(plan)
    translations, rotating = plan.translations, plan.rotating
    reference = plan.motions[plan.reference_index]
    _require_every_point(session, [reference, *translations, *rotating])

    points = session.points_px
    points_ref = points[session.reference_index]
    A, rhs = translation_system(np.array([m.b for m in translations])[None], points_ref[None],
                                points[[m.index for m in translations]][None])
    M_prime = solve_system(*seen_rows(A[0], rhs[0], 9), what="M' from the translations (eq. 12-13)")
    z01, K, R_camera_flange = decompose_projection(M_prime.reshape(3, 3))

    pm, depths = solve_mount_translation(K, R_camera_flange, [(m.R, m.b_for_mount) for m in rotating], points_ref,
                                         points[[m.index for m in rotating]], np.full(session.n_points, z01))

    warnings = session_warnings(session, plan)
    behind = sorted({rotating[j].name for j in np.flatnonzero(np.any(depths <= 0, axis=1))})
    if behind:
        warnings.append(CalibrationWarning(
            WarningKind.BEHIND_CAMERA, f"the solution puts points behind the camera at station(s) "
            f"{', '.join(behind)}: the data do not fit the model; check point order and poses"))
    T_flange_camera = invert_transform(make_transform(R_camera_flange, pm))
    return Calibration(method=Method.SUN2017, intrinsics=Intrinsics.from_K(K), T_mount_camera=T_flange_camera,
                       length_unit=session.length_unit, reference=session.reference,
                       motion_groups=plan.groups(), warnings=tuple(warnings))
