"""The README's export example shows the real output of its commands (numbers to 1e-6 relative)."""

from __future__ import annotations

from pathlib import Path

from helpers import documented_commands, run_documented, same_up_to_rounding

README = Path(__file__).resolve().parents[2] / "README.md"


def test_the_readme_export_example_prints_what_it_shows(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    text = README.read_text()
    pairs = documented_commands(text[text.index("## Export\n"):text.index("## Conventions\n")])
    assert len(pairs) == 4 and sum(shown is not None for _, shown in pairs) == 2
    for command, shown in pairs:
        code, out, err = run_documented(command)
        assert code == 0, (command, err)
        if shown is not None:
            assert same_up_to_rounding(shown, out), out


def test_the_comparison_sees_a_changed_number():
    assert same_up_to_rounding("x: 0.0162507574561\n", "x: 0.01625075746\n")
    assert not same_up_to_rounding("x: 0.0162507574561\n", "x: 0.0162517574561\n")
    assert not same_up_to_rounding("frame_id: tool0\n", "frame_id: tool1\n")
