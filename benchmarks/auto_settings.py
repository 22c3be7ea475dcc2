"""What the automatic settings of ``refined`` cost: the default (lens model and noise from the data) against
one solve with the right model and noise given.

    python benchmarks/auto_settings.py [--repeat 5] [--session FILE]

A simulated 30-station, 20-point session (4 pure translations, 2 pure rotations, 24 general motions; a
k1k2 lens; 0.3 px image noise, 0.3 mm / 0.03 deg robot noise), or a session file. Rows: ``refined`` with
``--distortion k1k2 --robot-noise 0.3,0.03 --pixel-noise 0.3`` (the right flags, one solve), the lens chosen
with the noise given, the noise estimated with the lens given, and both automatic (the default). Medians
over ``--repeat`` runs of ``calibrate`` (verdict and diagnostics included), in one process.
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np

from selfcal.io.session_file import load_session
from selfcal.sim.world import random_world
from selfcal.solvers import calibrate

NOISE = {"pixel_noise_px": 0.3, "robot_noise": (0.3, 0.03)}
ROWS = {
    "one solve, right flags (k1k2, noise given)": {"distortion": "k1k2", **NOISE},
    "lens chosen, noise given": {"distortion": "auto", **NOISE},
    "noise estimated, lens given": {"distortion": "k1k2", "robot_noise": "auto"},
    "both automatic (the default)": {},
}


def simulated_session():
    rng = np.random.default_rng(5)
    world = random_world(rng, n_points=20, n_translations=4, n_rotations=2, n_general=24, depth_spread=0.3,
                         skew=False, distortion={"k1": -0.12, "k2": 0.05})
    return world.to_session(rng=rng, image_noise_px=0.3, motion_noise_mm=0.3, rotation_noise_deg=0.03)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--session", default=None, help="a session file instead of the simulated one")
    args = parser.parse_args()
    session = load_session(args.session) if args.session else simulated_session()
    print(f"machine: {platform.machine()}, {platform.python_implementation()} {platform.python_version()}, "
          f"numpy {np.__version__}; {len(session.stations)} stations, {session.n_points} points")
    print()
    print("| refined | median s | x one solve | lens | noise estimated (px, mm, deg) |")
    print("|---|---|---|---|---|")
    base = None
    for name, options in ROWS.items():
        times = []
        for _ in range(args.repeat):
            start = time.perf_counter()
            calibration = calibrate(session, "refined", **options)
            times.append(time.perf_counter() - start)
        seconds = float(np.median(times))
        base = base or seconds
        estimates = calibration.fit.noise
        noise = "-" if estimates is None else ", ".join(
            f"{getattr(estimates, k):.3g}" for k in ("pixel_px", "position_mm", "rotation_deg"))
        print(f"| {name} | {seconds:.3f} | {seconds / base:.1f} | {calibration.distortion.model} | {noise} |")


if __name__ == "__main__":
    main()
