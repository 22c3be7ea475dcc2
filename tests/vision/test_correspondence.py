"""Correspondence: assignment near predictions, the focus of expansion of a translation, homographies."""

from __future__ import annotations

import numpy as np
import pytest

cv2 = pytest.importorskip("cv2", reason="OpenCV is not installed (pip install opencv-python-headless)")
pytestmark = pytest.mark.needs_cv2

from selfcal.vision.correspondence import (TranslationModel, apply_homography, assign, focus_of_expansion,
                                           homography_affine)
from selfcal.vision.status import TrackStatus


def test_assign_takes_the_only_candidate_near_each_prediction():
    candidates = np.array([[100.0, 100.0], [300.0, 300.0], [305.0, 302.0], [500.0, 80.0]])
    predicted = np.array([[101.0, 99.0], [302.0, 301.0], [np.nan, np.nan], [700.0, 700.0], [499.0, 81.0]])
    index, status = assign(candidates, predicted, gate=10.0)
    assert index.tolist() == [0, -1, -1, -1, 3]
    assert status == [TrackStatus.OK, TrackStatus.AMBIGUOUS, TrackStatus.UNMATCHED, TrackStatus.LOST, TrackStatus.OK]


def test_two_points_never_share_a_candidate():
    index, status = assign(np.array([[100.0, 100.0]]), np.array([[101.0, 100.0], [99.0, 100.0]]), gate=5.0)
    assert index.tolist() == [-1, -1] and status == [TrackStatus.AMBIGUOUS] * 2


def test_focus_of_expansion_of_a_forward_translation():
    rng = np.random.default_rng(0)
    e = np.array([420.0, 310.0])
    source = rng.uniform(0, 800, (60, 2))
    target = e + (source - e) * rng.uniform(1.05, 1.3, (60, 1))  # nearer points move more
    target[:6] = rng.uniform(0, 800, (6, 2))  # outliers
    found, inliers = focus_of_expansion(source, target, threshold=1.0, rng=np.random.default_rng(1))
    assert np.allclose(found[:2] / found[2], e, atol=1e-6)
    assert not inliers[:6].any() and inliers.sum() >= 50
    model = TranslationModel(found, 1.0, 1.4, 1.0)
    point = source[10]
    allowed = model.allowed(point, np.array([target[10], e + (point - e) * 2.0, point + [30.0, -40.0]]))
    assert allowed.tolist() == [0]


def test_homography_mapping_and_its_local_linear_map():
    H = np.array([[1.1, 0.05, 12.0], [-0.04, 0.95, -7.0], [1e-5, 2e-5, 1.0]])
    points = np.array([[100.0, 200.0], [640.0, 480.0]])
    mapped = apply_homography(H, points)
    expected = cv2.perspectiveTransform(points.reshape(-1, 1, 2), H).reshape(-1, 2)
    assert np.allclose(mapped, expected)
    A = homography_affine(H, points[0])
    step = np.array([3.0, -2.0])
    assert np.allclose(apply_homography(H, points[:1] + step)[0] - mapped[0], A @ step, atol=0.01)
