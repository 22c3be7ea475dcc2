"""The report's plots (matplotlib): residuals by station and by point, the residual vectors, and a 3-D sketch of
the stations, the scene points and the camera on the flange."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from selfcal.report.observations import Observations  # noqa: E402
from selfcal.result import Calibration  # noqa: E402
from selfcal.session import Session  # noqa: E402


def _save(figure, path: Path) -> Path:
    figure.tight_layout()
    figure.savefig(path, dpi=90)
    plt.close(figure)
    return path


def residual_bars(values: dict[str, float], title: str, expected_px: float | None, path: Path) -> Path:
    """RMS residual per station or per point, the expected noise dashed."""
    names = list(values)
    figure, axes = plt.subplots(figsize=(max(5.0, 0.32 * len(names) + 2), 3.2))
    axes.bar(range(len(names)), [values[n] for n in names], color="tab:blue")
    if expected_px:
        axes.axhline(expected_px, color="k", linestyle="--", linewidth=1, label=f"expected noise {expected_px:.2g} px")
        axes.legend(loc="upper right")
    step = max(1, len(names) // 40)
    axes.set_xticks(range(0, len(names), step), names[::step], rotation=90 if len(names) > 12 else 0, fontsize=8)
    axes.set_ylabel("RMS residual (px)")
    axes.set_title(title)
    return _save(figure, path)


def residual_scatter(observations: Observations, path: Path) -> Path:
    """Every residual vector from the origin: a round cloud is noise; a shifted or stretched one is a bias."""
    residual = observations.predicted - observations.observed
    kept = ~observations.left_out
    figure, axes = plt.subplots(figsize=(4.2, 4.2))
    axes.scatter(residual[kept, 0], residual[kept, 1], s=6, color="tab:blue", label="used")
    if (~kept).any():
        axes.scatter(residual[~kept, 0], residual[~kept, 1], s=18, marker="x", color="tab:red", label="left out")
    axes.axhline(0, color="0.7", linewidth=0.8)
    axes.axvline(0, color="0.7", linewidth=0.8)
    axes.set_aspect("equal", adjustable="datalim")
    axes.set_xlabel("u residual (px)")
    axes.set_ylabel("v residual (px)")
    axes.set_title("reprojected - observed")
    axes.legend(loc="upper right", fontsize=8)
    return _save(figure, path)


def _axes_lines(axes, T: np.ndarray, length: float, width: float = 1.5) -> None:
    for column, colour in zip(range(3), ("tab:red", "tab:green", "tab:blue")):
        end = T[:3, 3] + length * T[:3, column]
        axes.plot(*np.column_stack([T[:3, 3], end]), color=colour, linewidth=width)


def scene_sketch(session: Session, calibration: Calibration, path: Path) -> Path:
    """The flange at every station (small axes), the camera at every station (its optical axis), the scene
    points, in the base frame; and the camera frame on the flange at the reference, larger."""
    T_base_flange = session.T_base_flange
    T_base_camera = T_base_flange @ calibration.T_flange_camera
    flange, cameras = T_base_flange[:, :3, 3], T_base_camera[:, :3, 3]
    points = calibration.points_base if calibration.points_base is not None else np.zeros((0, 3))
    points = points[np.all(np.isfinite(points), axis=1)]
    everything = np.vstack([flange, cameras, points])
    extent = np.ptp(everything, axis=0).max() or 1.0
    figure = plt.figure(figsize=(6.4, 5.2))
    axes = figure.add_subplot(projection="3d")
    for T in T_base_flange:
        _axes_lines(axes, T, 0.05 * extent, 1.0)
    axes.scatter(*cameras.T, color="k", s=10, label="camera at each station")
    for T in T_base_camera:
        axes.plot(*np.column_stack([T[:3, 3], T[:3, 3] + 0.12 * extent * T[:3, 2]]), color="0.4", linewidth=0.8)
    if len(points):
        axes.scatter(*points.T, color="tab:orange", s=14, label="scene points")
    reference = session.reference_index
    _axes_lines(axes, T_base_flange[reference], 0.12 * extent, 2.5)
    _axes_lines(axes, T_base_camera[reference], 0.12 * extent, 2.5)
    axes.plot(*np.column_stack([flange[reference], cameras[reference]]), color="k", linewidth=2,
              label="flange to camera (hand-eye)")
    centre, half = (everything.max(axis=0) + everything.min(axis=0)) / 2, extent / 2
    axes.set_xlim(centre[0] - half, centre[0] + half)
    axes.set_ylim(centre[1] - half, centre[1] + half)
    axes.set_zlim(centre[2] - half, centre[2] + half)
    axes.set_box_aspect((1, 1, 1))  # equal scales: the sketch shows the cell's true proportions
    axes.set_xlabel(f"x ({session.length_unit})")
    axes.set_ylabel(f"y ({session.length_unit})")
    axes.set_zlabel(f"z ({session.length_unit})")
    axes.set_title("base frame: flange axes (x red, y green, z blue), cameras, points")
    axes.legend(loc="upper left", fontsize=7)
    return _save(figure, path)
