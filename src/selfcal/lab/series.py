"""The experiments of ``selfcal experiment``: the paper's Section IV, honestly, and OpenCV's board pipeline.

* ``image-noise`` (Section IV-A): Gaussian noise on the image points, 0.1 and 0.5 to 5.0 px;
* ``motion-noise`` (Section IV-B): noise on the recorded robot positions, 0 to 0.1 mm, and the variant
  ``motion-noise-rotation`` with noise on the recorded orientations, 0 to 0.05 deg;
* ``depth-offset`` (Section IV-C): noise on the depth of P1, 0.1 to 1 mm and on to 50 mm;
* ``vs-opencv``: a simulated checkerboard in view, OpenCV's ``calibrateCamera`` + ``solvePnP`` +
  ``calibrateHandEye`` (all five methods) against selfcal's methods on the same noisy data, error against
  the number of stations.

All on the paper's scene (its camera, mount and points; ``vs-opencv`` replaces the two points by the
board's corners). ``sun2017`` and ``linear`` run batched (:mod:`selfcal.solvers.batched`) with the
planned station roles, as the paper simulates them: translations keep their orientation, pure rotations
have no translation; ``refined`` runs per trial on the recorded poses.
"""

from __future__ import annotations

import csv
from collections.abc import Callable
from concurrent.futures import Executor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from selfcal.errors import InputError
from selfcal.lab.montecarlo import QUANTITIES, LevelResult, run_trials, world_bound
from selfcal.lab.vs_opencv import run_vs_opencv_level
from selfcal.motions import Tolerances
from selfcal.sim.paper import paper_world
from selfcal.sim.world import noisy_observations

PARAMETERS = ("fu", "fv", "skew", "u0", "v0", "rotation_deg", "rotation_x_deg", "rotation_y_deg", "rotation_z_deg",
              "translation", "translation_x", "translation_y", "translation_z")
STATISTICS = ("mean_signed", "mean_abs", "rms", "median", "p95", "crlb")

#: Paper, Table III: absolute errors of the intrinsics against the image noise (px).
PAPER_TABLE_III = {
    0.5: (0.0038, 0.0029, 0.0003, 0.0087, 0.0087), 1.0: (0.0325, 0.0248, 0.0024, 0.0069, 0.0159),
    1.5: (0.0522, 0.0399, 0.0039, 0.0077, 0.0292), 2.0: (0.1071, 0.0817, 0.0079, 0.0055, 0.0961),
    2.5: (0.0173, 0.0132, 0.0013, 0.0682, 0.1090), 3.0: (0.1011, 0.0772, 0.0074, 0.0012, 0.0735),
    3.5: (0.1749, 0.1335, 0.0129, 0.1280, 0.0438), 4.0: (0.1045, 0.0798, 0.0077, 0.0199, 0.0407),
    4.5: (0.3886, 0.2967, 0.0287, 0.1532, 0.0854), 5.0: (0.4392, 0.3353, 0.0324, 0.1700, 0.1029),
}


def _run_paper(bound, worlds, points, poses, methods, refined_options, progress, pool) -> LevelResult:
    """selfcal's methods on a batch of the paper's scene: the linear ones batched with the planned roles."""
    chosen = {m: (refined_options if m == "refined" else {}) for m in ("sun2017", "linear", "refined") if m in methods}
    return LevelResult(run_trials(worlds, points, poses, methods=chosen, planned_roles=True, progress=progress,
                                  pool=pool), bound)


def run_image_noise(level: float, *, trials: int, methods, rng: np.random.Generator, progress, pool) -> LevelResult:
    """Section IV-A: Gaussian noise of ``level`` px on the image points."""
    world = paper_world()
    points, poses = noisy_observations(world, trials, rng, image_noise_px=level)
    return _run_paper(world_bound(world, image_noise_px=level), [world], points, poses, methods,
                      {"skew": True, "pixel_noise_px": level}, progress, pool)


def _run_motion_noise(position: float, rotation: float, *, trials, methods, rng, progress, pool) -> LevelResult:
    world = paper_world()
    points, poses = noisy_observations(world, trials, rng, motion_noise_mm=position, rotation_noise_deg=rotation)
    # Tolerances wide enough that noisy records keep their planned roles (as a user would set them).
    options = {"skew": True, "pixel_noise_px": 0.01,
               "tolerances": Tolerances(max(0.05, 10 * rotation), max(0.05, 10 * position))}
    bound = {q: 0.0 for q in QUANTITIES}
    if position > 0 or rotation > 0:
        robot = (max(position, 1e-4), max(rotation, 1e-4))
        options["robot_noise"] = robot
        bound = world_bound(world, image_noise_px=1e-3, robot_noise=robot)
    return _run_paper(bound, [world], points, poses, methods, options, progress, pool)


def run_motion_noise(level: float, **kwargs) -> LevelResult:
    """Section IV-B: Gaussian noise of ``level`` mm on the recorded robot positions."""
    return _run_motion_noise(level, 0.0, **kwargs)


