"""The result of a calibration, as every method returns it: complete and immutable.

:class:`Calibration` holds typed sub-records: :class:`Residuals`, :class:`Uncertainty`, :class:`FitReport`,
:class:`Downweighted` observations and :class:`CalibrationWarning` with a :class:`WarningKind`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum
from typing import TYPE_CHECKING

import numpy as np

from selfcal.camera import Distortion, Intrinsics
from selfcal.geometry import invert_transform

if TYPE_CHECKING:
    from selfcal.session import Session


class Verdict(StrEnum):
    """How far a calibration can be trusted (see :mod:`selfcal.solvers.verdict`)."""

    GOOD = "good"
    POOR = "poor"
    FAILED = "failed"


class WarningKind(StrEnum):
    """What a warning is about, so that code can select warnings without reading their text."""

    REPEAT = "repeat"  # a station at the reference pose
    OUTSIDE_IMAGE = "outside-image"  # image points outside the image
    UNUSED_POINTS = "unused-points"  # points the method could not use
    BEHIND_CAMERA = "behind-camera"  # the solution puts points behind the camera
    NOISE_NOT_ESTIMATED = "noise-not-estimated"  # robot_noise="auto" could not separate a noise group
    PLAN = "plan"  # a questionable motion plan, with the accuracy the plan is predicted to reach
    OUTLIER = "outlier"  # an observation that fails the outlier test (left out, or left over)


@dataclass(frozen=True)
class CalibrationWarning:
    """A warning about a calibration: its kind and a message for a person."""

    kind: WarningKind
    message: str

    def __str__(self) -> str:
        return self.message


@dataclass(frozen=True)
class Uncertainty:
    """A covariance of the calibration parameters in reporting units.

    Attributes
    ----------
    names : tuple of str
        Parameter names; rotations carry ``_deg``.
    covariance : numpy.ndarray, shape (n, n)
    condition : float
        Condition number of the column-scaled normal matrix the covariance came from.
    """

    names: tuple[str, ...]
    covariance: np.ndarray
    condition: float

    @property
    def std(self) -> dict[str, float]:
        """Standard deviation of each parameter."""
        return dict(zip(self.names, np.sqrt(np.clip(np.diag(self.covariance), 0, None)).tolist()))

    def _block_norm(self, prefix: str) -> float:
        index = [i for i, n in enumerate(self.names) if n.startswith(prefix)]
        return float(np.sqrt(np.trace(self.covariance[np.ix_(index, index)])))

    @property
    def rotation_std_deg(self) -> float:
        """RMS of the hand-eye rotation angle error: sqrt of the trace of the rotation block, degrees."""
        return self._block_norm("rotation_")

    @property
    def translation_std(self) -> float:
        """RMS of the hand-eye translation error vector's length: sqrt of the trace of its block."""
        return self._block_norm("translation_")



@dataclass(frozen=True)
class ResidualStructure:
    """Structure in a refined fit's image residuals (:mod:`selfcal.solvers.residual_structure`).

    Attributes
    ----------
    radial_px : float
        The fitted radial trend at the largest observed distance from the principal point.
    radial_f : float
        Its F statistic (2 and ``M - 2`` degrees of freedom; about 1 without a trend).
    station_offset_px : float
        RMS of the stations' mean residual vectors (one coordinate).
    station_f : float
        Its F statistic (about 1 without per-station offsets; NaN with fewer than two stations of two
        observations).
    """

    radial_px: float
    radial_f: float
    station_offset_px: float
    station_f: float

    def as_dict(self) -> dict:
        return {"radial_px": self.radial_px, "radial_f": self.radial_f,
                "station_offset_px": self.station_offset_px, "station_f": self.station_f}


