"""Sessions of many stations: reading, classification, the plan's checks and method linear against the count.

    OPENBLAS_NUM_THREADS=1 python benchmarks/many_stations.py [--stations 1000,5000,20000]

A random world of 8 points seen from ten translations, ten rotations and the rest general motions, written
as a YAML session file, then each step timed once.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from selfcal.io.session_file import load_session, write_session
from selfcal.motions import MotionPlan
from selfcal.sim.world import random_world
from selfcal.solvers import calibrate
from selfcal.solvers.judge.plan import check_linear_plan


def timed(function):
    start = time.perf_counter()
    result = function()
    return result, time.perf_counter() - start


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stations", default="1000,5000,20000")
    args = parser.parse_args()
    print("| stations | write | load | classify | plan checks | linear (with residuals, verdict) |")
    print("|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as folder:
        for count in (int(c) for c in args.stations.split(",")):
            rng = np.random.default_rng(count)
            world = random_world(rng, n_points=8, n_translations=10, n_rotations=10, n_general=count - 21,
                                 max_tries=1000)
            path = Path(folder) / f"s{count}.yaml"
            _, write = timed(lambda: write_session(world.to_session(rng=rng, image_noise_px=0.3), path))
            session, load = timed(lambda: load_session(path))
            plan, classify = timed(lambda: MotionPlan.of(session))
            _, check = timed(lambda: check_linear_plan(plan))
            _, linear = timed(lambda: calibrate(session, "linear"))
            print(f"| {count} | {write:.2f} s | {load:.2f} s | {classify:.2f} s | {check:.2f} s | {linear:.2f} s |",
                  flush=True)


if __name__ == "__main__":
    main()
