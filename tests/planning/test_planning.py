"""The planner: its information adds up to the Cramér-Rao bound, the paper's method's linearised covariance
matches Monte Carlo, and the issue's acceptance: plans keep the points in view (also with wrong guesses), beat
Table II by 3x, predict what the solvers reach, and round-trip through the command line."""

from __future__ import annotations

import numpy as np
import pytest

from selfcal.errors import InputError
from selfcal.geometry import rotation_angle_deg
from selfcal.lab.montecarlo import run_trials
from selfcal.motions import MotionPlan
from selfcal.planning.candidates import Bounds
from selfcal.planning.check import check_poses
from selfcal.planning.design import plan_design
from selfcal.planning.guesses import Guesses
from selfcal.planning.information import (DEFAULT_TARGET, Target, calibration_covariances, reported_std,
                                          station_information)
from selfcal.planning.linear_prediction import NAMES, sun2017_covariances
from selfcal.planning.planned import make_plan
from selfcal.sim.paper import K_PAPER, POINTS_CAMERA_MM, REFERENCE_T_BASE_FLANGE, paper_world
from selfcal.sim.world import World, noisy_observations, random_world
from selfcal.solvers.engine.model import ModelSpec
from selfcal.solvers.judge.plan import check_linear_plan
from selfcal.solvers.engine.uncertainty import cramer_rao_bound

#: The issue's bounds: Table II's motion sizes.
TABLE_II_BOUNDS = Bounds(max_translation_mm=40.0, max_rotation_deg=30.0, margin_px=20.0)
TARGET = Target.parse(DEFAULT_TARGET, 800.0)


def paper_guesses(**changes) -> Guesses:
    world = paper_world()
    values = dict(K=K_PAPER, image_size=world.image_size, T_mount_camera=world.T_flange_camera,
                  points_camera=np.array(POINTS_CAMERA_MM), T_base_flange_reference=REFERENCE_T_BASE_FLANGE)
    return Guesses(**{**values, **changes})


def world_of(guesses: Guesses, poses: np.ndarray, kinds) -> World:
    return World(K=guesses.K, T_flange_camera=guesses.T_mount_camera, points_base=guesses.points_scene,
                 T_base_flange=poses, names=tuple(f"s{i}" for i in range(len(poses))), kinds=tuple(kinds),
                 image_size=guesses.image_size)


def in_image(world: World, margin: float = 0.0) -> np.ndarray:
    """Whether every point is inside the image at each station (by the simulator's own projection)."""
    uv = world.project()
    width, height = world.image_size
    z = world.points_camera()[..., 2]
    inside = ((uv[..., 0] >= margin - 0.5) & (uv[..., 0] <= width - 0.5 - margin) & (uv[..., 1] >= margin - 0.5)
              & (uv[..., 1] <= height - 0.5 - margin) & (z > 0))
    return inside.all(axis=1)


def rms_of(results, name: str) -> float:
    return results.rms(name)


@pytest.mark.parametrize("robot_noise", [None, (0.5, np.radians(0.05))])
def test_the_stations_information_adds_up_to_the_cramer_rao_bound(robot_noise):
    world = random_world(np.random.default_rng(4), n_points=5, n_general=3, depth_spread=0.3)
    guesses = Guesses(K=np.array([[world.K[0, 0], 0, world.K[0, 2]], [0, world.K[1, 1], world.K[1, 2]], [0, 0, 1]]),
                      image_size=world.image_size, T_mount_camera=world.T_flange_camera,
                      points_camera=world.points_camera()[0], T_base_flange_reference=world.T_base_flange[0])
    spec = ModelSpec(skew=False, pixel_noise_px=0.7, robot_noise=robot_noise)
    information = station_information(guesses, world.T_base_flange, spec).sum(axis=0)
    ours = calibration_covariances(information, len(spec.calibration_names))
    bound = cramer_rao_bound(guesses.K, world.T_flange_camera, world.points_base, world.T_base_flange,
                             pixel_noise_px=0.7, skew=False, robot_noise=robot_noise)
    std = reported_std(ours, spec)
    for name, value in bound.std.items():
        assert std[name] == pytest.approx(value, rel=1e-6), name
    assert std["translation"] == pytest.approx(bound.translation_std, rel=1e-6)
    if robot_noise is None:  # the points eliminated block by block give the same
        blocks = calibration_covariances(information, len(spec.calibration_names), points_coupled=False)
        scale = np.sqrt(np.outer(np.diag(ours), np.diag(ours)))
        assert np.all(np.abs(blocks - ours) < 1e-5 * scale)


