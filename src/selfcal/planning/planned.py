"""A finished plan: the designed stations named, as a session to fill in, and the record of how it was made."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from threadpoolctl import threadpool_limits

from selfcal.planning.candidates import Bounds
from selfcal.planning.design import Design, meets, plan_design, smallest_design
from selfcal.planning.guesses import Guesses
from selfcal.planning.information import Target, reported_std
from selfcal.planning.linear_prediction import sun2017_covariances
from selfcal.session import Session, scene_mount_poses
from selfcal.solvers.engine.model import ModelSpec
from selfcal.units import mm_to_length

#: Station name prefix of each kind.
PREFIX = {"translation": "t", "general": "r"}


@dataclass(frozen=True)
class Plan:
    """Planned stations and what they predict.

    Attributes
    ----------
    design : Design
    guesses : Guesses
    bounds : Bounds
    protocol : str
    target : Target
    target_met : bool or None
        With a target search: whether the plan meets it (None without one).
    sun2017_std : dict or None
        The sun2017 protocol: the paper's method's standard errors, linearised.
    """

    design: Design
    guesses: Guesses
    bounds: Bounds
    protocol: str
    target: Target
    target_met: bool | None = None
    sun2017_std: dict | None = None

    @property
    def names(self) -> list[str]:
        """``ref``, then ``t1, t2, ...`` for translations and ``r1, r2, ...`` for rotating motions."""
        counts: dict[str, int] = {}
        names = []
        for kind in self.design.kinds:
            if kind == "reference":
                names.append("ref")
                continue
            prefix = PREFIX[kind]
            counts[prefix] = counts.get(prefix, 0) + 1
            names.append(f"{prefix}{counts[prefix]}")
        return names

    def session(self, length_unit: str, point_names: tuple[str, ...] = ()) -> Session:
        """The plan as a session of the robot's flange poses in ``length_unit`` whose points are not yet filled
        (NaN)."""
        poses = scene_mount_poses(self.design.T_scene_mount, self.guesses.setup)
        poses[:, :3, 3] = mm_to_length(poses[:, :3, 3], length_unit)
        S, N = len(poses), len(self.guesses.points_camera)
        return Session.from_arrays(poses, np.full((S, N, 2), np.nan), length_unit=length_unit,
                                   image_size=self.guesses.image_size, names=self.names, point_names=point_names,
                                   setup=self.guesses.setup)


def make_plan(guesses: Guesses, bounds: Bounds, spec: ModelSpec, target: Target, *, protocol: str = "free",
              stations: int = 12, search_target: bool = False, max_stations: int = 40,
              rng: np.random.Generator | None = None) -> Plan:
    """Plan the stations (:func:`~selfcal.planning.design.plan_design`); with ``search_target`` the fewest
    free-design stations up to ``max_stations`` that meet ``target``."""
    with threadpool_limits(1, user_api="blas"):  # small matrices: threads cost more than they bring
        return _make_plan(guesses, bounds, spec, target, protocol, stations, search_target, max_stations, rng)


def _make_plan(guesses, bounds, spec, target, protocol, stations, search_target, max_stations, rng) -> Plan:
    met = None
    if search_target and protocol == "free":
        design, met = smallest_design(guesses, bounds, spec, target, max_stations=max_stations)
    else:
        design = plan_design(guesses, bounds, spec, target, stations=stations, protocol=protocol, rng=rng)
        if search_target:
            met = meets(design.std, target)
    sun2017_std = None
    if protocol == "sun2017":
        covariance = sun2017_covariances(guesses, design.T_scene_mount[None], list(design.kinds),
                                         spec.pixel_noise_px)[0]
        sun2017_std = reported_std(covariance, ModelSpec(skew=True))
    return Plan(design, guesses, bounds, protocol, target, met, sun2017_std)
