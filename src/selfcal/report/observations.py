"""Every observation of a session beside where a calibration puts it: what the report's tables, plots and
overlays show (numpy only)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from selfcal.camera import project
from selfcal.geometry import invert_transform
from selfcal.result import Calibration
from selfcal.session import Session


@dataclass(frozen=True)
class Observations:
    """The observed and reprojected pixels of every seen point.

    Attributes
    ----------
    station, point : numpy.ndarray of int, shape (M,)
    observed, predicted : numpy.ndarray, shape (M, 2)
        Pixels; ``predicted`` through the recorded flange poses and the calibration's scene points (NaN where
        the calibration placed no point).
    left_out : numpy.ndarray of bool, shape (M,)
        Observations the outlier screening left out of the fit.
    """

    station: np.ndarray
    point: np.ndarray
    observed: np.ndarray
    predicted: np.ndarray
    left_out: np.ndarray

    @property
    def error_px(self) -> np.ndarray:
        """Length of each residual vector (NaN where not reprojected)."""
        return np.linalg.norm(self.predicted - self.observed, axis=1)

    def worst(self, count: int) -> np.ndarray:
        """Indices of the ``count`` largest residuals, largest first."""
        error = np.nan_to_num(self.error_px, nan=-1.0)
        return np.argsort(-error, kind="stable")[:count]


def observations_of(session: Session, calibration: Calibration) -> Observations:
    """The observations of ``session`` and their reprojections through ``calibration``."""
    pixels = session.points_px
    station, point = np.nonzero(np.all(np.isfinite(pixels), axis=2))
    points = calibration.points_scene
    if points is None or len(points) != session.n_points:
        points = np.full((session.n_points, 3), np.nan)
    T_camera_scene = invert_transform(session.T_scene_mount @ calibration.T_mount_camera)
    predicted = project(calibration.K, calibration.distortion, T_camera_scene, np.nan_to_num(points))
    predicted[:, ~np.all(np.isfinite(points), axis=1)] = np.nan
    out = {(o.station, o.point) for o in (calibration.fit.outliers if calibration.fit else ())}
    left_out = np.array([(session.names[s], session.point_names[k]) in out for s, k in zip(station, point)], bool)
    return Observations(station, point, pixels[station, point], predicted[station, point], left_out)
