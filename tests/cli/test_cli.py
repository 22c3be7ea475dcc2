"""The command line end to end: simulate, solve (table and JSON, one and several files), demo, bad input."""

from __future__ import annotations

import json
import re
import subprocess
import sys

import numpy as np
import pytest
import yaml

from helpers import run_cli as run
from selfcal.sim.truth_file import load_truth


def run_process(*args):
    """Run the real console entry point, as a user would."""
    done = subprocess.run([sys.executable, "-m", "selfcal", *map(str, args)], capture_output=True, text=True,
                          timeout=120)
    return done.returncode, done.stdout, done.stderr


@pytest.fixture
def paper_session(tmp_path):
    path = tmp_path / "paper.yaml"
    code, out, _ = run("simulate", "--scene", "paper", "--out", path)
    assert code == 0, out
    return path


def test_simulate_writes_session_and_truth(paper_session):
    truth = load_truth(paper_session.with_suffix(".truth.json"))
    assert truth["intrinsics"] == {"fu": 800.0, "fv": 600.0, "skew": 0.01, "u0": 400.0, "v0": 280.0}
    assert np.allclose(truth["T_camera_flange"][:3, 3], [20.21, 13.57, 17.83])
    assert truth["euler_sequence"] == "xyz"
    data = yaml.safe_load(paper_session.read_text())
    assert data["format"] == "selfcal-session/1"
    assert [s["name"] for s in data["stations"]] == ["ref", "t1", "t2", "t3", "r4", "r5"]


def test_solve_table(paper_session):
    code, out, err = run("solve", paper_session, "--method", "sun2017")
    assert code == 0, err
    assert re.search(r"fu\s+800\.0000", out)
    assert re.search(r"u0\s+400\.0000", out)
    assert "T_flange_camera" in out and "3 translations (t1, t2, t3)" in out


def test_solve_json_several_files(tmp_path, paper_session):
    other = tmp_path / "other.json"
    code, _, _ = run("simulate", "--out", other, "--pose-convention", "kuka_abc", "--units", "m")
    assert code == 0
    code, out, err = run("solve", paper_session, other, "--json", "--method", "sun2017")
    assert code == 0, err
    lines = out.strip().splitlines()
    assert len(lines) == 2
    for line, path in zip(lines, [paper_session, other]):
        result = json.loads(line)
        truth = load_truth(path.with_suffix(".truth.json"))
        assert result["format"] == "selfcal-result/1"
        assert result["method"] == "sun2017"
        assert result["session"] == str(path)
        assert result["units"]["length"] == truth["units"]["length"]
        assert np.allclose(result["K"], truth["K"], rtol=1e-9, atol=1e-9)
        assert np.allclose(result["T_flange_camera"], truth["T_flange_camera"], rtol=0, atol=1e-9)
        assert np.allclose(result["T_camera_flange"], truth["T_camera_flange"], rtol=0, atol=1e-9)
        assert result["stations"] == {"reference": "ref", "translations": ["t1", "t2", "t3"],
                                      "rotations": ["r4", "r5"], "general": [], "repeats": []}
        assert all("outside" in w for w in result["warnings"])
    assert json.loads(lines[1])["units"]["length"] == "m"


def test_simulate_with_noise_is_seeded(tmp_path):
    a, b, c = tmp_path / "a.yaml", tmp_path / "b.yaml", tmp_path / "c.yaml"
    for path, seed in ((a, 1), (b, 1), (c, 2)):
        assert run("simulate", "--out", path, "--image-noise", 0.5, "--motion-noise", 0.05,
                   "--seed", seed)[0] == 0
    assert a.read_text() == b.read_text() != c.read_text()
    code, out, _ = run("solve", a, "--json")
    assert code == 0
    fu = json.loads(out)["intrinsics"]["fu"]
    assert 0 < abs(fu - 800.0) < 200  # noisy, not exact, not absurd


def test_depth_offset_moves_p1(tmp_path):
    path = tmp_path / "d.yaml"
    assert run("simulate", "--out", path, "--depth-offset", 50)[0] == 0
    truth = load_truth(path.with_suffix(".truth.json"))
    assert truth["depth_offset_mm"] == 50
    code, out, _ = run("solve", path, "--json", "--method", "sun2017")
    assert abs(json.loads(out)["intrinsics"]["u0"] - 400.0) > 1.0


