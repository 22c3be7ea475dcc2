"""Method ``linear``: the paper's linear equations without its equal-depth assumption.

Differences from ``sun2017``:

* one unknown depth ratio ``rho_k = z_0k / z_0a`` per point beyond an anchor point ``a`` (the point seen
  at the reference and at the most translations), so the translation equations (eq. 12 with ``rho_k``)
  stay linear and are exact for any depths;
* any number of points (two or more), translations (three or more) and rotating motions (two or more);
  a point may be missing at any station (it gives no equations there);
* pixel coordinates are normalised before solving (centre of the image to 0, half the larger image side
  to 1), which keeps over-determined systems well balanced; ``K`` is un-normalised at the end;
* the hand-eye translation (eq. 22-23) uses each point's own depth ``z_0k = rho_k z_0a``.
"""

from __future__ import annotations

import numpy as np

from selfcal.camera import Intrinsics
from selfcal.errors import DegenerateError
from selfcal.geometry import invert_transform, make_transform
from selfcal.motions import MotionPlan
from selfcal.result import Calibration, CalibrationWarning, WarningKind, listed
from selfcal.session import Session
from selfcal.solvers.options import Method, Options
from selfcal.solvers.judge.plan import check_linear_plan, session_warnings
from selfcal.solvers.linear.paper_equations import (apply_normalisation, decompose_projection, pixel_normalisation,
                                             seen_rows, solve_mount_translation, solve_system, translation_system)


def solve_linear(session: Session, plan: MotionPlan, options: Options = Options()) -> Calibration:
    """Calibrate with the linear method without the equal-depth assumption.

    Parameters
    ----------
    session : Session
        At least three non-coplanar pure translations and two rotating motions about different axes;
        at least two points seen at the reference; points may be missing elsewhere.
    plan : MotionPlan
        The session's motions, classified.
    options : Options
        Not used: the linear method has no options.

    Returns
    -------
    Calibration
    """
    check_linear_plan(plan)
    translations, rotating = plan.translations, plan.rotating

    N = pixel_normalisation(session.image_size)
    points = apply_normalisation(N, session.points_px)
    points_ref = points[session.reference_index]
    seen_ref = np.all(np.isfinite(points_ref), axis=1)
    if seen_ref.sum() < 2:
        raise DegenerateError(f"station {session.reference!r} (the reference) sees {seen_ref.sum()} point(s); "
                              "the linear method needs at least two points seen at the reference")
    points_t = points[[m.index for m in translations]]
    counts = np.where(seen_ref, np.all(np.isfinite(points_t), axis=2).sum(axis=0), -1)
    anchor = int(np.argmax(counts))

    b = np.array([m.b for m in translations])
    rho_points = [k for k in range(session.n_points) if k != anchor and seen_ref[k]
                  and np.any(np.all(np.isfinite(points_t[:, k]), axis=1))]
    order = [anchor, *rho_points]  # the anchor first: its depth ratio is 1
    A, rhs = translation_system(b[None], points_ref[order][None], points_t[:, order][None], depth_ratios=True)
    x = solve_system(*seen_rows(A[0], rhs[0], 9 + len(rho_points)),
                     what="M' and depth ratios from the translations")
    z0, K_normalised, R_camera_flange = decompose_projection(x[:9].reshape(3, 3))
    depths_ref = np.full(session.n_points, np.nan)
    depths_ref[anchor] = z0
    depths_ref[rho_points] = x[9:] * z0
    warnings = []
    if np.any(depths_ref[rho_points] <= 0):
        bad = [session.point_names[k] for k in rho_points if depths_ref[k] <= 0]
        raise DegenerateError(f"the translations put point(s) {', '.join(bad)} behind the camera at the "
                              "reference: the image points do not match the robot motions")
    unknown = [session.point_names[k] for k in range(session.n_points) if not np.isfinite(depths_ref[k])]
    if unknown:
        warnings.append(CalibrationWarning(
            WarningKind.UNUSED_POINTS, f"{len(unknown)} point(s) ({listed(unknown)}) are not seen at the reference and "
            "after a translation; the linear method does not use them"))

    usable = np.where(np.isfinite(depths_ref)[None, :, None], points[[m.index for m in rotating]], np.nan)
    pm, _ = solve_mount_translation(K_normalised, R_camera_flange, [(m.R, m.b_for_mount) for m in rotating],
                                    points_ref, usable, np.nan_to_num(depths_ref))
    K = np.linalg.solve(N, K_normalised)
    K /= K[2, 2]
    warnings += session_warnings(session, plan)
    return Calibration(method=Method.LINEAR, intrinsics=Intrinsics.from_K(K),
                       T_mount_camera=invert_transform(make_transform(R_camera_flange, pm)),
                       length_unit=session.length_unit, reference=session.reference,
                       motion_groups=plan.groups(), warnings=tuple(warnings))

