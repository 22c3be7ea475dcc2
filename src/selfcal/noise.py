"""The noise a calibration is weighted with, as one value: the image noise, the robot's pose noise, the loss.

The robot's pose noise is given in one set of units everywhere, whatever a session's or a command's length unit:
millimetres for the position, degrees for the rotation (:class:`RobotNoise`). It is parsed once where it
enters (the command line, :class:`~selfcal.solvers.options.RefineOptions`, the planner) and converted once, to
the reprojection model's units (the session's length unit and radians), by :meth:`RobotNoise.sigmas`.

>>> noise = RobotNoise.parse("0.5,0.05")
>>> noise
RobotNoise(position_mm=0.5, rotation_deg=0.05)
>>> [round(v, 8) for v in noise.sigmas("m")]
[0.0005, 0.00087266]
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from selfcal._compat import StrEnum
from selfcal.errors import InputError, parse_choice
from selfcal.units import mm_to_length

#: Default expected image noise (px) used to weigh residuals and to judge them.
PIXEL_NOISE_PX = 0.5
#: The robot noise (and, with it, the image noise) estimated from the data.
AUTO = "auto"


class Loss(StrEnum):
    """Losses of the refinement (scipy's names)."""

    LINEAR = "linear"
    HUBER = "huber"
    SOFT_L1 = "soft_l1"
    CAUCHY = "cauchy"

    @classmethod
    def parse(cls, value) -> Loss:
        return parse_choice(cls, value, "loss")


#: The largest robot noise one can state: far beyond any robot (poses that bad are a mistake, which the
#: verdict names), yet small enough to weigh a pose by.
MAX_ROBOT_NOISE_MM, MAX_ROBOT_NOISE_DEG = 1e6, 180.0


@dataclass(frozen=True)
class RobotNoise:
    """The noise of the recorded flange poses: the standard deviation of each position coordinate and of the
    rotation about each axis.

    Attributes
    ----------
    position_mm : float
        Millimetres, whatever the session's length unit.
    rotation_deg : float
    """

    position_mm: float
    rotation_deg: float

    def __post_init__(self):
        values = (self.position_mm, self.rotation_deg)
        limits = (MAX_ROBOT_NOISE_MM, MAX_ROBOT_NOISE_DEG)
        if not all(isinstance(v, (int, float, np.floating, np.integer)) and not isinstance(v, bool) and 0 < v <= limit
                   for v, limit in zip(values, limits)):
            raise InputError(f"robot noise must be two positive numbers (mm, deg; at most {MAX_ROBOT_NOISE_MM:g} mm "
                             f"and {MAX_ROBOT_NOISE_DEG:g} deg), {AUTO} or none, got {self.position_mm!r}, "
                             f"{self.rotation_deg!r}")
        object.__setattr__(self, "position_mm", float(self.position_mm))
        object.__setattr__(self, "rotation_deg", float(self.rotation_deg))

    @classmethod
    def parse(cls, value) -> RobotNoise | str | None:
        """A robot noise from ``"MM,DEG"``, a ``(mm, deg)`` pair or a :class:`RobotNoise`; :data:`AUTO` from
        ``"auto"``; None from ``"none"`` or None. Raises :class:`~selfcal.errors.InputError` otherwise."""
        if value is None or isinstance(value, cls):
            return value
        if isinstance(value, str):
            text = value.strip()
            if text in ("none", AUTO):
                return None if text == "none" else AUTO
            parts = text.split(",")
        else:
            try:
                parts = list(value)
            except TypeError:
                parts = [value]
        try:
            mm, deg = (float(v) for v in parts)
        except (TypeError, ValueError):
            raise InputError(f"robot noise {value!r}: write MM,DEG (position in mm, rotation in deg, for example "
                             f"0.5,0.05), {AUTO} or none") from None
        return cls(mm, deg)

    def sigmas(self, length_unit: str) -> tuple[float, float]:
        """``(position in length_unit, rotation in radians)``: the reprojection model's units."""
        return mm_to_length(self.position_mm, length_unit), float(np.radians(self.rotation_deg))

    def __str__(self) -> str:
        return f"{self.position_mm:.3g} mm, {self.rotation_deg:.3g} deg"


@dataclass(frozen=True)
class NoiseModel:
    """How the observations of a calibration are weighted.

    Attributes
    ----------
    pixel_px : float
        Expected standard deviation of each image coordinate.
    robot : RobotNoise, "auto" or None
        The recorded poses' noise; :data:`AUTO`: estimated from the data (with the image noise); None: exact.
    loss : Loss
        Robust loss of the image residuals, of scale ``loss_scale_px``.
    loss_scale_px : float
    """

    pixel_px: float = PIXEL_NOISE_PX
    robot: RobotNoise | str | None = None
    loss: Loss = Loss.LINEAR
    loss_scale_px: float = 1.0

    def __post_init__(self):
        if not 0 < self.pixel_px < np.inf:
            raise InputError(f"the expected pixel noise must be positive and finite, got {self.pixel_px}")
        object.__setattr__(self, "robot", RobotNoise.parse(self.robot))
        object.__setattr__(self, "loss", Loss.parse(self.loss))
        if not 0 < self.loss_scale_px < np.inf:
            raise InputError(f"the loss scale must be positive and finite, got {self.loss_scale_px}")

    @property
    def estimated(self) -> bool:
        """Whether the robot's (and the image) noise is to be estimated from the data."""
        return self.robot == AUTO
