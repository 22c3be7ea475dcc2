"""The batched linear solvers agree with the per-session ones."""

from __future__ import annotations

import numpy as np
import pytest

from selfcal.solvers.batched import batch_inputs, solve_linear_batch, solve_sun2017_batch
from selfcal.motions import classify_motions
from selfcal.sim.paper import paper_world
from selfcal.sim.scenes import rich_world
from selfcal.solvers.linear import solve_linear
from selfcal.solvers.sun2017 import solve_sun2017


@pytest.mark.parametrize("scene", ["paper", "rich"])
def test_batched_solvers_match_the_per_session_solvers(scene):
    world = paper_world() if scene == "paper" else rich_world()
    rng = np.random.default_rng(0)
    sessions = [world.to_session(rng=rng, image_noise_px=0.5, motion_noise_mm=0.05) for _ in range(20)]
    motions = [classify_motions(s) for s in sessions]
    inputs = batch_inputs(sessions, motions)
    K, T = solve_sun2017_batch(*inputs)
    K_lin, T_lin = solve_linear_batch(*inputs, image_size=world.image_size)
    for i, session in enumerate(sessions):
        paper = solve_sun2017(session)
        linear = solve_linear(session)
        assert np.allclose(K[i], paper.K, rtol=1e-8, atol=1e-8)
        assert np.allclose(T[i], paper.T_flange_camera, rtol=1e-8, atol=1e-8)
        assert np.allclose(K_lin[i], linear.K, rtol=1e-8, atol=1e-8)
        assert np.allclose(T_lin[i], linear.T_flange_camera, rtol=1e-8, atol=1e-8)