@dataclass(frozen=True)
class FitReport:
    """Facts about a refinement (method ``refined``).

    Attributes
    ----------
    converged : bool
    iterations : int
        Function evaluations.
    dof : int
        Degrees of freedom of the residuals.
    noise_estimate_px : float
        The image noise the residuals imply.
    pixel_noise_px : float
        The expected image noise the fit was weighted with.
    loss : str
    loss_scale_px : float
    skew : str
        ``"zero"`` or ``"free"``.
    distortion : str
        The distortion model.
    robot_noise : tuple of float or None
        ``(mm, deg)`` of the flange poses, when modelled.
    distortion_choice : str
        ``"given"``, or ``"auto"`` when the model was chosen from the data.
    distortion_scores : dict of str to float or None
        With ``auto``: each model's information criterion (lower is better).
    distortion_undetermined : tuple of str
        With ``auto``: the models left out because the data do not determine their coefficients.
    variance_components : dict of str to (float, float) or None
        With robot noise modelled: each observation group's (``pixel``, ``rotation``, ``position``) weighted
        squared residuals and redundancy; their ratio is the group's variance factor.
    noise_estimates : dict or None
        With ``robot_noise="auto"``: ``pixel_px``, ``position_mm``, ``rotation_deg`` estimated from the data,
        their standard errors (``*_std``; None where not estimated), and ``not_separable``, the groups kept at
        their start value.
    start : dict or None
        How the refinement was started: ``kind`` ``linear``, ``prior`` or ``global``; for ``global`` (no pure
        translations, no prior) the search's ``candidates``, ``finalists``, ``agreeing`` (finalists that
        reached the winner's calibration), ``gap`` (the best distinct optimum's RMS over the winner's) and
        ``ambiguous``.
    structure : ResidualStructure or None
        Structure in the image residuals that the model lacks (a radial trend, per-station offsets), for
        the verdict (:mod:`selfcal.solvers.residual_structure`).
    robust_noise_px : float
        The image noise the bulk of the residuals shows (their median length over that of a 2-D Gaussian's).
    suspects : tuple of Outlier
        With the linear loss: the observations of this fit that fail the outlier test, worst first.
    outliers : tuple of Outlier
        The observations left out before this fit (:mod:`selfcal.solvers.screening`).
    """

    converged: bool
    iterations: int
    dof: int
    noise_estimate_px: float
    pixel_noise_px: float
    loss: str
    loss_scale_px: float
    skew: str
    distortion: str
    robot_noise: tuple[float, float] | None
    distortion_choice: str = "given"
    distortion_scores: dict[str, float] | None = None
    distortion_undetermined: tuple[str, ...] = ()
    variance_components: dict[str, tuple[float, float]] | None = None
    noise_estimates: dict[str, float] | None = None
    structure: ResidualStructure | None = None
    start: dict | None = None
    robust_noise_px: float = float("nan")
    suspects: tuple = ()
    outliers: tuple = ()

    def automatic_settings(self) -> tuple[str, ...]:
        """One line for each setting chosen from the data, saying what was chosen and why."""
        lines = []
        if self.distortion_choice == "auto":
            scores = ", ".join(f"{model} {score:.6g}" for model, score in self.distortion_scores.items())
            undetermined = (f"; not determined by the data: {', '.join(self.distortion_undetermined)}"
                            if self.distortion_undetermined else "")
            lines.append(f"distortion model {self.distortion}, chosen automatically: the lowest information "
                         f"criterion of the models the data determine ({scores}{undetermined})")
        if self.noise_estimates:
            estimates, parts = self.noise_estimates, []
            for label, key, group in (("image px", "pixel_px", "pixel"), ("flange position mm", "position_mm", "position"),
                                      ("flange rotation deg", "rotation_deg", "rotation")):
                std = estimates[f"{key}_std"]
                how = (f" +- {std:.2g}" if std else " (not separable: the start value)"
                       if group in estimates["not_separable"] else " (at its floor: the data show less)")
                parts.append(f"{label} {estimates[key]:.3g}{how}")
            lines.append("noise estimated from the data (variance components): " + "; ".join(parts))
        if self.start and self.start["kind"] == "global":
            start, gap = self.start, self.start["gap"]
            lines.append(f"started by a global search (no pure translations, no prior): {start['candidates']} starts "
                         f"(24 axis-aligned mounts x fields of view), {start['agreeing']} of the {start['finalists']} "
                         "best reach this calibration; "
                         + ("no other optimum found" if gap is None else f"the next optimum's RMS is {gap:.3g} times this one's"))
        return tuple(lines)

    def as_dict(self) -> dict:
        """The fields by name, as the result file writes them."""
        return {"converged": self.converged, "iterations": self.iterations, "dof": self.dof,
                "noise_estimate_px": self.noise_estimate_px, "pixel_noise_px": self.pixel_noise_px,
                "loss": str(self.loss), "loss_scale_px": self.loss_scale_px, "skew": self.skew,
                "distortion": str(self.distortion),
                "robot_noise": None if self.robot_noise is None else list(self.robot_noise),
                "distortion_choice": self.distortion_choice, "distortion_scores": self.distortion_scores,
                "distortion_undetermined": list(self.distortion_undetermined),
                "variance_components": None if self.variance_components is None else {
                    group: {"weighted_squares": squares, "redundancy": redundancy}
                    for group, (squares, redundancy) in self.variance_components.items()},
                "noise_estimates": self.noise_estimates,
                "structure": None if self.structure is None else self.structure.as_dict(),
                "start": self.start, "automatic_settings": list(self.automatic_settings()),
                "robust_noise_px": self.robust_noise_px, "outliers": [o.as_dict() for o in self.outliers],
                "suspects": [o.as_dict() for o in self.suspects]}


