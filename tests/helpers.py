"""Helpers shared by the tests: worlds, error measures, running a method or the command line."""

from __future__ import annotations

import numpy as np
import csv
import importlib.util
import json
import os
import re
import shlex
from pathlib import Path

from click.testing import CliRunner
from scipy.spatial.transform import Rotation

from selfcal.geometry import VENDOR_ALIASES, rotation_difference_deg, transform_to_pose
from selfcal.io.result_file import result_from_dict
from selfcal.io.pose_files import csv_columns
from selfcal.motions import MotionPlan
from selfcal.session import Session, Station
from selfcal.sim.world import World, random_world
from selfcal.solvers import METHODS
from selfcal.solvers.options import Method, options_for

#: The shared real and rendered data sets (../shared/data, or $SELFCAL_DATA).
DATA_DIR = Path(os.environ.get("SELFCAL_DATA", Path(__file__).resolve().parents[2] / "shared" / "data"))
#: Whether OpenCV is installed (tests marked ``needs_cv2`` skip without it).
HAS_CV2 = importlib.util.find_spec("cv2") is not None

#: Every pose convention, with Euler sequences of both kinds and the vendor aliases.
ALL_CONVENTIONS = ["matrix", "xyz_quat_wxyz", "xyz_quat_xyzw", "xyz_rotvec", "xyz_euler_xyz",
                   "xyz_euler_ZYX", "xyz_euler_zxz", "xyz_euler_YXY", *VENDOR_ALIASES]


def solve(method: str, session: Session, **values):
    """Run one method alone (no residuals of the linear methods, no plan warnings, no verdict)."""
    method = Method.parse(method)
    options = options_for(method, **values)
    return METHODS[method](session, MotionPlan.of(session, options.tolerances), options)


def relative_errors(calibration, world: World, length_scale=1.0):
    """Largest relative intrinsics error, hand-eye rotation error (rad) and relative translation error."""
    K_err = np.abs(calibration.K - world.K).max() / world.K[0, 0]
    R_err = np.linalg.norm(Rotation.from_matrix(
        calibration.T_flange_camera[:3, :3].T @ world.T_flange_camera[:3, :3]).as_rotvec())
    t_true = world.T_flange_camera[:3, 3] * length_scale
    t_err = np.linalg.norm(calibration.T_flange_camera[:3, 3] - t_true) / np.linalg.norm(t_true)
    return K_err, R_err, t_err


def assert_within_standard_errors(calibration, world: World, k: float):
    """Every intrinsic (skew aside) and every hand-eye component within ``k`` reported standard errors of the
    world's truth (an eye-in-hand or an eye-to-hand world)."""
    from selfcal.lab.montecarlo import errors_of

    errors = errors_of(calibration.K, calibration.T_mount_camera, world)
    std = calibration.uncertainty.std
    for name in ("fu", "fv", "u0", "v0", "rotation_x_deg", "rotation_y_deg", "rotation_z_deg", "translation_x",
                 "translation_y", "translation_z"):
        assert abs(errors[name]) < k * std[name], (name, errors[name], std[name])


def assert_exact(calibration, world, length_scale=1.0, tol=1e-8):
    K_err, R_err, t_err = relative_errors(calibration, world, length_scale)
    assert K_err < tol and R_err < tol and t_err < tol, (K_err, R_err, t_err)


def drop_points(session: Session, rng, share: float) -> Session:
    """Hide a share of the observations away from the reference (each point stays seen somewhere)."""
    stations = []
    for station in session.stations:
        points = station.points_px.copy()
        if station.name != session.reference:
            hide = rng.random(len(points)) < share
            hide[int(rng.integers(len(points)))] = False
            points[hide] = np.nan
        stations.append(Station(station.name, station.T_base_flange, points))
    return Session(tuple(stations), session.reference, session.length_unit, session.image_size)


def draw_world_and_session(rng, hide_points: bool):
    """2-20 points with depths within +-30 %, 3-10 translations, 2-6 rotations or general motions."""
    n_rot = int(rng.integers(0, 4))
    world = random_world(rng, n_points=int(rng.integers(2, 21)), n_translations=int(rng.integers(3, 11)),
                         n_rotations=n_rot, n_general=int(rng.integers(max(0, 2 - n_rot), 7 - n_rot)),
                         depth_spread=0.3)
    session = world.to_session()
    if world.points_base.shape[0] > 3 and hide_points:
        session = drop_points(session, rng, 0.3)
    return world, session


