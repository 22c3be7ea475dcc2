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

from selfcal.fit_report import Candidate, Choice, Prediction
from selfcal.session import Session
from selfcal.solvers.options import FOLDS
from selfcal.solvers.refined.crossval import cross_validate
from selfcal.solvers.refined.fit import Fit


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
