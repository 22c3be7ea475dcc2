"""The cases pinned by ``test_regression.py``: solve, extract and experiment, driven through the command line.

Each case writes its inputs with ``selfcal simulate`` (or reads ``../shared/data``), runs the command and
returns what it printed or wrote, as plain JSON values; :mod:`digest` reduces that to what is pinned.
``python tests/regression/cases.py`` rewrites ``golden.json`` (the digests, and the versions of the libraries
that wrote them) from the code as it stands, the cases that depend on OpenCV for the OpenCV it runs on (run it
once per OpenCV version pinned, the newest and the oldest supported): do that only when a change of results is
intended, or to pin another OpenCV version, and say so in the commit.
"""

from __future__ import annotations

import csv
import json
import platform
import sys
import tempfile
from pathlib import Path

import numpy as np
from click.testing import CliRunner

from selfcal.cli import cli

HERE = Path(__file__).resolve().parent
GOLDEN = HERE / "golden.json"
sys.path.insert(0, str(HERE.parent))  # tests/, for helpers when run as a script

from helpers import DATA_DIR  # noqa: E402

#: (case name, scene, simulate options, solve options)
SOLVE_CASES = [
    ("paper-sun2017", "paper", ["--image-noise", "0.5", "--seed", "1"], ["--method", "sun2017"]),
    ("paper-linear", "paper", ["--image-noise", "0.5", "--seed", "1"], ["--method", "linear"]),
    ("paper-refined", "paper", ["--image-noise", "0.5", "--seed", "1"], []),
    ("paper-depth-linear", "paper", ["--depth-offset", "50"], ["--method", "linear"]),
    ("rich-sun2017", "rich", ["--image-noise", "0.3", "--motion-noise", "0.1", "--seed", "2"],
     ["--method", "sun2017", "--orientation-tol-deg", "0.1"]),
    ("rich-linear", "rich", ["--image-noise", "0.3", "--motion-noise", "0.1", "--seed", "2"],
     ["--method", "linear"]),
    ("rich-refined-free", "rich", ["--image-noise", "0.3", "--motion-noise", "0.1", "--seed", "2"],
     ["--skew", "free", "--distortion", "k1k2", "--pixel-noise", "0.3"]),
    ("rich-refined-robot", "rich", ["--image-noise", "0.3", "--motion-noise", "0.1", "--seed", "2"],
     ["--distortion", "k1k2p1p2", "--robot-noise", "0.1,0.02", "--pixel-noise", "0.3"]),
    ("rich-refined-huber", "rich", ["--image-noise", "0.3", "--seed", "3"],
     ["--loss", "huber", "--loss-scale", "0.5", "--pixel-noise", "0.3"]),
    ("rich-refined-cauchy", "rich", ["--image-noise", "0.3", "--seed", "3", "--units", "m"],
     ["--loss", "cauchy", "--pixel-noise", "0.3"]),
    ("rich-refined-prior", "rich", ["--image-noise", "0.3", "--seed", "4"],
     ["--prior-intrinsics", "830,580,410,270", "--prior-mount", "xyz_rotvec:23.789,-21.098,-11.427,0.390,-82.058,3.091",
      "--pixel-noise", "0.3"]),
]


def _printed(text: str) -> list[str]:
    """What a command printed, less the line naming the file it wrote (a temporary path)."""
    return [line for line in text.strip().splitlines() if not line.startswith("wrote ")]


def _run(*args) -> tuple[int, str, str]:
    result = CliRunner().invoke(cli, [str(a) for a in args])
    return result.exit_code, result.stdout, result.stderr


def _solve_json(path: Path, options: list[str]) -> dict:
    code, out, err = _run("solve", path, "--json", *options)
    record = {"exit": code}
    if out.strip():
        result = json.loads(out)
        for key in ("session", "session_sha256", "selfcal_version"):
            result.pop(key, None)
        record["result"] = result
    record["error"] = err.strip()
    return record


def solve_cases(folder: Path) -> dict:
    out = {}
    for name, scene, simulate, options in SOLVE_CASES:
        path = folder / f"{name}.yaml"
        code, text, err = _run("simulate", "--scene", scene, *simulate, "--out", path)
        assert code == 0, text + err
        out[name] = _solve_json(path, options)
    return out


def random_world_cases(folder: Path) -> dict:
    """Random absolute-pose worlds, noisy, through the session file and every method."""
    from selfcal.io.session_file import write_session
    from selfcal.sim.world import random_world

    out = {}
    rng = np.random.default_rng(20261214)
    for index in range(4):
        world = random_world(rng, n_points=3 + index, n_translations=3 + index % 2, n_rotations=2,
                             n_general=1 + index)
        session = world.to_session(rng=rng, image_noise_px=0.2)
        path = folder / f"random-{index}.json"
        write_session(session, path)
        for method in ("sun2017", "linear", "refined"):
            out[f"random-{index}-{method}"] = _solve_json(path, ["--method", method, "--pixel-noise", "0.2"])
    return out


