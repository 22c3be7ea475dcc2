"""Method sun2017 on simulated absolute-pose worlds: exact recovery, invariances and degenerate input."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from selfcal.result import WarningKind
from selfcal.errors import DegenerateError, InputError
from selfcal.io.session_file import load_session, write_session
from selfcal.session import Session, Station
from selfcal.sim.paper import paper_world
from selfcal.sim.world import World, random_world

from helpers import ALL_CONVENTIONS, assert_exact, solve


@pytest.mark.parametrize("seed", range(60))
def test_exact_on_random_worlds(seed):
    rng = np.random.default_rng(1000 + seed)
    n_rot = int(rng.integers(0, 4))
    world = random_world(rng, n_points=int(rng.integers(2, 7)), n_translations=int(rng.integers(3, 7)),
                         n_rotations=n_rot, n_general=max(0, 2 - n_rot) + int(rng.integers(0, 2)))
    calibration = solve("sun2017", world.to_session())
    assert_exact(calibration, world)
    assert [w for w in calibration.warnings if w.kind != WarningKind.OUTSIDE_IMAGE] == []
    assert list(calibration.motion_groups["translations"]) == [n for n, k in zip(world.names, world.kinds)
                                                     if k == "translation"]


def test_paper_scene_is_exact():
    world = paper_world()
    calibration = solve("sun2017", world.to_session())
    assert_exact(calibration, world, tol=1e-10)
    # The paper's own numbers, independently of how the world is stored.
    assert np.allclose(calibration.intrinsics.as_dict()["fu"], 800.0, atol=1e-8)
    assert np.allclose(calibration.T_camera_flange[:3, 3], [20.21, 13.57, 17.83], atol=1e-8)


def test_paper_scene_reference_pixels_match_the_paper():
    # X01 = [200, 200, 500] through K of Section IV: u = 800*0.4 + 0.01*0.4 + 400, v = 600*0.4 + 280.
    points = paper_world().project()[0]
    assert np.allclose(points[0], [720.004, 520.0], atol=1e-9)
    assert np.allclose(points[1], [80.0 - 0.004, 40.0], atol=1e-9)


def test_same_world_in_every_convention_gives_the_same_result(tmp_path):
    world = random_world(np.random.default_rng(5), n_points=3, n_translations=4, n_rotations=1, n_general=2)
    results = []
    for convention in ALL_CONVENTIONS:
        for angle_unit in ("deg", "rad"):
            path = tmp_path / f"{convention}-{angle_unit}.yaml"
            write_session(world.to_session(), path, pose_convention=convention, angle_unit=angle_unit)
            results.append(solve("sun2017", load_session(path)))
    for calibration in results:
        assert_exact(calibration, world)
        assert np.allclose(calibration.T_flange_camera, results[0].T_flange_camera, atol=1e-9)
        assert np.allclose(calibration.K, results[0].K, atol=1e-7)


def test_metres_and_millimetres_agree():
    world = random_world(np.random.default_rng(8), n_general=1)
    in_m = solve("sun2017", world.to_session(length_unit="m"))
    assert in_m.length_unit == "m"
    assert_exact(in_m, world, length_scale=1e-3)


def test_station_order_and_reference_choice():
    world = random_world(np.random.default_rng(11), n_points=4, n_translations=4, n_rotations=3)
    session = world.to_session()
    stations = list(session.stations)
    shuffled = [stations[0], *np.random.default_rng(0).permutation(stations[1:])]
    a = solve("sun2017", session)
    b = solve("sun2017", Session(tuple(shuffled), session.reference, "mm", session.image_size))
    assert np.allclose(a.T_flange_camera, b.T_flange_camera, atol=1e-10)
    # The reference need not be first in the file.
    moved = Session(tuple([*stations[1:4], stations[0], *stations[4:]]), "s0", "mm", session.image_size)
    assert_exact(solve("sun2017", moved), world)


def test_equal_depth_assumption_matters():
    # The paper's method is exact only at equal depths; 10 mm on P1 already costs pixels on u0.
    offset = paper_world(depth_offset_mm=10.0)
    calibration = solve("sun2017", offset.to_session())
    assert abs(calibration.intrinsics.u0 - 400.0) > 1.0


def session_without(world, keep):
    session = world.to_session()
    stations = tuple(s for s in session.stations if s.name in keep)
    return Session(stations, session.reference, "mm", session.image_size)


def test_two_translations_are_refused():
    world = random_world(np.random.default_rng(2))
    with pytest.raises(DegenerateError, match="2 pure translation.*s1, s2"):
        solve("sun2017", session_without(world, {"s0", "s1", "s2", "s4", "s5"}))


def test_one_rotation_is_refused():
    world = random_world(np.random.default_rng(2))
    with pytest.raises(DegenerateError, match="1 rotating motion.*s4"):
        solve("sun2017", session_without(world, {"s0", "s1", "s2", "s3", "s4"}))


def _with_poses(world, poses):
    return World(K=world.K, T_flange_camera=world.T_flange_camera, points_base=world.points_base,
                 T_base_flange=np.array(poses), names=tuple(f"s{i}" for i in range(len(poses))),
                 kinds=("reference",) + ("?",) * (len(poses) - 1), image_size=world.image_size)


def test_coplanar_and_collinear_translations_are_refused():
    world = random_world(np.random.default_rng(4))
    T0 = world.T_base_flange[0]
    rotations = list(world.T_base_flange[4:])

    def shifted(d):
        T = T0.copy()
        T[:3, 3] += d
        return T

    coplanar = _with_poses(world, [T0, shifted([30, 0, 0]), shifted([0, 30, 0]), shifted([20, 20, 0]), *rotations])
    with pytest.raises(DegenerateError, match="translations s1, s2, s3 are coplanar"):
        solve("sun2017", coplanar.to_session())
    collinear = _with_poses(world, [T0, shifted([30, 0, 0]), shifted([-20, 0, 0]), shifted([50, 0, 0]), *rotations])
    with pytest.raises(DegenerateError, match="collinear"):
        solve("sun2017", collinear.to_session())


def test_parallel_rotation_axes_are_refused():
    world = random_world(np.random.default_rng(6))
    T0 = world.T_base_flange[0]
    axis = np.array([0.2, -0.5, 0.8])
    axis /= np.linalg.norm(axis)
    turns = []
    for angle in (10.0, -15.0, 20.0):
        T = T0.copy()
        T[:3, :3] = T0[:3, :3] @ Rotation.from_rotvec(np.radians(angle) * axis).as_matrix()
        turns.append(T)
    parallel = _with_poses(world, [*world.T_base_flange[:4], *turns])
    with pytest.raises(DegenerateError, match="parallel axes"):
        solve("sun2017", parallel.to_session())


def test_missing_point_is_refused_with_station_and_point():
    session = random_world(np.random.default_rng(9), n_points=3).to_session()
    stations = list(session.stations)
    points = stations[4].points_px.copy()
    points[2] = np.nan
    stations[4] = Station(stations[4].name, stations[4].T_base_flange, points)
    with pytest.raises(InputError, match="station 's4', field 'points': point 2"):
        solve("sun2017", Session(tuple(stations), session.reference, "mm", session.image_size, source="x.yaml"))


def test_a_repeat_of_the_reference_is_ignored_with_a_warning():
    world = random_world(np.random.default_rng(12))
    repeated = _with_poses(world, [*world.T_base_flange, world.T_base_flange[0]])
    calibration = solve("sun2017", repeated.to_session())
    assert_exact(calibration, world)
    assert calibration.motion_groups["repeats"] == ("s6",)
    assert any("s6" in w.message for w in calibration.warnings)


def test_mirrored_points_are_refused_not_answered():
    # Swapping u and v (a transposed image) cannot be a real camera: refuse rather than answer.
    session = random_world(np.random.default_rng(13)).to_session()
    flipped = tuple(Station(s.name, s.T_base_flange, s.points_px[:, ::-1].copy()) for s in session.stations)
    with pytest.raises(DegenerateError, match="negative focal length"):
        solve("sun2017", Session(flipped, session.reference, "mm", session.image_size))
