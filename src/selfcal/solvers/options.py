"""The options of the calibration methods, as typed values checked once when they are made.

Every method has the signature ``(session, plan, options) -> Calibration``; :class:`Options` holds what every
method shares (the expected image noise, the station classification tolerances, the verdict thresholds),
:class:`RefineOptions` adds what only ``refined`` has.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np

from selfcal.camera import Distortion, DistortionModel
from selfcal.errors import InputError
from selfcal.motions import Tolerances
from selfcal.noise import AUTO, PIXEL_NOISE_PX, Loss, NoiseModel, RobotNoise
from selfcal.result import Method
from selfcal.solvers.judge.verdict import Thresholds

#: Folds of the cross-validation by station (:mod:`selfcal.solvers.refined.crossval`); fewer with fewer stations.
FOLDS = 5

@dataclass(frozen=True)
class Prior:
    """A starting point for refinement: intrinsics, hand-eye transform (session length unit; ``T_flange_camera``,
    or ``T_base_camera`` for an eye-to-hand session) and, optionally, the lens distortion (its coefficients that
    the refined model does not carry are dropped)."""

    K: np.ndarray
    T_mount_camera: np.ndarray
    distortion: Distortion = field(default_factory=Distortion)


@dataclass(frozen=True)
class Options:
    """What every method takes.

    Attributes
    ----------
    pixel_noise_px : float
        Expected image noise: for the verdict, the plan diagnostics and (method ``refined``) the weights.
    tolerances : Tolerances
        Station classification tolerances.
    thresholds : Thresholds
        When the verdict is ``poor`` or ``failed``.
    folds : int or None
        Folds of the cross-validation by station that predicts the error at a new pose (and, with automatic
        settings, chooses them); None: no cross-validation (no prediction, automatic settings chosen in-sample).
    """

    pixel_noise_px: float = PIXEL_NOISE_PX
    tolerances: Tolerances = field(default_factory=Tolerances)
    thresholds: Thresholds = field(default_factory=Thresholds)
    folds: int | None = FOLDS

    def __post_init__(self):
        if not 0 < self.pixel_noise_px < np.inf:
            raise InputError(f"the expected pixel noise must be positive and finite, got {self.pixel_noise_px}")
        if self.folds is not None and (isinstance(self.folds, bool) or not isinstance(self.folds, (int, np.integer))
                                       or self.folds < 2):
            raise InputError(f"folds must be a whole number of at least 2 (or None: no cross-validation), got {self.folds!r}")


#: ``RefineOptions.distortion`` value: choose the lens model from the data.
AUTO_DISTORTION = "auto"
#: ``RefineOptions.robot_noise`` value: estimate the image and robot noise from the data.
AUTO_ROBOT_NOISE = AUTO


@dataclass(frozen=True)
class RefineOptions(Options):
    """The options of method ``refined``.

    Attributes
    ----------
    skew : bool
        Whether the skew is estimated (else fixed at 0).
    distortion : DistortionModel or "auto"
        Lens distortion coefficients to estimate (OpenCV's model), or ``"auto"`` (the default): the model
        the data support, chosen by :mod:`selfcal.solvers.refined.lens`.
    loss : Loss
        Robust loss; ``loss_scale_px`` is its scale in pixels.
    loss_scale_px : float
    robot_noise : RobotNoise, "auto" or None
        The recorded flange poses' noise (:class:`~selfcal.noise.RobotNoise`: millimetres and degrees, whatever
        the session's length unit; a ``(mm, deg)`` pair or ``"MM,DEG"`` is read as one); each station's pose then
        gets a correction with a Gaussian prior, and the covariance includes that noise. ``"auto"`` (the
        default): it and the image noise estimated from the data (:mod:`selfcal.solvers.refined.noise`); None
        (or ``"none"``): the poses taken as exact.
    prior : Prior or None
        Start from these intrinsics and hand-eye transform instead of the linear method.
    """

    skew: bool = False
    distortion: DistortionModel | str = AUTO_DISTORTION
    loss: Loss = Loss.LINEAR
    loss_scale_px: float = 1.0
    robot_noise: RobotNoise | str | None = AUTO_ROBOT_NOISE
    prior: Prior | None = None

    @classmethod
    def of(cls, options: Options) -> RefineOptions:
        """``options`` itself, or the refined defaults with the shared fields of plain :class:`Options`."""
        if isinstance(options, cls):
            return options
        return cls(pixel_noise_px=options.pixel_noise_px, tolerances=options.tolerances, thresholds=options.thresholds,
                   folds=options.folds)

    def __post_init__(self):
        super().__post_init__()
        if self.distortion != AUTO_DISTORTION:
            try:
                object.__setattr__(self, "distortion", DistortionModel.parse(self.distortion))
            except InputError as error:
                raise InputError(f"{error} or {AUTO_DISTORTION} (chosen from the data)") from None
        if not isinstance(self.skew, (bool, np.bool_)):
            raise InputError(f"skew must be True (estimated) or False (fixed at 0), got {self.skew!r}")
        noise = self.noise  # the noise parsed once: the loss, its scale and the robot's noise checked
        object.__setattr__(self, "loss", noise.loss)
        object.__setattr__(self, "robot_noise", noise.robot)

    @property
    def noise(self) -> NoiseModel:
        """The noise the observations are weighted with."""
        return NoiseModel(self.pixel_noise_px, self.robot_noise, self.loss, self.loss_scale_px)


#: The options type of each method.
OPTIONS = {Method.SUN2017: Options, Method.LINEAR: Options, Method.REFINED: RefineOptions}


def options_for(method: Method, **values) -> Options:
    """The options of ``method`` from keyword values (an :class:`InputError` for one it does not take)."""
    kind = OPTIONS[method]
    known = {f.name for f in fields(kind)}
    unknown = sorted(set(values) - known)
    if unknown:
        raise InputError(f"method {method} takes no option {', '.join(unknown)}; its options are "
                         f"{', '.join(sorted(known))}")
    return kind(**values)
