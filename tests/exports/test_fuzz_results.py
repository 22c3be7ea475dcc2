"""Malformed result files: a field of a valid result replaced by a value of another type, shape or range is a
one-line error (exit 2) naming the file and the field, in every export, never a crash (exit 3) and never a file
that a robot would read with NaN, a non-rotation, fu <= 0 or a 0 x 0 image."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from helpers import run_cli
from selfcal.errors import InputError
from selfcal.exports import FORMATS
from selfcal.io.result_file import load_result, result_to_dict
from test_exports import make_calibration

VALID = result_to_dict(make_calibration())
REPLACEMENTS = st.sampled_from([None, "x", "", [], {}, [1, 2], [[1, 2], [3, 4]], True, -1, 0, 1e300, -1e300,
                                [[0.0] * 4] * 4, [[1.0, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0]], {"fu": "800"},
                                {"length": "inch", "angle": "deg"}, [0, 0], [640, -480], ["a", "b"],
                                [[[1]]], "nan", {"a": [1, {"b": None}]}, 10 ** 400, [10 ** 400, 0]])


def _paths(value, prefix=()):
    """Every path into a JSON value (keys and list indices), depth first."""
    yield prefix
    if isinstance(value, dict):
        for key, item in value.items():
            yield from _paths(item, (*prefix, key))
    elif isinstance(value, list):
        for index, item in enumerate(value[:4]):
            yield from _paths(item, (*prefix, index))


PATHS = [p for p in _paths(VALID) if p and p[0] != "format"]


def _replaced(data, path, value):
    data = json.loads(json.dumps(data))
    target = data
    for key in path[:-1]:
        target = target[key]
    target[path[-1]] = value
    return data


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(path=st.sampled_from(PATHS), value=REPLACEMENTS, format_name=st.sampled_from([*FORMATS, "pose:kuka_abc"]))
def test_a_malformed_result_is_exported_sanely_or_refused_in_one_line(tmp_path, path, value, format_name):
    file = tmp_path / "result.json"
    file.write_text(json.dumps(_replaced(VALID, path, value)))
    code, out, err = run_cli("export", file, "--to", format_name, "--force")
    assert code in (0, 2), (path, value, err)
    if code == 2:
        assert err.startswith(f"selfcal: error: {file}") and len(err.strip().splitlines()) == 1, err
        return
    values = [line for line in out.lower().splitlines() if not line.lstrip().startswith(("#", "<!--"))]
    assert not re.search(r"\b(nan|inf)\b", "\n".join(values)), (path, value, out)
    calibration = load_result(file)
    assert calibration.intrinsics.fu > 0 and calibration.intrinsics.fv > 0
    R = calibration.T_mount_camera[:3, :3]
    assert np.allclose(R.T @ R, np.eye(3), atol=1e-6)


@pytest.mark.parametrize("path, value, field", [
    (("intrinsics",), [800, 800, 0, 320, 240], "intrinsics"),
    (("intrinsics", "fu"), "800", "intrinsics"),
    (("intrinsics", "fu"), -800.0, "intrinsics"),
    (("T_flange_camera",), [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "T_flange_camera"),
    (("T_flange_camera", 0, 0), 2.0, "T_flange_camera"),
    (("units", "length"), "inch", "units.length"),
    (("image_size",), [0, 0], "image_size"),
    (("session",), ["a"], "session"),
    (("intrinsics", "fu"), 1e308, "intrinsics"),
    (("method",), "refined\nfoo: bar", "method"),
    (("setup",), "eye-on-head", "setup"),
    (("verdict",), 5, "verdict"),
    (("distortion", "model"), "k9", "distortion.model"),
])
def test_the_field_a_result_gets_wrong_is_named(tmp_path, path, value, field):
    file = tmp_path / "result.json"
    file.write_text(json.dumps(_replaced(VALID, path, value)))
    with pytest.raises(InputError, match=rf"{file}: a selfcal-result/1 file, but its field '{field}"):
        load_result(file)


PREDICTION = {"rms_px": 0.31, "rms_px_std": 0.017, "distance_mm": 0.2, "per_station": {"t1": 0.3, "g1": float("nan")},
              "per_point": {"a": 0.3}, "folds": 5, "predicted": 40}


@pytest.mark.parametrize("field, value", [("rms_px", float("-inf")), ("rms_px", float("nan")), ("rms_px_std", -1.0),
                                          ("distance_mm", float("inf")), ("per_point", {"a": float("-inf")})])
def test_a_held_out_prediction_that_is_no_residual_is_named(tmp_path, field, value):
    """The report fuzzing's find: a prediction of -inf px reached the page as '-inf +- 0.017 px'."""
    file = tmp_path / "result.json"
    file.write_text(json.dumps({**VALID, "prediction": PREDICTION}))
    assert load_result(file).prediction.rms_px == 0.31  # a station without held-out observations: NaN is allowed
    file.write_text(json.dumps({**VALID, "prediction": {**PREDICTION, field: value}}))
    with pytest.raises(InputError, match=rf"{file}: a selfcal-result/1 file, but its field 'prediction' must be "
                                         "held-out residuals in pixels"):
        load_result(file)
