"""docs/tutorial.md runs as written on the shared kuka3 data: every command succeeds and prints (or writes)
what the page shows, numbers to 1e-6 relative; its pictures exist."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest

from helpers import DATA_DIR, documented_commands, run_documented, same_up_to_rounding

pytest.importorskip("cv2", reason="the tutorial reads images (OpenCV)")
pytest.importorskip("matplotlib", reason="the tutorial writes a report (matplotlib)")

DOCS = Path(__file__).resolve().parents[2] / "docs"
PAGE = DOCS / "tutorial.md"


def test_the_tutorial_pictures_exist():
    pictures = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", PAGE.read_text())
    assert len(pictures) == 3 and all((DOCS / p).is_file() for p in pictures)


def test_the_tutorial_runs_as_written(tmp_path, monkeypatch):
    if not (DATA_DIR / "rwhe-kuka3").is_dir():
        pytest.skip(f"{DATA_DIR / 'rwhe-kuka3'} is absent (the shared real data sets)")
    monkeypatch.chdir(tmp_path)
    pairs = documented_commands(PAGE.read_text())
    assert len(pairs) == 5
    for command, shown in pairs:
        code, out, err = run_documented(command, {"$DATA": str(DATA_DIR)})
        assert code == 0, (command, err)
        words = shlex.split(command)
        if shown is not None and "--out" in words and words[1] == "export":
            out = Path(words[words.index("--out") + 1]).read_text()
        if shown is not None:
            assert same_up_to_rounding(shown, out), (command, out)
    assert Path("kuka3-report/index.html").is_file()