@pytest.mark.needs_cv2
def test_demo_recovers_the_paper_scene_exactly(tmp_path):
    code, out, err = run_process("demo", "--out", tmp_path / "kept")
    assert code == 0, err
    kept = tmp_path / "kept"  # with --out, both parts' sessions and the rendered images stay
    assert all((kept / name).is_file() for name in ("paper.yaml", "paper.truth.json", "rich.yaml"))
    assert len(list((kept / "rich-images").iterdir())) == 11
    for method in ("sun2017", "linear", "refined"):
        assert f"method {method}" in out
    part1, part2 = out.split("selfcal demo, part 2")
    matches = re.findall(r"hand-eye rotation error (\S+) deg, translation error (\S+) mm", part1)
    assert len(matches) == 3
    assert all(float(a) < 1e-8 and float(b) < 1e-8 for a, b in matches)
    errors = [float(line.split()[4]) for line in part1.splitlines()
              if line.strip().startswith(("fu ", "fv ", "u0 ", "v0 ", "skew "))]
    assert len(errors) == 15 and max(map(abs, errors)) < 1e-8
    # Part 2, rendered images -> extract -> solve: within the predicted error.
    match = re.search(r"rotation error (\S+) deg, translation error (\S+) mm \(standard errors (\S+) deg, (\S+) mm\)",
                      part2)
    rotation, translation, rotation_se, translation_se = map(float, match.groups())
    assert rotation < 4 * rotation_se and translation < 4 * translation_se
    assert "verdict good" in part2


def test_demo_without_out_takes_the_image_noise_and_leaves_no_file(tmp_path, monkeypatch):
    # (--out, which keeps the files, and part 2 are the exact-recovery test's)
    monkeypatch.chdir(tmp_path)
    code, out, _ = run("demo", "--image-noise", 0.2, "--no-images")
    assert code == 0
    assert "image noise 0.2 px" in out and "part 2" not in out
    assert list(tmp_path.iterdir()) == []


def write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return path


def good_dict(tmp_path):
    path = tmp_path / "good.yaml"
    run("simulate", "--out", path)
    return yaml.safe_load(path.read_text())


BAD_EDITS = {
    "unknown format": (lambda d: d.update(format="selfcal-session/9"), "field 'format'"),
    "unknown units": (lambda d: d["units"].update(length="ft"), "units.length"),
    "unknown convention": (lambda d: d.update(pose_convention="xyz_quat"), "pose_convention"),
    "non-unit quaternion": (lambda d: d["stations"][2]["flange_pose"].__setitem__(3, 3.0), "station 't2', field 'flange_pose'"),
    "zero quaternion": (lambda d: d["stations"][2].update(flange_pose=[1, 2, 3, 0, 0, 0, 0]), "station 't2', field 'flange_pose'.*zero"),
    "NaN": (lambda d: d["stations"][1]["points"][0].__setitem__(0, float("nan")), "station 't1', field 'points'"),
    "inf": (lambda d: d["stations"][1]["flange_pose"].__setitem__(0, float("inf")), "station 't1', field 'flange_pose'"),
    "duplicate names": (lambda d: d["stations"][3].update(name="t1"), "station 't1': the name is used by two stations"),
    "point count": (lambda d: d["stations"][4]["points"].pop(), "station 'r4', field 'points'"),
    "missing point": (lambda d: d["stations"][4]["points"].__setitem__(1, None), "station 'r4', field 'points': point 1"),
    "missing reference point": (lambda d: d["stations"][0]["points"].__setitem__(0, None), "station 'ref', field 'points': point 0"),
    "two translations": (lambda d: d["stations"].pop(3), "2 pure translation"),
    "coplanar translations": (lambda d: [d["stations"][i]["flange_pose"].__setitem__(2, 800.0) for i in (1, 2, 3)], "coplanar"),
    "one rotation": (lambda d: d["stations"].pop(5), "1 rotating motion"),
    "parallel rotation axes": (lambda d: d["stations"][5].update(flange_pose=_same_axis(d)), "parallel axes"),
}


