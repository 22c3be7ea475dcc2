"""The cost of one Levenberg-Marquardt step's normal equations, and of whole default calibrations.

    OPENBLAS_NUM_THREADS=1 taskset -c 0 python benchmarks/solver_step.py [--rounds 5]
    OPENBLAS_NUM_THREADS=1 taskset -c 0 python benchmarks/solver_step.py --compare <other checkout>/src

The session of the lens tests (``tests/solvers/test_lens_choice.py``): 20 points, 5 pure translations and 8
general motions, a k1k2 lens, 0.3 px image noise. ``ReprojectionModel.normal_blocks`` at a point off the optimum,
with exact poses and with pose corrections, eye-in-hand and eye-to-hand (the residuals given, as the solver gives
them); then three default calibrations (``calibrate(session, pixel_noise_px=0.3)``) of three such sessions.
Fastest of ``--rounds`` runs. ``--compare`` runs the same measurement in alternating subprocesses on another
checkout's ``src`` and on this one (the host's speed moves within minutes: alternating and taking the fastest
of each compares like with like) and prints both.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
import timeit
from pathlib import Path

import numpy as np

LENS = {"k1": -0.15, "k2": 0.12}


def sessions():
    from selfcal.sim.world import random_world

    out = []
    for seed in (7000, 7010, 7020):
        world = random_world(np.random.default_rng(seed), n_points=20, n_translations=5, n_general=8,
                             depth_spread=0.2, skew=False, distortion=LENS)
        out.append((world, world.to_session(rng=np.random.default_rng(seed + 1), image_noise_px=0.3)))
    return out


def measure(rounds: int) -> dict[str, float]:
    """Seconds: each model's ``normal_blocks``, and the three default calibrations."""
    from threadpoolctl import threadpool_limits

    from selfcal.camera import Distortion, DistortionModel
    from selfcal.session import Setup
    from selfcal.solvers import calibrate
    from selfcal.solvers.engine.model import ModelSpec, Observations, ReprojectionModel

    threadpool_limits(1)
    out = {}
    (world, session), *_ = cases = sessions()
    observations = Observations.from_points(session.points_px, session.T_base_flange)
    for setup in (Setup.EYE_IN_HAND, Setup.EYE_TO_HAND):
        for robot in (None, (0.2, 0.001)):
            spec = ModelSpec(distortion=DistortionModel.parse("k1k2"), pixel_noise_px=0.3, robot_noise=robot,
                             setup=setup)
            model = ReprojectionModel(spec, observations, world.T_flange_camera[:3, :3])
            x = model.pack(world.K, Distortion.from_dict(LENS), world.T_flange_camera, world.points_scene,
                           np.random.default_rng(1).normal(0, 1e-3, (model.n_stations, 6)))
            x[model.s_rotation] = [0.01, -0.02, 0.03]
            residuals = model.residuals(x)
            n = 150
            seconds = min(timeit.repeat(lambda: model.normal_blocks(x, residuals=residuals), number=n,
                                        repeat=rounds)) / n
            out[f"normal_blocks, {setup.value}, {'pose corrections' if robot else 'exact poses'}"] = seconds
    calibrate(cases[0][1], pixel_noise_px=0.3)  # imports and first-call costs before the clock
    best = np.inf
    for _ in range(rounds):
        start = time.perf_counter()
        for _, s in cases:
            calibrate(s, pixel_noise_px=0.3)
        best = min(best, time.perf_counter() - start)
    out["three default calibrations"] = best
    return out


def compare(other_src: Path, rounds: int) -> None:
    here = Path(__file__).resolve().parents[1] / "src"
    best: dict[str, dict[str, float]] = {"other": {}, "this": {}}
    for _ in range(rounds):
        for name, src in (("other", other_src), ("this", here)):
            env = {**os.environ, "PYTHONPATH": str(src)}
            done = subprocess.run([sys.executable, __file__, "--rounds", "1", "--raw"], env=env, check=True,
                                  capture_output=True, text=True)
            for line in done.stdout.splitlines():
                key, value = line.rsplit("\t", 1)
                best[name][key] = min(best[name].get(key, np.inf), float(value))
    print(f"| what | {other_src} | this checkout |")
    print("|---|---|---|")
    for key in best["this"]:
        print(f"| {key} | {best['other'][key] * 1e3:.2f} ms | {best['this'][key] * 1e3:.2f} ms |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--compare", type=Path, help="another checkout's src folder")
    parser.add_argument("--raw", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.compare:
        compare(args.compare, args.rounds)
        return
    results = measure(args.rounds)
    for key, seconds in results.items():
        print(f"{key}\t{seconds}" if args.raw else f"{key}: {seconds * 1e3:.2f} ms")


if __name__ == "__main__":
    main()
