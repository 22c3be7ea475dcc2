"""The report's plots (matplotlib): residuals by station and by point, the residual vectors, and a 3-D sketch of
the stations, the scene points and the camera on the flange."""

from __future__ import annotations

import warnings
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from selfcal.report.observations import Observations  # noqa: E402
from selfcal.result import Calibration  # noqa: E402
from selfcal.session import Session, Setup  # noqa: E402


def plain_text():
    """A context in which every label is drawn as the text it is: names like ``$x$`` are not TeX (mathtext)."""
    return matplotlib.rc_context({"text.parse_math": False, "text.usetex": False})


def _save(figure, path: Path) -> Path:
    # long labels: the layout does what it can; a name in a script the font lacks is drawn as boxes: the user has
    # nothing to fix in either
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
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
    """In the base frame: the flange at every station (small axes) and the points; the camera at every station
    (its optical axis) and, larger, the reference flange and camera frames joined by the hand-eye. For a fixed
    camera (eye-to-hand): the marks at every station, the one camera, and the base origin joined to it."""
    T_base_flange = session.T_base_flange
    fixed = calibration.setup == Setup.EYE_TO_HAND
    points = calibration.points_scene if calibration.points_scene is not None else np.zeros((0, 3))
    points = points[np.all(np.isfinite(points), axis=1)]
    if fixed:
        T_base_camera = calibration.T_mount_camera[None]
        points = (T_base_flange[:, None, :3, :3] @ points[None, :, :, None])[..., 0].reshape(-1, 3) \
            + np.repeat(T_base_flange[:, :3, 3], len(points), axis=0)
        anchor = np.zeros(3)
    else:
        T_base_camera = T_base_flange @ calibration.T_mount_camera
    flange, cameras = T_base_flange[:, :3, 3], T_base_camera[:, :3, 3]
    reference = session.reference_index
    everything = np.vstack([flange, cameras, points] + ([anchor[None]] if fixed else []))
    extent = np.ptp(everything, axis=0).max() or 1.0
    figure = plt.figure(figsize=(9.0, 8.0))  # room for the three axes and the legend
    axes = figure.add_subplot(projection="3d")
    for T in T_base_flange:
        _axes_lines(axes, T, 0.05 * extent, 1.0)
    axes.scatter(*cameras.T, color="k", s=10, label="the fixed camera" if fixed else "camera at each station")
    for T in T_base_camera:
        axes.plot(*np.column_stack([T[:3, 3], T[:3, 3] + 0.12 * extent * T[:3, 2]]), color="0.4", linewidth=0.8)
    if len(points):
        axes.scatter(*points.T, color="tab:orange", s=14 if not fixed else 6,
                     label="marks on the gripper at each station" if fixed else "scene points")
    _axes_lines(axes, T_base_flange[reference], 0.12 * extent, 2.5)
    camera = T_base_camera[0 if fixed else reference]
    _axes_lines(axes, camera, 0.12 * extent, 2.5)
    start = anchor if fixed else flange[reference]
    axes.plot(*np.column_stack([start, camera[:3, 3]]), color="k", linewidth=2,
              label="base to camera (hand-eye)" if fixed else "flange to camera (hand-eye)")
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
