"""``selfcal report`` and ``solve --report``: a page that parses, whose every picture exists and loads in a real
browser (Debian's Chromium, headless, where installed), showing the verdict, every station's residuals and
overlays, and the plan's prediction beside the result."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from dataclasses import replace
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest
import yaml

from helpers import DATA_DIR, run_cli

pytest.importorskip("matplotlib", reason="the report needs matplotlib (pip install 'selfcal[lab]')")

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
VOID = {"area", "base", "br", "col", "embed", "hr", "img", "input", "link", "meta", "source", "track", "wbr"}
CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync"]


class PageChecker(HTMLParser):
    """Nesting of every element, the pictures' sources, the text of elements by id."""

    def __init__(self):
        super().__init__()
        self.stack, self.errors, self.images, self.links, self.text, self._id = [], [], [], [], {}, None

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if tag == "a":
            self.links.append(attrs.get("href"))
        if tag == "img":
            self.images.append(attrs.get("src"))
            if not attrs.get("alt"):
                self.errors.append(f"an image without alt text: {attrs.get('src')}")
        if tag not in VOID:
            self.stack.append(tag)
        self._id = attrs.get("id", self._id if tag not in VOID else self._id)

    def handle_endtag(self, tag):
        if tag in VOID:
            return
        if not self.stack or self.stack[-1] != tag:
            self.errors.append(f"</{tag}> closes {self.stack[-1] if self.stack else 'nothing'}")
        else:
            self.stack.pop()
        self._id = None

    def handle_data(self, data):
        if self._id:
            self.text[self._id] = self.text.get(self._id, "") + data


def checked_page(path: Path) -> PageChecker:
    checker = PageChecker()
    checker.feed(path.read_text(encoding="utf-8"))
    checker.close()
    assert checker.errors == [] and checker.stack == [], (checker.errors, checker.stack)
    for source in checker.images:
        assert not source.startswith(("http:", "https:", "/")), source  # nothing from the network or elsewhere
        assert (path.parent / source).is_file(), source
    return checker


@pytest.fixture(scope="module")
def rendered_report(tmp_path_factory):
    """The shipped example images extracted, solved, and reported in the same run."""
    pytest.importorskip("cv2", reason="extracting the example images needs OpenCV")
    folder = tmp_path_factory.mktemp("report")
    session = folder / "extracted.yaml"
    code, _, err = run_cli("extract", "--images", EXAMPLES / "images" / "*.jpg", "--poses",
                           EXAMPLES / "images" / "poses.csv", "--pose-format", "csv:xyz_quat_wxyz", "--units", "mm",
                           "--angle-unit", "deg", "--detector", "circles", "--out", session)
    assert code == 0, err
    code, _, err = run_cli("solve", session, "--pixel-noise", "0.1", "--report", folder / "page")
    assert code == 0, err
    return session, folder / "page" / "index.html"


def test_the_page_parses_and_shows_every_station(rendered_report):
    session, page = rendered_report
    checker = checked_page(page)
    assert checker.text["verdict"] == "good"
    from selfcal.io.session_file import load_session

    names = load_session(session).names
    overlays = [src for src in checker.images if src.startswith("overlays/")]
    assert len(overlays) == len(names) == 11
    text = page.read_text()
    for name in names:
        assert f"station {name}, RMS" in text
    assert "Largest residuals through the recorded poses" in text and "Chosen automatically" in text
    assert set(overlays) <= set(checker.links)  # each overlay opens at full size
    assert "hand-eye rotation about the camera&#x27;s z axis" in text  # its standard error on a row of its own


def test_two_sessions_with_one_file_stem_get_a_report_each(tmp_path):
    for folder in ("a", "b"):
        (tmp_path / folder).mkdir()
        shutil.copy(EXAMPLES / "cell.yaml", tmp_path / folder / "cell.yaml")
    code, _, err = run_cli("solve", tmp_path / "a" / "cell.yaml", tmp_path / "b" / "cell.yaml", "--no-validate",
                           "--report", tmp_path / "reports")
    assert code == 0, err
    assert sorted(p.name for p in (tmp_path / "reports").iterdir()) == ["cell-1", "cell-2"]
    assert all((tmp_path / "reports" / name / "index.html").is_file() for name in ("cell-1", "cell-2"))


