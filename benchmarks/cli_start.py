"""How long a command takes to start: ``selfcal --help``, ``export`` and ``solve`` against ``import numpy``.

    python benchmarks/cli_start.py --repeat 15

Each command runs as a whole process (``python -X importtime`` says where a start goes); the commands take turns,
run by run, and each one's median wall time is compared with the median of ``python -c "import numpy"`` in the
same run, so a busy host slows both; the Python bytecode is written and used, as in an installed package. ``solve --method linear`` of the paper's session and ``python -c "import
selfcal.cli.solve"`` (what solve imports before it reads the session) separate solve's start from its work.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from selfcal.io.result_file import save_result
from selfcal.io.session_file import write_session
from selfcal.sim.paper import paper_world
from selfcal.solvers import calibrate


def commands(folder: Path) -> dict[str, list[str]]:
    session, result = folder / "paper.json", folder / "paper.result.json"
    write_session(paper_world().to_session(), session)
    save_result(calibrate(paper_world().to_session(), "linear"), result)
    selfcal = shutil.which("selfcal") or sys.exit("selfcal is not on PATH: pip install -e . in this environment")
    return {
        'python -c "import numpy"': [sys.executable, "-c", "import numpy"],
        "selfcal --help": [selfcal, "--help"],
        "selfcal export --to opencv-yaml": [selfcal, "export", str(result), "--to", "opencv-yaml"],
        "selfcal export --to ros-tf": [selfcal, "export", str(result), "--to", "ros-tf"],
        'python -c "import selfcal.cli.solve"': [sys.executable, "-c", "import selfcal.cli.solve"],
        "selfcal solve --method linear (paper)": [selfcal, "solve", str(session), "--method", "linear"],
        "selfcal solve (paper, defaults)": [selfcal, "solve", str(session)],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=15)
    repeat = parser.parse_args().repeat
    with tempfile.TemporaryDirectory() as folder:
        runs = commands(Path(folder))
        times: dict[str, list[float]] = {name: [] for name in runs}
        env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}  # start as users do
        for trial in range(repeat + 1):  # the first round warms the caches and writes the bytecode
            for name, argv in runs.items():
                start = time.perf_counter()
                subprocess.run(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=False, env=env)
                if trial:
                    times[name].append(time.perf_counter() - start)
    baseline = statistics.median(times['python -c "import numpy"'])
    print("| command | median wall (s) | x import numpy |\n|---|---|---|")
    for name, wall in times.items():
        print(f"| `{name}` | {statistics.median(wall):.3f} | {statistics.median(wall) / baseline:.2f} |")


if __name__ == "__main__":
    main()
