"""Property-based tests of the readers: whatever the bytes, a session or pose file gives a session or an
:class:`InputError`, never another exception (which the command line would report as an internal error)."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from selfcal.errors import InputError, SelfcalError
from selfcal.io.pose_files import read_pose_csv, read_rowmajor4x4
from selfcal.io.session_file import load_session, session_to_dict
from selfcal.io.structured import write_structured_file
from selfcal.sim.paper import paper_world
from selfcal.solvers import calibrate

FUZZ = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


def valid_text(tmp_path) -> bytes:
    path = tmp_path / "valid.yaml"
    write_structured_file(session_to_dict(paper_world().to_session()), path)
    return path.read_bytes()


def load_or_input_error(path):
    try:
        return load_session(path)
    except InputError:
        return None


@FUZZ
@given(data=st.data())
def test_mutated_session_files_load_or_give_an_input_error(tmp_path, data):
    text = bytearray(valid_text(tmp_path))
    for _ in range(data.draw(st.integers(1, 6))):
        where = data.draw(st.integers(0, len(text) - 1))
        action = data.draw(st.sampled_from(["replace", "delete", "insert"]))
        byte = data.draw(st.integers(0, 255))
        if action == "replace":
            text[where] = byte
        elif action == "delete":
            del text[where]
        else:
            text.insert(where, byte)
    path = tmp_path / "mutated.yaml"
    path.write_bytes(bytes(text))
    session = load_or_input_error(path)
    if session is not None:  # what loads must calibrate or be refused, never crash or give NaN
        try:
            calibration = calibrate(session, "linear")
        except SelfcalError:
            return
        assert all(math.isfinite(v) for v in calibration.intrinsics.as_dict().values())
        assert np.all(np.isfinite(calibration.T_flange_camera))


SCALARS = st.one_of(st.none(), st.booleans(), st.integers(), st.floats(allow_nan=True, allow_infinity=True),
                    st.text(max_size=8))
VALUES = st.recursive(SCALARS, lambda children: st.lists(children, max_size=4)
                      | st.dictionaries(st.text(max_size=6), children, max_size=4), max_leaves=12)


@FUZZ
@given(field=st.sampled_from(["format", "units", "pose_convention", "image_size", "reference", "point_names",
                              "stations"]), value=VALUES)
def test_any_value_in_any_field_is_an_input_error_or_a_session(tmp_path, field, value):
    data = session_to_dict(paper_world().to_session())
    data[field] = value
    path = tmp_path / "field.json"
    try:
        write_structured_file(data, path)
    except (TypeError, ValueError):  # not writable as JSON (e.g. NaN keys): nothing to read
        return
    load_or_input_error(path)


@FUZZ
@given(field=st.sampled_from(["name", "flange_pose", "points", "image"]), value=VALUES)
def test_any_value_in_a_station_is_an_input_error_or_a_session(tmp_path, field, value):
    data = session_to_dict(paper_world().to_session())
    data["stations"][2][field] = value
    path = tmp_path / "station.json"
    try:
        write_structured_file(data, path)
    except (TypeError, ValueError):
        return
    load_or_input_error(path)


@FUZZ
@given(text=st.text(alphabet=st.sampled_from(list("0123456789.-e, \\tx\\nabc")), max_size=200))
def test_pose_files_read_or_give_an_input_error(tmp_path, text):
    for name, read in (("poses.txt", read_rowmajor4x4),
                       ("poses.csv", lambda p: read_pose_csv(p, "xyz_rotvec", degrees=True))):
        path = tmp_path / name
        path.write_text("x,y,z,rx,ry,rz\\n" + text if name.endswith(".csv") else text)
        try:
            read(path)
        except InputError:
            pass
