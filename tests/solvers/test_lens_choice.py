"""distortion="auto": the lens model chosen from the data, and the report of the choice."""

from __future__ import annotations

import numpy as np
import pytest

from selfcal.sim.world import random_world
from selfcal.solvers import calibrate
from selfcal.solvers.refined.noise import START_ROBOT_NOISE

from helpers import assert_exact

TRUE_MODELS = {"none": {}, "k1": {"k1": -0.12}, "k1k2": {"k1": -0.15, "k2": 0.12}}


def lens_session(seed: int, truth: str):
    world = random_world(np.random.default_rng(seed), n_points=20, n_translations=5, n_general=8, depth_spread=0.2,
                         skew=False, distortion=TRUE_MODELS[truth] or None)
    return world.to_session(rng=np.random.default_rng(seed + 1), image_noise_px=0.3)


#: The information criterion's pre-screen chooses at the start's robot noise, before the noise is estimated and the
#: candidates are cross-validated: those stages left out, the same choice (test_the_prescreen_is_made_before_...),
#: unless the outlier screening leaves observations out, when the choice reported is the re-solve's (none did in
#: the 24 worlds of the three truths compared when this was written).
PRESCREEN_ONLY = {"robot_noise": START_ROBOT_NOISE, "folds": None}


def right_share(truth: str, trials: int, *, prescreen: bool = False) -> float:
    """The share of worlds whose chosen lens model (``prescreen``: the information criterion's) is the true one."""
    def model(seed: int) -> str:
        calibration = calibrate(lens_session(seed, truth), "refined", pixel_noise_px=0.3,
                                **(PRESCREEN_ONLY if prescreen else {}))
        return calibration.fit.lens.chosen if prescreen else calibration.fit.distortion
    return float(np.mean([model(7000 + 10 * t) == truth for t in range(trials)]))


@pytest.mark.parametrize("truth", list(TRUE_MODELS))
def test_the_prescreen_is_made_before_the_noise_estimate_and_the_cross_validation(truth):
    for seed in (7000, 7010):
        default = calibrate(lens_session(seed, truth), "refined", pixel_noise_px=0.3).fit.lens
        prescreen = calibrate(lens_session(seed, truth), "refined", pixel_noise_px=0.3, **PRESCREEN_ONLY).fit.lens
        assert prescreen.chosen == default.chosen and prescreen.scores == default.scores


@pytest.mark.parametrize("truth", list(TRUE_MODELS))
def test_the_right_lens_model_is_chosen(truth):
    assert right_share(truth, 10) >= 0.9


@pytest.mark.slow
@pytest.mark.parametrize("truth", list(TRUE_MODELS))
def test_the_right_lens_model_is_chosen_in_nine_of_ten_worlds(truth):
    # The information criterion's pre-screen finds the true model; the choice by held-out prediction then keeps a
    # simpler one where the richer predicts no better (the one-standard-error rule): what that costs in accuracy,
    # the next test bounds (within 10 % of the true model's errors).
    assert right_share(truth, 100, prescreen=True) >= 0.9


def test_exact_data_without_distortion_keep_none_and_report_every_score():
    world = random_world(np.random.default_rng(5), n_points=8, n_general=3, skew=False)
    calibration = calibrate(world.to_session(), "refined")
    assert_exact(calibration, world)
    fit = calibration.fit
    assert fit.distortion == "none" and fit.lens.chosen == "none"
    assert set(fit.lens.scores) == {"none", "k1", "k1k2", "k1k2p1p2"}
    assert min(fit.lens.scores, key=fit.lens.scores.get) == "none"


def test_a_given_model_is_used_as_given():
    world = random_world(np.random.default_rng(5), n_points=8, n_general=3, skew=False)
    calibration = calibrate(world.to_session(), "refined", distortion="k1")
    assert calibration.fit.distortion == "k1" and calibration.fit.lens is None


@pytest.mark.slow
def test_the_choice_costs_under_ten_percent_of_the_oracles_accuracy():
    from selfcal.lab.montecarlo import errors_of

    chosen, oracle = [], []
    for t in range(100):
        seed = 7000 + 10 * t
        world = random_world(np.random.default_rng(seed), n_points=20, n_translations=5, n_general=8,
                             depth_spread=0.2, skew=False, distortion=TRUE_MODELS["k1k2"])
        session = world.to_session(rng=np.random.default_rng(seed + 1), image_noise_px=0.3)
        for out, model in ((chosen, "auto"), (oracle, "k1k2")):
            calibration = calibrate(session, "refined", pixel_noise_px=0.3, distortion=model)
            errors = errors_of(calibration.K, calibration.T_flange_camera, world)
            out.append([errors["rotation_deg"], errors["translation"], errors["fu"]])
    rms_chosen, rms_oracle = (np.sqrt(np.mean(np.square(e), axis=0)) for e in (chosen, oracle))
    assert np.all(rms_chosen <= 1.1 * rms_oracle), (rms_chosen, rms_oracle)


def test_the_text_report_says_which_model_was_chosen(tmp_path):
    from helpers import run_cli
    from selfcal.io.session_file import write_session

    world = random_world(np.random.default_rng(5), n_points=12, n_translations=5, n_general=5, depth_spread=0.2,
                         skew=False, distortion={"k1": -0.2})
    write_session(world.to_session(rng=np.random.default_rng(6), image_noise_px=0.2), tmp_path / "s.json")
    code, stdout, stderr = run_cli("solve", tmp_path / "s.json", "--pixel-noise", "0.2")
    assert code == 0, stderr
    assert "settings chosen by held-out prediction (cross-validation by station): k1 with" in stdout


def test_an_equally_predictive_lens_that_moves_the_calibration_is_named():
    """Truth k1 -0.173, k2 0.025 at 0.5 px: k1 alone predicts held-out stations as well as k1k2 and is chosen, yet
    v0 lies 2.7 and the hand-eye rotation 2.3 of its standard errors from the truth. The warning names the other
    model and how far it moves them; with k1 alone as the truth, the same world gets no such warning."""
    import dataclasses

    from selfcal.result import WarningKind

    def calibrated(distortion):
        rng = np.random.default_rng(3)
        world = dataclasses.replace(random_world(rng, n_points=20, n_translations=3), distortion=distortion)
        return world, calibrate(world.to_session(rng=rng, image_noise_px=0.5), "refined", pixel_noise_px=0.5)

    world, calibration = calibrated({"k1": -0.173, "k2": 0.025})
    assert calibration.fit.distortion == "k1"
    assert abs(calibration.intrinsics.v0 - world.K[1, 2]) > 2 * calibration.uncertainty.std["v0"]
    warning = next(w.message for w in calibration.warnings if w.kind == WarningKind.LENS)
    assert warning.startswith("the chosen k1 with exact poses and k1k2 with ") and "v0 by" in warning
    assert "--distortion" in warning
    _, calibration = calibrated({"k1": -0.173})
    assert not any(w.kind == WarningKind.LENS for w in calibration.warnings)
