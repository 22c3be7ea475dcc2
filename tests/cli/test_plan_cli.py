"""``selfcal plan`` end to end: a plan file and CSV that robot programs and the other commands read, the
round trip through simulate and solve, ``--check``, and bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml

from helpers import run_cli as run
from selfcal.planning.plan_file import load_plan
from selfcal.io.pose_files import read_pose_csv
from selfcal.sim.truth_file import load_truth

PAPER = ["--intrinsics-guess", "800,600,400,280", "--image-size", "1000,1000",
         "--mount-guess", "xyz_rotvec:13.7887,-13.0975,-23.427,0.7284,-80.042,-2.3322",
         "--points-camera", "200,200,500;-200,-200,500", "--reference-pose", "xyz_euler_xyz:600,0,800,180,0,90",
         "--max-translation", "40", "--max-rotation", "30"]


def in_metres(args: list[str]) -> list[str]:
    """The paper's options with every length in metres."""
    out = list(args)
    out[out.index("--mount-guess") + 1] = "xyz_rotvec:0.0137887,-0.0130975,-0.023427,0.7284,-80.042,-2.3322"
    out[out.index("--points-camera") + 1] = "0.2,0.2,0.5;-0.2,-0.2,0.5"
    out[out.index("--reference-pose") + 1] = "xyz_euler_xyz:0.6,0,0.8,180,0,90"
    out[out.index("--max-translation") + 1] = "0.04"  # in --units, as every length
    return out + ["--units", "m"]


@pytest.fixture(scope="module")
def plan_file(tmp_path_factory):
    folder = tmp_path_factory.mktemp("plan")
    code, out, err = run("plan", *PAPER, "--stations", "10", "--pixel-noise", "0.5", "--out", folder / "plan.yaml",
                         "--csv", folder / "poses.csv", "--pose-convention", "kuka_abc")
    assert code == 0, err
    return folder / "plan.yaml", out


def test_the_plan_is_a_session_to_fill_in_with_its_prediction_and_a_csv_for_the_robot(plan_file):
    path, out = plan_file
    planned = load_plan(path)
    session, block = planned.session, planned.plan
    assert len(session.stations) == 10 and np.isnan(session.points_px).all()
    assert block["protocol"] == "free" and block["method"] == "refined" and block["pixel_noise_px"] == 0.5
    assert set(block["predicted_std"]) >= {"fu", "fv", "u0", "v0", "rotation_deg", "translation"}
    assert f"+-{block['predicted_std']['fu']:.3g} px" in out
    data = yaml.safe_load(path.read_text())
    assert data["pose_convention"] == "kuka_abc"
    poses, names = read_pose_csv(path.parent / "poses.csv", "kuka_abc", degrees=True)
    assert names == list(session.names) and np.allclose(poses, session.T_base_flange, atol=1e-6)  # the station column
    assert data["stations"][0]["flange_pose"] == [600, 0, 800, 90, 0, 180]  # not 89.99999999999999 or 4.3e-17
    assert (path.parent / "poses.csv").read_text().splitlines()[1] == "ref,600,0,800,90,0,180"
    assert "(the reference, " in out
    code, _, err = run("solve", path)
    assert code == 2 and "no station has an image point" in err and "simulate --plan" in err


def test_a_plan_round_trips_through_simulate_and_solve(plan_file, tmp_path):
    path, _ = plan_file
    simulated = tmp_path / "sim.yaml"
    code, _, err = run("simulate", "--plan", path, "--image-noise", "0.5", "--seed", "3", "--out", simulated)
    assert code == 0, err
    assert yaml.safe_load(simulated.read_text())["plan"]["protocol"] == "free"  # the plan block stays
    truth = load_truth(simulated.with_suffix(".truth.json"))
    code, out, err = run("solve", simulated, "--json", "--robot-noise", "none", "--distortion", "none",
                         "--pixel-noise", "0.5")
    assert code == 0, err
    result = json.loads(out)
    assert result["verdict"] == "good"
    predicted = load_plan(path).plan["predicted_std"]
    for name in ("fu", "fv", "u0", "v0"):
        error = result["intrinsics"][name] - truth["intrinsics"][name]
        assert abs(error) < 4 * predicted[name], name
        assert result["std_errors"][name] == pytest.approx(predicted[name], rel=0.35), name
    error = np.linalg.norm(np.array(result["T_flange_camera"])[:3, 3] - truth["T_flange_camera"][:3, 3])
    assert error < 4 * predicted["translation"]


