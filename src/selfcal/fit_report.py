"""What method ``refined`` reports about its fit: one typed record per stage of its pipeline
(:mod:`selfcal.solvers.refined.pipeline`), gathered in :class:`FitReport`.

Every record here is a frozen dataclass of plain types; its JSON form (the ``fit`` block of a result file) is
generated from its fields by :mod:`selfcal.records`.
"""

from __future__ import annotations

from dataclasses import dataclass

from selfcal._compat import StrEnum
from selfcal.camera import DistortionModel
from selfcal.noise import Loss, RobotNoise
from selfcal.records import from_plain, to_plain


class StartKind(StrEnum):
    """Where the refinement began."""

    LINEAR = "linear"  # method linear's solution
    PRIOR = "prior"  # the user's priors
    GLOBAL = "global"  # the global search (no pure translations, no prior)


@dataclass(frozen=True)
class StartReport:
    """How the refinement was started (:mod:`selfcal.solvers.refined.global_start` for ``global``).

    Attributes
    ----------
    kind : StartKind
    candidates, finalists, agreeing : int or None
        The global search's starts screened, the best of them fitted to convergence, and those that reached the
        winner's calibration.
    gap : float or None
        The best distinct optimum's RMS over the winner's (None when every finalist agreed).
    ambiguous : bool
        Whether the gap is small enough that the global optimum is not certain.
    """

    kind: StartKind
    candidates: int | None = None
    finalists: int | None = None
    agreeing: int | None = None
    gap: float | None = None
    ambiguous: bool = False


@dataclass(frozen=True)
class LensChoice:
    """The lens model chosen from the data (``distortion="auto"``, :mod:`selfcal.solvers.refined.lens`).

    Attributes
    ----------
    chosen : DistortionModel
    scores : dict of str to float
        Each candidate model's information criterion (lower is better), by model name.
    undetermined : tuple of DistortionModel
        The candidates whose coefficients the data do not determine (not eligible).
    """

    chosen: DistortionModel
    scores: dict[str, float]
    undetermined: tuple[DistortionModel, ...] = ()


@dataclass(frozen=True)
class NoiseEstimate:
    """The image and robot noise estimated from the data (``robot_noise="auto"``,
    :mod:`selfcal.solvers.refined.noise`).

    Attributes
    ----------
    pixel_px, position_mm, rotation_deg : float
    pixel_px_std, position_mm_std, rotation_deg_std : float or None
        Their standard errors; None where the group was not estimated.
    not_separable : tuple of str
        The groups (``pixel``, ``position``, ``rotation``) the data cannot separate from the rest: kept at
        their start value.
    """

    pixel_px: float
    position_mm: float
    rotation_deg: float
    pixel_px_std: float | None = None
    position_mm_std: float | None = None
    rotation_deg_std: float | None = None
    not_separable: tuple[str, ...] = ()

    @property
    def robot(self) -> RobotNoise:
        return RobotNoise(self.position_mm, self.rotation_deg)


@dataclass(frozen=True)
class VarianceComponent:
    """One observation group's share of a robot-noise fit: its weighted squared residuals and its redundancy
    (their ratio is the group's variance factor)."""

    weighted_squares: float
    redundancy: float


