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


#: Commands of the README's "Use" and "Eye-to-hand" sections that other tests run (minutes each), and those
#: that stand for the reader's own data.
ELSEWHERE = ("selfcal demo", "selfcal experiment", "selfcal plan ...", "selfcal extract --images 'cell/",
             "selfcal extract --images 'run/", "selfcal extract --images 'room/", "selfcal extract --bag")


def test_the_readme_use_commands_run_in_order_on_a_fresh_checkout(tmp_path, monkeypatch):
    """Every command the README shows for the shipped examples and simulated sessions runs as written, in the
    order shown, from a folder holding only examples/: no file it names is missing, no output is overwritten
    by a later command, and only the paper's method on the paper's weak scene fails its verdict."""
    import shutil

    shutil.copytree(README.parent / "examples", tmp_path / "examples")
    monkeypatch.chdir(tmp_path)
    text = README.read_text()
    commands = [c for c, _ in documented_commands(text[text.index("## Use\n"):text.index("## Report\n")])
                if not c.startswith(ELSEWHERE)]
    assert len(commands) >= 20
    written = {}
    for command in commands:
        code, out, err = run_documented(command)
        expected = 1 if command == "selfcal solve paper.yaml --method sun2017" else 0
        assert code == expected, (command, err[-500:])
        if " --out " in command:
            target = command.split(" --out ")[1].split()[0]
            assert target not in written, f"{command} overwrites what {written[target]} wrote"
            written[target] = command
    assert "the linear equations amplify the image noise" in run_documented(
        "selfcal solve paper.yaml --method sun2017")[1]
