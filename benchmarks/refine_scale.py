"""Time and peak memory of method ``refined`` against the number of points and stations, beside scipy.

    OPENBLAS_NUM_THREADS=1 python benchmarks/refine_scale.py [--points 2,10,50,100,200,500] [--stations 6,30,60]

Random absolute-pose worlds (points at 300-1500 mm, 0.3 px image noise, 0.05 mm / 0.01 deg robot noise), each
solved four ways: plain loss; Huber loss with k1k2 distortion and robot noise (the issue's hard case); and,
for problems small enough, scipy's ``least_squares`` (``trf``, dense, the solver refined used for robust
losses before) on the same model and start. Peak memory is what ``tracemalloc`` sees numpy allocate during
the solve.
"""

from __future__ import annotations

import argparse
import time
import tracemalloc

import numpy as np
from scipy.optimize import least_squares

from selfcal.camera import Distortion
from selfcal.errors import DegenerateError
from selfcal.motions import MotionPlan
from selfcal.sim.world import random_world
from selfcal.solvers.model import ModelSpec, Observations, ReprojectionModel
from selfcal.solvers.options import RefineOptions
from selfcal.solvers.plan import check_linear_plan
from selfcal.solvers.refine import solve_refined
from selfcal.solvers.triangulation import triangulate_points

SCIPY_LARGEST = 40_000  # observations x parameters x 8 bytes: the dense Jacobian scipy needs


def session_of(points: int, stations: int, seed: int):
    """A noisy session whose translations the linear start can use (worlds with coplanar ones are redrawn)."""
    rng = np.random.default_rng(seed)
    while True:
        world = random_world(rng, n_points=points, n_translations=4, n_rotations=2, n_general=stations - 7,
                             depth_spread=0.3, skew=False, image_size=(1600, 1200))
        session = world.to_session(rng=rng, image_noise_px=0.3, motion_noise_mm=0.05, rotation_noise_deg=0.01)
        try:
            check_linear_plan(MotionPlan.of(session))
        except DegenerateError:
            continue
        return session


def measured(function):
    tracemalloc.start()
    start = time.perf_counter()
    result = function()
    seconds = time.perf_counter() - start
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return result, seconds, peak / 2**20


def scipy_trf(session, options):
    """The previous robust path: scipy's dense trust-region solver on the same model and start."""
    linear = solve_refined(session, MotionPlan.of(session), RefineOptions(pixel_noise_px=0.3))
    K0, T0 = linear.K.copy(), linear.T_flange_camera
    points0 = triangulate_points(K0, np.zeros(4), session.T_base_flange @ T0, session.points_px)
    spec = ModelSpec(distortion=options.distortion, pixel_noise_px=options.pixel_noise_px,
                     robot_noise=None if options.robot_noise is None else
                     (options.robot_noise[0], np.radians(options.robot_noise[1])))
    model = ReprojectionModel(spec, Observations.from_points(session.points_px, session.T_base_flange), T0[:3, :3])
    x0 = model.pack(K0, Distortion(), T0, points0)
    return least_squares(model.residuals, x0, jac=model.jacobian, method="trf", loss=str(options.loss),
                         f_scale=options.loss_scale_px / options.pixel_noise_px, x_scale="jac", max_nfev=200,
                         xtol=1e-12, ftol=1e-12, gtol=1e-12)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", default="2,10,50,100,200,500")
    parser.add_argument("--stations", default="6,30,60")
    args = parser.parse_args()
    cases = {"plain": RefineOptions(pixel_noise_px=0.3),
             "huber+k1k2+robot": RefineOptions(pixel_noise_px=0.3, loss="huber", distortion="k1k2",
                                               robot_noise=(0.05, 0.01))}
    print("| points | stations | observations | plain: s, MB | huber+k1k2+robot: s, MB | scipy trf, huber+k1k2+robot: s, MB |")
    print("|---|---|---|---|---|---|")
    for stations in (int(s) for s in args.stations.split(",")):
        for points in (int(p) for p in args.points.split(",")):
            session = session_of(points, stations, seed=points * 100 + stations)
            plan = MotionPlan.of(session)
            cells = []
            for options in cases.values():
                _, seconds, megabytes = measured(lambda: solve_refined(session, plan, options))
                cells.append(f"{seconds:.3f}, {megabytes:.0f}")
            observations = int(np.isfinite(session.points_px[..., 0]).sum())
            size = 2 * observations * (3 * points + 6 * stations + 12)
            if size <= SCIPY_LARGEST * 1000:
                _, seconds, megabytes = measured(lambda: scipy_trf(session, cases["huber+k1k2+robot"]))
                cells.append(f"{seconds:.3f}, {megabytes:.0f}")
            else:
                cells.append("-")
            print(f"| {points} | {stations} | {observations} | " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main()