@dataclass(frozen=True)
class ResidualStructure:
    """Structure in a refined fit's image residuals (:mod:`selfcal.solvers.judge.residual_structure`).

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


@dataclass(frozen=True)
class Outlier:
    """An observation that fails the outlier test of :mod:`selfcal.solvers.refined.outlier_test`.

    Attributes
    ----------
    station, point : str
    error_px : float
        Its estimated error when it was tested (its residual scaled back by its redundancy).
    statistic, critical : float
        Its test statistic and the critical value it exceeds (NaN when a robust fit named it).
    """

    station: str
    point: str
    error_px: float
    statistic: float
    critical: float


@dataclass(frozen=True)
class Prediction:
    """How well a calibration predicts stations it was not fitted on: cross-validation by station
    (:mod:`selfcal.solvers.refined.crossval`). Each fold calibrates on the other stations, locates the points
    from them alone and predicts every held-out observation from its recorded pose (no pose correction exists
    for a new pose).

    Attributes
    ----------
    rms_px : float
        RMS of the held-out image residuals (one coordinate): the expected error at a new pose.
    rms_px_std : float
        Its standard error (the stations as the sampling units).
    distance_mm : float
        RMS distance of each point, as the other stations locate it, from the ray of its held-out observation: how
        far off a point located at a new pose would be, in millimetres.
    per_station, per_point : dict of str to float
        The held-out RMS by station and by point (px).
    folds : int
    predicted, unpredicted : int
        Held-out observations predicted, and those of points the other stations could not place.
    """

    rms_px: float
    rms_px_std: float
    distance_mm: float
    per_station: dict[str, float]
    per_point: dict[str, float]
    folds: int
    predicted: int
    unpredicted: int = 0


@dataclass(frozen=True)
class Candidate:
    """One setting the automatic choice tried: a lens model and a robot noise (None: exact poses).

    Attributes
    ----------
    distortion : DistortionModel
    robot_noise : RobotNoise or None
    estimated : bool
        Whether the robot noise is the estimate from the data (:class:`NoiseEstimate`).
    rms_px, rms_px_std : float
        Its cross-validated prediction error and standard error.
    """

    distortion: DistortionModel
    robot_noise: RobotNoise | None
    estimated: bool
    rms_px: float
    rms_px_std: float

    def describe(self) -> str:
        robot = "exact poses" if self.robot_noise is None else (
            f"robot noise {'estimated ' if self.estimated else ''}{self.robot_noise}")
        return f"{self.distortion} with {robot}"


@dataclass(frozen=True)
class Choice:
    """The settings chosen by held-out prediction: of the candidates whose cross-validated error is within one
    standard error of the best's, the one of the fewest lens coefficients, and of those the robot noise estimated
    from the data (when the data determine it), else the one that predicts best.

    Attributes
    ----------
    candidates : tuple of Candidate
        Every candidate tried, in the order of preference.
    chosen : int
        The index of the chosen one.
    """

    candidates: tuple[Candidate, ...]
    chosen: int


#: How :class:`Choice` chooses, in the words the reports print.
CHOICE_RULE = ("of those within one standard error of the best, the fewest lens coefficients, then the noise the data "
               "determine, else the best prediction")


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
    loss : Loss
    loss_scale_px : float
    skew : bool
        Whether the skew was estimated.
    distortion : DistortionModel
        The lens model fitted.
    robot_noise : RobotNoise or None
        The flange poses' noise, when modelled.
    start : StartReport
    lens : LensChoice or None
        With ``distortion="auto"``: the choice.
    noise : NoiseEstimate or None
        With ``robot_noise="auto"``: the estimates.
    variance_components : dict of str to VarianceComponent or None
        With robot noise modelled: each observation group's (``pixel``, ``rotation``, ``position``) share at the
        noise fitted.
    structure : ResidualStructure or None
        Structure in the image residuals that the model lacks, for the verdict.
    robust_noise_px : float
        The image noise the bulk of the residuals shows (their median length over that of a 2-D Gaussian's).
    suspects : tuple of Outlier
        With the linear loss: the observations of this fit that fail the outlier test, worst first.
    outliers : tuple of Outlier
        The observations left out before this fit (:mod:`selfcal.solvers.refined.screening`).
    choice : Choice or None
        With automatic settings: every candidate's prediction and the one chosen.
    """

    converged: bool
    iterations: int
    dof: int
    noise_estimate_px: float
    pixel_noise_px: float
    loss: Loss
    loss_scale_px: float
    skew: bool
    distortion: DistortionModel
    robot_noise: RobotNoise | None
    start: StartReport
    lens: LensChoice | None = None
    noise: NoiseEstimate | None = None
    variance_components: dict[str, VarianceComponent] | None = None
    structure: ResidualStructure | None = None
    robust_noise_px: float = float("nan")
    suspects: tuple[Outlier, ...] = ()
    outliers: tuple[Outlier, ...] = ()
    choice: Choice | None = None

    def automatic_settings(self) -> tuple[str, ...]:
        """One line for each setting chosen from the data, saying what was chosen and why."""
        lines = []
        if self.choice is not None:
            tried = "; ".join(f"{c.describe()} {c.rms_px:.3g} +- {c.rms_px_std:.2g} px" for c in self.choice.candidates)
            lines.append(f"{self._choice_headline()}: {CHOICE_RULE} ({tried})")
        return (*lines, *self._screening_lines())

    def automatic_settings_table(self) -> tuple[str, ...]:
        """:meth:`automatic_settings` for a terminal: the choice's candidates one a line."""
        if self.choice is None:
            return self._screening_lines()
        rows = [f"    {c.rms_px:>6.3g} +- {c.rms_px_std:<6.2g} {c.describe()}{'  (chosen)' if i == self.choice.chosen else ''}"
                for i, c in enumerate(self.choice.candidates)]
        return (self._choice_headline(), f"  ({CHOICE_RULE})", "    held-out px     candidate", *rows,
                *self._screening_lines())

    def _choice_headline(self) -> str:
        chosen = self.choice.candidates[self.choice.chosen]
        return f"settings chosen by held-out prediction (cross-validation by station): {chosen.describe()}"

    def _screening_lines(self) -> tuple[str, ...]:
        lines = []
        if self.lens is not None:
            scores = ", ".join(f"{model} {score:.6g}" for model, score in self.lens.scores.items())
            undetermined = (f"; not determined by the data: {', '.join(map(str, self.lens.undetermined))}"
                            if self.lens.undetermined else "")
            lines.append(f"lens models screened by an information criterion ({scores}{undetermined})" if self.choice
                         else f"distortion model {self.distortion}, chosen automatically: the lowest information "
                              f"criterion of the models the data determine ({scores}{undetermined})")
        if self.noise is not None:
            estimates, parts = self.noise, []
            for label, key, group in (("image px", "pixel_px", "pixel"), ("flange position mm", "position_mm", "position"),
                                      ("flange rotation deg", "rotation_deg", "rotation")):
                std = getattr(estimates, f"{key}_std")
                how = (f" +- {std:.2g}" if std else " (not separable: the start value)"
                       if group in estimates.not_separable else " (at its floor: the data show less)")
                parts.append(f"{label} {getattr(estimates, key):.3g}{how}")
            lines.append("noise estimated from the data (variance components): " + "; ".join(parts))
        start = self.start
        if start.kind == StartKind.GLOBAL:
            lines.append(f"started by a global search (no pure translations, no prior): {start.candidates} starts "
                         f"(24 axis-aligned mounts x fields of view), {start.agreeing} of the {start.finalists} "
                         "best reach this calibration; "
                         + ("no other optimum found" if start.gap is None
                            else f"the next optimum's RMS is {start.gap:.3g} times this one's"))
        return tuple(lines)

    def as_dict(self) -> dict:
        """The fields as the result file writes them, with the derived ``automatic_settings`` for people."""
        return {**to_plain(self), "automatic_settings": list(self.automatic_settings())}

    @classmethod
    def from_dict(cls, data: dict) -> FitReport:
        """The inverse of :meth:`as_dict`; also reads the flat ``fit`` block of selfcal 0.2."""
        if "lens" not in data and "distortion_choice" in data:
            data = _from_flat(data)
        return from_plain(cls, {k: v for k, v in data.items() if k != "automatic_settings"}, "fit")


def _from_flat(data: dict) -> dict:
    """The ``fit`` block of selfcal 0.2 (flat, stringly) in today's layout."""
    out = {k: v for k, v in data.items() if k not in ("distortion_choice", "distortion_scores",
                                                       "distortion_undetermined", "noise_estimates")}
    out["skew"] = data.get("skew") == "free"
    robot = data.get("robot_noise")
    out["robot_noise"] = None if robot is None else {"position_mm": robot[0], "rotation_deg": robot[1]}
    if data.get("distortion_choice") == "auto":
        out["lens"] = {"chosen": data["distortion"], "scores": data.get("distortion_scores") or {},
                       "undetermined": data.get("distortion_undetermined") or []}
    if data.get("noise_estimates"):
        out["noise"] = data["noise_estimates"]
    out["start"] = data.get("start") or {"kind": StartKind.LINEAR.value}
    return out