@dataclass(frozen=True)
class Outlier:
    """An observation that fails the outlier test of :mod:`selfcal.solvers.outlier_test`.

    Attributes
    ----------
    station, point : str
    error_px : float
        Its estimated error when it was tested (its residual scaled back by its redundancy).
    statistic, critical : float
        Its test statistic and the critical value it exceeds.
    """

    station: str
    point: str
    error_px: float
    statistic: float
    critical: float

    def as_dict(self) -> dict:
        return {"station": self.station, "point": self.point, "error_px": self.error_px,
                "statistic": self.statistic, "critical": self.critical}


@dataclass(frozen=True)
class Downweighted:
    """An observation a robust loss down-weighted."""

    station: str
    point: str
    residual_px: float
    weight: float

    def as_dict(self) -> dict:
        return {"station": self.station, "point": self.point, "residual_px": self.residual_px,
                "weight": self.weight}


@dataclass(frozen=True)
class Residuals:
    """Reprojection residuals of a calibration, in pixels.

    Attributes
    ----------
    rms_px : float
        RMS over every image coordinate.
    max_px : float
        Largest residual vector length.
    per_station, per_point : dict of str to float
        RMS over each station's and each point's coordinates.
    count : int
        Number of observations (image points).
    """

    rms_px: float
    max_px: float
    per_station: dict[str, float]
    per_point: dict[str, float]
    count: int

    @classmethod
    def from_observations(cls, residual_px: np.ndarray, station: np.ndarray, point: np.ndarray,
                          session: Session) -> Residuals:
        """Summarise residuals ``(M, 2)`` of observations at ``station (M,)``, ``point (M,)`` indices."""
        squared = np.sum(residual_px**2, axis=1)

        def rms_by(index, names):
            counts = np.bincount(index, minlength=len(names))
            sums = np.bincount(index, weights=squared, minlength=len(names))
            return {names[i]: float(np.sqrt(sums[i] / counts[i] / 2)) for i in np.flatnonzero(counts)}

        return cls(rms_px=float(np.sqrt(squared.mean() / 2)), max_px=float(np.sqrt(squared.max())),
                   per_station=rms_by(station, session.names), per_point=rms_by(point, session.point_names),
                   count=int(len(squared)))


@dataclass(frozen=True)
class Calibration:
    """Camera intrinsics and hand-eye transform estimated from one session.

    :func:`selfcal.solvers.calibrate` returns it complete (residuals, plan warnings and verdict filled in);
    a method returns it without the verdict, and ``dataclasses.replace`` adds what comes after.

    Attributes
    ----------
    method : str
        The method that produced it.
    intrinsics : Intrinsics
    T_flange_camera : numpy.ndarray, shape (4, 4)
        Camera pose in the flange frame (``p_flange = T_flange_camera @ p_camera``), translation in
        ``length_unit``.
    length_unit : str
    reference : str
        The reference station.
    motion_groups : dict of str to tuple of str
        Station names by motion kind: ``translations``, ``rotations``, ``general`` and ``repeats``
        (stations at the reference pose).
    warnings : tuple of CalibrationWarning
    distortion : Distortion
        Estimated lens distortion (OpenCV's model; ``none`` for the linear methods).
    uncertainty : Uncertainty or None
        Covariance of the calibration parameters (method ``refined``).
    residuals : Residuals or None
        Reprojection residuals.
    downweighted : tuple of Downweighted
        Observations a robust loss down-weighted, largest first.
    points_base : numpy.ndarray or None, shape (N, 3)
        Estimated scene points in the base frame (NaN for points the method could not place).
    fit : FitReport or None
        Facts about the refinement (method ``refined``).
    verdict : Verdict or None
        ``good``, ``poor`` or ``failed`` (None until judged).
    verdict_reasons : tuple of str
    """

    method: str
    intrinsics: Intrinsics
    T_flange_camera: np.ndarray
    length_unit: str
    reference: str
    motion_groups: dict[str, tuple[str, ...]]
    warnings: tuple[CalibrationWarning, ...] = ()
    distortion: Distortion = field(default_factory=Distortion)
    uncertainty: Uncertainty | None = None
    residuals: Residuals | None = None
    downweighted: tuple[Downweighted, ...] = ()
    points_base: np.ndarray | None = None
    fit: FitReport | None = None
    verdict: Verdict | None = None
    verdict_reasons: tuple[str, ...] = ()

    @property
    def K(self) -> np.ndarray:
        """The 3x3 camera matrix."""
        return self.intrinsics.K

    @property
    def T_camera_flange(self) -> np.ndarray:
        """The paper's ``(Rm, pm)``: ``X_camera = Rm X_flange + pm``."""
        return invert_transform(self.T_flange_camera)
