"""images -> extract -> solve on rendered data, pose files, and bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

cv2 = pytest.importorskip("cv2", reason="OpenCV is not installed (pip install opencv-python-headless)")
pytestmark = pytest.mark.needs_cv2

from helpers import assert_within_standard_errors, run_cli as run, write_pose_csv
from selfcal.errors import InputError
from selfcal.vision.extract import extract
from selfcal.geometry import make_transform
from selfcal.io.pose_files import natural_key
from selfcal.sim.render import background_card, board_card, dot_grid_card, render_world
from selfcal.sim.scenes import rich_world
from selfcal.sim.world import World
from selfcal.solvers import calibrate
from selfcal.lab.montecarlo import errors_of

WORLD = rich_world()


@pytest.fixture(scope="module", params=["rings", "crosses"])
def rendered(request, tmp_path_factory):
    folder = tmp_path_factory.mktemp(request.param)
    paths = render_world(WORLD, folder, feature=request.param, rng=np.random.default_rng(1))
    return request.param, folder, paths


def match_truth(session):
    """Index of the true point behind each extracted point (nearest in the reference image)."""
    truth = WORLD.project()[0]
    return [int(np.argmin(np.linalg.norm(truth - p, axis=1))) for p in session.stations[0].points_px]


def test_render_extract_solve_recovers_the_truth_within_the_predicted_error(rendered):
    feature, folder, paths = rendered
    detector = "circles" if feature == "rings" else "crosses"
    session = extract(paths, WORLD.T_base_flange, length_unit="mm", detector=detector, points="auto:8",
                      session_dir=folder).session
    index = match_truth(session)
    assert sorted(index) == list(range(8))  # the eight stickers, each once
    error = session.points_px - WORLD.project()[:, index]
    assert np.nanmax(np.abs(error)) < 1.0  # every point is the right physical point
    assert np.sqrt(np.nanmean(error**2)) < 0.15
    assert np.isfinite(error).all(axis=2).mean() > 0.95
    calibration = calibrate(session, "refined", skew=True, pixel_noise_px=0.1)
    assert_within_standard_errors(calibration, WORLD, 4)
    assert calibration.verdict == "good"


def test_template_tracking_from_seeds(tmp_path):
    paths = render_world(WORLD, tmp_path, feature="crosses", rng=np.random.default_rng(2))
    seeds = ";".join(f"{u:.0f},{v:.0f}" for u, v in WORLD.project()[0])
    session = extract(paths, WORLD.T_base_flange, length_unit="mm", detector="template", points=seeds,
                      session_dir=tmp_path).session
    error = session.points_px - WORLD.project()
    assert np.isfinite(error).all(axis=2).mean() > 0.9
    assert np.nanmax(np.abs(error)) < 1.5
    calibration = calibrate(session, "refined", skew=True, pixel_noise_px=0.3)
    assert errors_of(calibration.K, calibration.T_flange_camera, WORLD)["rotation_deg"] < 0.2


def board_world(rolls_deg, translations: bool = True, card_of=board_card):
    """A chessboard (or another ``card_of(T_base_card, 7, 4, 40.0)``) 500 mm in front of the reference camera;
    stations roll the camera about its axis (and three pure translations follow, if asked)."""
    T_base_camera = WORLD.T_base_flange[0] @ WORLD.T_flange_camera
    T_card = T_base_camera @ make_transform(np.eye(3), [-120.0, -75.0, 500.0])
    card, corners = card_of(T_card, 7, 4, 40.0)
    T_flange_camera = WORLD.T_flange_camera
    poses = [WORLD.T_base_flange[0]]
    rng = np.random.default_rng(3)
    for roll in rolls_deg:
        turn = make_transform(Rotation.from_euler("zx", [roll, rng.uniform(-8, 8)], degrees=True).as_matrix(),
                              rng.uniform(-30, 30, 3))
        poses.append(T_base_camera @ turn @ np.linalg.inv(T_flange_camera))
    for d in ([40, 0, 0], [0, 40, 0], [0, 0, 40])[:3 if translations else 0]:
        poses.append(make_transform(poses[0][:3, :3], poses[0][:3, 3] + d))
    world = World(K=WORLD.K, T_flange_camera=T_flange_camera, points_base=corners, T_base_flange=np.array(poses),
                  names=tuple(f"s{i:02d}" for i in range(len(poses))), kinds=("?",) * len(poses),
                  image_size=WORLD.image_size)
    return world, card


def test_chessboard_numbering_follows_the_robot_even_when_the_camera_rolls_over(tmp_path):
    world, card = board_world([20, 150, -160, 100])
    paths = render_world(world, tmp_path, rng=np.random.default_rng(4),
                         cards=[card, background_card(world, np.random.default_rng(5))])
    session = extract(paths, world.T_base_flange, length_unit="mm", detector="chessboard:7x4",
                      session_dir=tmp_path).session
    error = session.points_px - world.project()
    assert np.nanmax(np.abs(error)) < 0.2


@pytest.mark.parametrize("bright", [True, False])
def test_a_circle_grid_dark_or_bright_by_id(tmp_path, bright):
    world, card = board_world([15, -25, 30, 160], card_of=lambda *grid: dot_grid_card(*grid, bright=bright))
    paths = render_world(world, tmp_path, rng=np.random.default_rng(6),
                         cards=[card, background_card(world, np.random.default_rng(7))])
    session = extract(paths, world.T_base_flange, length_unit="mm", detector="circlegrid:7x4",
                      session_dir=tmp_path).session
    error = session.points_px - world.project()
    assert np.isfinite(error).all() and np.max(np.abs(error)) < 0.2
    calibration = calibrate(session, "refined", pixel_noise_px=0.1)
    assert calibration.verdict == "good"
    assert_within_standard_errors(calibration, world, 4)


def test_chessboard_numbering_follows_the_robots_rotations_without_pure_translations(tmp_path):
    world, card = board_world([20, 150, -160, 100, 95, -120], translations=False)
    paths = render_world(world, tmp_path, rng=np.random.default_rng(4),
                         cards=[card, background_card(world, np.random.default_rng(5))])
    extracted = extract(paths, world.T_base_flange, length_unit="mm", detector="chessboard:7x4",
                        session_dir=tmp_path)
    error = extracted.session.points_px - world.project()
    assert np.nanmax(np.abs(error)) < 0.2
    assert not any("numbering" in note or "turn otherwise" in note for note in extracted.notes)
    swapped = world.T_base_flange[[0, 1, 4, 3, 2, 5, 6]]  # images s02 and s04 paired with each other's poses
    notes = extract(paths, swapped, length_unit="mm", detector="chessboard:7x4", session_dir=tmp_path).notes
    assert notes[0].startswith("2 of 7 images turn otherwise than their poses: s02.png"), notes


def test_extract_on_the_command_line_with_csv_poses_and_overlays(rendered, tmp_path):
    feature, folder, paths = rendered
    poses_mm = WORLD.T_base_flange.copy()
    poses_m = poses_mm.copy()
    poses_m[:, :3, 3] /= 1000.0
    names = [p.name for p in paths][::-1]  # rows in another order than the images: paired by name
    write_pose_csv(tmp_path / "poses.csv", poses_m[::-1], "ur_rotvec", names=names, degrees=False)
    out = tmp_path / "session.json"
    detector = "circles" if feature == "rings" else "crosses"
    code, stdout, stderr = run("extract", "--images", folder / "*.png", "--poses", tmp_path / "poses.csv",
                               "--pose-format", "csv:ur_rotvec", "--angle-unit", "rad", "--units", "m",
                               "--detector", detector, "--points", "auto:6", "--overlays", tmp_path / "ov",
                               "--out", out)
    assert code == 0, stderr
    assert "6 points" in stdout
    data = json.loads(out.read_text())
    assert data["units"]["length"] == "m" and len(data["stations"]) == len(paths)
    assert all((out.parent / s["image"]).exists() for s in data["stations"])
    overlay = cv2.imread(str(tmp_path / "ov" / f"{paths[0].stem}.overlay.png"))
    assert overlay is not None and overlay.shape[2] == 3
    code, stdout, stderr = run("solve", out, "--json", "--skew", "free", "--pixel-noise", 0.1)
    assert code == 0, stderr
    assert json.loads(stdout)["verdict"] == "good"


def _png_claiming(width: int, height: int) -> bytes:
    """A PNG whose header declares ``width x height`` pixels, with almost no data."""
    import struct
    import zlib

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    header = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", zlib.compress(b"\x00" * 100))
            + chunk(b"IEND", b""))


@pytest.mark.parametrize("change, message", [
    (lambda f: (f / "zz.png").write_text("not an image"), "cannot read the image"),
    (lambda f: cv2.imwrite(str(f / "zz.png"), np.zeros((10, 10), np.uint8)), "must have the same size"),
    (lambda f: (f / "zz.png").write_bytes(_png_claiming(60000, 60000)), "declares more pixels than OpenCV decodes"),
])
def test_bad_images(rendered, tmp_path, change, message):
    feature, folder, paths = rendered
    import shutil

    for p in paths:
        shutil.copy(p, tmp_path / p.name)
    change(tmp_path)
    poses = np.concatenate([WORLD.T_base_flange, WORLD.T_base_flange[:1]])
    with pytest.raises(InputError, match=message):
        extract(sorted(tmp_path.glob("*.png"), key=natural_key), poses, length_unit="mm", detector="crosses")


@pytest.mark.parametrize("args, message", [
    (["--detector", "blobs"], "unknown detector"),
    (["--detector", "crosses", "--points", "auto:1"], "auto:N"),
    (["--detector", "crosses", "--points", "0,5"], "no crosses feature within 15 px"),
    (["--detector", "crosses", "--points", "3,3;"], "no crosses feature within 15 px"),
    (["--detector", "chessboard:9x6"], "board was not found"),
])
def test_bad_extract_options(rendered, tmp_path, args, message):
    feature, folder, paths = rendered
    np.savetxt(tmp_path / "poses.txt", WORLD.T_base_flange.reshape(len(paths), 16))
    code, _, stderr = run("extract", "--images", folder / "*.png", "--poses", tmp_path / "poses.txt",
                          "--pose-format", "rowmajor4x4", "--units", "mm", "--out", tmp_path / "s.json", *args)
    assert code == 2 and message in stderr and "Traceback" not in stderr
    assert len(stderr.strip().splitlines()) == 1


def test_counts_and_units_must_match(rendered, tmp_path):
    feature, folder, paths = rendered
    np.savetxt(tmp_path / "poses.txt", WORLD.T_base_flange[:-1].reshape(len(paths) - 1, 16))
    common = ["extract", "--images", folder / "*.png", "--poses", tmp_path / "poses.txt", "--pose-format",
              "rowmajor4x4", "--detector", "crosses", "--out", tmp_path / "s.json"]
    code, _, stderr = run(*common, "--units", "mm")
    assert code == 2 and "11 images" in stderr and "10 poses" in stderr
    np.savetxt(tmp_path / "poses.txt", WORLD.T_base_flange.reshape(len(paths), 16))
    code, _, stderr = run(*common)
    assert code == 2 and "--units" in stderr


def test_per_image_pose_files_inverted_and_column_major_with_a_folder_of_images(rendered, tmp_path):
    from selfcal.geometry import invert_transform
    from selfcal.io.session_file import load_session

    feature, folder, paths = rendered
    (tmp_path / "poses").mkdir()
    for path, T in zip(paths, invert_transform(WORLD.T_base_flange)):  # T_flange_base, as some tools store it
        np.savetxt(tmp_path / "poses" / f"{path.stem}.txt", T.T.reshape(1, 16))
    detector = "circles" if feature == "rings" else "crosses"
    out = tmp_path / "s.json"
    code, stdout, stderr = run("extract", "--images", folder, "--poses", tmp_path / "poses" / "*.txt",
                               "--pose-format", "colmajor4x4:inverse", "--units", "mm", "--detector", detector,
                               "--points", "auto:6", "--out", out)
    assert code == 0, stderr
    assert f"{len(paths)} images paired with their poses by the pose files' names" in stdout, stdout
    session = load_session(out)
    truth = dict(zip((p.stem for p in paths), WORLD.T_base_flange))
    assert np.allclose(session.T_base_flange, [truth[name] for name in session.names], atol=1e-6)


def test_an_unquoted_glob_and_images_without_points_are_named(rendered, tmp_path):
    feature, folder, paths = rendered
    np.savetxt(tmp_path / "poses.txt", WORLD.T_base_flange.reshape(len(paths), 16))
    common = ["--poses", tmp_path / "poses.txt", "--pose-format", "rowmajor4x4", "--units", "mm", "--detector",
              "circles" if feature == "rings" else "crosses", "--out", tmp_path / "s.json"]
    code, _, stderr = run("extract", "--images", *paths, *common)  # what the shell makes of --images *.png
    assert code == 2 and "if the shell expanded a glob, quote it so that selfcal does" in stderr, stderr
    assert f"got unexpected extra arguments ({paths[1]} {paths[2]} ... {paths[-1]})" in stderr
    assert len(stderr) < 400  # the names shortened, whatever their number
    still = tmp_path / "still"  # a fixed camera whose every candidate stays put: the background, left out
    still.mkdir()
    for p in paths:
        (still / p.name).write_bytes(paths[0].read_bytes())
    code, _, stderr = run("extract", "--images", still / "*.png", *common, "--setup", "eye-to-hand")
    assert code == 2 and "the reference image has no" in stderr, stderr
    assert not (tmp_path / "s.json").exists()


def test_a_tracker_that_finds_fewer_than_two_points_fails_the_extraction(rendered, monkeypatch):
    import selfcal.vision.extract as module
    from selfcal.vision.tracking import Tracks

    feature, folder, paths = rendered
    empty = Tracks(np.zeros((len(paths), 1, 2)), ("0",), (), (), None, (), ())
    monkeypatch.setattr(module, "_track", lambda *args: empty)
    with pytest.raises(InputError, match="--detector crosses found one point in the 11 images; a calibration needs"):
        extract(paths, WORLD.T_base_flange, length_unit="mm", detector="crosses", session_dir=folder)


def test_image_and_overlay_paths_that_are_not_utf8_are_read_and_written(rendered, tmp_path):
    """OpenCV's own file functions crashed (a segmentation fault) on a path that is not UTF-8: the images are read
    and the overlays written through Python's files, so a folder named b'\\xff' works as any other; an image whose
    own name is not UTF-8 is named (the session records it as text)."""
    feature, _, paths = rendered
    if feature != "rings":
        pytest.skip("one detector is enough")
    folder = tmp_path / "images"
    folder.mkdir()
    for i, p in enumerate(paths):  # named in the poses' order
        (folder / f"{i:02d}.png").write_bytes(p.read_bytes())
    np.savetxt(tmp_path / "poses.txt", WORLD.T_base_flange.reshape(len(paths), 16))
    common = ["--poses", tmp_path / "poses.txt", "--pose-format", "rowmajor4x4", "--units", "mm", "--detector",
              "circles", "--overlays", tmp_path / "\udcffoverlays", "--out", tmp_path / "s.yaml"]
    code, out, err = run("extract", "--images", str(folder / "*.png"), *common)
    assert code == 0, err
    assert len(list((tmp_path / "\udcffoverlays").glob("*.overlay.png"))) == len(paths)
    (folder / "00.png").rename(folder / "\udcff00.png")
    code, out, err = run("extract", "--images", str(folder / "*.png"), *common)
    assert code == 2 and "the file name is not UTF-8" in err and len(err.strip().splitlines()) == 1, err


def test_a_damaged_image_is_one_selfcal_line_not_the_decoders(rendered, tmp_path, capfd):
    """libpng and libjpeg write their complaints on standard error themselves; they are folded into selfcal's one
    line (an error for an image that cannot be read, a warning for one that reads all the same)."""
    from selfcal.errors import InputWarning
    from selfcal.io.images import read_image

    _, _, paths = rendered  # PNG files
    damaged = bytearray(paths[0].read_bytes())
    damaged[100:110] = b"\xff" * 10
    (tmp_path / "bad.png").write_bytes(bytes(damaged))
    with pytest.raises(InputError, match=r"bad.png: cannot read the image \(libpng error: "):
        read_image(tmp_path / "bad.png")
    ok, jpeg = cv2.imencode(".jpg", read_image(paths[0]))
    zeroed = bytearray(jpeg.tobytes())
    zeroed[len(zeroed) // 2:len(zeroed) // 2 + 2000] = bytes(2000)
    (tmp_path / "short.jpg").write_bytes(bytes(zeroed))
    with pytest.warns(InputWarning, match=r"short.jpg: Corrupt JPEG data: .*\(read all the same\)"):
        read_image(tmp_path / "short.jpg")
    assert capfd.readouterr().err == ""
