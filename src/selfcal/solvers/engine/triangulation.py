"""Linear triangulation of scene points from known camera poses."""

from __future__ import annotations

import numpy as np

from selfcal.camera import pixels_to_normalized, undistort_pixels


def triangulate_points(K: np.ndarray, distortion: np.ndarray, T_base_camera: np.ndarray,
                       points_px: np.ndarray) -> np.ndarray:
    """Triangulate every point from the stations that see it.

    Parameters
    ----------
    K : numpy.ndarray, shape (3, 3)
    distortion : numpy.ndarray, shape (4,)
        OpenCV ``[k1, k2, p1, p2]``.
    T_base_camera : numpy.ndarray, shape (S, 4, 4)
        Camera pose at each station.
    points_px : numpy.ndarray, shape (S, N, 2)
        NaN where a point is not seen.

    Returns
    -------
    numpy.ndarray, shape (N, 3)
        Points in the base frame; NaN rows for points seen at fewer than two stations or from stations
        too close together to triangulate.
    """
    xy = pixels_to_normalized(K, undistort_pixels(K, distortion, points_px))
    T_camera_base = np.linalg.inv(T_base_camera)
    R, t = T_camera_base[:, :3, :3], T_camera_base[:, :3, 3]
    seen = np.all(np.isfinite(xy), axis=2)  # (S, N)
    x, y = np.where(seen, xy[..., 0], 0.0), np.where(seen, xy[..., 1], 0.0)
    # Two rows per observation: (x R3 - R1) p = t1 - x t3 and (y R3 - R2) p = t2 - y t3; unseen rows are 0.
    rows = np.stack([x[..., None] * R[:, None, 2] - R[:, None, 0], y[..., None] * R[:, None, 2] - R[:, None, 1]],
                    axis=2) * seen[..., None, None]  # (S, N, 2, 3)
    rhs = np.stack([t[:, None, 0] - x * t[:, None, 2], t[:, None, 1] - y * t[:, None, 2]], axis=2) * seen[..., None]
    normal = np.einsum("snri,snrj->nij", rows, rows)
    moment = np.einsum("snri,snr->ni", rows, rhs)
    out = np.full((points_px.shape[1], 3), np.nan)
    eigen = np.linalg.eigvalsh(normal)  # ascending: the squares of the singular values of the rows
    ok = (seen.sum(axis=0) >= 2) & (eigen[:, 0] > 1e-14 * np.maximum(eigen[:, -1], 1e-300))
    if ok.any():
        out[ok] = np.linalg.solve(normal[ok], moment[ok][..., None])[..., 0]
    return out
