"""The README's export example shows the real output of its commands (numbers to 1e-6 relative)."""

from __future__ import annotations

import re
from pathlib import Path


from helpers import run_cli

README = Path(__file__).resolve().parents[2] / "README.md"
NUMBER = re.compile(r"-?\d+(?:\.\d+)?(?:e[-+]?\d+)?")


def export_section() -> tuple[list[str], list[str]]:
    """The section's shell commands and the output blocks after them."""
    text = README.read_text()
    section = text[text.index("## Export\n"):text.index("## Conventions\n")]
    blocks = re.findall(r"```(\w+)\n(.*?)```", section, re.S)
    commands = [line.split("#")[0].strip() for kind, body in blocks if kind == "sh" for line in body.splitlines()]
    return [c for c in commands if c], [body for kind, body in blocks if kind == "yaml"]


def same_up_to_rounding(expected: str, actual: str) -> bool:
    if NUMBER.sub("#", expected) != NUMBER.sub("#", actual):
        return False
    return all(abs(float(e) - float(a)) <= 1e-6 * max(abs(float(e)), 1e-9)
               for e, a in zip(NUMBER.findall(expected), NUMBER.findall(actual)))


def test_the_readme_export_example_prints_what_it_shows(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    commands, shown = export_section()
    assert len(commands) == 4 and len(shown) == 2
    printed = []
    for command in commands:
        words, _, target = command.partition(">")
        arguments = words.split()
        assert arguments[0] == "selfcal"
        code, out, err = run_cli(*arguments[1:])
        assert code == 0, (command, err)
        if target:
            Path(target.strip()).write_text(out)
        elif arguments[1] == "export":
            printed.append(out)
    for expected, actual in zip(shown, printed):
        assert same_up_to_rounding(expected, actual), actual


def test_the_comparison_sees_a_changed_number():
    assert same_up_to_rounding("x: 0.0162507574561\n", "x: 0.01625075746\n")
    assert not same_up_to_rounding("x: 0.0162507574561\n", "x: 0.0162517574561\n")
    assert not same_up_to_rounding("frame_id: tool0\n", "frame_id: tool1\n")
