"""What the automatic settings of ``refined`` and its cross-validation cost: the default (lens model and noise
chosen by held-out prediction) against one solve with the right model and noise given, each with and without
the cross-validation (``--no-validate``).

    python benchmarks/auto_settings.py [--repeat 5] [--session FILE]

A simulated 30-station, 20-point session (4 pure translations, 2 pure rotations, 24 general motions; a
k1k2 lens; 0.3 px image noise, 0.3 mm / 0.03 deg robot noise), or a session file. Rows: ``refined`` with
``--distortion k1k2 --robot-noise 0.3,0.03 --pixel-noise 0.3`` (the right flags, one solve), the lens chosen
with the noise given, the noise estimated with the lens given, and both automatic (the default), each
cross-validated in 5 folds (the default) and not (``folds=None``: the automatic settings then chosen
in-sample). Medians over ``--repeat`` runs of ``calibrate`` (verdict and diagnostics included), in one process.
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
    print("| refined | cross-validated | median s | x one solve | lens | robot noise | held-out px |")
    print("|---|---|---|---|---|---|---|")
    base = None
    for name, options in ROWS.items():
        for folds in (None, 5):
            times = []
            for _ in range(args.repeat):
                start = time.perf_counter()
                calibration = calibrate(session, "refined", folds=folds, **options)
                times.append(time.perf_counter() - start)
            seconds = float(np.median(times))
            base = base or seconds
            predicted = "-" if calibration.prediction is None else f"{calibration.prediction.rms_px:.3g}"
            print(f"| {name} | {'no' if folds is None else 'yes'} | {seconds:.3f} | {seconds / base:.1f} | "
                  f"{calibration.distortion.model} | {calibration.fit.robot_noise or 'exact'} | {predicted} |")


if __name__ == "__main__":
    main()
