"""Time per calibration of selfcal's methods against OpenCV's calibrateHandEye, and batched throughput.

    python benchmarks/calibration_speed.py [--repeat 20]

For a plan of S stations of the vs-opencv scene (a 9 x 6 board, 0.2 px image noise, 0.05 mm / 0.01 deg
robot noise): selfcal's sun2017, linear and refined (two board corners as the points, and all 54) on one
session, against OpenCV's calibrateHandEye (Tsai, Park) given the board poses (which a board pipeline
gets from calibrateCamera and solvePnP, timed separately). Then trials per second of the batched
linear solvers on the paper's scene. One thread for OpenCV; numpy's BLAS as installed.
"""

from __future__ import annotations

import argparse
import platform
import time

import cv2
import numpy as np

from selfcal.lab.vs_opencv import VS_OPENCV_NOISE, VS_OPENCV_TOLERANCES, board_world
from selfcal.motions import MotionPlan
from selfcal.session import Session, Station
from selfcal.sim.paper import paper_world
from selfcal.sim.world import noisy_observations
from selfcal.solvers import METHODS
from selfcal.solvers.options import Options, RefineOptions
from selfcal.solvers.linear.paper_equations import planned_inputs, solve_linear_batch, solve_sun2017_batch

LINEAR = Options(tolerances=VS_OPENCV_TOLERANCES)


def method_alone(name: str, session: Session, options: Options) -> None:
    """One method as ``calibrate`` runs it, without the residuals, plan warnings and verdict around it."""
    METHODS[name](session, MotionPlan.of(session, options.tolerances), options)


def median_ms(function, repeat):
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        function()
        times.append(1000 * (time.perf_counter() - start))
    return float(np.median(times))


def subset(session: Session, points) -> Session:
    return Session(tuple(Station(s.name, s.T_base_flange, s.points_px[list(points)]) for s in session.stations),
                   session.reference, session.length_unit, session.image_size)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=20)
    args = parser.parse_args()
    cv2.setNumThreads(1)
    print(f"machine: {platform.machine()}, {platform.python_implementation()} {platform.python_version()}, "
          f"numpy {np.__version__}, OpenCV {cv2.__version__}")
    print()
    print("| stations | sun2017, 2 points | linear, 2 points | refined, 2 points | refined, 54 points | "
          "OpenCV calibrateCamera + solvePnP | calibrateHandEye Tsai | calibrateHandEye Park |")
    print("|---|---|---|---|---|---|---|---|")
    image_noise, position_noise, rotation_noise = VS_OPENCV_NOISE
    for stations in (6, 10, 20, 30):
        world, object_points = board_world(stations)
        points, poses = noisy_observations(world, 1, np.random.default_rng(0), image_noise_px=image_noise,
                                           motion_noise_mm=position_noise, rotation_noise_deg=rotation_noise)
        session = world.session_of(points[0], poses[0])
        two = subset(session, (0, 53))
        refined = RefineOptions(skew=True, pixel_noise_px=image_noise, tolerances=VS_OPENCV_TOLERANCES,
                                distortion="none", robot_noise=None)
        cells = [median_ms(lambda: method_alone("sun2017", two, LINEAR), args.repeat),
                 median_ms(lambda: method_alone("linear", two, LINEAR), args.repeat),
                 median_ms(lambda: method_alone("refined", two, refined), args.repeat),
                 median_ms(lambda: method_alone("refined", session, refined), max(3, args.repeat // 4))]
        image_points = [c.astype(np.float32).reshape(-1, 1, 2) for c in points[0]]
        board_points = [object_points.astype(np.float32).reshape(-1, 1, 3)] * len(image_points)

        def board_poses():
            _, K, _, _, _ = cv2.calibrateCamera(board_points, image_points, world.image_size, None, None,
                                                flags=cv2.CALIB_FIX_K1 | cv2.CALIB_FIX_K2 | cv2.CALIB_FIX_K3
                                                | cv2.CALIB_ZERO_TANGENT_DIST)
            return K, [cv2.solvePnP(b, i, K, np.zeros(5))[1:] for b, i in zip(board_points, image_points)]

        cells.append(median_ms(board_poses, max(3, args.repeat // 4)))
        K, pnp = board_poses()
        R_t2c = [cv2.Rodrigues(r)[0] for r, _ in pnp]
        t_t2c = [t for _, t in pnp]
        R_g2b = [T[:3, :3] for T in poses[0]]
        t_g2b = [T[:3, 3:4] for T in poses[0]]
        for method in (cv2.CALIB_HAND_EYE_TSAI, cv2.CALIB_HAND_EYE_PARK):
            cells.append(median_ms(lambda: cv2.calibrateHandEye(R_g2b, t_g2b, R_t2c, t_t2c, method=method),
                                   args.repeat))
        print(f"| {stations} | " + " | ".join(f"{c:.2f} ms" for c in cells) + " |")
    print()
    world = paper_world()
    batch = 10000
    points, poses = noisy_observations(world, batch, np.random.default_rng(1), image_noise_px=0.5)
    inputs = planned_inputs(world.kinds, points, poses)
    for name, solver, extra in (("sun2017", solve_sun2017_batch, {}),
                                ("linear", solve_linear_batch, {"image_size": world.image_size})):
        ms = median_ms(lambda: solver(*inputs, **extra), 5)
        one = world.session_of(points[0], poses[0])
        single = median_ms(lambda: method_alone(name, one, Options()), args.repeat)
        print(f"batched {name}: {batch / (ms / 1000):,.0f} trials per second on the paper's scene "
              f"({batch} trials in {ms:.0f} ms; one session alone {single:.2f} ms)")


if __name__ == "__main__":
    main()
