"""The calibration session: robot stations, each with a flange pose and the image points seen there.

This module is the in-memory model only; reading and writing files is :mod:`selfcal.io.session_file`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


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
    """

    stations: tuple[Station, ...]
    reference: str
    length_unit: str
    image_size: tuple[int, int]
    point_names: tuple[str, ...] = field(default=())
    source: str | None = None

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
        """All flange poses, ``(S, 4, 4)``."""
        return np.stack([station.T_base_flange for station in self.stations])

    @property
    def points_px(self) -> np.ndarray:
        """All image points, ``(S, N, 2)``, NaN where not seen."""
        return np.stack([station.points_px for station in self.stations])

    @classmethod
    def from_arrays(cls, T_base_flange: np.ndarray, points_px: np.ndarray, *, length_unit: str,
                    image_size: tuple[int, int], names: list[str] | None = None, reference: str | None = None,
                    point_names: tuple[str, ...] = (), images: list[str] | None = None,
                    source: str | None = None) -> Session:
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
        """
        names = list(names) if names is not None else [str(i) for i in range(len(T_base_flange))]
        images = list(images) if images is not None else [None] * len(names)
        stations = tuple(Station(name, np.asarray(T_base_flange[i], dtype=float), np.asarray(points_px[i], dtype=float),
                                 images[i]) for i, name in enumerate(names))
        return cls(stations, names[0] if reference is None else reference, length_unit, tuple(image_size),
                   tuple(point_names), source)

    def label(self) -> str:
        """How messages name this session."""
        return self.source or "<session>"
