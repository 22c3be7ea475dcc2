"""Session files: write-read round trips in JSON and YAML, and one test per kind of malformed input."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest
import yaml

from selfcal.errors import InputError
from selfcal.io.session_file import load_session, session_from_dict, write_session
from selfcal.sim.world import random_world

from helpers import ALL_CONVENTIONS


def make_session(seed=0, **kwargs):
    return random_world(np.random.default_rng(seed), **kwargs).to_session()


@pytest.mark.parametrize("suffix", [".json", ".yaml"])
@pytest.mark.parametrize("convention", ALL_CONVENTIONS)
def test_write_read_round_trip(tmp_path, suffix, convention):
    session = make_session(n_points=3, n_general=1)
    path = tmp_path / f"session{suffix}"
    write_session(session, path, pose_convention=convention, angle_unit="rad")
    back = load_session(path)
    assert back.names == session.names
    assert back.reference == session.reference
    assert back.image_size == session.image_size
    assert np.allclose(back.T_base_flange, session.T_base_flange, atol=1e-9, rtol=0)
    assert np.array_equal(back.points_px, session.points_px)


def test_missing_points_survive_as_null(tmp_path):
    session = make_session(n_points=3)
    points = session.stations[2].points_px
    points[1] = np.nan
    path = tmp_path / "s.json"
    write_session(session, path)
    assert json.loads(path.read_text())["stations"][2]["points"][1] is None
    assert np.isnan(load_session(path).stations[2].points_px[1]).all()


def base_dict():
    return {
        "format": "selfcal-session/1",
        "units": {"length": "mm", "angle": "deg"},
        "pose_convention": "xyz_quat_wxyz",
        "image_size": [1000, 800],
        "stations": [
            {"name": "s0", "flange_pose": [0, 0, 0, 1, 0, 0, 0], "points": [[1, 2], [3, 4]]},
            {"name": "s1", "flange_pose": [10, 0, 0, 1, 0, 0, 0], "points": [[5, 6], None]},
        ],
    }


def test_base_dict_is_valid():
    session = session_from_dict(base_dict(), source="f.yaml")
    assert session.reference == "s0"
    assert session.n_points == 2
    assert session.point_names == ("0", "1")


def edit(path, value):
    data = base_dict()
    target = data
    for key in path[:-1]:
        target = target[key]
    if value is KeyError:
        del target[path[-1]]
    else:
        target[path[-1]] = value
    return data


BAD = [
    ("format", edit(["format"], "selfcal-session/2"), "format"),
    ("no format", edit(["format"], KeyError), "format"),
    ("length unit", edit(["units", "length"], "inch"), "units.length"),
    ("angle unit", edit(["units", "angle"], "grad"), "units.angle"),
    ("units missing", edit(["units"], KeyError), "units"),
    ("convention", edit(["pose_convention"], "xyz_quat"), "pose_convention"),
    ("convention missing", edit(["pose_convention"], KeyError), "pose_convention"),
    ("image size", edit(["image_size"], [1000]), "image_size"),
    ("zero quaternion", edit(["stations", 1, "flange_pose"], [0, 0, 0, 0, 0, 0, 0]), "station 's1', field 'flange_pose'.*zero"),
    ("non-unit quaternion", edit(["stations", 1, "flange_pose"], [0, 0, 0, 2, 0, 0, 0]), "station 's1', field 'flange_pose'.*norm"),
    ("pose NaN", edit(["stations", 0, "flange_pose"], [float("nan"), 0, 0, 1, 0, 0, 0]), "station 's0', field 'flange_pose'.*NaN"),
    ("pose inf", edit(["stations", 0, "flange_pose"], [float("inf"), 0, 0, 1, 0, 0, 0]), "station 's0'.*infinity"),
    ("pose count", edit(["stations", 0, "flange_pose"], [0, 0, 0, 1, 0, 0]), "station 's0', field 'flange_pose'.*7 numbers"),
    ("point NaN", edit(["stations", 1, "points"], [[float("nan"), 1], [1, 1]]), "station 's1', field 'points'.*null"),
    ("point inf", edit(["stations", 1, "points"], [[1, float("inf")], [1, 1]]), "station 's1', field 'points'.*point 0"),
    ("point shape", edit(["stations", 1, "points"], [[1, 2, 3], [1, 1]]), "station 's1', field 'points'.*point 0"),
    ("point count", edit(["stations", 1, "points"], [[1, 2]]), "station 's1', field 'points'.*1 points.*'s0' has 2"),
    ("duplicate names", edit(["stations", 1, "name"], "s0"), "station 's0': the name is used by two stations; station names must be unique"),
    ("no name", edit(["stations", 1, "name"], ""), "station #2: every station needs a non-empty name"),
    ("unknown station field", edit(["stations", 1, "pose"], [1]), "station 's1'.*unknown field.*'pose'"),
    ("unknown top field", edit(["statoins"], []), "unknown field.*'statoins'"),
    ("no stations", edit(["stations"], []), "stations"),
    ("reference", edit(["reference"], "s9"), "reference.*not a station"),
    ("point names", edit(["point_names"], ["a"]), "point_names"),
    ("no pose", edit(["stations", 0, "flange_pose"], KeyError), "station 's0', field 'flange_pose' is missing"),
]


@pytest.mark.parametrize("label, data, message", BAD, ids=[b[0] for b in BAD])
def test_bad_content_names_file_station_and_field(label, data, message):
    with pytest.raises(InputError, match=message) as info:
        session_from_dict(data, source="cell.yaml")
    text = str(info.value)
    assert text.startswith("cell.yaml: ")
    assert "\n" not in text


def test_matrix_not_rotation_names_station():
    data = base_dict()
    data["pose_convention"] = "matrix"
    for station in data["stations"]:
        station["flange_pose"] = np.eye(4).ravel().tolist()
    data["stations"][1]["flange_pose"][0] = 1.5
    with pytest.raises(InputError, match="station 's1', field 'flange_pose'.*rotation"):
        session_from_dict(data, source="m.json")


@pytest.mark.parametrize("text, suffix, message", [
    ("{not json", ".json", "not valid JSON \\(line 1"),
    ("a: [1, 2\nb: 3", ".yaml", "not valid YAML \\(line"),
    ("- 1\n- 2\n", ".yaml", "mapping"),
    ("", ".yaml", "mapping"),
])
def test_unparsable_files(tmp_path, text, suffix, message):
    path = tmp_path / f"bad{suffix}"
    path.write_text(text)
    with pytest.raises(InputError, match=message):
        load_session(path)


def test_missing_file(tmp_path):
    with pytest.raises(InputError, match="cannot read"):
        load_session(tmp_path / "nope.yaml")


def test_json_nan_literal_is_refused(tmp_path):
    data = base_dict()
    text = json.dumps(data).replace("[5, 6]", "[NaN, 6]")
    path = tmp_path / "nan.json"
    path.write_text(text)
    with pytest.raises(InputError, match="station 's1', field 'points'"):
        load_session(path)


def test_yaml_and_json_read_the_same(tmp_path):
    data = base_dict()
    (tmp_path / "a.json").write_text(json.dumps(data))
    (tmp_path / "a.yaml").write_text(yaml.safe_dump(copy.deepcopy(data)))
    a, b = load_session(tmp_path / "a.json"), load_session(tmp_path / "a.yaml")
    assert np.array_equal(a.T_base_flange, b.T_base_flange)
    assert np.array_equal(a.points_px, b.points_px, equal_nan=True)