def test_a_session_without_images_gets_plots_and_says_it_has_no_overlays(tmp_path):
    code, out, err = run_cli("report", EXAMPLES / "cell.yaml", "--out", tmp_path / "cell", "--pixel-noise", "0.3")
    assert code == 0, err
    assert "(verdict good)" in out
    checker = checked_page(tmp_path / "cell" / "index.html")
    assert not any(src.startswith("overlays/") for src in checker.images)
    assert len(checker.images) == 4 and "The session names no images." in (tmp_path / "cell" / "index.html").read_text()


def test_a_given_result_is_reported_and_a_result_of_another_session_refused(tmp_path):
    cell = tmp_path / "cell.yaml"
    shutil.copy(EXAMPLES / "cell.yaml", cell)
    code, out, _ = run_cli("solve", cell, "--json", "--pixel-noise", "0.3")
    result = tmp_path / "cell.result.json"
    result.write_text(out)
    code, _, err = run_cli("report", cell, result, "--out", tmp_path / "page")
    assert code == 0 and err == "", err
    with cell.open("a") as handle:
        handle.write("# edited after solving\n")
    code, _, err = run_cli("report", cell, result, "--out", tmp_path / "page")
    assert code == 0 and "was computed from another version of" in err
    other = tmp_path / "paper.yaml"
    run_cli("simulate", "--scene", "paper", "--out", other)
    code, _, err = run_cli("report", other, result, "--out", tmp_path / "other")
    assert code == 2 and "this result is not of" in err


def test_a_planned_session_shows_the_prediction_beside_the_result(tmp_path):
    plan, session = tmp_path / "plan.yaml", tmp_path / "planned.yaml"
    code, _, err = run_cli("plan", "--intrinsics-guess", "800,600,400,280", "--image-size", "1000,1000",
                           "--mount-guess", "xyz_rotvec:13.79,-13.10,-23.43,0.728,-80.04,-2.332", "--points-camera",
                           "200,200,500;-200,-200,500;150,-100,450;-120,160,520", "--reference-pose",
                           "xyz_euler_xyz:600,0,800,180,0,90", "--stations", "8", "--out", plan)
    assert code == 0, err
    assert run_cli("simulate", "--plan", plan, "--image-noise", "0.5", "--out", session)[0] == 0
    code, _, err = run_cli("report", session, "--out", tmp_path / "page", "--pixel-noise", "0.5")
    assert code == 0, err
    text = (tmp_path / "page" / "index.html").read_text()
    assert "Planned against achieved" in text and "<td>fu</td>" in text
    # a plan block's text is text on the page, never markup
    data = yaml.safe_load(session.read_text())
    data["plan"]["pixel_noise_px"] = "<script>alert(1)</script>"
    data["plan"]["predicted_std"]["fu"] = "<b>x</b>"
    session.write_text(yaml.safe_dump(data))
    code, _, err = run_cli("report", session, "--out", tmp_path / "page", "--pixel-noise", "0.5")
    assert code == 0, err
    text = (tmp_path / "page" / "index.html").read_text()
    assert "<script>alert" not in text and "&lt;script&gt;alert(1)&lt;/script&gt;" in text and "<b>x</b>" not in text


def chromium() -> str:
    found = shutil.which("chromium") or shutil.which("chromium-browser")
    if found is None:
        pytest.skip("no Chromium (apt-get install chromium): the page is checked by the HTML parser only")
    return found


def test_the_page_loads_every_picture_in_a_real_browser(rendered_report, tmp_path):
    _, page = rendered_report
    browser = chromium()
    dom = subprocess.run([browser, *CHROMIUM_FLAGS, f"--user-data-dir={tmp_path / 'profile'}",
                          "--virtual-time-budget=10000", "--dump-dom", page.resolve().as_uri()],
                         capture_output=True, text=True, timeout=120).stdout
    checker = PageChecker()
    checker.feed(dom)
    assert checker.text.get("image-check", "").startswith("all 15 pictures loaded"), checker.text.get("image-check")
    assert checker.text["verdict"] == "good"
    shot = tmp_path / "report.png"
    subprocess.run([browser, *CHROMIUM_FLAGS, f"--user-data-dir={tmp_path / 'profile2'}", "--window-size=1280,1800",
                    f"--screenshot={shot}", page.resolve().as_uri()], capture_output=True, timeout=120)
    import cv2

    image = cv2.imread(str(shot), cv2.IMREAD_GRAYSCALE)
    assert image is not None and image.shape == (1800, 1280)
    dark = image < 100  # text, plot lines and bars on a white page
    assert 0.01 < dark.mean() < 0.5 and np.std(image) > 30


