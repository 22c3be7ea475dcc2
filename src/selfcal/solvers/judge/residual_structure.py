"""Structure in the residuals that the model lacks, for the verdict.

Two tests on the image residuals of a refined fit (``e = predicted - observed``, pixels):

* **radial trend** (an unmodelled or under-modelled lens): the residuals' components along the direction
  from the principal point, regressed on ``(r / R, (r / R)^3)`` (``r`` the distance from the principal
  point, ``R`` the largest observed). The trend's size is its fitted value at ``R``; its significance the
  F statistic of the regression against the residuals' own scatter.
* **per-station offset** (robot poses noisier than modelled): each station's mean residual vector against the
  scatter within stations, as the F statistic of a one-way analysis of variance; its size is the RMS of the
  offsets.

Both sizes are in pixels, to compare with the image noise.
"""

from __future__ import annotations

import numpy as np

from selfcal.fit_report import ResidualStructure


def residual_structure(residual_px: np.ndarray, observed_px: np.ndarray, principal_point: np.ndarray,
                       station: np.ndarray) -> ResidualStructure:
    """The two tests of the module docstring.

    Parameters
    ----------
    residual_px : numpy.ndarray, shape (M, 2)
        Predicted minus observed pixels.
    observed_px : numpy.ndarray, shape (M, 2)
    principal_point : numpy.ndarray, shape (2,)
    station : numpy.ndarray of int, shape (M,)
        Each observation's station.
    """
    offset = observed_px - principal_point
    r = np.linalg.norm(offset, axis=1)
    keep = r > 0
    radial = np.einsum("mi,mi->m", residual_px[keep], offset[keep]) / r[keep]
    s = r[keep] / r.max() if r.max() > 0 else r[keep]
    basis = np.column_stack([s, s ** 3])
    radial_px = radial_f = 0.0
    if len(radial) > 4:
        coefficients, *_ = np.linalg.lstsq(basis, radial, rcond=None)
        fitted = basis @ coefficients
        rest = np.sum((radial - fitted) ** 2) / (len(radial) - 2)
        radial_px = float(abs(coefficients.sum()))
        radial_f = float(np.sum(fitted ** 2) / 2 / rest) if rest > 0 else np.inf
    counts = np.bincount(station)
    many = counts[station] >= 2
    station_offset_px = station_f = float("nan")
    groups = np.unique(station[many])
    if len(groups) >= 2:
        e, index = residual_px[many], np.searchsorted(groups, station[many])
        n = np.bincount(index)
        means = np.stack([np.bincount(index, weights=e[:, k]) / n for k in range(2)], axis=1)
        between = np.sum(n[:, None] * means ** 2) / (2 * len(groups))
        within = np.sum((e - means[index]) ** 2) / (2 * (len(e) - len(groups)))
        station_offset_px = float(np.sqrt(np.mean(means ** 2)))
        station_f = float(between / within) if within > 0 else np.inf
    return ResidualStructure(radial_px, radial_f, station_offset_px, station_f)
