"""Monte-Carlo trials of the calibration methods on a simulated world.

Errors are signed, estimate minus truth: intrinsics in pixels; the hand-eye rotation as the rotation
vector of ``R_true^T R_est`` about the camera axes (degrees) and its angle; the hand-eye translation
(camera position in the flange frame) per axis and as a length. The same quantities are what
:class:`~selfcal.solvers.uncertainty.Uncertainty` reports, so errors, standard errors and the Cramér-Rao
bound line up parameter by parameter.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from selfcal.errors import SelfcalError
from selfcal.result import Calibration
from selfcal.sim.world import World
from selfcal.solvers import METHODS
from selfcal.solvers.uncertainty import Uncertainty, cramer_rao_bound

#: Scalar parameters compared with standard errors and the bound.
SCALARS = ("fu", "fv", "skew", "u0", "v0", "rotation_x_deg", "rotation_y_deg", "rotation_z_deg",
           "translation_x", "translation_y", "translation_z")
#: Every reported quantity: the scalars, the rotation angle and the translation length.
QUANTITIES = (*SCALARS, "rotation_deg", "translation")


def errors_of(K: np.ndarray, T_flange_camera: np.ndarray, world: World) -> dict[str, float]:
    """Signed errors of an estimate ``(K, T_flange_camera)`` against the world's truth (module docstring)."""
    truth = world.K
    errors = {"fu": K[0, 0] - truth[0, 0], "fv": K[1, 1] - truth[1, 1], "skew": K[0, 1] - truth[0, 1],
              "u0": K[0, 2] - truth[0, 2], "v0": K[1, 2] - truth[1, 2]}
    rotvec = Rotation.from_matrix(world.T_flange_camera[:3, :3].T @ T_flange_camera[:3, :3]).as_rotvec(degrees=True)
    translation = T_flange_camera[:3, 3] - world.T_flange_camera[:3, 3]
    for axis, r, t in zip("xyz", rotvec, translation):
        errors[f"rotation_{axis}_deg"], errors[f"translation_{axis}"] = float(r), float(t)
    errors["rotation_deg"] = float(np.linalg.norm(rotvec))
    errors["translation"] = float(np.linalg.norm(translation))
    return {name: float(value) for name, value in errors.items()}


def calibration_errors(calibration: Calibration, world: World) -> dict[str, float]:
    """Signed errors of a calibration against the world's truth (see the module docstring)."""
    return errors_of(calibration.K, calibration.T_flange_camera, world)


def bound_of(bound: Uncertainty) -> dict[str, float]:
    """The bound's standard deviation of every quantity (``rotation_deg`` and ``translation`` as RMS)."""
    return {**bound.std, "rotation_deg": bound.rotation_std_deg, "translation": bound.translation_std}


@dataclass
class TrialResults:
    """Errors (and, where the method reports them, standard errors) of one method over the trials."""

    errors: list[dict[str, float]] = field(default_factory=list)
    std_errors: list[dict[str, float]] = field(default_factory=list)
    failures: int = 0

    def array(self, name: str) -> np.ndarray:
        return np.array([e[name] for e in self.errors])

    def rms(self, name: str) -> float:
        return float(np.sqrt(np.mean(self.array(name) ** 2)))

    def share_within_one_std(self, name: str) -> float:
        """Share of trials whose error lies within one reported standard error."""
        errors = self.array(name)
        std = np.array([s[name] for s in self.std_errors])
        return float(np.mean(np.abs(errors) <= std))


def run_trials(world: World, *, methods: dict[str, dict], trials: int, rng: np.random.Generator,
               image_noise_px: float = 0.0, motion_noise_mm: float = 0.0,
               rotation_noise_deg: float = 0.0) -> dict[str, TrialResults]:
    """Simulate ``trials`` noisy sessions of ``world`` and calibrate each with every method.

    Parameters
    ----------
    world : World
    methods : dict
        Method name to its options, e.g. ``{"refined": {"skew": "free"}}``.
    trials : int
    rng : numpy.random.Generator
    image_noise_px, motion_noise_mm, rotation_noise_deg : float
        Noise of each trial (see :meth:`World.to_session`).

    Returns
    -------
    dict of str to TrialResults
        A trial that a method refuses (degenerate under that noise) counts as a failure.
    """
    results = {name: TrialResults() for name in methods}
    for _ in range(trials):
        session = world.to_session(rng=rng, image_noise_px=image_noise_px, motion_noise_mm=motion_noise_mm,
                                   rotation_noise_deg=rotation_noise_deg)
        for name, options in methods.items():
            try:
                calibration = METHODS[name](session, **options)
            except SelfcalError:
                results[name].failures += 1
                continue
            results[name].errors.append(calibration_errors(calibration, world))
            if calibration.uncertainty is not None:
                u = calibration.uncertainty
                results[name].std_errors.append({**u.std, "rotation_deg": u.rotation_std_deg,
                                                 "translation": u.translation_std})
    return results


def world_bound(world: World, *, image_noise_px: float, skew: bool = True,
                robot_noise: tuple[float, float] | None = None) -> dict[str, float]:
    """The Cramér-Rao bound of a world's geometry for every quantity (robot noise in mm and radians)."""
    return bound_of(cramer_rao_bound(world.K, world.T_flange_camera, world.points_base, world.T_base_flange,
                                     pixel_noise_px=image_noise_px, skew=skew, robot_noise=robot_noise))