def test_check_predicts_a_pose_list_and_names_what_would_help(plan_file, tmp_path):
    path, _ = plan_file
    code, out, err = run("plan", "--check", path, "--pixel-noise", "0.5", "--max-translation", "40",
                         "--max-rotation", "30")
    assert code == 0, err
    predicted = load_plan(path).plan["predicted_std"]
    assert f"fu             +-{predicted['fu']:.3g} px" in out  # the plan's own guesses, the same prediction
    assert "weakest directions" in out and "x its target" in out
    assert "the motion that would help most" in out and "xyz_quat_wxyz:" in out
    # a session of the paper without a plan block: the guesses as options
    paper = tmp_path / "paper.yaml"
    assert run("simulate", "--scene", "paper", "--out", paper)[0] == 0
    guesses = [a for a in PAPER[:8]]
    code, out, err = run("plan", "--check", paper, *guesses, "--pixel-noise", "1", "--skew", "free")
    assert code == 0, err
    assert "fu             +-89.9 px" in out  # Table II's bound (docs/accuracy.md)
    unobserved = yaml.safe_load(path.read_text())
    del unobserved["plan"]
    (tmp_path / "unobserved.yaml").write_text(yaml.safe_dump(unobserved))
    code, _, err = run("plan", "--check", tmp_path / "unobserved.yaml")  # no plan, no observation to calibrate
    assert code == 2 and "not a plan" in err and "--intrinsics-guess" in err
    simulated = tmp_path / "simulated.yaml"
    assert run("simulate", "--plan", path, "--image-noise", "0.5", "--seed", "3", "--out", simulated)[0] == 0
    data = yaml.safe_load(simulated.read_text())
    del data["plan"]
    (tmp_path / "observed.yaml").write_text(yaml.safe_dump(data))
    code, out, err = run("plan", "--check", tmp_path / "observed.yaml", "--pixel-noise", "0.5")  # from its calibration
    assert code == 0 and "not a plan; the guesses are the session's own calibration" in out, err
    fu = float(out.split("fu             +-")[1].split()[0])
    assert fu == pytest.approx(predicted["fu"], rel=0.3)  # near the plan's prediction from the true guesses


def test_metres_and_millimetres_plan_the_same(tmp_path):
    code, out_mm, err = run("plan", *PAPER, "--stations", "6", "--out", tmp_path / "mm.yaml")
    assert code == 0, err
    code, out_m, err = run("plan", *in_metres(PAPER), "--stations", "6", "--out", tmp_path / "m.yaml")
    assert code == 0, err
    mm, m = load_plan(tmp_path / "mm.yaml"), load_plan(tmp_path / "m.yaml")
    assert np.allclose(mm.session.T_base_flange[:, :3, 3] / 1000, m.session.T_base_flange[:, :3, 3], atol=1e-9)
    assert m.plan["predicted_std"]["translation"] == pytest.approx(mm.plan["predicted_std"]["translation"] / 1000)


def test_the_robot_noise_is_millimetres_and_degrees_whatever_the_units(tmp_path):
    """plan reads --robot-noise as solve does, MM,DEG whatever --units: it once read 0.5 as 0.5 m with --units m
    (fu +-1.88e3 px predicted instead of +-9 px)."""
    noise = ["--robot-noise", "0.5,0.05", "--stations", "6"]
    code, _, err = run("plan", *PAPER, *noise, "--out", tmp_path / "mm.yaml")
    assert code == 0, err
    code, _, err = run("plan", *in_metres(PAPER), *noise, "--out", tmp_path / "m.yaml")
    assert code == 0, err
    mm, m = load_plan(tmp_path / "mm.yaml").plan, load_plan(tmp_path / "m.yaml").plan
    assert m["predicted_std"]["fu"] == pytest.approx(mm["predicted_std"]["fu"], rel=1e-6) and mm["predicted_std"]["fu"] < 20
    assert m["robot_noise"] == {"position": pytest.approx(0.0005), "rotation_deg": 0.05}


def test_the_workspace_and_the_robot_noise_are_honoured(tmp_path):
    box = "550,650,-50,50,790,820"  # the flange may not go more than 10 mm below the reference
    code, _, err = run("plan", *PAPER, "--stations", "8", "--workspace", box, "--robot-noise", "0.5,0.05",
                       "--out", tmp_path / "p.yaml")
    assert code == 0, err
    planned = load_plan(tmp_path / "p.yaml")
    z = planned.session.T_base_flange[:, 2, 3]
    assert z.min() >= 790 - 1e-6 and z.max() <= 820 + 1e-6
    assert planned.plan["robot_noise"] == {"position": 0.5, "rotation_deg": 0.05}
    code, _, err = run("plan", *PAPER, "--stations", "8", "--workspace", box, "--out", tmp_path / "q.yaml")
    exact = load_plan(tmp_path / "q.yaml").plan["predicted_std"]
    assert planned.plan["predicted_std"]["translation"] > exact["translation"]


