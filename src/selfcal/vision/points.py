"""Point features at sub-pixel accuracy: circles (filled dots or rings, dark or bright) and crosses.

Each detector has two steps: ``candidates(image)`` finds every plausible feature roughly (with a score),
``refine(image, xy)`` moves rough positions to sub-pixel ones (NaN where the feature is not there):

* circles: the centre of an ellipse fitted to sub-pixel edge points, found along rays from the rough
  centre as the maxima of the intensity gradient (parabolic interpolation). For a ring the inner and the
  outer edge give two ellipses; their centres are averaged.
* crosses (checker or cross corners): the saddle point of a quadratic surface fitted to the smoothed
  intensity around the corner, iterated until it moves less than 0.005 px.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class Candidates:
    """Rough feature positions in one image: ``xy (M, 2)``, a ``score (M,)`` (larger is stronger) and a
    ``size (M,)`` (radius in pixels for circles, window half-width for crosses)."""

    xy: np.ndarray
    score: np.ndarray
    size: np.ndarray


def _sample(image: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    return cv2.remap(image, x.astype(np.float32), y.astype(np.float32), cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_REPLICATE)


def _conic_fit(points: np.ndarray):
    """The least-squares conic through ``points (K, 2)`` in normalised coordinates (mean 0, RMS radius 1):
    its coefficients ``(a, b, c, d, e, f)``, the design matrix, the mean and the scale; None if under-determined."""
    if len(points) < 6:
        return None
    mean = points.mean(axis=0)
    scale = np.sqrt(((points - mean) ** 2).sum(axis=1).mean())
    if scale == 0:
        return None
    p = (points - mean) / scale
    x, y = p[:, 0], p[:, 1]
    D = np.column_stack([x * x, x * y, y * y, x, y, np.ones_like(x)])
    return np.linalg.svd(D, full_matrices=False)[2][-1], D, mean, scale


def _fit_ellipse_centre(points: np.ndarray) -> tuple[np.ndarray, float] | None:
    """Centre of the least-squares conic through ``points (K, 2)`` and the RMS algebraic distance (px)."""
    fit = _conic_fit(points)
    if fit is None:
        return None
    coefficients, D, mean, scale = fit
    a, b, c, d, e, f = coefficients
    det = 4 * a * c - b * b
    if det <= 0:  # not an ellipse
        return None
    cx = (b * e - 2 * c * d) / det
    cy = (b * d - 2 * a * e) / det
    # Geometric-ish residual: the radial distance of the points from the fitted ellipse.
    x, y = D[:, 3], D[:, 4]
    value = D @ coefficients
    grad = np.sqrt((2 * a * x + b * y + d) ** 2 + (b * x + 2 * c * y + e) ** 2)
    rms = float(np.sqrt(np.mean((value / np.maximum(grad, 1e-12)) ** 2)) * scale)
    return np.array([cx, cy]) * scale + mean, rms


class CircleDetector:
    """Filled dots or rings, dark on bright or bright on dark.

    Parameters
    ----------
    polarity : {"auto", "dark", "bright"}
    min_radius, max_radius : float
        Radius range in pixels.
    rays : int
        Edge samples per edge.
    """

    name = "circles"

    def __init__(self, polarity: str = "auto", min_radius: float = 4.0, max_radius: float = 200.0, rays: int = 60):
        self.polarity = polarity
        self.min_radius, self.max_radius = min_radius, max_radius
        self.rays = rays

    def candidates(self, image: np.ndarray) -> Candidates:
        """Blobs of the right size and shape, scored by their contrast with their surroundings.

        Large images are searched at half resolution when the smallest radius allows (four times faster);
        positions come back in full-resolution pixels and are refined there.
        """
        scale = 2 if image.size > 1_500_000 and self.min_radius >= 4 else 1
        small = image if scale == 1 else cv2.resize(image, None, fx=1 / scale, fy=1 / scale,
                                                     interpolation=cv2.INTER_AREA)
        params = cv2.SimpleBlobDetector_Params()
        params.minThreshold, params.maxThreshold, params.thresholdStep = 20, 235, 15
        params.minArea = np.pi * (self.min_radius / scale) ** 2
        params.maxArea = np.pi * (self.max_radius / scale) ** 2
        params.filterByCircularity = True
        params.minCircularity = 0.7
        params.filterByConvexity = True
        params.minConvexity = 0.9
        params.filterByInertia = True
        params.minInertiaRatio = 0.3
        params.minDistBetweenBlobs = 2 * self.min_radius / scale
        # The colour filter looks at the blob's centre, which is bright in a dark ring: filter here instead.
        params.filterByColor = False
        found = [((k.pt[0] + 0.5) * scale - 0.5, (k.pt[1] + 0.5) * scale - 0.5, k.size / 2 * scale)
                 for k in cv2.SimpleBlobDetector_create(params).detect(small)]
        if not found:
            return Candidates(np.zeros((0, 2)), np.zeros(0), np.zeros(0))
        found = np.array(found)
        # A ring is also found as the blob of its hole: keep the outer one of concentric blobs.
        keep = []
        for i in np.argsort(-found[:, 2]):
            if all(np.linalg.norm(found[i, :2] - found[j, :2]) > 0.6 * found[j, 2] for j in keep):
                keep.append(i)
        found = found[keep]
        xy, radius = found[:, :2], found[:, 2]
        angles = np.linspace(0, 2 * np.pi, 12, endpoint=False)
        image32 = image.astype(np.float32)

        def ring(scale):
            x = xy[:, 0:1] + scale * radius[:, None] * np.cos(angles)
            y = xy[:, 1:2] + scale * radius[:, None] * np.sin(angles)
            return _sample(image32, x, y)

        inside, outside = ring(0.8), ring(1.3)
        difference = inside.mean(axis=1) - outside.mean(axis=1)
        wanted = {"dark": difference < 0, "bright": difference > 0, "auto": np.ones(len(xy), bool)}[self.polarity]
        # Contrast between body and surroundings, against the spread within each (a dot on texture is weak).
        contrast = np.abs(difference) / (1.0 + inside.std(axis=1) + outside.std(axis=1))
        return Candidates(xy[wanted], contrast[wanted], radius[wanted])

    def _edges(self, image, centre, radius, sign, ring_limit=None):
        """Sub-pixel edge points along rays from ``centre``.

        With ``sign`` = +1 when the surroundings are brighter than the circle's body (a dark dot), the outer
        edge is where the signed radial derivative peaks between 0.1 and 1.7 radii. With ``ring_limit`` set
        (the outer edge's distance on each ray), the inner edge of a ring is where it dips below zero
        inside that limit. Returns ``(K, 2)`` points and their distances from ``centre``.
        """
        angles = np.linspace(0, 2 * np.pi, self.rays, endpoint=False)
        steps = np.linspace(0.1 * radius, 1.7 * radius, max(24, int(1.6 * radius * 3)))
        step = steps[1] - steps[0]
        directions = np.stack([np.cos(angles), np.sin(angles)], axis=1)
        profile = _sample(image, centre[0] + directions[:, 0:1] * steps, centre[1] + directions[:, 1:2] * steps)
        derivative = sign * np.diff(profile, axis=1)
        if ring_limit is not None:
            derivative = -derivative
            positions = steps[:-1] + 0.5 * step
            derivative[positions[None, :] > (ring_limit[:, None] - 1.5 * step)] = -np.inf
        peak = np.argmax(derivative, axis=1)
        rows = np.arange(len(peak))
        ok = (peak > 0) & (peak < derivative.shape[1] - 1)
        g0 = derivative[rows, np.maximum(peak - 1, 0)]
        g1 = derivative[rows, peak]
        g2 = derivative[rows, np.minimum(peak + 1, derivative.shape[1] - 1)]
        ok &= np.isfinite(g0) & np.isfinite(g2) & (g1 > 0)
        denominator = g0 - 2 * g1 + g2
        offset = np.where(ok & (denominator < 0), 0.5 * (g0 - g2) / np.where(denominator < 0, denominator, -1), 0.0)
        distance = steps[0] + (peak + 0.5 + offset) * step
        if ok.any():
            ok &= g1 > 0.3 * np.median(g1[ok])
        return centre + directions[ok] * distance[ok, None], np.where(ok, distance, np.nan)

    def refine(self, image: np.ndarray, xy: np.ndarray, size: np.ndarray | None = None) -> np.ndarray:
        """Sub-pixel centres of the circles near ``xy (K, 2)`` (``size``: rough radii)."""
        image = image.astype(np.float32)
        out = np.full((len(xy), 2), np.nan)
        for i, centre in enumerate(np.asarray(xy, dtype=float)):
            radius = float(size[i]) if size is not None else self._radius(image, centre)
            if not np.isfinite(radius) or radius < 1:
                continue
            radius = self._outer_radius_if_hole(image, centre, radius)
            sign = self._sign(image, centre, radius)
            estimate, distances = centre, None
            for _ in range(3):
                edge, distances = self._edges(image, estimate, radius, sign)
                fit = _fit_ellipse_centre(edge)
                if fit is None or fit[1] > 0.2 * radius:
                    estimate = None
                    break
                moved = np.linalg.norm(fit[0] - estimate)
                estimate = fit[0]
                radius = float(np.nanmedian(distances))
                if moved < 0.02:
                    break
            if estimate is None:
                continue
            if self._is_ring(image, estimate, radius):
                outer_edge, distances = self._edges(image, estimate, radius, sign)
                inner_edge, _ = self._edges(image, estimate, radius, sign, ring_limit=distances)
                centre_of_ring = ring_centre(outer_edge, inner_edge)
                if centre_of_ring is not None and np.linalg.norm(centre_of_ring - estimate) < 0.2 * radius:
                    estimate = centre_of_ring
            out[i] = estimate
        return out

    @staticmethod
    def _outer_radius_if_hole(image, centre, radius) -> float:
        """If the blob is the hole of a ring (its surroundings turn back to its own brightness beyond a
        band), the ring's outer radius; else ``radius``."""
        angles = np.linspace(0, 2 * np.pi, 24, endpoint=False)
        radii = radius * np.arange(0.5, 4.01, 0.1)
        means = _sample(image, centre[0] + radii[:, None] * np.cos(angles), centre[1] + radii[:, None] * np.sin(angles)
                        ).mean(axis=1)
        body = means[0]
        band_index = int(np.argmax(np.abs(means[:12] - body)))  # the darkest (or brightest) ring within 1.6 R
        band = means[band_index]
        if abs(band - body) < 10:
            return radius
        back = np.flatnonzero(np.abs(means[band_index:] - body) < 0.3 * abs(band - body))
        if back.size == 0:
            return radius
        return float(radii[band_index + back[0]])

    @staticmethod
    def _sign(image, centre, radius) -> float:
        angles = np.linspace(0, 2 * np.pi, 16, endpoint=False)
        ring = lambda r: _sample(image, (centre[0] + r * radius * np.cos(angles))[None],  # noqa: E731
                                 (centre[1] + r * radius * np.sin(angles))[None]).mean()
        return 1.0 if ring(1.5) > ring(0.8) else -1.0

    @staticmethod
    def _is_ring(image, centre, radius) -> bool:
        centre_value = _sample(image, np.array([[centre[0]]]), np.array([[centre[1]]]))[0, 0]
        angles = np.linspace(0, 2 * np.pi, 16, endpoint=False)
        body = _sample(image, (centre[0] + 0.8 * radius * np.cos(angles))[None],
                       (centre[1] + 0.8 * radius * np.sin(angles))[None]).mean()
        outside = _sample(image, (centre[0] + 1.4 * radius * np.cos(angles))[None],
                          (centre[1] + 1.4 * radius * np.sin(angles))[None]).mean()
        return abs(centre_value - outside) < 0.5 * abs(body - outside)

    def _radius(self, image, centre) -> float:
        """A rough radius for a seed without one: the nearest candidate's."""
        found = self.candidates(np.clip(image, 0, 255).astype(np.uint8))
        if not len(found.xy):
            return np.nan
        nearest = np.argmin(np.linalg.norm(found.xy - centre, axis=1))
        return float(found.size[nearest])


def _conic(points: np.ndarray) -> np.ndarray | None:
    """The symmetric 3x3 conic through ``points (K, 2)`` in least squares (pixel coordinates)."""
    fit = _conic_fit(points)
    if fit is None:
        return None
    (a, b, c, d, e, f), _, mean, scale = fit
    C = np.array([[a, b / 2, d / 2], [b / 2, c, e / 2], [d / 2, e / 2, f]])
    N = np.array([[1 / scale, 0, -mean[0] / scale], [0, 1 / scale, -mean[1] / scale], [0, 0, 1]])
    return N.T @ C @ N


def ring_centre(outer_edge: np.ndarray, inner_edge: np.ndarray) -> np.ndarray | None:
    """The image of the common centre of two concentric circles from their imaged edges.

    The centre of an imaged circle's ellipse is not the image of the circle's centre (perspective moves
    it). For two concentric circles the image of the plane's line at infinity ``v`` has the same pole under
    both imaged conics, ``C1^-1 v ~ C2^-1 v``, so ``v`` is the eigenvector of ``C2 C1^-1`` whose eigenvalue
    (``r2^2 / r1^2``) stands apart from the other two (a double eigenvalue, 1); the centre's image is that
    common pole. This is exact under perspective, whatever the orientation of the circles' plane.
    """
    C1, C2 = _conic(outer_edge), _conic(inner_edge)
    if C1 is None or C2 is None:
        return None
    try:
        eigenvalues, vectors = np.linalg.eig(C2 @ np.linalg.inv(C1))
    except np.linalg.LinAlgError:
        return None
    if np.max(np.abs(eigenvalues.imag)) > 1e-9 * np.max(np.abs(eigenvalues)):
        return None
    eigenvalues, vectors = eigenvalues.real, vectors.real
    apart = [min(abs(eigenvalues[i] - eigenvalues[j]) for j in range(3) if j != i) for i in range(3)]
    v = vectors[:, int(np.argmax(apart))]
    poles = [np.linalg.solve(C, v) for C in (C1, C2)]
    if min(abs(p[2]) for p in poles) < 1e-12:
        return None
    return 0.5 * (poles[0][:2] / poles[0][2] + poles[1][:2] / poles[1][2])


class CrossDetector:
    """Cross or checker corners (saddle points of the intensity).

    Parameters
    ----------
    window : int
        Half-width in pixels of the quadratic fit.
    max_candidates : int
        Most corners proposed per image.
    smoothing : float
        Gaussian smoothing (px) before the fit.
    """

    name = "crosses"

    def __init__(self, window: int = 5, max_candidates: int = 500, smoothing: float = 1.2):
        self.window = window
        self.max_candidates = max_candidates
        self.smoothing = smoothing
        w = window
        yy, xx = np.mgrid[-w:w + 1, -w:w + 1].astype(float)
        weights = np.exp(-(xx**2 + yy**2) / (2 * (0.6 * w) ** 2)).ravel()
        basis = np.column_stack([xx.ravel()**2, xx.ravel() * yy.ravel(), yy.ravel()**2, xx.ravel(), yy.ravel(),
                                 np.ones(xx.size)])
        self._solve = np.linalg.pinv(basis * weights[:, None]) * weights[None, :]  # weighted least squares
        self._offsets = (xx.ravel(), yy.ravel())

    def candidates(self, image: np.ndarray) -> Candidates:
        """Saddle points: local maxima of minus the Hessian determinant of the smoothed image."""
        smooth = cv2.GaussianBlur(image.astype(np.float32), (0, 0), self.smoothing * 1.5)
        ixx = cv2.Sobel(smooth, cv2.CV_32F, 2, 0, ksize=3)
        iyy = cv2.Sobel(smooth, cv2.CV_32F, 0, 2, ksize=3)
        ixy = cv2.Sobel(smooth, cv2.CV_32F, 1, 1, ksize=3)
        response = -(ixx * iyy - ixy * ixy)
        peak = response == cv2.dilate(response, np.ones((2 * self.window + 1,) * 2, np.uint8))
        strong = response > max(0.1 * float(response.max()), 1e-3)
        ys, xs = np.nonzero(peak & strong)
        margin = self.window + 1
        keep = (xs >= margin) & (ys >= margin) & (xs < image.shape[1] - margin) & (ys < image.shape[0] - margin)
        xs, ys = xs[keep], ys[keep]
        score = response[ys, xs]
        order = np.argsort(-score)[: self.max_candidates]
        xy = np.column_stack([xs[order], ys[order]]).astype(float)
        return Candidates(xy, score[order].astype(float), np.full(len(order), float(self.window)))

    def _fit(self, smooth, centre):
        values = _sample(smooth, (centre[0] + self._offsets[0])[None], (centre[1] + self._offsets[1])[None]).ravel()
        return self._solve @ values

    def refine(self, image: np.ndarray, xy: np.ndarray, size: np.ndarray | None = None) -> np.ndarray:
        """Sub-pixel saddle points near ``xy (K, 2)``: Newton steps on a quadratic fit until < 0.005 px."""
        smooth = cv2.GaussianBlur(image.astype(np.float32), (0, 0), self.smoothing)
        out = np.full((len(xy), 2), np.nan)
        for i, start in enumerate(np.asarray(xy, dtype=float)):
            estimate = start.copy()
            for _ in range(20):
                a, b, c, d, e, _ = self._fit(smooth, estimate)
                det = 4 * a * c - b * b
                if det >= 0:  # not a saddle
                    estimate = None
                    break
                step = np.array([(b * e - 2 * c * d) / det, (b * d - 2 * a * e) / det])
                if np.linalg.norm(step) > self.window:
                    estimate = None
                    break
                estimate = estimate + step
                if np.linalg.norm(step) < 0.005:
                    break
            if estimate is not None and np.linalg.norm(estimate - start) <= 2 * self.window:
                out[i] = estimate
        return out