def _same_axis(d):
    from scipy.spatial.transform import Rotation
    ref = Rotation.from_quat(d["stations"][0]["flange_pose"][3:], scalar_first=True)
    r4 = Rotation.from_quat(d["stations"][4]["flange_pose"][3:], scalar_first=True)
    doubled = ref * (ref.inv() * r4) ** 2
    return [*d["stations"][0]["flange_pose"][:3], *doubled.as_quat(scalar_first=True).tolist()]


@pytest.mark.parametrize("label", BAD_EDITS)
def test_bad_session_gives_one_line_and_exit_2(tmp_path, label):
    data = good_dict(tmp_path)
    change, message = BAD_EDITS[label]
    change(data)
    path = write(tmp_path, "bad.yaml", yaml.safe_dump(data, sort_keys=False))
    code, out, err = run("solve", path, "--method", "sun2017")
    assert code == 2
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"selfcal: error: {path}")
    assert re.search(message, lines[0]), lines[0]


@pytest.mark.parametrize("text, message", [
    ("stations: [unclosed", "not valid YAML"),
    ("just a string", "mapping"),
])
def test_malformed_file_through_the_real_entry_point(tmp_path, text, message):
    path = write(tmp_path, "broken.yaml", text)
    code, out, err = run_process("solve", path)
    assert code == 2
    assert "Traceback" not in err
    assert len(err.strip().splitlines()) == 1 and message in err


def test_missing_file_and_bad_option(tmp_path):
    code, _, err = run_process("solve", tmp_path / "absent.yaml")
    assert code == 2 and "cannot read" in err and "Traceback" not in err
    code, _, err = run_process("simulate", "--out", tmp_path / "x.yaml", "--pose-convention", "euler")
    assert code == 2 and "unknown pose convention" in err and "Traceback" not in err


def test_one_bad_file_among_several(tmp_path, paper_session):
    bad = write(tmp_path, "bad.json", "{}")
    code, out, err = run("solve", paper_session, bad, "--json", "--method", "sun2017")
    assert code == 2
    assert len(out.strip().splitlines()) == 1 and json.loads(out)["method"] == "sun2017"
    assert str(bad) in err and len(err.strip().splitlines()) == 1


def test_refined_is_the_default_and_reports_uncertainty(tmp_path):
    path = tmp_path / "rich.json"
    assert run("simulate", "--scene", "rich", "--image-noise", 0.3, "--seed", 4, "--out", path)[0] == 0
    code, out, err = run("solve", path, "--json", "--pixel-noise", 0.3)
    assert code == 0, err
    result = json.loads(out)
    truth = load_truth(path.with_suffix(".truth.json"))
    assert result["method"] == "refined"
    assert result["verdict"] == "good" and result["verdict_reasons"] == []
    std = result["std_errors"]
    assert set(std) == {"fu", "fv", "u0", "v0", "rotation_x_deg", "rotation_y_deg", "rotation_z_deg",
                        "translation_x", "translation_y", "translation_z"}
    assert abs(result["intrinsics"]["fu"] - truth["intrinsics"]["fu"]) < 4 * std["fu"]
    cov = result["covariance"]
    assert cov["parameters"] == list(std) and np.allclose(np.sqrt(np.diag(cov["matrix"])), list(std.values()))
    assert set(result["residuals"]["per_station"]) == {"ref", "t1", "t2", "t3", "t4", "t5", "t6", "g1", "g2",
                                                       "g3", "g4"}
    assert len(result["points_base"]) == 8
    assert result["distortion"] == {"model": "none", "k1": 0.0, "k2": 0.0, "p1": 0.0, "p2": 0.0,
                                    "opencv": [0.0, 0.0, 0.0, 0.0, 0.0]}
    assert result["image_size"] == [1000, 1000] and result["session"] == str(path)
    code, out, _ = run("solve", path, "--pixel-noise", 0.3)
    assert code == 0 and "+- " in out and "verdict  good" in out


def test_failed_verdict_exits_1(tmp_path):
    path = tmp_path / "rich.yaml"
    run("simulate", "--scene", "rich", "--out", path)
    data = yaml.safe_load(path.read_text())
    for station in data["stations"]:
        if station["name"].startswith("g"):
            station["points"] = station["points"][::-1]
    path.write_text(yaml.safe_dump(data))
    code, out, err = run("solve", path, "--json")
    assert code == 1
    assert json.loads(out)["verdict"] == "failed"