@pytest.mark.needs_cv2
def test_the_kuka3_report_shows_every_stations_residuals_and_overlay(tmp_path):
    folder = DATA_DIR / "rwhe-kuka3"
    if not folder.is_dir():
        pytest.skip(f"{folder} is absent (the shared real data sets)")
    session = tmp_path / "kuka3.json"
    code, _, err = run_cli("extract", "--images", folder / "*.png", "--poses", folder / "RobotPosesVec.txt",
                           "--pose-format", "rowmajor4x4", "--units", "m", "--detector", "charuco:12x9:60:DICT_5X5_1000",
                           "--points", "0,87", "--reference", "11", "--out", session)
    assert code == 0, err
    code, out, err = run_cli("solve", session, "--json", "--report", tmp_path / "page")
    assert code == 0, err
    page = tmp_path / "page" / "index.html"
    checker = checked_page(page)
    assert len([s for s in checker.images if s.startswith("overlays/")]) == 29
    text = page.read_text()
    result = json.loads(out)
    for station in result["residuals"]["per_station"]:
        assert f"station {station}, RMS" in text


def test_an_eye_to_hand_report_shows_the_fixed_camera_and_reprojects_through_the_recorded_poses(tmp_path):
    session = tmp_path / "gripper.yaml"
    assert run_cli("simulate", "--setup", "eye-to-hand", "--image-noise", "0.3", "--out", session)[0] == 0
    code, out, err = run_cli("solve", session, "--json", "--pixel-noise", "0.3", "--robot-noise", "none")
    assert code == 0, err
    result = tmp_path / "gripper.result.json"
    result.write_text(out)
    code, _, err = run_cli("report", session, result, "--out", tmp_path / "page")
    assert code == 0, err
    text = (tmp_path / "page" / "index.html").read_text()
    assert "T_base_camera (p_base = T p_camera)" in text and "hand-eye translation x (base axes)" in text
    assert "Stations, points and the camera in the cell" in text
    # the report's reprojections (through the recorded poses) are the fit's: the same RMS
    from selfcal.io.result_file import load_result
    from selfcal.io.session_file import load_session
    from selfcal.report.observations import observations_of

    observations = observations_of(load_session(session), load_result(result))
    rms = np.sqrt(np.mean((observations.predicted - observations.observed) ** 2))
    assert rms == pytest.approx(json.loads(out)["residuals"]["rms_px"], rel=1e-6)
    from selfcal.io.session_file import write_session
    from selfcal.session import Setup
    from selfcal.sim.fixed_camera import gripper_world

    other = tmp_path / "eye-in-hand.yaml"  # the same stations and points, as an eye-in-hand session
    write_session(replace(gripper_world().to_session(), setup=Setup.EYE_IN_HAND), other)
    code, _, err = run_cli("report", other, result, "--out", tmp_path / "other")
    assert code == 2 and "an eye-to-hand result, but" in err and "is an eye-in-hand session" in err


def test_a_report_that_fails_midway_leaves_the_previous_one_whole(tmp_path, monkeypatch):
    session = tmp_path / "rich.yaml"
    assert run_cli("simulate", "--scene", "rich", "--image-noise", "0.3", "--out", session)[0] == 0
    folder = tmp_path / "page"
    (folder).mkdir()
    (folder / "notes.txt").write_text("mine")  # the user's own file in the folder stays
    assert run_cli("report", session, "--out", folder, "--pixel-noise", "0.3")[0] == 0
    before = {p.relative_to(folder): p.read_bytes() for p in folder.rglob("*") if p.is_file()}
    from selfcal.report import page as page_module

    def broken(*args, **kwargs):
        raise OSError(28, "No space left on device", str(folder / "index.html"))

    monkeypatch.setattr(page_module, "render_page", broken)
    code, _, err = run_cli("report", session, "--out", folder, "--pixel-noise", "0.5")
    assert code == 2 and "No space left on device" in err and len(err.strip().splitlines()) == 1, err
    after = {p.relative_to(folder): p.read_bytes() for p in folder.rglob("*") if p.is_file()}
    assert after == before and sorted(p.name for p in folder.iterdir()) == ["figures", "index.html", "notes.txt"]
    monkeypatch.undo()
    assert run_cli("report", session, "--out", folder, "--pixel-noise", "0.5")[0] == 0
    assert (folder / "notes.txt").read_text() == "mine" and len(list((folder / "figures").glob("scene.*.png"))) == 1
    assert sorted(p.name for p in folder.iterdir()) == ["figures", "index.html", "notes.txt"]