def fisher_by_finite_differences(world: World, sigma: float, skew: bool):
    """Fisher information of the calibration from the simulator's World.project, by central differences.

    Parameters in the order of ModelSpec: intrinsics, rotation about camera axes (right perturbation of
    R_flange_camera), flange-frame translation, then every point in the base frame.
    """
    names = ["fu", "fv", "skew", "u0", "v0"] if skew else ["fu", "fv", "u0", "v0"]
    entry = {"fu": (0, 0), "fv": (1, 1), "skew": (0, 1), "u0": (0, 2), "v0": (1, 2)}
    n_points = len(world.points_base)

    def image(theta):
        K = world.K.copy()
        for i, name in enumerate(names):
            K[entry[name]] = theta[i]
        n = len(names)
        T = world.T_flange_camera.copy()
        T[:3, :3] = T[:3, :3] @ Rotation.from_rotvec(theta[n:n + 3]).as_matrix()
        T[:3, 3] = theta[n + 3:n + 6]
        points = theta[n + 6:].reshape(n_points, 3)
        moved = World(K=K, T_flange_camera=T, points_base=points, T_base_flange=world.T_base_flange,
                      names=world.names, kinds=world.kinds, image_size=world.image_size)
        return moved.project().ravel() / sigma

    theta0 = np.concatenate([[world.K[entry[n]] for n in names], np.zeros(3), world.T_flange_camera[:3, 3],
                             world.points_base.ravel()])
    J = central_differences(image, theta0, step=1e-6)
    return np.linalg.inv(J.T @ J)[: len(names) + 6, : len(names) + 6]


def central_differences(f, x, step=1e-6):
    """The Jacobian of ``f`` at ``x`` by central differences."""
    f0 = f(x)
    J = np.zeros((f0.size, x.size))
    for i in range(x.size):
        dx = np.zeros_like(x)
        dx[i] = step * max(1.0, abs(x[i]))
        J[:, i] = (f(x + dx) - f(x - dx)) / (2 * dx[i])
    return J


NUMBER = re.compile(r"-?\d+(?:\.\d+)?(?:e[-+]?\d+)?")


def same_up_to_rounding(expected: str, actual: str, relative: float = 1e-6) -> bool:
    """Whether two printed texts are the same but for numbers within ``relative`` of each other."""
    if NUMBER.sub("#", expected) != NUMBER.sub("#", actual):
        return False
    return all(abs(float(e) - float(a)) <= relative * max(abs(float(e)), 1e-9)
               for e, a in zip(NUMBER.findall(expected), NUMBER.findall(actual)))


def documented_commands(text: str) -> list[tuple[str, str | None]]:
    """The ``sh`` blocks of a page, one command each, with the output block (``text`` or ``yaml``) that
    follows it, if any."""
    blocks = re.findall(r"```(\w+)\n(.*?)```", text, re.S)
    pairs = []
    for i, (kind, body) in enumerate(blocks):
        if kind != "sh":
            continue
        following = blocks[i + 1] if i + 1 < len(blocks) and blocks[i + 1][0] in ("text", "yaml") else None
        body = body.replace("\\\n", " ")  # a command continued over several lines
        commands = [line.split(" #")[0].strip() for line in body.splitlines()
                    if line.strip() and not line.lstrip().startswith("#")]
        for k, command in enumerate(commands):
            pairs.append((command, following[1] if following and k == len(commands) - 1 else None))
    return pairs


def run_documented(command: str, substitutions: dict[str, str] | None = None) -> tuple[int, str, str]:
    """Run one documented ``selfcal ...`` command in-process (``> FILE`` writes its stdout to FILE)."""
    for name, value in (substitutions or {}).items():
        command = command.replace(name, value)
    words, _, target = command.partition(" > ")
    arguments = shlex.split(words)
    assert arguments[0] == "selfcal", command
    code, out, err = run_cli(*arguments[1:])
    if target:
        Path(target.strip()).write_text(out)
    return code, out, err


def run_cli(*args):
    """Run ``selfcal ARGS`` in-process; returns the exit code, stdout and stderr."""
    from selfcal.cli import cli

    result = CliRunner().invoke(cli, [str(a) for a in args])
    return result.exit_code, result.stdout, result.stderr


def write_pose_csv(path, poses, convention, names=None, degrees=True):
    """Write poses ``(S, 4, 4)`` as a CSV pose file (with an ``image`` column when ``names`` are given)."""
    columns = csv_columns(convention)
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow((["image"] if names else []) + columns)
        for i, T in enumerate(poses):
            writer.writerow(([names[i]] if names else []) + transform_to_pose(T, convention, degrees=degrees))


def assert_near_truth(result: dict, truth_path: Path, k: float = 3.0) -> None:
    """A result's intrinsics, hand-eye translation (per axis) and rotation within ``k`` standard errors of a
    simulation's truth file (eye-in-hand or eye-to-hand)."""
    truth = json.loads(truth_path.read_text())
    calibration = result_from_dict(result)
    std = calibration.uncertainty.std
    for name in ("fu", "fv", "u0", "v0"):
        assert abs(getattr(calibration.intrinsics, name) - truth["intrinsics"][name]) < k * std[name], name
    T_truth = np.array(truth["T_base_camera" if truth.get("setup") == "eye-to-hand" else "T_flange_camera"])
    translation = calibration.T_mount_camera[:3, 3] - T_truth[:3, 3]
    for axis, error in zip("xyz", translation):
        assert abs(error) < k * std[f"translation_{axis}"], axis
    assert rotation_difference_deg(calibration.T_mount_camera[:3, :3], T_truth[:3, :3]) < k * max(
        std[f"rotation_{a}_deg"] for a in "xyz") * np.sqrt(3)
