"""--detector features on rendered images of a textured wall (no board, no stickers): images -> extract ->
solve against the renderer's truth, the command line, masks, the start without translations, memory."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path
import sys

import numpy as np
import pytest

cv2 = pytest.importorskip("cv2", reason="OpenCV is not installed (pip install opencv-python-headless)")
pytestmark = pytest.mark.needs_cv2

from helpers import assert_within_standard_errors, run_cli as run
from selfcal.camera import Distortion, project
from selfcal.geometry import invert_transform, make_transform
from selfcal.io.pose_files import natural_key
from selfcal.io.session_file import load_session
from selfcal.sim.render import background_card, render_world
from selfcal.sim.scenes import rich_world
from selfcal.solvers import calibrate
from selfcal.solvers.options import Prior
from selfcal.solvers.engine.triangulation import triangulate_points
from selfcal.vision.extract import extract
from scipy.spatial.transform import Rotation

WORLD = rich_world()
NAMES = list(WORLD.names)


@pytest.fixture(scope="module")
def wall(tmp_path_factory):
    """The rich scene's stations looking at the renderer's textured wall, nothing else."""
    folder = tmp_path_factory.mktemp("wall")
    paths = render_world(WORLD, folder, rng=np.random.default_rng(3), cards=[background_card(WORLD, np.random.default_rng(4))])
    poses = folder / "poses.txt"  # one line per image, in the images' sorted order
    order = [NAMES.index(p.stem) for p in sorted(paths, key=lambda p: natural_key(p.name))]
    np.savetxt(poses, WORLD.T_base_flange[order].reshape(len(paths), 16), delimiter="\t")
    return folder, paths, poses


def spread_against_the_truth(session) -> np.ndarray:
    """Each observation's distance from the true projection of its track's point (triangulated with the
    true camera): one physical point per track means small distances."""
    order = [NAMES.index(name) for name in session.names]
    T_base_camera = WORLD.T_base_flange[order] @ WORLD.T_flange_camera
    points = triangulate_points(WORLD.K, np.zeros(4), T_base_camera, session.points_px)
    predicted = project(WORLD.K, Distortion(), invert_transform(T_base_camera), points)
    return np.linalg.norm(predicted - session.points_px, axis=2)


def test_a_textured_wall_calibrates_within_three_standard_errors(wall):
    folder, paths, _ = wall
    extraction = extract(paths, WORLD.T_base_flange, length_unit="mm", detector="features", session_dir=folder)
    session = extraction.session
    seen = np.all(np.isfinite(session.points_px), axis=2)
    assert session.n_points == 200 and seen.sum(axis=0).min() >= 3
    spread = spread_against_the_truth(session)
    # the right physical points, to a tenth of a pixel per coordinate
    assert np.sqrt(np.nanmean(spread**2)) < 0.2 and np.nanquantile(spread, 0.99) < 0.6
    calibration = calibrate(session, "refined", skew=True, pixel_noise_px=0.1)
    assert_within_standard_errors(calibration, WORLD, 3)
    assert calibration.verdict == "good"


def test_features_on_the_command_line_with_a_mask_overlays_and_solve(wall, tmp_path):
    folder, paths, poses = wall
    width, height = WORLD.image_size
    mask = tmp_path / "mask.json"
    mask.write_text(json.dumps({"exclude_px": [[[0, 0], [width / 2, 0], [width / 2, height], [0, height]]]}))
    out = tmp_path / "wall.json"
    code, stdout, stderr = run("extract", "--images", folder / "*.png", "--poses", poses, "--pose-format",
                               "rowmajor4x4", "--units", "mm", "--detector", "features", "--points", "auto:40",
                               "--mask", mask, "--reference", "ref", "--overlays", tmp_path / "overlays", "--out", out)
    assert code == 0, stderr
    assert "40 points" in stdout
    pixels = load_session(out).points_px
    assert np.nanmin(pixels[..., 0]) > width / 2 - 4  # nothing from the masked half (sub-pixel moves <= 3 px)
    assert len(list((tmp_path / "overlays").glob("*.png"))) == len(paths)
    code, stdout, stderr = run("solve", out, "--json", "--pixel-noise", "0.1", "--skew", "free")
    assert code == 0, stderr
    result = json.loads(stdout)
    assert abs(result["intrinsics"]["fu"] / WORLD.K[0, 0] - 1) < 0.01


def test_the_session_does_not_depend_on_the_threads(wall):
    # keypoints, pair matching (FLANN's trees, MAGSAC's samples) and sub-pixel alignment run on --jobs threads
    folder, paths, _ = wall
    one, three = (extract(paths, WORLD.T_base_flange, length_unit="mm", detector="features", points="auto:40",
                          session_dir=folder, jobs=jobs).session for jobs in (1, 3))
    assert one.point_names == three.point_names
    assert np.array_equal(one.points_px, three.points_px, equal_nan=True)


def test_pixel_seeds_pick_the_nearest_tracks(wall):
    folder, paths, _ = wall
    auto = extract(paths, WORLD.T_base_flange, length_unit="mm", detector="features", points="auto:10",
                   session_dir=folder).session
    truth = auto.stations[0].points_px[[0, 5]] + [2.0, -1.0]  # near two tracks that auto found
    extraction = extract(paths, WORLD.T_base_flange, length_unit="mm", detector="features",
                         points=";".join(f"{u:.1f},{v:.1f}" for u, v in truth), session_dir=folder)
    reference = extraction.session.stations[0].points_px
    assert reference.shape == (2, 2) and np.all(np.linalg.norm(reference - truth, axis=1) < 3)


def test_general_motions_only_extract_and_solve_without_a_prior(wall):
    # No pure translations: the global search starts the trackers' rough calibrations and the solve.
    folder, paths, _ = wall
    general = [NAMES.index(n) for n in ("ref", "g1", "g2", "g3", "g4")]
    chosen = [paths[i] for i in general]
    session = extract(chosen, WORLD.T_base_flange[general], length_unit="mm", detector="features",
                      session_dir=folder).session
    assert session.n_points >= 50
    spread = spread_against_the_truth(session)
    assert np.sqrt(np.nanmean(spread**2)) < 0.2 and np.nanquantile(spread, 0.99) < 0.6
    calibration = calibrate(session, "refined", skew=True, pixel_noise_px=0.1)
    assert calibration.fit.start.kind == "global"
    assert abs(calibration.intrinsics.fu / WORLD.K[0, 0] - 1) < 0.01


def test_without_translations_a_prior_still_starts_it(wall):
    folder, paths, _ = wall
    general = [NAMES.index(n) for n in ("ref", "g1", "g2", "g3", "g4")]
    chosen = [paths[i] for i in general]
    K = WORLD.K.copy()
    K[0, 0] *= 1.03
    K[1, 1] *= 0.98
    turn = Rotation.from_rotvec(np.radians([1.5, -1.0, 1.0])).as_matrix()
    T = make_transform(turn @ WORLD.T_flange_camera[:3, :3], WORLD.T_flange_camera[:3, 3] + [8.0, -5.0, 5.0])
    session = extract(chosen, WORLD.T_base_flange[general], length_unit="mm", detector="features",
                      prior=Prior(K, T), session_dir=folder).session
    assert session.n_points >= 50
    spread = spread_against_the_truth(session)
    assert np.sqrt(np.nanmean(spread**2)) < 0.2 and np.nanquantile(spread, 0.99) < 0.6
    calibration = calibrate(session, "refined", skew=True, pixel_noise_px=0.1, prior=Prior(K, T))
    assert abs(calibration.intrinsics.fu / WORLD.K[0, 0] - 1) < 0.01


def test_a_small_extraction_stays_small_in_memory(wall):
    """(The benchmark measures the 29 real images: benchmarks/feature_extraction.py.)"""
    if not Path("/proc/self/status").exists():
        pytest.skip("the peak memory is read from /proc/self/status (Linux)")
    folder, paths, _ = wall
    script = ("import sys, numpy as np\n"
              "from pathlib import Path\n"
              "from selfcal.vision.extract import extract\n"
              "from selfcal.sim.scenes import rich_world\n"
              "from selfcal.lab.memory import peak_memory_gb\n"
              f"paths = sorted(Path({str(folder)!r}).glob('*.png'))\n"
              "world = rich_world()\n"
              "order = [list(world.names).index(p.stem) for p in paths]\n"
              "extract(paths, world.T_base_flange[order], length_unit='mm', detector='features', points='auto:500')\n"
              "print(peak_memory_gb())\n")
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    peak_gb = float(done.stdout.split()[-1])
    assert 0.05 < peak_gb < 1.0, peak_gb


def test_farthest_point_sampling_never_picks_a_point_twice():
    """Tracks first seen at the same pixel tie at distance zero; they were once picked over and over (the same
    track ten times in one rough calibration)."""
    from selfcal.vision.tracking import farthest_point_sampling

    points = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 0.0], [0.0, 10.0], [0.0, 10.0], [5.0, 5.0]])
    for count in range(1, len(points)):
        chosen = farthest_point_sampling(points, count)
        assert len(chosen) == count and len(set(chosen)) == count
    assert farthest_point_sampling(points, 4) == [5, 0, 1, 3]  # the centroid's nearest, then the farthest each time
