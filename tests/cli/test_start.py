"""The command line imports what a command needs and no more: ``selfcal --help`` and ``selfcal export`` start
without scipy and YAML (docs/benchmarks.md times them against ``import numpy``)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from selfcal.cli.app import COMMANDS, cli
from selfcal.io.result_file import save_result
from selfcal.sim.paper import paper_world
from selfcal.solvers import calibrate

#: Print which of the heavy libraries a command imported.
PROBE = ("import sys\nfrom selfcal.cli import main\nsys.argv = ['selfcal', *sys.argv[1:]]\n"
         "try:\n    main()\nexcept SystemExit as e:\n    assert not e.code, e.code\n"
         "print(sorted({m.split('.')[0] for m in sys.modules} & {'scipy', 'yaml', 'cv2', 'matplotlib'}))\n")


def imported(*args: str) -> str:
    done = subprocess.run([sys.executable, "-c", PROBE, *args], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    return done.stdout.splitlines()[-1]


def test_the_command_list_needs_no_command_imported():
    assert imported("--help") == "[]"


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    path = tmp_path_factory.mktemp("start") / "paper.result.json"
    save_result(calibrate(paper_world().to_session(), "linear"), path)
    return path


@pytest.mark.parametrize("format_name", ["opencv-yaml", "ros-tf", "urdf", "easy-handeye", "ros-camera-info",
                                         "moveit"])
def test_export_starts_without_scipy(result, format_name):
    assert imported("export", str(result), "--to", format_name) == "[]"


@pytest.mark.parametrize("options", [["--method", "linear"], ["--no-validate"], []])
def test_solve_of_a_small_session_imports_no_scipy(tmp_path, options):
    """scipy.spatial (0.45 s to import, with its kd-trees and sparse matrices) and scipy.linalg (0.17 s) are what
    solve's start paid for most; the solvers' rotation conversions are numpy (``selfcal.geometry``) and so are
    the small systems' solves (``normal_equations.spd_solve``)."""
    session = tmp_path / "paper.json"
    from selfcal.io.session_file import write_session

    write_session(paper_world().to_session(), session)
    probe = PROBE.replace("{m.split('.')[0] for m in sys.modules} & {'scipy', 'yaml', 'cv2', 'matplotlib'}",
                          "{'.'.join(m.split('.')[:2]) for m in sys.modules if m.startswith('scipy.')}")
    done = subprocess.run([sys.executable, "-c", probe, "solve", str(session), *options], capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines()[-1] == "[]", done.stdout


def test_every_listed_command_loads_and_says_what_it_does():
    """The list that --help shows without importing names exactly the commands that exist."""
    for name, summary in COMMANDS.items():
        command = cli.get_command(None, name)
        assert command.name == name and command.short_help == summary
        assert command.help and summary.endswith(".")
    modules = {p.stem for p in Path(sys.modules["selfcal.cli.app"].__file__).parent.glob("*.py")}
    assert set(COMMANDS) == modules - {"__init__", "app", "options", "text"}
