"""The calibration session: robot stations, each with a flange pose and the image points seen there.

This module is the in-memory model only; reading and writing files is :mod:`selfcal.io.session_file`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from selfcal._compat import StrEnum
from selfcal.camera import MAX_PIXELS
from selfcal.errors import InputError
from selfcal.geometry import MATRIX_ORTHONORMALITY_TOLERANCE, invert_transform
from selfcal.units import LENGTH_UNITS_IN_MM


class Setup(StrEnum):
    """Where the camera is mounted.

    ``eye-in-hand``: on the flange, the scene points fixed in the cell; the unknowns are ``T_flange_camera`` and
    the points in the base frame. ``eye-to-hand``: fixed in the cell, the points on the gripper (moving with the
    flange); the unknowns are ``T_base_camera`` and the points in the flange frame. Either way the camera is
    fixed in its :attr:`mount_frame` and the points in the :attr:`scene_frame`, and one set of equations serves
    both (:func:`scene_mount_poses`, docs/conventions.md).
    """

    EYE_IN_HAND = "eye-in-hand"
    EYE_TO_HAND = "eye-to-hand"

    @property
    def mount_frame(self) -> str:
        """The frame the camera is fixed in: ``flange`` (eye-in-hand) or ``base`` (eye-to-hand)."""
        return "base" if self == Setup.EYE_TO_HAND else "flange"

    @property
    def scene_frame(self) -> str:
        """The frame the points are fixed in: ``base`` (eye-in-hand) or ``flange`` (eye-to-hand)."""
        return "flange" if self == Setup.EYE_TO_HAND else "base"

    @classmethod
    def parse(cls, value: object, where: str = "setup") -> Setup:
        try:
            return cls(value)
        except ValueError:
            raise InputError(f"{where} is {value!r}; use eye-in-hand (the camera on the flange) or eye-to-hand "
                             "(the camera fixed in the cell, the points on the gripper)") from None


@dataclass(frozen=True)
class WrittenPoses:
    """The flange poses as a session file wrote them, kept for naming a mistake in reading them
    (:mod:`selfcal.solvers.judge.pose_mistakes`).

    Attributes
    ----------
    convention : str
        The file's ``pose_convention``.
    angle_unit : str
        The file's ``units.angle``.
    values : numpy.ndarray, shape (S, n)
        Every station's ``flange_pose`` numbers, in station order.
    """

    convention: str
    angle_unit: str
    values: np.ndarray


@dataclass(frozen=True)
class Station:
    """One robot stop.

    Attributes
    ----------
    name : str
        Unique station name.
    T_base_flange : numpy.ndarray, shape (4, 4)
        Flange pose in the robot base frame as read from the controller (``p_base = T_base_flange @
        p_flange``); translation in the session's length unit.
    points_px : numpy.ndarray, shape (N, 2)
        Image position ``(u, v)`` in pixels of each scene point, NaN where the point is not seen. Point
        ``k`` is the same physical point at every station.
    image : str or None
        Image file of the station, as written in the session (relative to the session file).
    """

    name: str
    T_base_flange: np.ndarray
    points_px: np.ndarray
    image: str | None = None

    def seen(self) -> np.ndarray:
        """Boolean mask ``(N,)`` of the points seen at this station."""
        return np.all(np.isfinite(self.points_px), axis=1)


@dataclass(frozen=True)
class Session:
    """A whole calibration session.

    Attributes
    ----------
    stations : tuple of Station
        The stations in file order.
    reference : str
        Name of the reference station that motions are measured from.
    length_unit : str
        ``"mm"`` or ``"m"``: the unit of every translation, and of the results.
    image_size : tuple of int
        ``(width, height)`` in pixels.
    point_names : tuple of str
        A label for each point (``"0"``, ``"1"``, ... unless the file names them).
    source : str or None
        The file the session was read from, for messages.
    setup : Setup
        Where the camera is mounted (eye-in-hand unless the file says ``setup: eye-to-hand``).
    written : WrittenPoses or None
        The poses as the file wrote them (None for a session made from arrays).
    """

    stations: tuple[Station, ...]
    reference: str
    length_unit: str
    image_size: tuple[int, int]
    point_names: tuple[str, ...] = field(default=())
    source: str | None = None
    setup: Setup = Setup.EYE_IN_HAND
    written: WrittenPoses | None = None

    def __post_init__(self):
        if not self.point_names:
            object.__setattr__(self, "point_names", tuple(str(k) for k in range(self.n_points)))

    @property
    def n_points(self) -> int:
        """Number of scene points."""
        return int(self.stations[0].points_px.shape[0]) if self.stations else 0

    @property
    def names(self) -> list[str]:
        """Station names in order."""
        return [station.name for station in self.stations]

    @property
    def reference_index(self) -> int:
        """Index of the reference station."""
        return self.names.index(self.reference)

    @property
    def T_base_flange(self) -> np.ndarray:
        """All recorded flange poses, ``(S, 4, 4)``."""
        return np.stack([station.T_base_flange for station in self.stations])

    @property
    def T_scene_mount(self) -> np.ndarray:
        """The camera's mount frame in the points' frame at every station, ``(S, 4, 4)``: ``T_base_flange``
        (eye-in-hand) or ``T_flange_base`` (eye-to-hand); see :func:`scene_mount_poses`."""
        return scene_mount_poses(self.T_base_flange, self.setup)

    @property
    def points_px(self) -> np.ndarray:
        """All image points, ``(S, N, 2)``, NaN where not seen."""
        return np.stack([station.points_px for station in self.stations])

    @classmethod
    def from_arrays(cls, T_base_flange: np.ndarray, points_px: np.ndarray, *, length_unit: str,
                    image_size: tuple[int, int], names: list[str] | None = None, reference: str | None = None,
                    point_names: tuple[str, ...] = (), images: list[str] | None = None,
                    source: str | None = None, setup: Setup | str = Setup.EYE_IN_HAND,
                    written: WrittenPoses | None = None) -> Session:
        """A session from stacked poses and points.

        Parameters
        ----------
        T_base_flange : numpy.ndarray, shape (S, 4, 4)
            Flange poses, translations in ``length_unit``.
        points_px : numpy.ndarray, shape (S, N, 2)
            Image points, NaN where not seen.
        length_unit : str
        image_size : tuple of int
            ``(width, height)``.
        names : list of str, optional
            Station names (default ``"0"``, ``"1"``, ...).
        reference : str, optional
            The reference station (default the first).
        point_names : tuple of str
        images : list of str, optional
            Image file of each station.
        source : str, optional
        setup : Setup or str
            ``eye-in-hand`` (default) or ``eye-to-hand``.
        written : WrittenPoses, optional
            The poses as a file wrote them.

        Raises
        ------
        InputError
            On what a session file would be refused for: shapes that do not match, a pose that is not a rigid
            transform (a non-orthonormal rotation, a last row other than ``[0, 0, 0, 1]``, NaN), an infinite
            image point, an unknown length unit, a bad image size, duplicate or unknown names. This is the one
            validation of a session: :func:`selfcal.io.session_file.load_session` checks the file's own fields
            and hands the arrays here.
        """
        label = source or "<session>"

        def fail(message: str) -> InputError:
            return InputError(f"{label}: {message}")

        T_base_flange = np.asarray(T_base_flange, dtype=float)
        points_px = np.asarray(points_px, dtype=float)
        if T_base_flange.ndim != 3 or T_base_flange.shape[1:] != (4, 4) or len(T_base_flange) == 0:
            raise fail(f"T_base_flange must be (S, 4, 4) with S >= 1 stations, got shape {T_base_flange.shape}")
        if points_px.ndim != 3 or points_px.shape[0] != len(T_base_flange) or points_px.shape[2] != 2:
            raise fail(f"points_px must be (S, N, 2) with S = {len(T_base_flange)} stations, got shape "
                       f"{points_px.shape}")
        names = [str(i) for i in range(len(T_base_flange))] if names is None else [str(n) for n in names]
        images = list(images) if images is not None else [None] * len(names)
        if len(names) != len(T_base_flange) or len(images) != len(names):
            raise fail(f"{len(names)} station names and {len(images)} images for {len(T_base_flange)} poses")
        _check_names(names, fail)
        _check_rigid(T_base_flange, names, fail)
        bad = np.isinf(points_px) | (np.abs(np.nan_to_num(points_px)) >= 1e300)
        if bad.any():
            station, point = np.argwhere(bad.any(axis=2))[0]
            raise fail(f"station {names[station]!r}, point {point}: {points_px[station, point].tolist()} is not a "
                       "pixel position; use NaN for a point that is not seen")
        if length_unit not in LENGTH_UNITS_IN_MM:
            raise fail(f"length_unit is {length_unit!r}; use one of {', '.join(LENGTH_UNITS_IN_MM)}")
        reach_m = np.abs(T_base_flange[:, :3, 3]).max(axis=1) * LENGTH_UNITS_IN_MM[length_unit] / 1000.0
        if (reach_m > MAX_REACH_M).any():
            station = int(np.argmax(reach_m > MAX_REACH_M))
            raise fail(f"station {names[station]!r}: the flange is {reach_m[station]:.3g} m from the base, beyond "
                       f"any robot (at most {MAX_REACH_M:g} m here); check the poses' values and their length unit")
        size = tuple(image_size) if isinstance(image_size, (list, tuple)) else ()
        if len(size) != 2 or not all(isinstance(v, (int, np.integer)) and not isinstance(v, bool)
                                     and 0 < v <= MAX_PIXELS for v in size):
            raise fail(f"image_size must be [width, height] in whole pixels (at most {MAX_PIXELS:.0e}), got "
                       f"{image_size!r}")
        reference = names[0] if reference is None else reference
        if not isinstance(reference, str) or reference not in names:
            raise fail(f"reference {reference!r} is not a station; the stations are {', '.join(names[:8])}"
                       + (" ..." if len(names) > 8 else ""))
        point_names = tuple(str(p) for p in point_names)
        if point_names and (len(point_names) != points_px.shape[1] or len(set(point_names)) != len(point_names)):
            raise fail(f"point_names must be {points_px.shape[1]} unique labels, one per point")
        unprintable = next((name for name in point_names if not name.isprintable() or not name.strip()), None)
        if unprintable is not None:
            raise fail(f"point name {unprintable!r} is empty or holds a control character; use printable characters")
        stations = tuple(Station(name, T_base_flange[i].copy(), points_px[i].copy(), images[i])
                         for i, name in enumerate(names))
        setup = Setup.parse(setup, f"{label}: setup")
        return cls(stations, reference, length_unit, (int(size[0]), int(size[1])), point_names, source, setup,
                   written)

    def label(self) -> str:
        """How messages name this session."""
        return self.source or "<session>"


def scene_mount_poses(T_base_flange: np.ndarray, setup: Setup) -> np.ndarray:
    """The camera's mount frame in the frame the points are fixed in, for recorded flange poses ``(..., 4, 4)``.

    Eye-in-hand the camera rides on the flange and the points stand in the base frame: ``T_scene_mount`` is
    ``T_base_flange`` itself. Eye-to-hand the camera stands in the base frame and the points ride on the flange:
    it is ``T_flange_base = inv(T_base_flange)``. Either way the camera at a station is at
    ``T_scene_camera = T_scene_mount @ T_mount_camera`` and sees ``inv(T_scene_camera) @ p_scene``: one set of
    equations, with ``T_flange_camera`` or ``T_base_camera`` as the mount (docs/conventions.md). The map is its
    own inverse; the result is a new array.
    """
    return invert_transform(T_base_flange) if Setup(setup) == Setup.EYE_TO_HAND else np.array(T_base_flange, dtype=float)


def _check_names(names: list[str], fail) -> None:
    """Refuse station names that are empty, unprintable or used twice, naming the first."""
    seen: set[str] = set()
    for index, name in enumerate(names):
        if not name.strip():
            raise fail(f"station #{index + 1}: every station needs a non-empty name")
        if not name.isprintable():
            raise fail(f"station #{index + 1}: the name {name!r} holds a control character; use printable characters")
        if name in seen:
            raise fail(f"station {name!r}: the name is used by two stations; station names must be unique")
        seen.add(name)


#: A flange farther than this from the base (metres) is a mistake in the poses (a gantry spans tens of metres;
#: millimetres read as metres put a robot's reach at a few kilometres, which the solvers name themselves).
MAX_REACH_M = 1e5


def _check_rigid(T: np.ndarray, names: list[str], fail) -> None:
    """Refuse poses ``(S, 4, 4)`` that are not rigid transforms, naming the first bad station."""
    R = T[:, :3, :3]
    with np.errstate(invalid="ignore"):
        error = np.abs(np.swapaxes(R, 1, 2) @ R - np.eye(3)).max(axis=(1, 2))
        det = np.linalg.det(np.nan_to_num(R))
    finite = np.all(np.isfinite(T), axis=(1, 2))
    last_row = np.all(np.abs(T[:, 3] - [0.0, 0.0, 0.0, 1.0]) <= 1e-9, axis=1)
    bad = ~finite | ~last_row | ~(error <= MATRIX_ORTHONORMALITY_TOLERANCE) | (det < 0)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        why = ("holds NaN or infinity" if not finite[i] else "has a last row other than [0, 0, 0, 1]"
               if not last_row[i] else f"has a rotation block that is not a rotation (|R^T R - I| = {error[i]:.2g}, "
               f"det = {det[i]:.4g})")
        raise fail(f"station {names[i]!r}: T_base_flange {why}; give rigid transforms, translation in the "
                   "session's length unit")
