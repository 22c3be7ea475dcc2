"""Time and peak memory of method ``refined`` against the number of points and stations, beside scipy.

    OPENBLAS_NUM_THREADS=1 python benchmarks/refine_scale.py [--points 2,10,50,100,200,500] [--stations 6,30,60]

Random absolute-pose worlds (points at 300-1500 mm, 0.3 px image noise, 0.05 mm / 0.01 deg robot noise), each
solved four ways: selfcal's ``refined`` with the plain loss, and with a Huber loss, k1k2 distortion and robot
noise; scipy's ``least_squares`` (``trf``) on the same model and start with the same loss, dense (the
solver refined used for robust losses before; only where its Jacobian fits) and with a sparse Jacobian
and ``tr_solver="lsmr"``. Peak memory is what ``tracemalloc`` sees numpy allocate during
a second run of each solve (timed apart: tracing slows numpy).
"""

from __future__ import annotations

import argparse
import time
import tracemalloc

import numpy as np
from scipy.optimize import least_squares
from scipy.sparse import coo_matrix

from selfcal.camera import Distortion
from selfcal.errors import DegenerateError
from selfcal.motions import MotionPlan
from selfcal.sim.world import random_world
from selfcal.solvers.engine.model import ModelSpec, Observations, ReprojectionModel
from selfcal.solvers.options import RefineOptions
from selfcal.solvers.judge.plan import check_linear_plan
from selfcal.solvers.refined.fit import solve_refined
from selfcal.solvers.engine.triangulation import triangulate_points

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
    """Seconds of one run, then the peak memory of a second run under ``tracemalloc`` (which slows numpy)."""
    start = time.perf_counter()
    result = function()
    seconds = time.perf_counter() - start
    tracemalloc.start()
    function()
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return result, seconds, peak / 2**20


def sparse_jacobian(model: ReprojectionModel, x: np.ndarray):
    """The model's Jacobian as a scipy sparse matrix, assembled from its blocks (no dense array)."""
    blocks = model.jacobian_blocks(x)
    obs = model.obs
    M = len(obs.station)
    rows = np.arange(2 * M).reshape(M, 2)
    parts = [(rows[:, :, None], np.arange(model.n_calibration)[None, None, :], blocks.calibration),
             (rows[:, :, None], (model.s_points.start + 3 * obs.point[:, None] + np.arange(3))[:, None, :],
              blocks.point)]
    if blocks.pose is not None:
        parts.append((rows[:, :, None], (model.s_poses.start + 6 * obs.station[:, None] + np.arange(6))[:, None, :],
                      blocks.pose))
        prior_rows = 2 * M + np.arange(6 * model.n_stations)
        parts.append((prior_rows, model.s_poses.start + np.arange(6 * model.n_stations),
                      np.tile(blocks.prior, model.n_stations)))
    r, c, v = zip(*((np.broadcast_to(a, np.broadcast_shapes(a.shape, b.shape, d.shape)).ravel(),
                     np.broadcast_to(b, np.broadcast_shapes(a.shape, b.shape, d.shape)).ravel(), d.ravel())
                    for a, b, d in parts))
    return coo_matrix((np.concatenate(v), (np.concatenate(r), np.concatenate(c))),
                      shape=(model.n_residuals, model.size)).tocsr()


def scipy_trf(session, options, *, sparse: bool):
    """scipy's trust-region solver on the same model and start: dense (the robust path refined had before)
    or with a sparse Jacobian and LSMR."""
    linear = solve_refined(session, MotionPlan.of(session), RefineOptions(pixel_noise_px=0.3, distortion="none",
                                                                          robot_noise=None))
    K0, T0 = linear.K.copy(), linear.T_flange_camera
    points0 = triangulate_points(K0, np.zeros(4), session.T_base_flange @ T0, session.points_px)
    spec = ModelSpec(distortion=options.distortion, pixel_noise_px=options.pixel_noise_px,
                     robot_noise=None if options.robot_noise is None else
                     (options.robot_noise[0], np.radians(options.robot_noise[1])))
    model = ReprojectionModel(spec, Observations.from_points(session.points_px, session.T_base_flange), T0[:3, :3])
    x0 = model.pack(K0, Distortion(), T0, points0)
    jac = (lambda x: sparse_jacobian(model, x)) if sparse else model.jacobian
    return least_squares(model.residuals, x0, jac=jac, method="trf", loss=str(options.loss),
                         f_scale=options.loss_scale_px / options.pixel_noise_px, x_scale="jac", max_nfev=200,
                         xtol=1e-12, ftol=1e-12, gtol=1e-12, tr_solver="lsmr" if sparse else "exact")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", default="2,10,50,100,200,500")
    parser.add_argument("--stations", default="6,30,60")
    args = parser.parse_args()
    cases = {"plain": RefineOptions(pixel_noise_px=0.3, distortion="none", robot_noise=None),
             "huber+k1k2+robot": RefineOptions(pixel_noise_px=0.3, loss="huber", distortion="k1k2",
                                               robot_noise=(0.05, 0.01))}
    print("| points | stations | observations | selfcal plain: s, MB | selfcal huber+k1k2+robot: s, MB | "
          "scipy trf dense, huber+k1k2+robot: s, MB | scipy trf sparse LSMR, huber+k1k2+robot: s, MB |")
    print("|---|---|---|---|---|---|---|")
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
                _, seconds, megabytes = measured(lambda: scipy_trf(session, cases["huber+k1k2+robot"], sparse=False))
                cells.append(f"{seconds:.3f}, {megabytes:.0f}")
            else:
                cells.append("-")
            _, seconds, megabytes = measured(lambda: scipy_trf(session, cases["huber+k1k2+robot"], sparse=True))
            cells.append(f"{seconds:.3f}, {megabytes:.0f}")
            print(f"| {points} | {len(session.stations)} | {observations} | " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main()