def run_motion_noise_rotation(level: float, **kwargs) -> LevelResult:
    """Section IV-B, the variant: noise of ``level`` deg on the recorded orientations."""
    return _run_motion_noise(0.0, level, **kwargs)


def run_depth_offset(level: float, *, trials: int, methods, rng: np.random.Generator, progress, pool) -> LevelResult:
    """Section IV-C: Gaussian noise of ``level`` mm on the depth of P1."""
    offsets = rng.normal(0.0, level, trials)
    worlds = [paper_world(depth_offset_mm=o) for o in offsets]
    points = np.stack([w.project() for w in worlds])
    poses = np.broadcast_to(worlds[0].T_base_flange, (trials, *worlds[0].T_base_flange.shape)).copy()
    return _run_paper(None, worlds, points, poses, methods, {"skew": True, "pixel_noise_px": 0.01}, progress, pool)


def run_vs_opencv(level: float, *, trials: int, methods, rng: np.random.Generator, progress, pool) -> LevelResult:
    """``vs-opencv``: ``level`` is the number of stations."""
    return run_vs_opencv_level(int(level), trials=trials, methods=methods, rng=rng, progress=progress, pool=pool)


@dataclass(frozen=True)
class Series:
    """One experiment's levels: what is varied, in which unit, and the runner of one level."""

    name: str
    levels: tuple[float, ...]
    label: str
    run: Callable[..., LevelResult]


SERIES = {
    "image-noise": Series("image-noise", (0.1, 0.5, *np.round(np.arange(1.0, 5.01, 0.5), 2)), "image noise (px)",
                          run_image_noise),
    "motion-noise": Series("motion-noise", (0.0, 0.02, 0.04, 0.06, 0.08, 0.1), "robot position noise (mm)",
                           run_motion_noise),
    "motion-noise-rotation": Series("motion-noise-rotation", (0.0, 0.005, 0.01, 0.02, 0.03, 0.05),
                                    "robot orientation noise (deg)", run_motion_noise_rotation),
    "depth-offset": Series("depth-offset", (0.1, 0.2, 0.4, 0.6, 0.8, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0),
                           "noise on the depth of P1 (mm)", run_depth_offset),
    "vs-opencv": Series("vs-opencv", (6, 10, 20, 30), "stations", run_vs_opencv),
}
#: What each ``selfcal experiment NAME`` runs.
EXPERIMENTS = {"image-noise": ("image-noise",), "motion-noise": ("motion-noise", "motion-noise-rotation"),
               "depth-offset": ("depth-offset",), "vs-opencv": ("vs-opencv",)}
EXPERIMENTS["all"] = tuple(s for names in EXPERIMENTS.values() for s in names)


def statistics(values: np.ndarray, bound: float | None) -> dict[str, float]:
    """mean signed, mean |e|, RMS, median |e|, 95th percentile of |e|, and the bound (NaN if none)."""
    values = np.asarray(values, dtype=float)
    magnitude = np.abs(values)
    return {"mean_signed": float(values.mean()), "mean_abs": float(magnitude.mean()),
            "rms": float(np.sqrt(np.mean(values**2))), "median": float(np.median(magnitude)),
            "p95": float(np.percentile(magnitude, 95)), "crlb": float("nan") if bound is None else float(bound)}


def run_level(series: str, level: float, *, trials: int, methods, rng: np.random.Generator,
              progress=lambda: None, pool: Executor | None = None) -> LevelResult:
    """Every method at one level of one series (the trials run per trial in ``pool``, see
    :func:`~selfcal.lab.montecarlo.trial_pool`)."""
    if series not in SERIES:
        raise InputError(f"unknown series {series!r}; the series are {', '.join(SERIES)}")
    return SERIES[series].run(level, trials=trials, methods=methods, rng=rng, progress=progress, pool=pool)


def rows_of(series: str, level: float, result: LevelResult) -> list[dict]:
    """``results.csv`` rows of one level: one per (method, parameter)."""
    rows = []
    for method, trial_results in result.methods.items():
        errors = trial_results.errors
        for parameter in PARAMETERS:
            bound = None if result.bound is None else result.bound.get(parameter)
            if errors:
                stats = statistics(np.array([e[parameter] for e in errors]), bound)
            else:  # every trial failed: the row says so, with no statistics
                stats = {**{s: float("nan") for s in STATISTICS}, "crlb": statistics(np.zeros(1), bound)["crlb"]}
            rows.append({"experiment": series, "level": level, "method": method, "parameter": parameter, **stats,
                         "trials": len(errors), "failures": trial_results.failures})
    return rows


CSV_COLUMNS = ("experiment", "level", "method", "parameter", *STATISTICS)


def write_csv(rows: list[dict], path: Path) -> None:
    """Write ``results.csv``: one row per (series, level, method, parameter), NaN bounds empty."""
    with Path(path).open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(CSV_COLUMNS)
        for row in rows:
            writer.writerow([row[c] if not (isinstance(row[c], float) and np.isnan(row[c])) else ""
                             for c in CSV_COLUMNS])
