"""The output layer: a file is written whole or not at all, an output that is an input is refused, and an
unwritable path is a one-line error naming it."""

from __future__ import annotations

import os

import pytest

from helpers import run_cli
from selfcal.errors import InputError
from selfcal.io import output
from selfcal.io.output import refuse_overwriting_inputs, write_text
from selfcal.io.result_file import save_result
from test_exports import make_calibration


def test_a_failed_write_leaves_the_previous_file_whole_and_no_partial_file(tmp_path, monkeypatch):
    target = tmp_path / "camera.yaml"
    target.write_text("good: 1\n")

    def full_disk(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(output.os, "fsync", full_disk)
    with pytest.raises(InputError, match=r"camera.yaml: cannot write the file \(No space left on device\)"):
        write_text(target, "good: 2\n" * 1000)
    assert target.read_text() == "good: 1\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["camera.yaml"]


def test_a_written_file_replaces_the_old_one_and_keeps_its_permissions(tmp_path):
    target = tmp_path / "camera.yaml"
    target.write_text("old\n")
    os.chmod(target, 0o640)
    write_text(target, "new\n")
    assert target.read_text() == "new\n" and (target.stat().st_mode & 0o777) == 0o640
    assert write_text(tmp_path / "sub" / "new.yaml", "x\n").read_text() == "x\n"


def test_an_output_that_is_an_input_is_refused(tmp_path):
    result = tmp_path / "cell.result.json"
    save_result(make_calibration(), result)
    before = result.read_text()
    code, _, err = run_cli("export", result, "--to", "opencv-yaml", "--out", result)
    assert code == 2 and "--out" in err and "that is the input" in err and len(err.strip().splitlines()) == 1
    assert result.read_text() == before
    os.symlink(result, tmp_path / "link.json")
    with pytest.raises(InputError, match="that is the input"):
        refuse_overwriting_inputs(tmp_path / "link.json", [result])


def test_an_unwritable_output_is_exit_2_naming_it(tmp_path):
    result = tmp_path / "cell.result.json"
    save_result(make_calibration(), result)
    blocker = tmp_path / "file"
    blocker.write_text("")
    code, _, err = run_cli("export", result, "--to", "ros-tf", "--out", blocker / "tf.yaml")
    assert code == 2 and str(blocker / "tf.yaml") in err and "cannot write the file" in err, err
