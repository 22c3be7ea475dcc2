"""The renderer: features land exactly where the camera model projects them."""

from __future__ import annotations

import numpy as np
import pytest

cv2 = pytest.importorskip("cv2", reason="OpenCV is not installed (pip install opencv-python-headless)")
pytestmark = pytest.mark.needs_cv2

from selfcal.vision.points import CircleDetector, CrossDetector, ring_centre
from selfcal.sim.render import Renderer, background_card, board_card, project_world_points, sticker_cards
from selfcal.sim.scenes import rich_world
from selfcal.sim.world import World


@pytest.fixture(scope="module")
def world():
    return rich_world()


def detect_near(detector, image, truth):
    candidates = detector.candidates(image)
    index = [int(np.argmin(np.linalg.norm(candidates.xy - p, axis=1))) for p in truth]
    return detector.refine(image, candidates.xy[index], candidates.size[index])


def test_crosses_render_at_their_projection(world):
    renderer = Renderer(world.K, world.image_size, supersample=4)
    cards = sticker_cards(world, "crosses")
    for station in (0, 7):
        image = renderer.render(cards, world.T_base_flange[station] @ world.T_flange_camera, background=0.5)
        error = detect_near(CrossDetector(), image, world.project()[station]) - world.project()[station]
        assert np.abs(error).max() < 0.1
        assert np.abs(error.mean(axis=0)).max() < 0.03


def test_distortion_moves_the_features_with_the_model(world):
    distorted = World(K=world.K, T_flange_camera=world.T_flange_camera, points_base=world.points_base,
                      T_base_flange=world.T_base_flange, names=world.names, kinds=world.kinds,
                      image_size=world.image_size, distortion={"k1": -0.08, "p1": 0.002})
    renderer = Renderer(world.K, world.image_size, distortion=distorted.distortion, supersample=4)
    image = renderer.render(sticker_cards(distorted, "crosses"), distorted.T_base_flange[0] @ distorted.T_flange_camera,
                            background=0.5)
    truth = distorted.project()[0]
    assert np.abs(truth - world.project()[0]).max() > 3  # the distortion matters here
    assert np.abs(detect_near(CrossDetector(), image, truth) - truth).max() < 0.1


def test_filled_circles_are_biased_by_perspective_and_rings_are_corrected(world):
    renderer = Renderer(world.K, world.image_size, supersample=4)
    station = 9
    T = world.T_base_flange[station] @ world.T_flange_camera
    truth = world.project()[station]
    dots = detect_near(CircleDetector(), renderer.render(sticker_cards(world, "circles", size_mm=30), T,
                                                         background=0.5), truth)
    rings = detect_near(CircleDetector(), renderer.render(sticker_cards(world, "rings", size_mm=30), T,
                                                          background=0.5), truth)
    dot_error = np.linalg.norm(dots - truth, axis=1)
    ring_error = np.linalg.norm(rings - truth, axis=1)
    assert np.median(dot_error) > 0.1  # the ellipse centre is not the image of the circle centre
    assert np.median(ring_error) < 0.1 and np.median(ring_error) < 0.5 * np.median(dot_error)


def test_ring_centre_is_exact_under_perspective():
    # Two concentric circles seen through an arbitrary homography.
    H = np.array([[820.0, 35.0, 300.0], [-20.0, 760.0, 250.0], [0.25, -0.18, 1.0]])
    t = np.linspace(0, 2 * np.pi, 100, endpoint=False)

    def imaged(radius):
        p = np.column_stack([radius * np.cos(t), radius * np.sin(t), np.ones_like(t)]) @ H.T
        return p[:, :2] / p[:, 2:]

    centre = H @ [0.0, 0.0, 1.0]
    assert np.allclose(ring_centre(imaged(0.3), imaged(0.15)), centre[:2] / centre[2], atol=1e-6)


def test_board_corners_render_at_their_projection(world):
    T_base_camera = world.T_base_flange[0] @ world.T_flange_camera
    T = np.eye(4)
    T[:3, :3] = T_base_camera[:3, :3]
    T[:3, 3] = T_base_camera[:3, 3] + T_base_camera[:3, :3] @ [-150.0, -100.0, 500.0]
    card, corners = board_card(T, 9, 6, 30.0)
    renderer = Renderer(world.K, world.image_size, supersample=4)
    rng = np.random.default_rng(0)
    image = renderer.render([card, background_card(world, rng)], T_base_camera)
    truth = project_world_points(world, corners)[0]
    assert np.abs(detect_near(CrossDetector(), image, truth) - truth).max() < 0.05
