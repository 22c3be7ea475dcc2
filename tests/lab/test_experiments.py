"""selfcal experiment: results.csv, tables, plots, the bound column, and the statistics."""

from __future__ import annotations

import csv

import numpy as np
import pytest
from click.testing import CliRunner

cv2 = pytest.importorskip("cv2", reason="OpenCV is not installed (pip install opencv-python-headless)")
pytestmark = pytest.mark.needs_cv2

from selfcal.cli import cli
from selfcal.lab.series import CSV_COLUMNS, PARAMETERS, SERIES, statistics
from selfcal.sim.paper import paper_world

from helpers import fisher_by_finite_differences


def read_rows(path):
    with path.open() as handle:
        return list(csv.DictReader(handle))


@pytest.fixture(scope="module")
def image_noise_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("image-noise")
    document = out / "doc.md"
    document.write_text("# Doc\n\n<!-- generated: start -->\nold\n<!-- generated: end -->\n\nafter\n")
    result = CliRunner().invoke(cli, ["experiment", "image-noise", "--trials", "6", "--seed", "3", "--out", str(out),
                                      "--no-progress", "--update-doc", str(document), "--jobs", "2"])
    assert result.exit_code == 0, result.output
    return out, document


def test_results_csv_has_a_row_per_level_method_and_parameter(image_noise_run):
    out, _ = image_noise_run
    rows = read_rows(out / "results.csv")
    assert tuple(rows[0].keys()) == CSV_COLUMNS
    keys = {(r["level"], r["method"], r["parameter"]) for r in rows}
    assert len(keys) == len(rows) == len(SERIES["image-noise"].levels) * 3 * len(PARAMETERS)
    assert {r["method"] for r in rows} == {"sun2017", "linear", "refined"}
    assert all(r["experiment"] == "image-noise" for r in rows)
    for r in rows:
        assert float(r["p95"]) >= float(r["median"]) >= 0 and float(r["rms"]) > 0


def test_the_numbers_do_not_depend_on_the_processes(image_noise_run, tmp_path):
    """The fixture's run calibrates its trials in a pool of the cores available; one process gives the same file."""
    out, _ = image_noise_run
    result = CliRunner().invoke(cli, ["experiment", "image-noise", "--trials", "6", "--seed", "3", "--out",
                                      str(tmp_path), "--no-progress", "--jobs", "1"])
    assert result.exit_code == 0, result.output
    assert (tmp_path / "results.csv").read_text() == (out / "results.csv").read_text()


def test_bound_column_agrees_with_an_independent_finite_difference_computation(image_noise_run):
    out, _ = image_noise_run
    rows = read_rows(out / "results.csv")
    sigma = 1.5
    covariance = fisher_by_finite_differences(paper_world(), sigma, skew=True)
    std = np.sqrt(np.diag(covariance))
    names = ["fu", "fv", "skew", "u0", "v0"]
    for i, name in enumerate(names):
        row = next(r for r in rows if float(r["level"]) == sigma and r["parameter"] == name and r["method"] == "refined")
        assert abs(float(row["crlb"]) / std[i] - 1) < 0.01
    rotation = np.degrees(np.sqrt(np.trace(covariance[5:8, 5:8])))
    row = next(r for r in rows if float(r["level"]) == sigma and r["parameter"] == "rotation_deg")
    assert abs(float(row["crlb"]) / rotation - 1) < 0.01


def test_tables_plots_and_the_document(image_noise_run):
    out, document = image_noise_run
    assert (out / "image-noise.png").stat().st_size > 10_000
    tables = (out / "tables.md").read_text()
    assert "Cramér-Rao bound" in tables and "paper / sun2017 / bound" in tables
    assert "| 0.5 | 0.0038 / " in tables  # Table III's first value beside ours
    text = document.read_text()
    assert "old" not in text and "after" in text and "### image-noise" in text


def test_statistics():
    values = np.array([-1.0, 2.0, -3.0, 4.0])
    stats = statistics(values, 2.5)
    assert stats["mean_signed"] == 0.5 and stats["mean_abs"] == 2.5
    assert np.isclose(stats["rms"], np.sqrt(7.5)) and stats["median"] == 2.5 and stats["crlb"] == 2.5
    assert np.isclose(stats["p95"], np.percentile([1, 2, 3, 4], 95))
    assert np.isnan(statistics(values, None)["crlb"])


def test_other_experiments_run(tmp_path):
    for name in ("motion-noise", "depth-offset", "vs-opencv"):
        out = tmp_path / name
        result = CliRunner().invoke(cli, ["experiment", name, "--trials", "2", "--out", str(out), "--no-progress",
                                          "--methods", "sun2017,linear,refined"])
        assert result.exit_code == 0, result.output
        rows = read_rows(out / "results.csv")
        experiments = {r["experiment"] for r in rows}
        methods = {r["method"] for r in rows}
        if name == "motion-noise":
            assert experiments == {"motion-noise", "motion-noise-rotation"}
        if name == "vs-opencv":
            assert {"opencv-tsai", "opencv-park", "opencv-horaud", "opencv-andreff", "opencv-daniilidis"} <= methods
        if name == "depth-offset":
            # Without noise, only the paper's equal-depth assumption errs; the bound does not apply.
            assert all(r["crlb"] == "" for r in rows)
            linear = [float(r["rms"]) for r in rows if r["method"] == "linear" and r["parameter"] == "fu"]
            paper = [float(r["rms"]) for r in rows if r["method"] == "sun2017" and r["parameter"] == "fu"]
            assert max(linear) < 1e-6 < max(paper)
        for experiment in experiments:
            assert (out / f"{experiment}.png").exists()


def test_bad_methods_option(tmp_path):
    result = CliRunner().invoke(cli, ["experiment", "image-noise", "--methods", "sun2017,magic", "--out",
                                      str(tmp_path)])
    assert result.exit_code == 2 and "magic" in result.stderr
