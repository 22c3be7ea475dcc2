"""The shipped examples do what README.md and examples/README.md say: the session solves, the images extract
and solve, both within three standard errors of their truth."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from helpers import assert_near_truth, run_cli

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def test_the_eye_to_hand_example_solves_good_near_its_truth():
    code, out, err = run_cli("solve", EXAMPLES / "gripper.yaml", "--json", "--pixel-noise", "0.3")
    assert code == 0, err
    result = json.loads(out)
    assert result["setup"] == "eye-to-hand" and result["verdict"] == "good"
    assert_near_truth(result, EXAMPLES / "gripper.truth.json")


def test_the_example_session_solves_good():
    code, out, err = run_cli("solve", EXAMPLES / "cell.yaml", "--json", "--pixel-noise", "0.3")
    assert code == 0, err
    result = json.loads(out)
    assert result["verdict"] == "good"
    assert_near_truth(result, EXAMPLES / "cell.truth.json")


@pytest.mark.needs_cv2
def test_the_example_images_extract_and_solve(tmp_path):
    out = tmp_path / "extracted.yaml"
    code, stdout, err = run_cli("extract", "--images", EXAMPLES / "images" / "*.jpg", "--poses",
                                EXAMPLES / "images" / "poses.csv", "--pose-format", "csv:xyz_quat_wxyz", "--units",
                                "mm", "--angle-unit", "deg", "--detector", "circles", "--out", out)
    assert code == 0, err
    assert "11 stations, 8 points" in stdout
    code, stdout, err = run_cli("solve", out, "--json", "--pixel-noise", "0.1")
    assert code == 0, err
    result = json.loads(stdout)
    assert result["verdict"] == "good"
    assert_near_truth(result, EXAMPLES / "images" / "truth.json")


def test_simulate_render_writes_a_pose_file_that_extract_reads(tmp_path):
    pytest.importorskip("cv2", reason="rendering needs OpenCV")
    folder = tmp_path / "images"
    code, stdout, err = run_cli("simulate", "--scene", "rich", "--render", folder, "--out", tmp_path / "rich.yaml",
                                "--pose-convention", "kuka_abc", "--units", "m")
    assert code == 0, err
    assert f"--poses {folder / 'poses.csv'} --pose-format csv:kuka_abc --units m --angle-unit deg" in stdout
    command = stdout.split("selfcal ", 1)[1].split()
    command[command.index("--out") + 1] = str(tmp_path / "extracted.yaml")
    command = [c.strip("'") for c in command]
    code, stdout, err = run_cli(*command)
    assert code == 0, err
    from selfcal.io.session_file import load_session

    simulated, extracted = load_session(tmp_path / "rich.yaml"), load_session(tmp_path / "extracted.yaml")
    order = [simulated.names.index(name) for name in extracted.names]
    np.testing.assert_allclose(extracted.T_base_flange, simulated.T_base_flange[order], atol=1e-7)
