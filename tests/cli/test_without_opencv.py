"""The core and ``selfcal solve`` need neither OpenCV nor matplotlib nor tqdm: only the commands that read
or draw images (extract, simulate --render, demo) and the lab import them, when they run."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from selfcal.cli.experiment import EXPERIMENT_NAMES

BLOCKED = ("cv2", "matplotlib", "tqdm")
EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
#: Run a command with the optional libraries made unimportable (``import cv2`` raises ImportError).
PRELUDE = "import sys\nfor name in {blocked!r}: sys.modules[name] = None\n"


def run_blocked(code: str):
    done = subprocess.run([sys.executable, "-c", PRELUDE.format(blocked=BLOCKED) + code], capture_output=True,
                          text=True, timeout=120)
    return done.returncode, done.stdout, done.stderr


def test_simulate_and_solve_run_without_opencv(tmp_path):
    path = tmp_path / "paper.yaml"
    code, out, err = run_blocked(
        "from selfcal.cli import main\n"
        f"sys.argv = ['selfcal', 'simulate', '--scene', 'rich', '--image-noise', '0.3', '--out', {str(path)!r}]\n"
        "try:\n    main()\nexcept SystemExit as e:\n    assert not e.code, e.code\n"
        f"sys.argv = ['selfcal', 'solve', {str(path)!r}, '--json', '--distortion', 'k1k2', '--pixel-noise', '0.3']\n"
        "main()\n")
    assert code == 0, err
    result = json.loads(out.splitlines()[-1])
    assert result["verdict"] == "good" and abs(result["intrinsics"]["fu"] - 800) < 5


def test_the_core_loads_none_of_the_optional_libraries():
    code, out, err = run_blocked(
        "import selfcal, selfcal.cli, selfcal.solvers, selfcal.io.session_file, selfcal.sim.truth_file\n"
        "print(sorted(n for n in sys.modules if n.split('.')[0] in ('cv2', 'matplotlib', 'tqdm')"
        " and sys.modules[n] is not None))\n")
    assert code == 0, err
    assert out.strip() == "[]"


def test_an_image_command_without_opencv_fails_in_one_line(tmp_path):
    code, out, err = run_blocked(
        "from selfcal.cli import main\n"
        f"sys.argv = ['selfcal', 'extract', '--images', {str(tmp_path / '*.png')!r}, '--poses', 'p.csv', "
        "'--pose-format', 'csv:xyz_quat_wxyz', '--detector', 'circles', '--out', 'x.yaml']\n"
        "main()\n")
    assert code == 2 and "Traceback" not in err
    assert err.strip().splitlines() == ["selfcal: error: 'selfcal extract' needs OpenCV, which is not installed; "
                                        "pip install 'selfcal[vision]' brings it (or any OpenCV wheel >= 4.10)"]


def test_the_experiment_names_of_the_command_line_are_the_labs():
    import pytest

    series = pytest.importorskip("selfcal.lab.series", reason="the lab needs OpenCV")
    assert set(EXPERIMENT_NAMES) == set(series.EXPERIMENTS)


def test_the_demo_without_opencv_runs_its_first_part_and_says_how_to_get_the_second():
    code, out, err = run_blocked("from selfcal.cli import main\nsys.argv = ['selfcal', 'demo']\nmain()\n")
    assert code == 0, err
    assert "part 1" in out and "verdict good" in out
    assert "part 2 (rendered images -> extract -> solve) needs OpenCV" in out and "selfcal[vision]" in out


def test_solve_and_export_run_without_opencv(tmp_path):
    session, result = tmp_path / "rich.yaml", tmp_path / "rich.result.json"
    code, out, err = run_blocked(
        "from selfcal.cli import main\n"
        f"sys.argv = ['selfcal', 'simulate', '--scene', 'rich', '--out', {str(session)!r}]\n"
        "try:\n    main()\nexcept SystemExit as e:\n    assert not e.code, e.code\n"
        "import selfcal\n"
        f"selfcal.save_result(selfcal.calibrate(selfcal.load_session({str(session)!r})), {str(result)!r})\n"
        f"sys.argv = ['selfcal', 'export', {str(result)!r}, '--to', 'urdf']\n"
        "main()\n")
    assert code == 0, err
    assert '<joint name="tool0_to_camera_optical_frame" type="fixed">' in out


def test_the_report_without_matplotlib_names_its_extra(tmp_path):
    code, out, err = run_blocked(
        "from selfcal.cli import main\n"
        f"sys.argv = ['selfcal', 'report', {str(EXAMPLES / 'cell.yaml')!r}, '--out', {str(tmp_path / 'page')!r}]\n"
        "main()\n")
    assert code == 2 and "Traceback" not in err
    assert err.strip().splitlines() == ["selfcal: error: 'selfcal report' needs matplotlib, which is not installed; "
                                        "pip install 'selfcal[report]' brings it"]


def test_the_experiment_without_its_libraries_names_the_lab(tmp_path):
    """The lab needs OpenCV, matplotlib and tqdm: whichever is missing first, the hint is the extra with all three."""
    code, out, err = run_blocked(
        "from selfcal.cli import main\n"
        f"sys.argv = ['selfcal', 'experiment', 'image-noise', '--trials', '2', '--out', {str(tmp_path / 'x')!r}]\n"
        "main()\n")
    assert code == 2 and "Traceback" not in err
    [line] = err.strip().splitlines()
    assert line.startswith("selfcal: error: 'selfcal experiment' needs ") and "pip install 'selfcal[lab]'" in line
