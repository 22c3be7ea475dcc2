"""Method linear: exact for any depths, any number of points and motions, missing points."""

from __future__ import annotations

import numpy as np
import pytest

from selfcal.errors import DegenerateError
from selfcal.session import Session, Station
from selfcal.sim.world import random_world

from helpers import assert_exact, draw_world_and_session, relative_errors, solve


@pytest.mark.parametrize("seed", range(40))
def test_exact_on_random_worlds_with_unequal_depths(seed):
    world, session = draw_world_and_session(np.random.default_rng(2000 + seed), hide_points=seed % 2 == 1)
    assert_exact(solve("linear", session), world)


def test_linear_is_exact_where_the_paper_is_not():
    world = random_world(np.random.default_rng(3), n_points=4, depth_spread=0.3)
    session = world.to_session()
    assert_exact(solve("linear", session), world)
    K_err, R_err, t_err = relative_errors(solve("sun2017", session), world)
    assert max(K_err, R_err, t_err) > 1e-3


def test_reference_must_see_two_points():
    session = random_world(np.random.default_rng(1), n_points=3).to_session()
    stations = list(session.stations)
    points = stations[0].points_px.copy()
    points[1:] = np.nan
    stations[0] = Station(stations[0].name, stations[0].T_base_flange, points)
    with pytest.raises(DegenerateError, match="reference.*sees 1 point"):
        solve("linear", Session(tuple(stations), session.reference, "mm", session.image_size))


def test_translations_must_still_span_space():
    world = random_world(np.random.default_rng(1), n_translations=2, n_general=3)
    with pytest.raises(DegenerateError, match="2 pure translation"):
        solve("linear", world.to_session())


def test_normalisation_keeps_noisy_overdetermined_systems_sane():
    # Many points and translations at realistic noise: the linear estimate stays near the truth.
    world = random_world(np.random.default_rng(8), n_points=20, n_translations=10, n_general=6,
                         depth_spread=0.2, skew=False)
    rng = np.random.default_rng(0)
    errors = [relative_errors(solve("linear", world.to_session(rng=rng, image_noise_px=0.5)), world)
              for _ in range(20)]
    assert np.median([e[0] for e in errors]) < 0.02
