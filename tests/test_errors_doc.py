"""docs/errors.md is the catalogue of errors, warnings and verdict reasons: every test it names exists, and every
warning kind the library can give is in it."""

from __future__ import annotations

import re
from pathlib import Path

from selfcal.result import WarningKind

ROOT = Path(__file__).resolve().parents[1]
DOC = (ROOT / "docs" / "errors.md").read_text()


def test_every_test_the_catalogue_names_exists():
    references = re.findall(r"`(tests/[\w/]+\.py)::(\w+)`", DOC)
    assert len(references) >= 50
    missing = [f"{path}::{name}" for path, name in references
               if not (ROOT / path).exists() or not re.search(rf"^def {name}\(", (ROOT / path).read_text(), re.M)]
    assert missing == []


def test_every_warning_kind_is_in_the_catalogue():
    for kind in WarningKind:
        assert f"| `{kind.value}` |" in DOC, kind


def test_every_exit_code_is_in_the_catalogue():
    for code in range(4):
        assert f"| {code} |" in DOC