def extract_cases(folder: Path) -> dict:
    """Rendered images (the demo's rich scene) -> extract -> session points, then solve."""
    out = {}
    images = folder / "images"
    session_path = folder / "rendered.yaml"
    code, text, err = _run("simulate", "--scene", "rich", "--seed", "5", "--render", images, "--out", session_path)
    assert code == 0, text + err
    poses = folder / "poses.csv"
    from selfcal.io.session_file import load_session

    truth_session = load_session(session_path)
    with poses.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["image", "x", "y", "z", "qw", "qx", "qy", "qz"])
        from selfcal.geometry import transform_to_pose

        for station in truth_session.stations:
            writer.writerow([Path(station.image).name, *transform_to_pose(station.T_base_flange, "xyz_quat_wxyz",
                                                                          degrees=True)])
    for detector, points in (("circles", "auto:8"), ("template", "auto:6")):
        extracted = folder / f"extracted-{detector}.json"
        code, text, err = _run("extract", "--images", images / "*.png", "--poses", poses, "--pose-format",
                               "csv:xyz_quat_wxyz", "--units", "mm", "--detector", detector, "--points", points,
                               "--out", extracted)
        record = {"exit": code, "output": _printed(text) if code == 0 else [], "error": err.strip()}
        if code == 0:
            session = load_session(extracted)
            record["reference"] = session.reference
            record["points_px"] = np.where(np.isfinite(session.points_px), session.points_px, None).tolist()
            record["solve"] = _solve_json(extracted, ["--skew", "free", "--pixel-noise", "0.1"])
        out[f"extract-{detector}"] = record
    return out


def shared_data_cases(folder: Path) -> dict:
    """Real images of ../shared/data: a KUKA arm (charuco corners) and a Franka arm (general motions)."""
    out = {}
    kuka = DATA_DIR / "rwhe-kuka3"
    if kuka.is_dir():
        extracted = folder / "kuka3.json"
        code, text, err = _run("extract", "--images", kuka / "*.png", "--poses", kuka / "RobotPosesVec.txt",
                               "--pose-format", "rowmajor4x4", "--units", "m", "--detector",
                               "charuco:12x9:60:DICT_5X5_1000", "--points", "0,87", "--reference", "11",
                               "--out", extracted)
        assert code == 0, text + err
        out["kuka3-extract"] = _printed(text)
        for name, options in (("default", []), ("k1k2-robot", ["--distortion", "k1k2", "--robot-noise", "0.5,0.05",
                                                             "--pixel-noise", "0.2"]),
                              ("linear", ["--method", "linear"])):
            out[f"kuka3-{name}"] = _solve_json(extracted, options)
    visp = DATA_DIR / "visp-eye-in-hand"
    if visp.is_dir():
        extracted = folder / "visp.yaml"
        mount = "xyz_rotvec:0.06771,-0.04193,-0.03027,4.08793,1.34283,94.57866"
        code, text, err = _run("extract", "--images", visp / "franka_image-*.png", "--poses",
                               visp / "franka_pose_rPe_*.yaml", "--pose-format", "visp_yaml", "--detector",
                               "chessboard:9x6", "--prior-intrinsics", "638,577,334,233", "--prior-mount", mount,
                               "--out", extracted)
        assert code == 0, text + err
        out["visp-extract"] = _printed(text)
        out["visp-robot"] = _solve_json(extracted, ["--prior-intrinsics", "638,577,334,233", "--prior-mount", mount,
                                                    "--robot-noise", "0.5,0.05", "--pixel-noise", "0.2"])
    return out


def experiment_cases(folder: Path) -> dict:
    out = {}
    for name in ("image-noise", "vs-opencv"):
        target = folder / f"experiment-{name}"
        code, text, err = _run("experiment", name, "--trials", "3", "--seed", "7", "--no-progress", "--out", target)
        assert code == 0, text + err
        with (target / "results.csv").open() as handle:
            out[f"experiment-{name}"] = list(csv.DictReader(handle))
    return out


def compute(*, shared: bool = True, images: bool = True) -> dict:
    """Every case; ``images`` (extract, experiments) needs OpenCV, ``shared`` also ../shared/data."""
    with tempfile.TemporaryDirectory(prefix="selfcal-regression-") as scratch:
        folder = Path(scratch)
        results = {}
        results.update(solve_cases(folder))
        results.update(random_world_cases(folder))
        if images:
            results.update(extract_cases(folder))
            results.update(experiment_cases(folder))
        if images and shared:
            results.update(shared_data_cases(folder))
        return results


def environment() -> dict:
    """The versions of what computed the numbers."""
    import scipy

    versions = {"python": platform.python_version(), "numpy": np.__version__, "scipy": scipy.__version__,
                "machine": platform.machine(), "system": platform.system()}
    try:
        import cv2

        versions["opencv"] = cv2.__version__
    except ImportError:
        versions["opencv"] = None
    return versions


#: Cases whose numbers depend on OpenCV's own arithmetic (its detectors, its renderer's warps, its board
#: pipeline): pinned per OpenCV version (major.minor), the others once for every numpy, scipy and BLAS.
OPENCV_PREFIXES = ("extract-", "kuka3-", "visp-", "experiment-vs-opencv")


def opencv_version() -> str | None:
    """OpenCV's ``major.minor``, or None without OpenCV."""
    try:
        import cv2
    except ImportError:
        return None
    return ".".join(cv2.__version__.split(".")[:2])


def golden(results: dict, previous: dict | None = None) -> dict:
    """The content of ``golden.json``: the environment and the digest of every case, those that depend on
    OpenCV under this OpenCV's version (the other versions' kept from ``previous``)."""
    from digest import digest

    digests = {name: digest(name, record) for name, record in results.items()}
    by_opencv = dict((previous or {}).get("opencv", {}))
    by_opencv[opencv_version()] = {"environment": environment(),
                                   "cases": {n: d for n, d in digests.items() if n.startswith(OPENCV_PREFIXES)}}
    return {"environment": environment(), "cases": {n: d for n, d in digests.items() if not n.startswith(OPENCV_PREFIXES)},
            "opencv": by_opencv}


if __name__ == "__main__":
    if not DATA_DIR.is_dir():
        sys.exit(f"the golden file needs ../shared/data ({DATA_DIR})")
    previous = json.loads(GOLDEN.read_text()) if GOLDEN.exists() else None
    GOLDEN.write_text(json.dumps(golden(compute(), previous), indent=1, sort_keys=True) + "\n")
    print(f"wrote {GOLDEN} (OpenCV {opencv_version()})")