def test_the_linearised_covariance_of_sun2017_matches_its_monte_carlo_errors():
    world = paper_world()
    guesses = paper_guesses()
    assert tuple(ModelSpec(skew=True).calibration_names) == NAMES
    predicted = reported_std(sun2017_covariances(guesses, world.T_base_flange[None], list(world.kinds), 0.1)[0],
                             ModelSpec(skew=True))
    points, poses = noisy_observations(world, 400, np.random.default_rng(1), image_noise_px=0.1)
    simulated = run_trials([world], points, poses, methods={"sun2017": {}}, planned_roles=True)["sun2017"]
    for name in ("fu", "translation", "rotation_deg"):
        assert simulated.rms(name) == pytest.approx(predicted[name], rel=0.15), name


def test_plans_keep_the_points_in_view_and_move_enough():
    guesses = paper_guesses()
    for protocol, stations in (("sun2017", 6), ("free", 12)):
        design = plan_design(guesses, TABLE_II_BOUNDS, ModelSpec(skew=protocol == "sun2017", pixel_noise_px=1.0),
                             TARGET, stations=stations, protocol=protocol)
        world = world_of(guesses, design.T_scene_mount, design.kinds)
        assert in_image(world, margin=TABLE_II_BOUNDS.margin_px).all()
        session = world.session_of(world.project(), world.T_base_flange)
        plan = MotionPlan.of(session)
        check_linear_plan(plan)  # not degenerate for the linear methods
        assert len(plan.translations) >= 3 and len(plan.rotating) >= 2
        shifts = np.linalg.norm(design.T_scene_mount[:, :3, 3] - REFERENCE_T_BASE_FLANGE[:3, 3], axis=1)
        assert shifts.max() <= 40.0 + 1e-6
        turns = rotation_angle_deg(np.swapaxes(design.T_scene_mount[:, :3, :3], 1, 2) @ REFERENCE_T_BASE_FLANGE[:3, :3])
        assert turns.max() <= 30.0 + 1e-6 and turns.max() > 10.0


def test_a_plan_made_with_wrong_guesses_still_sees_every_point_and_is_not_degenerate():
    """Issue 13 (5): the true camera's focal length 10 % off the guess, its mount turned by 5 deg, the
    points' depths 20 % off."""
    guesses = paper_guesses()
    rng = np.random.default_rng(7)
    for protocol, stations in (("sun2017", 6), ("free", 12)):
        design = plan_design(guesses, TABLE_II_BOUNDS, ModelSpec(pixel_noise_px=1.0), TARGET, stations=stations,
                             protocol=protocol)
        for _ in range(40):
            axis = rng.normal(size=3)
            truth = guesses.perturbed(rng.choice([0.9, 1.1]), 5.0 * axis / np.linalg.norm(axis), rng.choice([0.8, 1.2]))
            world = world_of(truth, design.T_scene_mount, design.kinds)
            assert in_image(world)[1:].all()  # the reference is where the user put it
            bound = cramer_rao_bound(truth.K, truth.T_mount_camera, truth.points_scene, design.T_scene_mount,
                                     pixel_noise_px=1.0, skew=False)
            assert np.isfinite(bound.condition) and bound.std["fu"] < 0.05 * truth.K[0, 0]
            check_linear_plan(MotionPlan.of(world.session_of(world.project(), world.T_base_flange)))


def test_sun2017_protocol_beats_table_ii_three_times_predicted_and_simulated():
    """Issue 13 (a): Table II's motion sizes as bounds, 1 px, 200 trials of the paper's method."""
    world_ii = paper_world()
    guesses = paper_guesses()
    assert not in_image(world_ii).all()  # Table II's rotations carry the points out of the image
    plan = make_plan(guesses, TABLE_II_BOUNDS, ModelSpec(skew=True, pixel_noise_px=1.0), TARGET, protocol="sun2017")
    planned = world_of(guesses, plan.design.T_scene_mount, plan.design.kinds)
    assert in_image(planned).all()

    bound_ii = reported_std(calibration_covariances(station_information(guesses, world_ii.T_base_flange,
                                                                        ModelSpec(skew=True)).sum(0), 11),
                            ModelSpec(skew=True))
    linear_ii = reported_std(sun2017_covariances(guesses, world_ii.T_base_flange[None], list(world_ii.kinds), 1.0)[0],
                             ModelSpec(skew=True))
    rng = np.random.default_rng(13)
    simulated = {}
    for name, world in (("table", world_ii), ("plan", planned)):
        points, poses = noisy_observations(world, 200, rng, image_noise_px=1.0)
        simulated[name] = run_trials([world], points, poses, methods={"sun2017": {}})["sun2017"]
        assert simulated[name].failures == 0
    for quantity in ("fu", "translation"):
        assert bound_ii[quantity] >= 3 * plan.design.std[quantity], quantity
        assert linear_ii[quantity] >= 3 * plan.sun2017_std[quantity], quantity
        assert simulated["table"].rms(quantity) >= 3 * simulated["plan"].rms(quantity), quantity


