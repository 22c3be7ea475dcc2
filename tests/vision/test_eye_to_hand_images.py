"""Eye-to-hand on rendered images: marks on a gripper in front of a fixed camera and a static wall, through
``simulate --setup eye-to-hand --render``, ``extract --setup eye-to-hand`` and ``solve``; the trackers' sessions;
and OpenCV's eye-to-hand pipeline (a board on the gripper) on the same poses."""

from __future__ import annotations

import json
import shlex
from pathlib import Path

import numpy as np
import pytest

from helpers import assert_near_truth, run_cli
from selfcal.geometry import invert_transform
from selfcal.session import Setup
from selfcal.sim.fixed_camera import gripper_world
from selfcal.vision.points import Candidates
from selfcal.vision.tracking import TrackingInput, drop_static_candidates

pytestmark = pytest.mark.needs_cv2


def test_rendered_marks_on_a_gripper_extract_and_solve_near_the_truth(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, out, err = run_cli("simulate", "--setup", "eye-to-hand", "--render", "gripper", "--image-format", "jpg",
                             "--out", "gripper.yaml")
    assert code == 0, err
    printed = next(line.strip() for line in out.splitlines() if line.strip().startswith("selfcal extract"))
    assert "--setup eye-to-hand" in printed
    code, out, err = run_cli(*shlex.split(printed)[1:])
    assert code == 0, err
    assert "21 stations, 8 points" in out
    seen = out.split("points, ")[1].split(" of ")[0]
    assert int(seen) >= 150  # of 168 observations
    code, out, err = run_cli("solve", "gripper-extracted.yaml", "--json", "--pixel-noise", "0.2")
    assert code == 0, err
    result = json.loads(out)
    assert result["setup"] == "eye-to-hand" and result["verdict"] == "good", result["verdict_reasons"]
    assert_near_truth(result, tmp_path / "gripper.truth.json")


def test_candidates_that_stay_put_are_the_static_background():
    rng = np.random.default_rng(0)
    wall = rng.uniform(0, 1000, (5, 2))  # at the same pixels in every image
    images = []
    for _ in range(6):
        moving = rng.uniform(0, 1000, (3, 2))
        xy = np.vstack([wall + rng.normal(0, 0.3, wall.shape), moving])
        images.append(Candidates(xy, np.ones(len(xy)), np.full(len(xy), 5.0)))
    kept = drop_static_candidates(images)
    for before, after in zip(images, kept):
        np.testing.assert_array_equal(after.xy, before.xy[5:])


def test_the_trackers_sessions_keep_the_recorded_poses_and_the_setup():
    poses = gripper_world().T_base_flange[:4]
    names = ("a", "b", "c", "d")
    inputs = TrackingInput(tuple(np.zeros((4, 3, 5), np.uint8)), poses, 2, names,
                           tuple(Path(f"{n}.png") for n in names), "mm", 0.2, Setup.EYE_TO_HAND)
    session = inputs.session(np.arange(8.0).reshape(4, 1, 2), ["0"])
    assert session.setup == Setup.EYE_TO_HAND and inputs.size == (5, 3)
    assert session.names == ["c", "a", "b", "d"] == [names[s] for s in inputs.session_order]
    np.testing.assert_array_equal(session.T_base_flange, poses[[2, 0, 1, 3]])
    np.testing.assert_array_equal(session.points_px[:, 0], np.arange(8.0).reshape(4, 2)[[2, 0, 1, 3]])
    np.testing.assert_allclose(inputs.T_scene_mount, invert_transform(poses))


@pytest.mark.slow
def test_selfcal_on_marks_against_opencv_on_a_board_on_the_gripper(tmp_path):
    """The same fixed camera and flange poses; selfcal within three standard errors of the truth, OpenCV's
    board pipeline (calibrateCamera, then calibrateHandEye with the inverted poses) within its own few
    millimetres, and the two agreeing within OpenCV's error."""
    from selfcal.lab.eye_to_hand import compare_with_opencv

    world = gripper_world()
    comparison = compare_with_opencv(world, tmp_path, seed=0)
    calibration = comparison.selfcal
    assert calibration.verdict == "good"
    std = calibration.uncertainty
    assert comparison.selfcal_errors.translation_mm < 3 * std.translation_std  # RMS length of the error vector
    assert comparison.selfcal_errors.rotation_deg < 3 * std.rotation_std_deg
    assert comparison.board_stations == len(world.names)
    best = min((e for e in comparison.opencv.values() if e is not None), key=lambda e: e.translation_mm)
    assert best.translation_mm < 5.0 and best.rotation_deg < 0.2
    T_opencv = comparison.opencv_T_base_camera["park"]
    assert np.linalg.norm(T_opencv[:3, 3] - calibration.T_base_camera[:3, 3]) < 5.0
    assert comparison.selfcal_errors.translation_mm < best.translation_mm
