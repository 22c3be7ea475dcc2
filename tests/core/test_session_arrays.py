"""``Session.from_arrays`` refuses what a session file would be refused for, in one message naming the station
or field."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from selfcal.errors import InputError
from selfcal.geometry import make_transform
from selfcal.session import Session


def arrays(stations: int = 4, points: int = 3):
    rng = np.random.default_rng(5)
    T = np.stack([make_transform(Rotation.random(random_state=s).as_matrix(), rng.normal(size=3) * 100)
                  for s in range(stations)])
    return T, rng.uniform(0, 600, size=(stations, points, 2))


def test_good_arrays_make_a_session():
    T, points = arrays()
    points[1, 2] = np.nan
    session = Session.from_arrays(T, points, length_unit="mm", image_size=(640, 480), names=["a", "b", "c", "d"],
                                  reference="b", point_names=("p", "q", "r"))
    assert session.reference == "b" and session.n_points == 3 and session.image_size == (640, 480)
    assert not session.stations[1].seen()[2]
    T[0, 0, 3] = 1e6
    assert session.stations[0].T_base_flange[0, 3] != 1e6  # the session holds copies


def _scaled(T, points):
    T[2, :3, :3] *= 1.001
    return T, points


def _reflected(T, points):
    T[1, :3, 0] *= -1
    return T, points


def _last_row(T, points):
    T[0, 3, 0] = 0.5
    return T, points


def _nan_pose(T, points):
    T[3, 1, 3] = np.nan
    return T, points


def _infinite_point(T, points):
    points[2, 1, 0] = np.inf
    return T, points


@pytest.mark.parametrize("spoil, message", [
    (_scaled, "station '2': T_base_flange has a rotation block that is not a rotation"),
    (_reflected, "station '1': T_base_flange has a rotation block that is not a rotation .* det = -1"),
    (_last_row, "station '0': T_base_flange has a last row other than"),
    (_nan_pose, "station '3': T_base_flange holds NaN or infinity"),
    (_infinite_point, r"station '2', point 1: \[inf, .*use NaN for a point that is not seen"),
])
def test_bad_poses_and_points_are_refused_naming_the_station(spoil, message):
    T, points = spoil(*arrays())
    with pytest.raises(InputError, match=message):
        Session.from_arrays(T, points, length_unit="mm", image_size=(640, 480))


@pytest.mark.parametrize("change, message", [
    ({"length_unit": "inch"}, "length_unit is 'inch'; use one of mm, m"),
    ({"image_size": (640.5, 480)}, "image_size must be"),
    ({"image_size": (640, 0)}, "image_size must be"),
    ({"names": ["a", "a", "b", "c"]}, "station names must be unique"),
    ({"names": ["a", "b"]}, "2 station names and 2 images for 4 poses"),
    ({"reference": "z"}, "reference 'z' is not a station"),
    ({"point_names": ("p", "q")}, "point_names must be 3 unique labels"),
])
def test_bad_fields_are_refused_naming_the_field(change, message):
    T, points = arrays()
    values = {"length_unit": "mm", "image_size": (640, 480), **change}
    with pytest.raises(InputError, match=message):
        Session.from_arrays(T, points, **values)


@pytest.mark.parametrize("shape_T, shape_points", [((4, 3, 4), (4, 3, 2)), ((4, 4, 4), (3, 3, 2)),
                                                   ((4, 4, 4), (4, 3, 3)), ((0, 4, 4), (0, 3, 2))])
def test_arrays_of_the_wrong_shape_are_refused(shape_T, shape_points):
    T = np.broadcast_to(np.eye(4), (shape_T[0], 4, 4))[:, : shape_T[1], : shape_T[2]] if shape_T[0] else np.zeros(shape_T)
    with pytest.raises(InputError, match="must be"):
        Session.from_arrays(T, np.zeros(shape_points), length_unit="mm", image_size=(640, 480))