def test_a_report_killed_at_any_moment_leaves_a_page_with_pictures_of_its_own_run(tmp_path, monkeypatch):
    """The new pictures are written under new names before the new page; the old ones go after it. Stopped
    after each picture (an interrupt), the page on disk is the old one with every picture it shows, and the
    new pictures are gone; those a hard kill would leave (unreferenced) go with the next run."""
    session = tmp_path / "rich.yaml"
    assert run_cli("simulate", "--scene", "rich", "--image-noise", "0.3", "--out", session)[0] == 0
    folder = tmp_path / "page"
    assert run_cli("report", session, "--out", folder, "--pixel-noise", "0.3")[0] == 0
    before = {p.relative_to(folder): p.read_bytes() for p in folder.rglob("*") if p.is_file()}
    from selfcal import calibrate
    from selfcal.io.session_file import load_session
    from selfcal.report import figures as plots, write_report

    loaded = load_session(session)
    calibration = calibrate(loaded, pixel_noise_px=0.5)

    def run_report():
        write_report(loaded, calibration, folder)

    class Killed(BaseException):  # as a kill: no handler of the program's runs, only the cleanup of its own files
        pass

    for after_pictures in range(1, 5):
        drawn = []

        def save_then_die(figure, path, *, real=plots._save):
            real(figure, path)
            drawn.append(path)
            if len(drawn) == after_pictures:
                raise Killed

        monkeypatch.setattr(plots, "_save", save_then_die)
        with pytest.raises(Killed):
            run_report()
        assert all(path.exists() is False for path in drawn)  # its own files went with it
        page = (folder / "index.html").read_text()
        shown = re.findall(r'src="([^"]+)"', page)
        assert shown and all((folder / src).is_file() for src in shown)
        assert {p.relative_to(folder): p.read_bytes() for p in folder.rglob("*") if p.is_file()} == before
    monkeypatch.undo()
    import os

    def die_at_the_page(source, target, *, real=os.replace):  # the last step: the page renamed into place
        if Path(target).name == "index.html":
            raise Killed
        real(source, target)

    monkeypatch.setattr(os, "replace", die_at_the_page)
    with pytest.raises(Killed):
        run_report()
    assert {p.relative_to(folder): p.read_bytes() for p in folder.rglob("*") if p.is_file()} == before
    monkeypatch.undo()
    (folder / "figures" / "scene.0123456789.png").write_bytes(b"left by a killed run")
    assert run_cli("report", session, "--out", folder, "--pixel-noise", "0.3")[0] == 0
    assert not (folder / "figures" / "scene.0123456789.png").exists()
    assert len(list((folder / "figures").iterdir())) == len(before) - 1  # the same pictures, the page aside


def test_long_names_and_a_point_far_outside_the_image_keep_every_overlay(rendered_report, tmp_path):
    """Station names of 300 characters (file names are bounded) and a point at 1e12 px (not drawn, not a crash)."""
    session, _ = rendered_report
    data = yaml.safe_load(session.read_text())
    for k, station in enumerate(data["stations"]):
        station["name"] = f"{k}-" + "é" * 300
        station["image"] = str((session.parent / station["image"]).resolve())
    data["reference"] = data["stations"][0]["name"]
    data["stations"][3]["points"][0] = [1e12, -1e12]
    hostile = tmp_path / "long.yaml"
    hostile.write_text(yaml.safe_dump(data, allow_unicode=True), encoding="utf-8")
    code, _, err = run_cli("report", hostile, "--out", tmp_path / "page", "--pixel-noise", "0.1")
    assert code in (0, 1), err
    checker = checked_page(tmp_path / "page" / "index.html")
    overlays = [src for src in checker.images if src.startswith("overlays/")]
    assert len(overlays) == 11 and all(len(Path(src).name.encode()) < 100 for src in overlays)


def test_the_page_writes_any_number_a_file_can_hold():
    """A plan block's or result's number as YAML gives it: an integer beyond 64 bits (exit 3 before), one of
    400 digits, NaN, a boolean."""
    from selfcal.report.page import _g

    assert [_g(10 ** 20, 3), _g(10 ** 400), _g(float("nan")), _g(True), _g(1.23456)] == ["1e+20", "-", "-", "-", "1.235"]
