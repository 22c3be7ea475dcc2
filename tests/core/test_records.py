"""The fit report as typed records: its JSON generated from the fields, read back checked, old files read."""

from __future__ import annotations

import json
import math

import pytest

from helpers import run_cli
from selfcal.camera import DistortionModel
from selfcal.fit_report import FitReport, LensChoice, NoiseEstimate, Outlier, StartKind, StartReport
from selfcal.noise import Loss, NoiseModel, RobotNoise
from selfcal.records import RecordError, from_plain, to_plain

REPORT = FitReport(converged=True, iterations=7, dof=120, noise_estimate_px=0.31, pixel_noise_px=0.3,
                   loss=Loss.LINEAR, loss_scale_px=1.0, skew=False, distortion=DistortionModel.K1,
                   robot_noise=RobotNoise(0.4, 0.03), start=StartReport(StartKind.GLOBAL, 96, 6, 5, None, False),
                   lens=LensChoice(DistortionModel.K1, {"none": 130.0, "k1": 101.5}, (DistortionModel.K1K2,)),
                   noise=NoiseEstimate(0.31, 0.4, 0.03, 0.02, None, 0.004, ("position",)),
                   robust_noise_px=float("nan"), outliers=(Outlier("s3", "2", 48.0, 310.0, 21.2),))


def test_a_report_round_trips_through_json_with_its_types():
    data = json.loads(json.dumps(REPORT.as_dict()))
    assert data["robust_noise_px"] is None and data["skew"] is False and data["lens"]["undetermined"] == ["k1k2"]
    back = FitReport.from_dict(data)
    assert back.loss is Loss.LINEAR and back.distortion is DistortionModel.K1 and back.start.kind is StartKind.GLOBAL
    assert back.lens == REPORT.lens and back.noise == REPORT.noise and back.outliers == REPORT.outliers
    assert back.robot_noise == RobotNoise(0.4, 0.03) and math.isnan(back.robust_noise_px)
    assert back.automatic_settings() == REPORT.automatic_settings()


@pytest.mark.parametrize("field, value, message", [
    ("dof", "120", "'fit.dof' must be a whole number, got '120'"),
    ("loss", "quadratic", "'fit.loss' must be one of linear, huber, soft_l1, cauchy, got 'quadratic'"),
    ("noise_estimate_px", [0.3], "'fit.noise_estimate_px' must be a number, got [0.3]"),
    ("lens", {"chosen": "k1", "scores": [1, 2]}, "'fit.lens.scores' must be a mapping, got list"),
    ("start", None, "'fit.start' must be a mapping, got NoneType"),
])
def test_a_value_that_does_not_fit_its_field_is_named(field, value, message):
    data = {**REPORT.as_dict(), field: value}
    with pytest.raises(RecordError) as raised:
        FitReport.from_dict(data)
    assert f"'{raised.value.args[0]}' must be {raised.value.args[1]}" == message


def test_a_missing_field_is_named():
    data = REPORT.as_dict()
    del data["converged"]
    with pytest.raises(RecordError, match="fit.converged"):
        FitReport.from_dict(data)


def test_the_flat_fit_block_of_selfcal_0_2_still_reads():
    old = {"converged": True, "iterations": 9, "dof": 139, "noise_estimate_px": 0.275, "pixel_noise_px": 0.275,
           "loss": "linear", "loss_scale_px": 1.0, "skew": "free", "distortion": "k1k2",
           "robot_noise": [0.121, 0.0005], "distortion_choice": "auto", "distortion_scores": {"none": 9.0, "k1k2": 3.0},
           "distortion_undetermined": ["k1k2p1p2"], "variance_components": None,
           "noise_estimates": {"not_separable": [], "pixel_px": 0.275, "pixel_px_std": 0.017, "position_mm": 0.12,
                               "position_mm_std": 0.02, "rotation_deg": 0.0005, "rotation_deg_std": None},
           "structure": None, "start": {"kind": "linear"}, "automatic_settings": ["..."], "robust_noise_px": 0.24,
           "outliers": [], "suspects": []}
    report = FitReport.from_dict(old)
    assert report.skew is True and report.robot_noise == RobotNoise(0.121, 0.0005)
    assert report.lens.chosen == "k1k2" and report.lens.undetermined == ("k1k2p1p2",)
    assert report.noise.position_mm == 0.12 and report.start.kind == "linear"


def test_a_malformed_fit_block_in_a_result_file_is_one_line_and_exit_2(tmp_path):
    session, result = tmp_path / "rich.yaml", tmp_path / "rich.json"
    assert run_cli("simulate", "--scene", "rich", "--out", session)[0] == 0
    code, out, _ = run_cli("solve", session, "--json")
    data = json.loads(out)
    data["fit"]["lens"] = {"chosen": "fisheye", "scores": {}}
    result.write_text(json.dumps(data))
    code, _, err = run_cli("export", result, "--to", "ros-tf")
    assert code == 2 and "'fit.lens.chosen' must be one of none, k1, k1k2, k1k2p1p2, got 'fisheye'" in err
    assert len(err.strip().splitlines()) == 1


def test_the_noise_model_checks_its_parts_once():
    assert NoiseModel(0.2, "0.5,0.05").robot == RobotNoise(0.5, 0.05)
    assert NoiseModel(0.2, "auto").estimated and NoiseModel(0.2, "none").robot is None
    for bad in ("0.5", "-1,0.1", "x,y", (0.5, float("inf"))):
        with pytest.raises(ValueError, match="robot noise"):
            NoiseModel(0.2, bad)
    assert to_plain(RobotNoise(0.5, 0.05)) == {"position_mm": 0.5, "rotation_deg": 0.05}
    assert from_plain(RobotNoise, {"position_mm": 1, "rotation_deg": 0.1}) == RobotNoise(1.0, 0.1)