def test_prior_start_on_the_command_line(tmp_path):
    path = tmp_path / "rich.yaml"
    run("simulate", "--scene", "rich", "--out", path)
    data = yaml.safe_load(path.read_text())
    data["stations"] = [s for s in data["stations"] if s["name"] == "ref" or s["name"].startswith("g")]
    path.write_text(yaml.safe_dump(data))
    truth = load_truth(path.with_suffix(".truth.json"))
    # No pure translations and no prior: the global search starts it.
    code, out, err = run("solve", path, "--json", "--skew", "free")
    assert code == 0, err
    assert json.loads(out)["fit"]["start"]["kind"] == "global"
    assert np.allclose(json.loads(out)["K"], truth["K"], atol=1e-6)
    from scipy.spatial.transform import Rotation
    T = truth["T_flange_camera"]
    rotvec = Rotation.from_matrix(T[:3, :3]).as_rotvec(degrees=True) + [1.0, -2.0, 1.0]
    mount = "xyz_rotvec:" + ",".join(f"{v:.3f}" for v in [*(T[:3, 3] + [5, -3, 4]), *rotvec])
    code, out, err = run("solve", path, "--json", "--skew", "free", "--prior-intrinsics", "780,610,390,290",
                         "--prior-mount", mount)
    assert code == 0, err
    result = json.loads(out)
    assert np.allclose(result["K"], truth["K"], atol=1e-6)
    assert np.allclose(result["T_flange_camera"], truth["T_flange_camera"], atol=1e-6)
    # A previous result file serves as the mount prior too.
    previous = tmp_path / "previous.json"
    previous.write_text(out)
    code, out, _ = run("solve", path, "--json", "--skew", "free", "--prior-intrinsics", "780,610,390,290",
                       "--prior-mount", previous)
    assert code == 0 and np.allclose(json.loads(out)["T_flange_camera"], truth["T_flange_camera"], atol=1e-6)


@pytest.mark.parametrize("args, message", [
    (["--prior-intrinsics", "800,600,400"], "both --prior-intrinsics and --prior-mount"),
    (["--prior-intrinsics", "800,600,400", "--prior-mount", "xyz_rotvec:1,2,3,0,0,0"], "expected 4 numbers"),
    (["--prior-intrinsics", "a,b,c,d", "--prior-mount", "xyz_rotvec:1,2,3,0,0,0"], "not a comma-separated"),
    (["--prior-intrinsics", "800,600,400,280", "--prior-mount", "quat:1,2,3"], "unknown pose convention"),
    (["--prior-intrinsics", "800,600,400,280", "--prior-mount", "1,2,3"], "neither a result file"),
    (["--robot-noise", "0.1"], "MM,DEG"),
    (["--distortion", "k3"], "k3"),
])
def test_bad_refinement_options(paper_session, args, message):
    code, out, err = run("solve", paper_session, *args)
    assert code == 2
    assert message in err and "Traceback" not in err


def test_robust_loss_and_distortion_options(tmp_path):
    path = tmp_path / "rich.yaml"
    run("simulate", "--scene", "rich", "--image-noise", 0.2, "--out", path)
    data = yaml.safe_load(path.read_text())
    data["stations"][5]["points"][2][0] += 30.0
    path.write_text(yaml.safe_dump(data))
    code, out, err = run("solve", path, "--json", "--loss", "cauchy", "--loss-scale", 1.0, "--pixel-noise", 0.2,
                         "--distortion", "k1")
    assert code in (0, 1), err
    result = json.loads(out)
    assert result["downweighted"][0]["station"] == data["stations"][5]["name"]
    assert result["distortion"]["model"] == "k1" and "k1" in result["std_errors"]


def test_no_help_text_is_split_inside_a_word():
    """click wraps an option's help at spaces, and breaks a word only when it is longer than the column (a
    detector spec split as 'cha' / 'ruco:...'): every word of every option's help is printed whole."""
    from selfcal.cli import cli

    for name, command in cli.commands.items():
        code, out, _ = run(name, "--help")
        assert code == 0, name
        printed = set(out.split())
        for option in command.params:
            for word in (getattr(option, "help", None) or "").replace("%%", "%").split():
                assert word in printed, (name, option.name, word)
