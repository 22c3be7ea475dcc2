"""Hostile input: every bad file or option ends in exit 2 with one line that names what is wrong."""

from __future__ import annotations

import importlib
import json
from pathlib import Path

import numpy as np
import pytest

from helpers import run_cli as run

GOOD_POSE = "[600, 0, 800, 0, 0.7071068, 0.7071068, 0]"


def session_text(*, pose=GOOD_POSE, name="s0", units="{length: mm, angle: deg}", convention="xyz_quat_wxyz",
                 point="[720.0, 520.0]", extra="", other_pose=GOOD_POSE):
    return (f"format: selfcal-session/1\nunits: {units}\npose_convention: {convention}\nimage_size: [1000, 1000]\n"
            f"{extra}stations:\n  - name: {name}\n    flange_pose: {pose}\n    points: [{point}, [80.0, 40.0]]\n"
            f"  - name: s1\n    flange_pose: {other_pose}\n    points: [[750.9, 579.4], [81.0, 41.0]]\n")


CASES = {
    "non-UTF-8 byte": (b"# 20\xb0 C, cp1252\n" + session_text().encode(), "line 1: byte 0xb0 is not UTF-8"),
    "huge integer in a point": (session_text(point="[1" + "0" * 400 + ", 5]"), "point 0 is"),
    "huge integer in a pose": (session_text(pose="[1" + "0" * 400 + ", 0, 800, 0, 0.7071068, 0.7071068, 0]"),
                               "field 'flange_pose'"),
    "a 1e300 rotation vector": (session_text(convention="xyz_rotvec", pose="[600, 0, 800, 1e300, 0, 0]",
                                             other_pose="[600, 0, 800, 1e-3, 0, 0]"), "beyond 1e+06"),
    "a list as the length unit": (session_text(units="{length: [mm], angle: deg}"), "field 'units'"),
    "a list as the pose convention": (session_text(convention="[xyz_rotvec]"), "pose convention must be a string"),
    "a mapping as a name": (session_text(name="{a: 1}"), "field 'name'"),
    "a list as the reference": (session_text(extra="reference: [s0]\n"), "reference ['s0'] is not a station"),
    "a quoted number in a pose": (session_text(pose="[600, '0', 800, 0, 0.7071068, 0.7071068, 0]"),
                                  "'0' is not a number"),
    "a boolean in a pose": (session_text(pose="[600, true, 800, 0, 0.7071068, 0.7071068, 0]"), "True is not"),
    "a key given twice": (session_text(extra="image_size: [640, 480]\n"), "'image_size' is given twice"),
    "a control character in a name": (session_text(name='"s\\u0007"'), "control character"),
    "a number as a key": (session_text(extra="1: a\n"), "the key 1 is not text; quote it"),
    "an integer of 5000 digits": (session_text(pose="[6" + "0" * 5000 + ", 0, 800, 0, 0.7071068, 0.7071068, 0]"),
                                  "a number of thousands of digits"),
    "an image of 1e30 pixels": (session_text().replace("[1000, 1000]", "[1000000000000000000000000000000, 1000]"),
                                "image_size must be [width, height] in whole pixels (at most 1e+07)"),
    "a flange 1e308 mm away": (session_text(pose="[1e308, 0, 800, 0, 0.7071068, 0.7071068, 0]"),
                               "station 's0': the flange is 1e+305 m from the base, beyond any robot"),
    "nested 100 000 deep": ("format: " + "[" * 100000 + "]" * 100000 + "\n", "nest"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_session_files_give_one_line_and_exit_2(tmp_path, case):
    content, message = CASES[case]
    path = tmp_path / "bad.yaml"
    path.write_bytes(content if isinstance(content, bytes) else content.encode())
    code, out, err = run("solve", path)
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith(f"selfcal: error: {path}") and message in lines[0], lines[0]


def test_a_nested_matrix_pose_is_read_row_by_row(tmp_path):
    rows = np.eye(4)
    rows[:3, 3] = [600, 0, 800]
    path = tmp_path / "nested.yaml"
    path.write_text(session_text(convention="matrix", pose=json.dumps(rows.tolist()),
                                 other_pose=json.dumps(rows.ravel().tolist())))
    from selfcal.io.session_file import load_session

    assert np.allclose(load_session(path).stations[0].T_base_flange, rows)


def test_a_key_twice_in_json_is_refused(tmp_path):
    path = tmp_path / "twice.json"
    path.write_text('{"format": "selfcal-session/1", "format": "selfcal-session/1"}')
    code, _, err = run("solve", path)
    assert code == 2 and "'format' is given twice" in err


@pytest.mark.parametrize("option", [["--pixel-noise", "nan"], ["--pixel-noise", "-1"], ["--loss-scale", "inf"],
                                    ["--robot-noise", "nan,1"], ["--orientation-tol-deg", "nan"],
                                    ["--position-tol-mm", "-0.1"]])
def test_numeric_options_refuse_nan_infinity_and_out_of_range(tmp_path, option):
    path = tmp_path / "s.yaml"
    path.write_text(session_text())
    code, _, err = run("solve", path, *option)
    assert code == 2 and option[0] in err and "Traceback" not in err


@pytest.mark.parametrize("arguments, message", [
    (["simulate", "--scene", "rich", "--seed", "-1"], "Invalid value for '--seed': -1 is not in the range"),
    (["solve"], "Missing argument 'SESSIONS...'"),
    (["solve", "x.yaml", "--bogus"], "No such option '--bogus'"),
    (["nope"], "No such command 'nope'"),
])
def test_usage_errors_are_one_line(arguments, message):
    code, _, err = run(*arguments)
    assert code == 2 and err.startswith("selfcal: error: ") and message in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("command", ["solve", "validate", "report", "export"])
def test_a_file_name_with_a_line_break_is_named_on_one_line(tmp_path, command):
    """A name holding a line break (or any control character) is printed as its escape: the error stays one
    line, and nothing after the break can pass for another line of output."""
    path = tmp_path / "a\nselfcal: ok\r.yaml"
    path.write_text("x")
    extra = {"export": ["--to", "ros-tf"], "report": ["--out", tmp_path / "r"]}.get(command, [])
    code, _, err = run(command, path, *extra)
    assert code == 2 and len(err.strip().splitlines()) == 1 and "a\\nselfcal: ok\\r.yaml" in err, err


def test_an_unwritable_output_is_exit_2_naming_it(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    session = tmp_path / "rich.yaml"
    assert run("simulate", "--scene", "rich", "--out", session)[0] == 0
    for arguments in (["simulate", "--scene", "rich", "--out", blocker / "x.yaml"],
                      ["report", session, "--out", blocker / "page"],
                      ["plan", "--intrinsics-guess", "800,600,400,280", "--image-size", "1000,1000", "--mount-guess",
                       "xyz_rotvec:13.79,-13.10,-23.43,0.728,-80.04,-2.332", "--points-camera",
                       "200,200,500;-200,-200,500", "--reference-pose", "xyz_euler_xyz:600,0,800,180,0,90",
                       "--stations", "6", "--out", blocker / "plan.yaml"]):
        code, _, err = run(*arguments)
        assert code == 2 and str(blocker) in err and len(err.strip().splitlines()) == 1, (arguments, err)


@pytest.mark.parametrize("field, value, message", [
    ("T_flange_camera", [["a"] * 4] * 4, "'T_flange_camera' must be a 4 x 4 matrix"),
    ("T_flange_camera", [[2, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], "must be a rigid transform"),
    ("units", "mm", "'units' must be"),
    ("intrinsics", {"fu": 1e308, "fv": 800.0, "skew": 0.0, "u0": 500.0, "v0": 500.0}, "must be pixels of a camera"),
])
def test_a_malformed_prior_file_is_named(tmp_path, field, value, message):
    session = tmp_path / "rich.yaml"
    assert run("simulate", "--scene", "rich", "--out", session)[0] == 0
    code, out, _ = run("solve", session, "--json")
    result = json.loads(out)
    result[field] = value
    prior = tmp_path / "prior.json"
    prior.write_text(json.dumps(result))
    code, _, err = run("solve", session, "--prior-mount", prior, "--prior-intrinsics", "800,800,500,500")
    assert code == 2 and f"--prior-mount: {prior}" in err and message in err and len(err.strip().splitlines()) == 1
    code, _, err = run("solve", session, "--prior-mount", "xyz_rotvec:0,0,0,0,0,0", "--prior-intrinsics",
                       "1e300,1e300,500,500")
    assert code == 2 and "--prior-intrinsics: '1e300,1e300,500,500' is beyond any camera" in err


def test_simulate_refuses_a_nan_noise(tmp_path):
    code, _, err = run("simulate", "--image-noise", "nan", "--out", tmp_path / "x.yaml")
    assert code == 2 and "--image-noise" in err and not (tmp_path / "x.yaml").exists()


@pytest.mark.parametrize("method", ["sun2017", "linear"])
def test_options_of_refined_with_another_method_are_an_error(tmp_path, method):
    path = tmp_path / "paper.yaml"
    assert run("simulate", "--out", path)[0] == 0
    code, _, err = run("solve", path, "--method", method, "--distortion", "k1k2", "--robot-noise", "1,1")
    assert code == 2
    assert err.strip() == ("selfcal: error: --distortion, --robot-noise: only method refined takes them; drop "
                           "them or use --method refined")
    assert run("solve", path, "--method", method)[0] in (0, 1)


def test_an_internal_error_on_one_file_does_not_hide_the_others(tmp_path, monkeypatch):
    solve_command = importlib.import_module("selfcal.cli.solve")  # the module, not the command it defines

    good, bad = tmp_path / "good.yaml", tmp_path / "bad.yaml"
    for path in (good, bad):
        assert run("simulate", "--scene", "rich", "--out", path)[0] == 0
    real = solve_command.calibrate

    def fails_on_bad(session, *args, **kwargs):
        if session.source == str(bad):
            raise RuntimeError("a bug")
        return real(session, *args, **kwargs)

    monkeypatch.setattr(solve_command, "calibrate", fails_on_bad)
    code, out, err = run("solve", bad, good, "--json")
    assert code == 3 and json.loads(out)["verdict"] == "good"
    assert err.strip().startswith(f"selfcal: internal error: {bad}: RuntimeError: a bug")


def test_an_exponent_without_a_dot_is_a_number_in_yaml(tmp_path):
    path = tmp_path / "exponent.yaml"
    path.write_text(session_text(convention="xyz_rotvec", pose="[6e2, 0, 8e2, 1e-3, 0, 0]",
                                 other_pose="[600, 0, 800, 0, 0, 0]"))
    from selfcal.io.session_file import load_session

    assert np.allclose(load_session(path).stations[0].T_base_flange[:3, 3], [600, 0, 800])


def _with_lengths(path, out, unit, scale):
    import yaml

    data = yaml.safe_load(path.read_text())
    data["units"]["length"] = unit
    for station in data["stations"]:
        station["flange_pose"][:3] = [v * scale for v in station["flange_pose"][:3]]
    out.write_text(yaml.safe_dump(data))
    return out


@pytest.mark.parametrize("method", ["sun2017", "linear", "refined"])
def test_millimetres_declared_as_metres_are_named(tmp_path, method):
    path = tmp_path / "paper.yaml"
    assert run("simulate", "--out", path)[0] == 0
    wrong = _with_lengths(path, tmp_path / "wrong.yaml", "m", 1.0)
    code, out, _ = run("solve", wrong, "--method", method, "--json")
    result = json.loads(out)
    assert code == 1 and result["verdict"] == "failed"
    assert any("millimetres declared as metres" in reason for reason in result["verdict_reasons"])


@pytest.mark.parametrize("method", ["sun2017", "linear", "refined"])
def test_metres_declared_as_millimetres_are_named(tmp_path, method):
    path = tmp_path / "paper.yaml"
    assert run("simulate", "--out", path)[0] == 0
    wrong = _with_lengths(path, tmp_path / "wrong.yaml", "mm", 1e-3)
    code, _, err = run("solve", wrong, "--method", method)
    assert code == 2 and "if the poses are in metres, the session must say units.length: m" in err


def test_scene_points_kilometres_away_fail_the_verdict_with_a_unit_hint():
    import dataclasses

    from selfcal.sim.paper import paper_world
    from selfcal.solvers import calibrate
    from selfcal.solvers.judge.verdict import judge

    calibration = calibrate(paper_world().to_session(), "linear")
    assert judge(calibration, pixel_noise_px=0.5)[0] == "good"
    far = dataclasses.replace(calibration, points_scene=calibration.points_base * 1e4)
    verdict, reasons = judge(far, pixel_noise_px=0.5)
    assert verdict == "failed" and any("km from the robot's base" in r and "units.length" in r for r in reasons)


def test_every_command_refuses_to_write_over_its_inputs(tmp_path):
    """An output that is one of the inputs (or another output) is refused before anything is written, whatever
    path names it; the input is left as it was."""
    from shutil import copy

    examples = Path(__file__).resolve().parents[2] / "examples"
    poses = copy(examples / "images" / "poses.csv", tmp_path / "poses.csv")
    session = tmp_path / "s.yaml"
    assert run("simulate", "--scene", "rich", "--out", session)[0] == 0
    code, out, _ = run("solve", session, "--json")
    result = tmp_path / "s.result.json"
    result.write_text(out)
    before = {p: p.read_bytes() for p in (poses, session, result)}
    plan = ["plan", "--intrinsics-guess", "800,600,400,280", "--image-size", "1000,1000", "--mount-guess", result,
            "--points-camera", "200,200,500;-200,-200,500", "--reference-pose", "xyz_euler_xyz:600,0,800,180,0,90"]
    cases = {
        "extract": (["extract", "--images", str(examples / "images" / "*.jpg"), "--poses", poses, "--pose-format",
                     "csv:xyz_quat_wxyz", "--units", "mm", "--detector", "circles", "--out", tmp_path / "." / "poses.csv"],
                    "that is the input"),
        "simulate --plan": (["simulate", "--plan", session, "--out", session], "that is the input"),
        "simulate --truth": (["simulate", "--out", tmp_path / "x.yaml", "--truth", tmp_path / "x.yaml"],
                             "that is the input or the session"),
        "plan --mount-guess": ([*plan, "--out", result], "that is the input"),
        "plan --csv": ([*plan, "--out", tmp_path / "p.yaml", "--csv", tmp_path / "p.yaml"], "that is the --csv file"),
        "export": (["export", result, "--to", "ros-tf", "--out", result], "that is the input"),
    }
    for name, (arguments, message) in cases.items():
        code, _, err = run(*arguments)
        assert code == 2 and message in err and len(err.strip().splitlines()) == 1, (name, err)
    assert {p: p.read_bytes() for p in before} == before
    (tmp_path / "loop1").symlink_to(tmp_path / "loop2")
    (tmp_path / "loop2").symlink_to(tmp_path / "loop1")
    code, _, err = run("export", result, "--to", "ros-tf", "--out", tmp_path / "loop1")
    assert code == 2 and "--out" in err and "cannot resolve the path (a loop of symbolic links)" in err, err
    code, _, err = run("simulate", "--out", tmp_path / ("a" * 250 + ".yaml"))  # its truth file's name: 257 bytes
    assert code == 2 and "the truth file (--out with .truth.json)" in err and "File name too long" in err, err
    assert len(err.splitlines()) == 1


def test_names_that_are_not_utf8_or_start_with_a_dash_are_handled(tmp_path):
    """A file name with bytes that are not UTF-8 is printed with escapes (not an encoding error after the work is
    done); a session named -x.yaml is named in the error with the fix."""
    import subprocess
    import sys

    code, out, err = run("simulate", "--scene", "rich", "--out", tmp_path / "\udcff.yaml")
    assert code == 0 and "\\udcff.yaml" in out, err
    (tmp_path / "-x.yaml").write_bytes((tmp_path / "\udcff.yaml").read_bytes())
    done = subprocess.run([sys.executable, "-m", "selfcal", "solve", "-x.yaml"], capture_output=True, text=True,
                          cwd=tmp_path, timeout=120)
    assert done.returncode == 2 and "'-x.yaml' is a file whose name starts with '-': write ./-x.yaml" in done.stderr
