"""Natural features before calibration: station pairs, verified matches, track assembly, patch alignment."""

from __future__ import annotations

import numpy as np
import pytest

cv2 = pytest.importorskip("cv2", reason="OpenCV is not installed (pip install opencv-python-headless)")
pytestmark = pytest.mark.needs_cv2

from selfcal.geometry import make_transform
from selfcal.sim.render import background_texture
from selfcal.vision.keypoints import Keypoints, assemble_tracks, detect_keypoints, match_keypoints, station_pairs
from selfcal.vision.template import align_patch, extract_patch
from scipy.spatial.transform import Rotation


def keypoints(n: int) -> Keypoints:
    return Keypoints(np.arange(2 * n, dtype=float).reshape(n, 2), np.zeros((n, 128), np.float32), np.ones(n))


def test_tracks_join_matches_across_images_and_drop_self_contradicting_chains():
    found = [keypoints(3), keypoints(3), keypoints(3)]
    matches = {(0, 1): (np.array([0, 1]), np.array([0, 1])),
               (1, 2): (np.array([0, 1]), np.array([2, 1])),
               (0, 2): (np.array([1]), np.array([0]))}  # chain 1 reaches keypoints 1 and 0 of image 2
    tracks = assemble_tracks(found, matches)
    assert tracks.conflicting == 1
    assert tracks.keypoint.tolist() == [[0], [0], [2]]
    assert np.allclose(tracks.positions(found)[:, 0], [[0, 1], [0, 1], [4, 5]])


def test_every_station_is_paired_with_the_reference_and_its_nearest_orientations():
    angles = [0, 0, 0, 10, 11, 40, 41]
    poses = np.array([make_transform(Rotation.from_euler("z", a, degrees=True).as_matrix(), [10.0 * i, 0, 0])
                      for i, a in enumerate(angles)])
    pairs = station_pairs(poses, ref=0, per_image=1)
    assert all((0, j) in pairs for j in range(1, 7))
    assert (3, 4) in pairs and (5, 6) in pairs  # nearest by orientation
    assert (1, 5) not in pairs and all(i < j for i, j in pairs)


def test_matches_of_a_shifted_texture_fit_the_shift():
    texture = (255 * np.clip(background_texture((480, 640), np.random.default_rng(0), contrast=0.25), 0, 1)).astype(np.uint8)
    shifted = np.roll(texture, (7, -12), axis=(0, 1))
    a, b = detect_keypoints(texture), detect_keypoints(shifted)
    assert len(a.xy) > 100
    ia, ib = match_keypoints(a, b)
    assert len(ia) > 50
    inside = np.all((a.xy[ia] > 20) & (a.xy[ia] < [620, 460]), axis=1)
    assert np.median(np.abs(b.xy[ib][inside] - a.xy[ia][inside] - [-12, 7])) < 0.3
    mask = np.full(texture.shape, 255, np.uint8)
    mask[:, :320] = 0
    assert detect_keypoints(texture, mask).xy[:, 0].min() >= 310


def test_a_warped_patch_is_aligned_to_a_hundredth_of_a_pixel():
    texture = background_texture((400, 400), np.random.default_rng(1), contrast=0.25) * 255
    A = np.array([[1.05, 0.08], [-0.06, 0.97]])
    centre, moved = np.array([200.0, 200.0]), np.array([203.37, 198.61])
    M = np.column_stack([A, moved - A @ centre])  # reference pixel x -> A (x - centre) + moved
    warped = cv2.warpAffine(texture.astype(np.float32), M, (400, 400), flags=cv2.INTER_CUBIC)
    patch = extract_patch(texture.astype(np.float32), centre, 15)
    position, correlation = align_patch(warped, patch, moved + [1.2, -0.8], np.eye(2), 3)
    assert correlation > 0.99
    assert np.linalg.norm(position - moved) < 0.01
    far, _ = align_patch(warped, patch, moved + [5.0, 0.0], np.eye(2), 3)
    assert far is None or np.linalg.norm(far - moved - [5.0, 0.0]) <= 3
