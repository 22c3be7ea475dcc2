"""Reading and writing ``selfcal-session/1`` files (JSON or YAML, same structure).

::

    format: selfcal-session/1
    units: {length: mm, angle: deg}        # length: mm | m ; angle: deg | rad
    pose_convention: xyz_quat_wxyz          # how every flange_pose is written
    setup: eye-in-hand                      # optional: eye-in-hand (default) | eye-to-hand (camera fixed in the cell)
    image_size: [1000, 1000]                # width, height in pixels
    reference: s0                           # optional; default: the first station
    point_names: [P1, P2]                   # optional labels, one per point
    stations:
      - name: s0
        flange_pose: [x, y, z, qw, qx, qy, qz]   # T_base_flange as read from the controller
        points: [[u, v], [u, v]]                 # same point order at every station; null where not seen
        image: images/s0.png                     # optional, relative to the session file
    plan: {...}                              # optional: how 'selfcal plan' made the poses (selfcal.planning.plan_file)

Every problem is raised as :class:`~selfcal.errors.InputError` with a message that names the file, the
station and the field.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from selfcal.errors import InputError
from selfcal.io.structured import read_structured_file, write_structured_file
from selfcal.geometry import RotationRepairs, parse_pose_convention, pose_to_transform
from selfcal.io.pose_files import pose_for_file
from selfcal.session import Session, Setup, WrittenPoses
from selfcal.units import ANGLE_UNITS, LENGTH_UNITS_IN_MM

FORMAT = "selfcal-session/1"
_TOP_KEYS = {"format", "units", "pose_convention", "image_size", "reference", "point_names", "stations",
             "comment", "plan", "setup"}
_STATION_KEYS = {"name", "flange_pose", "points", "image"}


def load_session(path: str | Path) -> Session:
    """Read and validate a session file.

    Parameters
    ----------
    path : str or pathlib.Path
        A ``selfcal-session/1`` file in JSON or YAML.

    Returns
    -------
    Session

    Raises
    ------
    InputError
        On any malformed or inconsistent content, naming file, station and field.
    """
    return session_from_dict(read_structured_file(path), source=str(path))


def session_from_dict(data: object, *, source: str = "<session>") -> Session:
    """Validate parsed session content (see :func:`load_session`): the file's own fields here, the session's
    rules (names, reference, point labels, image size, rigid poses) in :meth:`Session.from_arrays`."""

    def fail(message: str) -> InputError:
        return InputError(f"{source}: {message}")

    if not isinstance(data, dict):
        raise fail(f"a session file holds a mapping with 'format: {FORMAT}' at the top, "
                   f"not a {type(data).__name__}")
    unknown = sorted(set(data) - _TOP_KEYS)
    if unknown:
        raise fail(f"unknown field(s) {', '.join(map(repr, unknown))}; "
                   f"the fields are {', '.join(sorted(_TOP_KEYS))}")
    if data.get("format") != FORMAT:
        raise fail(f"field 'format' is {data.get('format')!r}; this version reads {FORMAT!r}")

    units = data.get("units")
    if (not isinstance(units, dict) or set(units) != {"length", "angle"}
            or not all(isinstance(v, str) for v in units.values())):
        raise fail("field 'units' must be {length: mm|m, angle: deg|rad}, "
                   f"got {units!r}")
    length_unit, angle_unit = units["length"], units["angle"]
    if length_unit not in LENGTH_UNITS_IN_MM:
        raise fail(f"field 'units.length' is {length_unit!r}; use one of {', '.join(LENGTH_UNITS_IN_MM)}")
    if angle_unit not in ANGLE_UNITS:
        raise fail(f"field 'units.angle' is {angle_unit!r}; use one of {', '.join(ANGLE_UNITS)}")

    if "pose_convention" not in data:
        raise fail("field 'pose_convention' is missing; say how flange_pose is written, "
                   "for example xyz_quat_wxyz")
    try:
        convention = parse_pose_convention(data["pose_convention"])
    except InputError as error:
        raise fail(f"field 'pose_convention': {error}") from None

    setup = Setup.parse(data.get("setup", Setup.EYE_IN_HAND), f"{source}: field 'setup'")

    stations_data = data.get("stations")
    if not isinstance(stations_data, list) or not stations_data:
        raise fail("field 'stations' must be a non-empty list of stations")

    names, poses, written, points, images, repairs = [], [], [], [], [], RotationRepairs()
    for index, entry in enumerate(stations_data):
        where = f"station #{index + 1}"
        if not isinstance(entry, dict):
            raise fail(f"{where}: a station is a mapping with name, flange_pose and points")
        name = entry.get("name")
        if not isinstance(name, str):
            raise fail(f"{where}, field 'name': every station needs a non-empty name (a string)")
        where = f"station {name!r}" if name.strip() and name.isprintable() else where
        unknown = sorted(set(entry) - _STATION_KEYS)
        if unknown:
            raise fail(f"{where}: unknown field(s) {', '.join(map(repr, unknown))}; "
                       f"the fields are {', '.join(sorted(_STATION_KEYS))}")
        if "flange_pose" not in entry:
            raise fail(f"{where}, field 'flange_pose' is missing")
        try:
            poses.append(pose_to_transform(entry["flange_pose"], convention, degrees=angle_unit == "deg",
                                           repairs=repairs))
        except InputError as error:
            raise fail(f"{where}, field 'flange_pose': {error}") from None
        written.append(np.asarray(entry["flange_pose"], dtype=float).ravel())
        points.append(_parse_points(entry.get("points"), lambda m: fail(f"{where}, field 'points': {m}")))
        if len(points[-1]) != len(points[0]):
            raise fail(f"{where}, field 'points': {len(points[-1])} points, but station {names[0]!r} "
                       f"has {len(points[0])}; every station lists the same points in the same order, "
                       "null where a point is not seen")
        image = entry.get("image")
        if image is not None and not isinstance(image, str):
            raise fail(f"{where}, field 'image' must be a file name, got {image!r}")
        names.append(name)
        images.append(image)

    repairs.warn(source)
    point_names = data.get("point_names")
    if point_names is not None:
        if not isinstance(point_names, list) or not all(isinstance(p, (str, int)) for p in point_names):
            raise fail(f"field 'point_names' must list {len(points[0])} labels, one per point")
    return Session.from_arrays(np.array(poses), np.array(points), length_unit=length_unit,
                               image_size=data.get("image_size"), names=names, reference=data.get("reference"),
                               point_names=tuple(point_names or ()), images=images, source=source, setup=setup,
                               written=WrittenPoses(convention.name, angle_unit, np.array(written)))


def _parse_points(value: object, fail) -> np.ndarray:
    if not isinstance(value, list) or not value:
        raise fail("must be a list of [u, v] pixel positions (null where a point is not seen)")
    points = np.full((len(value), 2), np.nan)
    for k, item in enumerate(value):
        if item is None:
            continue
        if (not isinstance(item, list) or len(item) != 2
                or not all(isinstance(c, (int, float)) and not isinstance(c, bool) for c in item)):
            raise fail(f"point {k} must be [u, v] or null, got {item!r}")
        if not all(abs(c) < 1e300 for c in item):  # NaN and infinity fail too
            raise fail(f"point {k} is {item!r}; write null for a point that is not seen, never NaN, inf or a "
                       "number beyond any image")
        points[k] = item
    return points


def session_to_dict(session: Session, *, pose_convention: str = "xyz_quat_wxyz",
                    angle_unit: str = "deg", plan: dict | None = None) -> dict:
    """Build the file content of a session, writing every pose in ``pose_convention`` (with the ``plan`` block
    of :mod:`selfcal.planning.plan_file` when given)."""
    convention = parse_pose_convention(pose_convention)
    if angle_unit not in ANGLE_UNITS:
        raise InputError(f"angle unit {angle_unit!r}: use one of {', '.join(ANGLE_UNITS)}")
    stations = []
    for station in session.stations:
        entry = {
            "name": station.name,
            "flange_pose": pose_for_file(station.T_base_flange, convention, degrees=angle_unit == "deg"),
            "points": [None if not np.all(np.isfinite(p)) else [float(p[0]), float(p[1])]
                       for p in station.points_px],
        }
        if station.image is not None:
            entry["image"] = station.image
        stations.append(entry)
    data = {
        "format": FORMAT,
        "units": {"length": session.length_unit, "angle": angle_unit},
        "pose_convention": convention.name,
        **({"setup": str(session.setup)} if session.setup != Setup.EYE_IN_HAND else {}),
        "image_size": [int(session.image_size[0]), int(session.image_size[1])],
        "reference": session.reference,
        "point_names": list(session.point_names),
        "stations": stations,
    }
    if plan is not None:
        data["plan"] = plan
    return data


def write_session(session: Session, path: str | Path, *, pose_convention: str = "xyz_quat_wxyz",
                  angle_unit: str = "deg", plan: dict | None = None) -> None:
    """Write a session file, JSON if ``path`` ends in ``.json``, else YAML (see :func:`session_to_dict`)."""
    write_structured_file(session_to_dict(session, pose_convention=pose_convention,
                                          angle_unit=angle_unit, plan=plan), path)
