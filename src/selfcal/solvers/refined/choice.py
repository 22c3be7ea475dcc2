"""The choice stage of method ``refined``: the automatic settings chosen by what predicts new poses.

Every candidate setting — each lens model the information criterion finds determined (``distortion="auto"``,
:mod:`.lens`), and with ``robot_noise="auto"`` the poses taken as exact, with a typical robot's noise (0.5 mm,
0.05 deg) or with the noise estimated from the data (:mod:`.noise`, with the lens model the criterion prefers) —
is fitted on all stations and cross-validated by station (:mod:`.crossval`). Of the candidates whose held-out
error is within one standard error of the best's, the one with the fewest lens coefficients is chosen (a richer
lens has to predict measurably better to be taken), and of those the robot noise estimated from the data when the
data determine it (it describes them; at its floor it is exact poses), else the one that predicts best
(:class:`~selfcal.fit_report.Choice`). Preferring exact poses within the standard error instead predicts within
5 % of the better of exact poses and the estimated noise in 52 % of 60 Monte-Carlo worlds with random pose noise,
this rule in 92 % (docs/methods.md, ``tests/solvers/test_prediction_montecarlo.py``). The in-sample criteria only
pre-screen.
"""

from __future__ import annotations

import numpy as np

from selfcal.fit_report import Candidate, Choice, Prediction
from selfcal.geometry import rotation_difference_deg
from selfcal.result import CalibrationWarning, Uncertainty, WarningKind
from selfcal.session import Session
from selfcal.solvers.options import FOLDS
from selfcal.solvers.refined.crossval import cross_validate
from selfcal.solvers.refined.fit import Fit
from selfcal.units import mm_to_length


def choose(session: Session, fits: list[Fit], estimated: list[bool], folds: int = FOLDS, *,
           determined: bool = True) -> tuple[Choice, int, list[Prediction]] | None:
    """Cross-validate every candidate fit (``estimated``: whether its robot noise is the estimate; ``determined``:
    whether the data determine that estimate) in ``folds`` folds and choose one: the choice, the chosen fit's index
    in ``fits`` and every fit's prediction; None when a candidate cannot be cross-validated (too few stations)."""
    predictions = [cross_validate(f, session, folds) for f in fits]
    if any(p is None for p in predictions):
        return None
    candidates = [Candidate(f.model.spec.distortion, f.noise.robot, e, p.rms_px, p.rms_px_std)
                  for f, e, p in zip(fits, estimated, predictions)]

    def preference(i: int) -> tuple:
        c = candidates[i]
        return len(c.distortion.names), not (c.estimated and determined), c.rms_px

    order = sorted(range(len(fits)), key=preference)
    best = min(candidates, key=lambda c: c.rms_px)
    chosen = next(i for i in order if candidates[i].rms_px <= best.rms_px + best.rms_px_std)
    return Choice(tuple(candidates[i] for i in order), order.index(chosen)), chosen, predictions


#: Standard errors (of the chosen fit) by which an equally predictive richer lens model must move a parameter for
#: the choice to be named as uncertain.
LENS_SENSITIVITY = 1.0
#: Moves below these matter to no camera (px, deg, mm), however small the standard errors (exact data).
IMMATERIAL_MOVE = {"px": 0.01, "deg": 1e-3, "mm": 0.01}


def lens_sensitivity(fits: list[Fit], predictions: list[Prediction], estimated: list[bool], chosen: int,
                     uncertainty: Uncertainty | None, length_unit: str) -> tuple[CalibrationWarning, ...]:
    """A warning when a candidate with a richer lens model than the chosen one predicts held-out stations within one
    standard error of the best as well, yet puts the intrinsics or the hand-eye transform more than
    :data:`LENS_SENSITIVITY` of the chosen fit's standard errors away: held-out prediction cannot tell the two apart,
    so the parameters depend on a choice the data do not make (the chosen fit's standard errors leave that out)."""
    if uncertainty is None:
        return ()
    std = uncertainty.std
    best = min(predictions, key=lambda p: p.rms_px)
    model, x = fits[chosen].model, fits[chosen].x
    K, T = model.K(x), model.T_mount_camera(x)
    floor = {**IMMATERIAL_MOVE, length_unit: mm_to_length(IMMATERIAL_MOVE["mm"], length_unit)}
    for j in sorted(range(len(fits)), key=lambda i: predictions[i].rms_px):
        other = fits[j]
        if (len(other.model.spec.distortion.names) <= len(model.spec.distortion.names)
                or predictions[j].rms_px > best.rms_px + best.rms_px_std):
            continue
        K_other, T_other = other.model.K(other.x), other.model.T_mount_camera(other.x)
        moved = [(name, abs(K_other[r, c] - K[r, c]), std[name], "px")
                 for name, r, c in (("fu", 0, 0), ("fv", 1, 1), ("u0", 0, 2), ("v0", 1, 2))]
        moved += [("the hand-eye rotation", rotation_difference_deg(T_other[:3, :3], T[:3, :3]),
                   uncertainty.rotation_std_deg, "deg"),
                  ("the hand-eye translation", float(np.linalg.norm(T_other[:3, 3] - T[:3, 3])),
                   uncertainty.translation_std, length_unit)]
        far = [f"{name} by {value:.3g} {what} ({value / se:.1f} standard errors)" for name, value, se, what in moved
               if np.isfinite(se) and se > 0 and value > max(LENS_SENSITIVITY * se, floor[what])]
        if far:
            return (CalibrationWarning(WarningKind.LENS, (
                f"the chosen {_setting(fits[chosen], estimated[chosen])} and {_setting(other, estimated[j])} predict "
                f"held-out stations alike ({predictions[chosen].rms_px:.3g} and {predictions[j].rms_px:.3g} px), but the "
                f"second moves {', '.join(far)}: the stations do not separate the lens from the rest, and the standard "
                "errors leave that choice out; add stations that bring the points near the image's edges and corners, "
                "or state the lens model (--distortion)")),)
    return ()


def _setting(fitted: Fit, estimated: bool) -> str:
    """A candidate's lens model and robot noise, as the choice's table names them."""
    return Candidate(fitted.model.spec.distortion, fitted.noise.robot, estimated, 0.0, 0.0).describe()
