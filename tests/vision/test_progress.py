"""The extraction's progress bar: shown on a terminal for long runs, never for a few images or into a pipe."""

from __future__ import annotations

import io
import sys

import pytest

from selfcal.vision.progress import PROGRESS_MIN_IMAGES, progress

pytest.importorskip("tqdm", reason="tqdm is not installed (pip install 'selfcal[vision]')")


class Terminal(io.StringIO):
    def isatty(self):
        return True


def test_a_long_run_on_a_terminal_shows_a_bar(monkeypatch):
    terminal = Terminal()
    monkeypatch.setattr(sys, "stderr", terminal)
    items = list(range(PROGRESS_MIN_IMAGES))
    assert list(progress(items, "reading images")) == items
    assert "reading images" in terminal.getvalue() and f"0/{PROGRESS_MIN_IMAGES}" in terminal.getvalue()


def test_few_images_or_a_pipe_show_nothing(monkeypatch):
    terminal, pipe = Terminal(), io.StringIO()
    monkeypatch.setattr(sys, "stderr", terminal)
    assert list(progress(list(range(PROGRESS_MIN_IMAGES - 1)), "reading images")) == list(range(PROGRESS_MIN_IMAGES - 1))
    monkeypatch.setattr(sys, "stderr", pipe)
    list(progress(list(range(3 * PROGRESS_MIN_IMAGES)), "reading images"))
    assert terminal.getvalue() == "" and pipe.getvalue() == ""