def test_the_sun2017_protocol_reports_the_papers_method_too(tmp_path):
    code, out, err = run("plan", *PAPER, "--protocol", "sun2017", "--pixel-noise", "1", "--out", tmp_path / "p.yaml")
    assert code == 0, err
    block = load_plan(tmp_path / "p.yaml").plan
    assert block["method"] == "sun2017" and block["model"]["skew"] is True
    assert list(block["kinds"].values()) == ["reference", "translation", "translation", "translation", "general",
                                             "general"]
    assert block["predicted_std_sun2017"]["fu"] > block["predicted_std"]["fu"]
    assert "method sun2017 (its own equations, linearised)" in out
    simulated = tmp_path / "s.yaml"
    assert run("simulate", "--plan", tmp_path / "p.yaml", "--image-noise", "1", "--out", simulated)[0] == 0
    code, out, err = run("solve", simulated, "--method", "sun2017")
    assert code in (0, 1), err and "outside the" not in out


def test_a_target_that_cannot_be_met_says_what_the_plan_reaches(tmp_path):
    code, out, err = run("plan", *PAPER, "--target-std", "t=0.01mm", "--max-stations", "7", "--out", tmp_path / "p.yaml")
    assert code == 1
    assert "no plan of up to 7 stations" in err and "t=0.01mm" in err
    assert (tmp_path / "p.yaml").exists() and "(target 0.01)" in out
    code, out, err = run("plan", *PAPER, "--pixel-noise", "0.2", "--target-std", "t=3mm,fu=2%", "--out", tmp_path / "q.yaml")
    assert code == 0, err
    assert "the fewest stations that reach --target-std t=3mm,fu=2%: 6" in out


@pytest.mark.parametrize("change, message", [
    (("--intrinsics-guess", None), "--intrinsics-guess"),
    (("--points-camera", "900,200,500;-200,-200,500"), "outside the 1000 x 1000 image"),
    (("--points-camera", "200,200,500;-200,-200"), "--points-camera"),
    (("--points-camera", "200,200,500"), "at least two points"),
    (("--mount-guess", "xyz_rotvec:1,2,3"), "--mount-guess"),
    (("--image-size", "1000.5,1000"), "--image-size"),
    (("--workspace", "0,1,0,1,0"), "--workspace"),
    (("--max-rotation", "120"), "--max-rotation"),
    (("--robot-noise", "auto"), "--robot-noise auto"),
    (("--target-std", "rot=1"), "--target-std"),
    (("--protocol", "sun2017", "--stations", "8"), "six stations"),
    (("--margin", "400"), "keep every point at least 400 px inside the image"),
    (("--max-translation", "1e308"), "--max-translation must be positive and at most 100000 m"),
    (("--robot-noise", "1e308,1e308"), "must be two positive numbers (mm, deg; at most 1e+06 mm"),
    (("--target-std", "rot=1e308deg"), "the standard error must be between"),
    (("--target-std", "rot=0.5deg,rot=0.1deg"), "rot is given twice"),
    (("--pixel-noise", "1e-320"), "must be at least 1e-06"),
])
def test_bad_input_is_one_line_and_exit_2(tmp_path, change, message):
    args = list(PAPER)
    flag, value, *more = change
    if flag in args:
        i = args.index(flag)
        args[i:i + 2] = [] if value is None else [flag, value]
    else:
        args += [flag, value, *more]
    code, out, err = run("plan", *args, "--out", tmp_path / "p.yaml")
    assert code == 2, (code, out, err)
    assert message in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err


@pytest.mark.parametrize("edit, message", [
    (lambda plan: plan["kinds"].update({next(iter(plan["kinds"])): float("-inf")}), "is not a finite number"),
    (lambda plan: plan["guesses"]["intrinsics"].update(fv=6 * 10 ** 400), "plan.guesses.intrinsics.fv is not a finite"),
    (lambda plan: plan["guesses"]["intrinsics"].update(fu=0.0), "fu, fv, u0, v0 must be pixels of a camera"),
    (lambda plan: plan["guesses"].update(distortion={"fu": 800}), "the coefficients are k1, k2, p1, p2"),
    (lambda plan: plan["guesses"]["points_camera"][0].__setitem__(2, -500.0), "in front of the camera"),
    (lambda plan: plan.update(deep=[[[[[[[[[[1]]]]]]]]]]), "nested deeper than a plan block"),
    (lambda plan: plan["guesses"]["points_camera"].pop(), "points for the session's"),
])
def test_a_damaged_plan_block_is_one_line_and_exit_2(plan_file, tmp_path, edit, message):
    """A plan file's block is checked before anything reads or copies it (simulate --plan wrote NaN and copied
    anything into its output; --check divided by a zero focal length)."""
    data = yaml.safe_load(plan_file[0].read_text())
    edit(data["plan"])
    damaged = tmp_path / "plan.yaml"
    damaged.write_text(yaml.safe_dump(data))
    for command in (["plan", "--check", damaged], ["simulate", "--plan", damaged, "--out", tmp_path / "s.yaml"]):
        code, _, err = run(*command)
        assert code == 2 and message in err and len(err.strip().splitlines()) == 1, (command, err)
