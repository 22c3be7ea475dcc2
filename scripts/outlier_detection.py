"""How often the default outlier screening finds wrong correspondences, and how often it cries wolf.

    python scripts/outlier_detection.py [--trials 200]

Random worlds (4-12 points, 8-20 stations: three pure translations, the rest general motions; depths within
+-30 %), observed with 0.3 px image noise and 0.1 mm / 0.01 deg robot noise, calibrated with every default
(``refined``: lens model and noise chosen from the data, linear loss, outlier screening). Clean: the same
sessions without outliers (false alarm: anything left out). Then 1, 2 or 3 observations at different stations
moved by 20, 50 or 200 px in a random direction: detected when each of them is left out, and wrongly left
out counts the clean observations that went with them.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from selfcal.session import Session
from selfcal.sim.world import random_world
from selfcal.solvers import calibrate

SIZES_PX = (20.0, 50.0, 200.0)
COUNTS = (1, 2, 3)


def draw(trial: int):
    rng = np.random.default_rng(7000 + trial)
    n_points, n_stations = int(rng.integers(4, 13)), int(rng.integers(8, 21))
    world = random_world(rng, n_points=n_points, n_translations=3, n_rotations=0, n_general=n_stations - 4,
                         depth_spread=0.3, skew=False)
    session = world.to_session(rng=rng, image_noise_px=0.3, motion_noise_mm=0.1, rotation_noise_deg=0.01)
    return rng, session


def with_outliers(session: Session, rng, count: int, size_px: float):
    points = session.points_px.copy()
    stations = rng.choice(np.arange(1, len(session.stations)), count, replace=False)
    wrong = set()
    for s in stations:
        k = int(rng.integers(session.n_points))
        angle = rng.uniform(0, 2 * np.pi)
        points[s, k] += size_px * np.array([np.cos(angle), np.sin(angle)])
        wrong.add((session.names[s], session.point_names[k]))
    return Session.from_arrays(session.T_base_flange, points, length_unit=session.length_unit,
                               image_size=session.image_size, names=session.names), wrong


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=200)
    args = parser.parse_args()
    start = time.perf_counter()
    false_alarms = 0
    found = {(c, s): [0, 0, 0] for c in COUNTS for s in SIZES_PX}  # all found, trials, clean ones left out
    for trial in range(args.trials):
        rng, session = draw(trial)
        false_alarms += bool(calibrate(session).fit.outliers)
        for count in COUNTS:
            for size in SIZES_PX:
                bad, wrong = with_outliers(session, rng, count, size)
                left_out = {(o.station, o.point) for o in calibrate(bad).fit.outliers}
                cell = found[count, size]
                cell[0] += wrong <= left_out
                cell[1] += 1
                cell[2] += len(left_out - wrong)
    print(f"{args.trials} random sessions, 0.3 px, 0.1 mm / 0.01 deg; {time.perf_counter() - start:.0f} s\n")
    print(f"false alarms on clean sessions: {false_alarms} of {args.trials} ({100 * false_alarms / args.trials:.1f} %)\n")
    print("| outliers | size px | all detected and left out | clean observations wrongly left out |")
    print("|---|---|---|---|")
    for (count, size), (hits, trials, extra) in found.items():
        print(f"| {count} | {size:g} | {100 * hits / trials:.1f} % | {extra} in {trials} sessions |")


if __name__ == "__main__":
    main()
