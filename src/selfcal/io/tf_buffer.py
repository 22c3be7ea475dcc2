"""A tf tree of recorded transforms (ROS's /tf and /tf_static), looked up at any instant by interpolation.

Each frame has one parent. A static transform holds at every instant; a dynamic one is interpolated between
the two records around the instant asked (linearly in translation, along the shortest rotation in
orientation), and refused when the nearest record is farther than a tolerance (the tf was not recorded then)
or the instant lies outside the records.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from selfcal.errors import InputError
from selfcal.geometry import make_transform


@dataclass
class _Edge:
    static: bool
    stamps_ns: list[int] = field(default_factory=list)
    transforms: list[np.ndarray] = field(default_factory=list)
    _sorted: tuple | None = None

    def add(self, stamp_ns: int, T: np.ndarray) -> None:
        self.stamps_ns.append(stamp_ns)
        self.transforms.append(T)
        self._sorted = None

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        if self._sorted is None:
            order = np.argsort(self.stamps_ns, kind="stable")
            self._sorted = (np.asarray(self.stamps_ns, dtype=np.int64)[order], np.stack(self.transforms)[order])
        return self._sorted


class TfBuffer:
    """Recorded transforms ``T_parent_child`` by child frame.

    Parameters
    ----------
    tolerance_s : float
        Largest gap between an instant and the nearest record of a dynamic transform.
    """

    def __init__(self, tolerance_s: float = 0.05):
        self.tolerance_ns = int(round(tolerance_s * 1e9))
        self._parent: dict[str, str] = {}
        self._edges: dict[str, _Edge] = {}

    def add(self, parent: str, child: str, stamp_ns: int, T_parent_child: np.ndarray, *, static: bool) -> None:
        """Record one transform (frame names without a leading slash)."""
        parent, child = parent.lstrip("/"), child.lstrip("/")
        known = self._parent.get(child)
        if known is not None and known != parent:
            raise InputError(f"the tf frame {child!r} has two parents, {known!r} and {parent!r}; a tf tree gives each "
                             "frame one")
        self._parent[child] = parent
        edge = self._edges.setdefault(child, _Edge(static))
        edge.static = edge.static and static
        edge.add(stamp_ns, np.asarray(T_parent_child, dtype=float))

    @property
    def frames(self) -> list[str]:
        return sorted(set(self._parent) | set(self._parent.values()))

    def chain(self, target: str, source: str) -> list[str]:
        """The frames from ``source`` up to ``target`` (child frames, each with its parent next)."""
        chain, frame = [], source
        while frame != target:
            if frame not in self._parent:
                raise InputError(f"the tf tree has no path from {source!r} up to {target!r}; its frames are "
                                 f"{', '.join(self.frames) or 'none'} (check --base-frame and --flange-frame)")
            if frame in chain:  # a frame that is its own ancestor: a damaged recording, not a tree
                raise InputError(f"the tf frames from {source!r} up to {target!r} run in a loop ("
                                 f"{' -> '.join([*chain[chain.index(frame):], frame])}): the recording is no tf tree")
            chain.append(frame)
            frame = self._parent[frame]
        return chain

    def lookup(self, target: str, source: str, stamp_ns: int) -> np.ndarray | None:
        """``T_target_source`` at ``stamp_ns``, or None when a dynamic link was not recorded near then."""
        T = np.eye(4)
        for child in self.chain(target, source):
            link = self._at(self._edges[child], stamp_ns)
            if link is None:
                return None
            T = link @ T
        return T

    def _at(self, edge: _Edge, stamp_ns: int) -> np.ndarray | None:
        stamps, transforms = edge.arrays()
        if edge.static:
            return transforms[-1]
        after = int(np.searchsorted(stamps, stamp_ns))
        if after < len(stamps) and stamps[after] == stamp_ns:
            return transforms[after]
        if after == 0 or after == len(stamps):
            return None
        t0, t1 = stamps[after - 1], stamps[after]
        if min(stamp_ns - t0, t1 - stamp_ns) > self.tolerance_ns:
            return None
        share = (stamp_ns - t0) / (t1 - t0)
        rotations = Rotation.from_matrix(transforms[after - 1:after + 1, :3, :3])
        rotation = Slerp([0.0, 1.0], rotations)([share]).as_matrix()[0]
        translation = (1 - share) * transforms[after - 1, :3, 3] + share * transforms[after, :3, 3]
        return make_transform(rotation, translation)

    def speed(self, target: str, source: str, stamp_ns: int, half_window_s: float = 0.05) -> tuple[float, float] | None:
        """The speed of ``source`` in ``target`` around ``stamp_ns``: (length per second, degrees per second),
        from the transforms ``half_window_s`` before and after (None where they are not recorded)."""
        window = int(round(half_window_s * 1e9))
        before = self.lookup(target, source, stamp_ns - window)
        after = self.lookup(target, source, stamp_ns + window)
        if before is None or after is None:
            return None
        linear = np.linalg.norm(after[:3, 3] - before[:3, 3]) / (2 * half_window_s)
        angle = Rotation.from_matrix(before[:3, :3].T @ after[:3, :3]).magnitude()
        return float(linear), float(np.degrees(angle) / (2 * half_window_s))
