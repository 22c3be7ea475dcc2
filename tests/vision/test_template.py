"""Template matching: a patch found again to sub-pixel accuracy, and refused where it is lost or ambiguous."""

from __future__ import annotations

import numpy as np
import pytest

cv2 = pytest.importorskip("cv2", reason="OpenCV is not installed (pip install opencv-python-headless)")
pytestmark = pytest.mark.needs_cv2

from selfcal.vision.status import TrackStatus
from selfcal.vision.template import extract_patch, match_template


def textured(seed=0, size=(240, 320)):
    noise = np.random.default_rng(seed).uniform(0, 255, (size[0] // 8, size[1] // 8)).astype(np.float32)
    return cv2.GaussianBlur(cv2.resize(noise, size[::-1], interpolation=cv2.INTER_CUBIC), (0, 0), 2.0)


def shifted(image, dx, dy):
    return cv2.warpAffine(image, np.float32([[1, 0, dx], [0, 1, dy]]), image.shape[::-1], flags=cv2.INTER_CUBIC,
                          borderMode=cv2.BORDER_REFLECT)


def test_a_shifted_patch_is_found_to_sub_pixel():
    image = textured()
    point = np.array([160.0, 120.0])
    patch = extract_patch(image, point, 20)
    moved = shifted(image, 7.3, -4.6)
    position, score, status = match_template(moved, patch, point + [5.0, -3.0], None, search=10)
    assert status == TrackStatus.OK and score > 0.95
    assert np.allclose(position, point + [7.3, -4.6], atol=0.15)


def test_the_local_affine_map_warps_the_patch():
    image = textured(1)
    point = np.array([160.0, 120.0])
    patch = extract_patch(image, point, 20)
    turn = cv2.getRotationMatrix2D(tuple(point), 25.0, 1.0)
    rotated = cv2.warpAffine(image, turn, image.shape[::-1], flags=cv2.INTER_CUBIC)
    affine = turn[:, :2]
    position, _, status = match_template(rotated, patch, point, affine, search=6)
    assert status == TrackStatus.OK and np.allclose(position, point, atol=0.3)


def test_blank_and_repetitive_images_are_refused():
    image = textured(2)
    patch = extract_patch(image, np.array([160.0, 120.0]), 20)
    position, _, status = match_template(np.full_like(image, 128.0), patch, np.array([160.0, 120.0]), None, 10)
    assert position is None and status == TrackStatus.LOST
    stripes = np.tile((np.arange(320) % 16 < 8).astype(np.float32) * 255, (240, 1))
    stripes = cv2.GaussianBlur(stripes, (0, 0), 1.0)
    patch = extract_patch(stripes, np.array([160.0, 120.0]), 20)
    position, _, status = match_template(stripes, patch, np.array([160.0, 120.0]), None, 20)
    assert position is None and status == TrackStatus.AMBIGUOUS


def test_a_huge_search_gate_is_bounded_by_the_image():
    # A poor rough calibration gives a gate of thousands of pixels; the window stays within the image size.
    from selfcal.vision.tracking import TemplateMatcher

    image = textured(3)
    point = np.array([160.0, 120.0])
    matcher = TemplateMatcher((image, shifted(image, 3.0, 2.0)))
    matcher.patches = [extract_patch(image, point, 20)]
    positions, statuses = matcher._match(1, [point], [None], [1e9])
    assert positions.shape == (1, 2) and len(statuses) == 1
    assert statuses[0] in (TrackStatus.OK, TrackStatus.LOST, TrackStatus.AMBIGUOUS)
