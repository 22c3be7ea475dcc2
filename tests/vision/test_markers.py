"""ArUco and AprilTag marker corners as the points: the specification, and rendered images -> extract -> solve."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

cv2 = pytest.importorskip("cv2", reason="OpenCV is not installed (pip install opencv-python-headless)")
pytestmark = pytest.mark.needs_cv2

from helpers import assert_within_standard_errors, run_cli
from selfcal.errors import InputError
from selfcal.geometry import make_transform
from selfcal.io.session_file import load_session
from selfcal.sim.render import Card, background_card, render_world
from selfcal.sim.scenes import rich_world
from selfcal.sim.world import World
from selfcal.solvers import calibrate
from selfcal.vision.markers import CORNERS, MarkerDetector, parse_markers

TEXELS_PER_MM = 8


def test_marker_specs():
    assert parse_markers("apriltag:36h11").dictionary == "DICT_APRILTAG_36h11"
    assert parse_markers("aruco:DICT_4X4_50").n_corners == 4 * 50
    for bad in ("apriltag:36h12", "aruco:4X4_50", "aruco:DICT_APRILTAG_36h11", "aruco:DICT_NOPE", "apriltag"):
        with pytest.raises(InputError, match="aruco:DICT .* apriltag:FAMILY"):
            parse_markers(bad)


def marker_grid(T_base_card, ids, cols, marker_mm, gap_mm):
    """An AprilGrid-like card of AprilTag 36h11 markers ``ids`` (row-major, ``cols`` per row) and their corners
    in the base frame, by point id ``(4 * max(ids) + 4, 3)`` (NaN for markers not on the card)."""
    dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
    rows = -(-len(ids) // cols)
    pitch = marker_mm + gap_mm
    size = (cols * pitch + gap_mm, rows * pitch + gap_mm)
    texture = np.full((round(size[1] * TEXELS_PER_MM), round(size[0] * TEXELS_PER_MM)), 0.9, np.float32)
    side = round(marker_mm * TEXELS_PER_MM)
    corners = np.full((CORNERS * (max(ids) + 1), 2), np.nan)
    for k, marker in enumerate(ids):
        x0, y0 = gap_mm + (k % cols) * pitch, gap_mm + (k // cols) * pitch
        i0, j0 = round(y0 * TEXELS_PER_MM), round(x0 * TEXELS_PER_MM)
        texture[i0:i0 + side, j0:j0 + side] = np.where(
            cv2.aruco.generateImageMarker(dictionary, marker, side) > 127, 0.9, 0.1)
        x0, y0 = j0 / TEXELS_PER_MM, i0 / TEXELS_PER_MM  # where the texels put it
        corners[CORNERS * marker:CORNERS * (marker + 1)] = [[x0, y0], [x0 + marker_mm, y0],
                                                            [x0 + marker_mm, y0 + marker_mm], [x0, y0 + marker_mm]]
    points = corners @ T_base_card[:3, :2].T + T_base_card[:3, 3]
    return Card(T_base_card, size, texture), points


@pytest.fixture(scope="module")
def rendered_grid(tmp_path_factory):
    """Ten markers 400 mm in front of the reference camera; the stations roll the camera by up to 160 deg."""
    base = rich_world()
    T_base_camera = base.T_base_flange[0] @ base.T_flange_camera
    card, corners = marker_grid(T_base_camera @ make_transform(np.eye(3), [-110.0, -70.0, 400.0]),
                                [3, 17, 42, 5, 100, 8, 250, 11, 23, 586], cols=4, marker_mm=40.0, gap_mm=12.0)
    seen = np.flatnonzero(np.isfinite(corners[:, 0]))
    rng = np.random.default_rng(3)
    poses = [base.T_base_flange[0]]
    for roll in (25, 160, -120, 70):
        turn = make_transform(Rotation.from_euler("zx", [roll, rng.uniform(-8, 8)], degrees=True).as_matrix(),
                              rng.uniform(-30, 30, 3))
        poses.append(T_base_camera @ turn @ np.linalg.inv(base.T_flange_camera))
    for step in ([40, 0, 0], [0, 40, 0], [0, 0, 40]):
        poses.append(make_transform(poses[0][:3, :3], poses[0][:3, 3] + step))
    world = World(K=base.K, T_flange_camera=base.T_flange_camera, points_base=corners[seen],
                  T_base_flange=np.array(poses), names=tuple(f"s{i:02d}" for i in range(len(poses))),
                  kinds=("?",) * len(poses), image_size=base.image_size)
    folder = tmp_path_factory.mktemp("markers")
    paths = render_world(world, folder, rng=np.random.default_rng(4),
                         cards=[card, background_card(world, np.random.default_rng(5))])
    return world, seen, folder, paths


def test_apriltag_corners_are_found_where_they_are_and_calibrate(rendered_grid, tmp_path):
    world, seen, folder, paths = rendered_grid
    poses = tmp_path / "poses.txt"
    poses.write_text("".join(" ".join(f"{v:.9f}" for v in T.ravel()) + "\n" for T in world.T_base_flange))
    out = tmp_path / "markers.json"
    code, stdout, stderr = run_cli("extract", "--images", folder / "*.png", "--poses", poses, "--pose-format",
                                   "rowmajor4x4", "--units", "mm", "--detector", "apriltag:36h11",
                                   "--out", out)
    assert code == 0, stderr
    session = load_session(out)
    ids = [int(name) for name in session.point_names]
    assert sorted(ids) == list(seen)  # every corner of every marker, named 4 * marker + corner
    error = session.points_px - world.project()[:, np.searchsorted(seen, ids)]
    assert np.isfinite(error).all()
    assert np.abs(error).max() < 0.3 and np.sqrt(np.mean(error**2)) < 0.08
    calibration = calibrate(session, "refined", pixel_noise_px=0.1)
    assert calibration.verdict == "good", calibration.verdict_reasons
    assert_within_standard_errors(calibration, world, 4)


def test_edge_refinement_is_more_accurate_than_opencvs_corner_refinement(rendered_grid):
    """The reason refine_quad exists: cornerSubPix pulls a blurred square's corners inwards."""
    world, seen, folder, paths = rendered_grid
    truth = world.project()
    ours = MarkerDetector(parse_markers("apriltag:36h11"))
    parameters = cv2.aruco.DetectorParameters()
    parameters.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    opencv = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11), parameters)
    errors = {"ours": [], "opencv": []}
    for s, path in enumerate(paths):
        image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        errors["ours"].append(ours.detect(image)[seen] - truth[s])
        quads, ids, _ = opencv.detectMarkers(image)
        for marker, quad in zip(ids.ravel(), quads):
            at = np.searchsorted(seen, CORNERS * marker + np.arange(CORNERS))
            errors["opencv"].append(quad.reshape(CORNERS, 2) - truth[s, at])
    rms = {name: float(np.sqrt(np.mean(np.concatenate(e, axis=None) ** 2))) for name, e in errors.items()}
    assert rms["ours"] < rms["opencv"] / 2, rms


def test_markers_of_another_dictionary_are_not_found(rendered_grid, tmp_path):
    world, seen, folder, paths = rendered_grid
    poses = tmp_path / "poses.txt"
    poses.write_text("".join(" ".join(f"{v:.9f}" for v in T.ravel()) + "\n" for T in world.T_base_flange))
    code, stdout, stderr = run_cli("extract", "--images", folder / "*.png", "--poses", poses, "--pose-format",
                                   "rowmajor4x4", "--units", "mm", "--detector", "aruco:DICT_4X4_50",
                                   "--out", tmp_path / "none.json")
    assert code == 2 and "(the reference image): no marker was found" in stderr, stderr