def test_free_design_predicts_what_refined_reaches_and_beats_the_protocol():
    """Issue 13 (b): 12 stations, the same bounds; predicted and simulated RMS within 15 %."""
    guesses = paper_guesses()
    free = make_plan(guesses, TABLE_II_BOUNDS, ModelSpec(skew=False, pixel_noise_px=1.0), TARGET, stations=12)
    protocol = make_plan(guesses, TABLE_II_BOUNDS, ModelSpec(skew=True, pixel_noise_px=1.0), TARGET,
                         protocol="sun2017")
    world = world_of(guesses, free.design.T_scene_mount, free.design.kinds)
    points, poses = noisy_observations(world, 200, np.random.default_rng(21), image_noise_px=1.0)
    refined = run_trials([world], points, poses, methods={"refined": {}})["refined"]
    assert refined.failures == 0
    for quantity in ("fu", "fv", "u0", "v0", "translation", "rotation_deg"):
        assert refined.rms(quantity) == pytest.approx(free.design.std[quantity], rel=0.15), quantity
    for quantity in ("fu", "translation"):
        assert free.design.std[quantity] < protocol.design.std[quantity]
        assert refined.rms(quantity) < protocol.sun2017_std[quantity]


def test_robot_noise_in_the_prediction_costs_accuracy():
    guesses = paper_guesses()
    exact = plan_design(guesses, TABLE_II_BOUNDS, ModelSpec(pixel_noise_px=0.5), TARGET, stations=8)
    noisy_spec = ModelSpec(pixel_noise_px=0.5, robot_noise=(0.5, np.radians(0.05)))
    noisy = plan_design(guesses, TABLE_II_BOUNDS, noisy_spec, TARGET, stations=8)
    bound = cramer_rao_bound(guesses.K, guesses.T_mount_camera, guesses.points_scene, noisy.T_scene_mount,
                             pixel_noise_px=0.5, skew=False, robot_noise=(0.5, np.radians(0.05)))
    assert noisy.std["translation"] == pytest.approx(bound.translation_std, rel=1e-6)
    assert noisy.std["translation"] > exact.std["translation"]


def test_a_target_search_finds_the_fewest_stations():
    guesses = paper_guesses()
    spec = ModelSpec(pixel_noise_px=0.3)
    target = Target.parse("t=2mm,rot=0.15deg", 800.0)
    plan = make_plan(guesses, TABLE_II_BOUNDS, spec, target, search_target=True, max_stations=30)
    assert plan.target_met
    S = len(plan.design.kinds)
    assert plan.design.std["translation"] <= 2.0 and plan.design.std["rotation_deg"] <= 0.15
    fewer = plan_design(guesses, TABLE_II_BOUNDS, spec, target, stations=S - 1, rng=np.random.default_rng(2017))
    assert fewer.std["translation"] > 2.0 or fewer.std["rotation_deg"] > 0.15
    hopeless = make_plan(guesses, TABLE_II_BOUNDS, spec, Target.parse("t=0.01mm", 800.0), search_target=True,
                         max_stations=8)
    assert hopeless.target_met is False and len(hopeless.design.kinds) == 8


def test_check_names_the_weak_directions_and_a_motion_that_helps():
    world = paper_world()
    guesses = paper_guesses()
    spec = ModelSpec(skew=True, pixel_noise_px=1.0)
    found = check_poses(guesses, world.T_base_flange, np.full((6, 2, 2), np.nan), spec, TARGET, TABLE_II_BOUNDS)
    # the rotations' points fall outside the image: predicted unseen, so the check is worse than the bound
    assert not found.visible[4:].all() and found.visible[:4].all()
    with_all = cramer_rao_bound(world.K, world.T_flange_camera, world.points_base, world.T_base_flange,
                                pixel_noise_px=1.0)
    assert found.std["fu"] > with_all.std["fu"]
    assert found.weak and found.weak[0].ratio > 1 and found.weak[0].components
    assert found.std_with_best["fu"] < found.std["fu"]
    assert found.best_motion is not None


def test_target_spec_errors_name_the_item():
    assert Target.parse("fu=0.5%,t=0.002m", 800.0).std == {"fu": 4.0, "t": 2.0}
    for bad in ("speed=1", "rot=0.05", "t=-1mm", "fu=nan%", "rot=x deg", ""):
        with pytest.raises(InputError, match="--target-std"):
            Target.parse(bad, 800.0)
