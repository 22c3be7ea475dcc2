"""Predicted against simulated accuracy of planned stations, on the paper's scene (docs/planning.md).

    python scripts/planning_accuracy.py [--trials 200] [--plot docs/planning-accuracy.png]

The paper's camera, mount and two points, a 1000 x 1000 image, Table II's motion sizes as the bounds
(translations up to 40 mm, rotations up to 30 deg), 1 px image noise, exact robot poses. Rows: Table II's
own stations, the planned ``--protocol sun2017`` stations, and free designs of 6 to 24 stations. Predicted:
the Cramér-Rao bound (what ``refined`` reaches) and, for the paper's method, its linearised covariance.
Simulated: the RMS error over the trials of ``refined`` (exact poses, no distortion, skew free on the
paper's protocol rows) and of ``sun2017``.
"""

from __future__ import annotations

import argparse

import numpy as np

from selfcal.lab.montecarlo import run_trials
from selfcal.planning.candidates import Bounds
from selfcal.planning.guesses import Guesses
from selfcal.planning.information import (DEFAULT_TARGET, Target, calibration_covariances, reported_std,
                                          station_information)
from selfcal.planning.linear_prediction import sun2017_covariances
from selfcal.planning.planned import make_plan
from selfcal.sim.paper import K_PAPER, POINTS_CAMERA_MM, REFERENCE_T_BASE_FLANGE, paper_world
from selfcal.sim.world import World, noisy_observations
from selfcal.solvers.engine.model import ModelSpec

QUANTITIES = (("fu", "px"), ("translation", "mm"), ("rotation_deg", "deg"))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=200)
    parser.add_argument("--plot", default=None, help="write the predicted-against-simulated plot here")
    args = parser.parse_args()
    paper = paper_world()
    guesses = Guesses(K=K_PAPER, image_size=paper.image_size, T_mount_camera=paper.T_flange_camera,
                      points_camera=np.array(POINTS_CAMERA_MM), T_base_flange_reference=REFERENCE_T_BASE_FLANGE)
    bounds = Bounds(max_translation_mm=40.0, max_rotation_deg=30.0, margin_px=20.0)
    target = Target.parse(DEFAULT_TARGET, 800.0)
    rows = [("Table II", paper.T_base_flange, paper.kinds, True)]
    protocol = make_plan(guesses, bounds, ModelSpec(skew=True, pixel_noise_px=1.0), target, protocol="sun2017")
    rows.append(("plan --protocol sun2017", protocol.design.T_scene_mount, protocol.design.kinds, True))
    for stations in (6, 8, 12, 16, 24):
        plan = make_plan(guesses, bounds, ModelSpec(pixel_noise_px=1.0), target, stations=stations)
        rows.append((f"plan --stations {stations}", plan.design.T_scene_mount, plan.design.kinds, False))

    rng = np.random.default_rng(2017)
    points_plot = []
    print(f"{args.trials} trials at 1 px; predicted / simulated RMS\n")
    print("| stations | in view | refined fu px | refined t mm | refined rot deg | sun2017 fu px | sun2017 t mm |")
    print("|---|---|---|---|---|---|---|")
    for name, poses, kinds, skew in rows:
        spec = ModelSpec(skew=skew, pixel_noise_px=1.0)
        bound = reported_std(calibration_covariances(station_information(guesses, poses, spec).sum(0),
                                                     len(spec.calibration_names)), spec)
        world = World(K=guesses.K, T_flange_camera=guesses.T_mount_camera, points_base=guesses.points_scene,
                      T_base_flange=poses, names=tuple(f"s{i}" for i in range(len(poses))), kinds=tuple(kinds),
                      image_size=guesses.image_size)
        uv = world.project()
        in_view = bool(np.all((uv >= -0.5) & (uv <= 999.5)))
        points, recorded = noisy_observations(world, args.trials, rng, image_noise_px=1.0)
        methods = {"refined": {"skew": skew}}
        if skew:
            methods["sun2017"] = {}
        results = run_trials([world], points, recorded, methods=methods)
        cells = []
        for quantity, _ in QUANTITIES:
            simulated = results["refined"].rms(quantity)
            cells.append(f"{bound[quantity]:.3g} / {simulated:.3g}")
            points_plot.append((quantity, bound[quantity], simulated, name.replace("plan ", "")))
        if skew:
            linear = reported_std(sun2017_covariances(guesses, poses[None], list(kinds), 1.0)[0], ModelSpec(skew=True))
            for quantity in ("fu", "translation"):
                cells.append(f"{linear[quantity]:.3g} / {results['sun2017'].rms(quantity):.3g}")
        else:
            cells += ["", ""]
        print(f"| {name} | {'yes' if in_view else 'no'} | " + " | ".join(cells) + " |")
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        from matplotlib.ticker import NullFormatter

        figure, axes = plt.subplots(1, 3, figsize=(12, 4))
        for axis, (quantity, unit) in zip(axes, QUANTITIES):
            pairs = np.array([(p, s) for q, p, s, _ in points_plot if q == quantity])
            axis.loglog(pairs[:, 0], pairs[:, 1], "o")
            for (p, s), label in zip(pairs, [n for q, *_, n in points_plot if q == quantity]):
                axis.annotate(label, (p, s), textcoords="offset points", xytext=(5, -10), fontsize=7)
            for ticks in (axis.xaxis, axis.yaxis):
                ticks.set_minor_formatter(NullFormatter())
            low, high = pairs.min() / 1.5, pairs.max() * 1.5
            axis.plot([low, high], [low, high], "k:", label="simulated = predicted")
            axis.set_xlabel(f"predicted (Cramér-Rao), {unit}")
            axis.set_ylabel(f"simulated RMS of refined, {unit}")
            axis.set_title(quantity)
        axes[0].legend(loc="upper left", fontsize=8)
        figure.tight_layout()
        figure.savefig(args.plot, dpi=110)
        print(f"\nwrote {args.plot}")


if __name__ == "__main__":
    main()
