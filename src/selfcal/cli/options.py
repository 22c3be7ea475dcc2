"""Options that several commands share: the calibration settings of ``solve`` and ``validate``
(:func:`calibration_options`), station tolerances, robot noise, and the priors ``--prior-intrinsics fu,fv,u0,v0``
and ``--prior-mount``.

``--prior-mount`` is either ``CONVENTION:v1,v2,...`` (a ``T_flange_camera`` written in any pose
convention, in the session's units), or the path of a ``selfcal-result/1`` file whose
``T_flange_camera`` (converted to the session's length unit) is used.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import click
import numpy as np

from selfcal.errors import InputError, SelfcalError
from selfcal.geometry import parse_pose_convention, pose_to_transform
from selfcal.camera import MAX_PIXELS
from selfcal.io.result_file import load_result
from selfcal.camera import DistortionModel
from selfcal.motions import ORIENTATION_TOLERANCE_DEG, POSITION_TOLERANCE_MM, Tolerances
from selfcal.noise import Loss, RobotNoise
from selfcal.solvers.options import FOLDS, PIXEL_NOISE_PX, Method, Options, Prior, RefineOptions
from selfcal.units import LENGTH_UNITS_IN_MM


def parse_numbers(text: str, count: int | None, what: str) -> list[float]:
    try:
        values = [float(v) for v in text.replace(";", ",").split(",") if v.strip()]
    except ValueError:
        raise InputError(f"{what}: {text!r} is not a comma-separated list of numbers") from None
    if count is not None and len(values) != count:
        raise InputError(f"{what}: expected {count} numbers, got {len(values)}")
    if not np.all(np.isfinite(values)):
        raise InputError(f"{what}: NaN or infinity in {text!r}")
    return values


def parse_prior_intrinsics(text: str, option: str = "--prior-intrinsics") -> np.ndarray:
    """``fu,fv,u0,v0`` in pixels to a camera matrix (skew 0)."""
    fu, fv, u0, v0 = parse_numbers(text, 4, option)
    if fu < 1 or fv < 1:
        raise InputError(f"{option}: focal lengths must be at least 1 px, got fu={fu:g}, fv={fv:g}")
    if max(fu, fv, abs(u0), abs(v0)) > MAX_PIXELS:
        raise InputError(f"{option}: {text!r} is beyond any camera (at most {MAX_PIXELS:.0e} px)")
    return np.array([[fu, 0.0, u0], [0.0, fv, v0], [0.0, 0.0, 1.0]])


def existing_file(text: str | None) -> Path | None:
    """``text`` as a path when it names an existing file (an option that takes a pose or a result file), else None;
    a value too long to be a file name is no file."""
    if not text:
        return None
    try:
        return Path(text) if Path(text).is_file() else None
    except OSError:
        return None


def parse_pose_option(text: str, option: str, length_unit: str, angle_unit: str = "deg", *,
                      result_file: bool = True) -> np.ndarray:
    """A transform from ``CONVENTION:values`` (lengths in ``length_unit``), or, with ``result_file``, from a
    selfcal-result/1 file's ``T_flange_camera`` (``T_base_camera`` for eye-to-hand) converted to ``length_unit``."""
    path = existing_file(text) if result_file else None
    if path is not None:
        try:
            calibration = load_result(path)  # the one checked reading of a result file
        except InputError as error:
            raise InputError(f"{option}: {error}") from None
        T = calibration.T_mount_camera.copy()
        T[:3, 3] *= LENGTH_UNITS_IN_MM[calibration.length_unit] / LENGTH_UNITS_IN_MM[length_unit]
        return T
    convention, sep, values = text.partition(":")
    if not sep:
        raise InputError(f"{option}: {text!r} is neither {'a result file nor ' if result_file else ''}"
                         "CONVENTION:v1,v2,... (for example xyz_rotvec:57.7,-33.9,-42.3,0.1,0.5,90.6)")
    numbers = parse_numbers(values, None, option)  # its errors name the option already
    try:
        return pose_to_transform(numbers, convention, degrees=angle_unit == "deg")
    except InputError as error:
        raise InputError(f"{option}: {error}") from None


def parse_prior_mount(text: str, length_unit: str, angle_unit: str = "deg") -> np.ndarray:
    """A ``T_flange_camera`` (``T_base_camera`` for an eye-to-hand session) from ``CONVENTION:values`` or a result
    file, in ``length_unit``."""
    return parse_pose_option(text, "--prior-mount", length_unit, angle_unit)


def parse_prior(length_unit: str, intrinsics: str | None, mount: str | None,
                angle_unit: str = "deg") -> Prior | None:
    """Both priors (the mount's translation in ``length_unit``), or None when neither is given."""
    if intrinsics is None and mount is None:
        return None
    if intrinsics is None or mount is None:
        raise InputError("give both --prior-intrinsics and --prior-mount to start from a prior")
    return Prior(K=parse_prior_intrinsics(intrinsics),
                 T_mount_camera=parse_prior_mount(mount, length_unit, angle_unit))


class FiniteFloat(click.ParamType):
    """A finite number (never NaN or infinity) within ``[low, high]`` (``low`` excluded when ``open_low``)."""

    name = "number"

    def __init__(self, low: float | None = None, *, open_low: bool = False, high: float | None = None):
        self.low, self.open_low, self.high = low, open_low, high

    def convert(self, value, param, ctx):
        try:
            number = float(value)
        except (TypeError, ValueError):
            self.fail(f"{value!r} is not a number", param, ctx)
        if not np.isfinite(number):
            self.fail(f"{value!r}: give a finite number", param, ctx)
        if self.low is not None and (number < self.low or (self.open_low and number == self.low)):
            self.fail(f"{value!r} must be {'above' if self.open_low else 'at least'} {self.low:g}", param, ctx)
        if self.high is not None and number > self.high:
            self.fail(f"{value!r} must be at most {self.high:g}", param, ctx)
        return number


#: A positive finite number, and a non-negative one.
POSITIVE = FiniteFloat(0.0, open_low=True)
NON_NEGATIVE = FiniteFloat(0.0)
#: An image noise in pixels: from a millionth of a pixel (below it the weights overflow) to 10 000 px.
PIXEL_NOISE = FiniteFloat(1e-6, high=1e4)


def tolerance_options(command):
    """``--orientation-tol-deg`` and ``--position-tol-mm``, given to the command as ``tolerances``."""
    def to_tolerances(function):
        def wrapper(*args, orientation_tol_deg, position_tol_mm, **kwargs):
            return function(*args, tolerances=Tolerances(orientation_tol_deg, position_tol_mm), **kwargs)
        wrapper.__name__, wrapper.__doc__ = function.__name__, function.__doc__
        return wrapper

    command = to_tolerances(command)
    command = click.option("--orientation-tol-deg", type=NON_NEGATIVE, default=ORIENTATION_TOLERANCE_DEG,
                           show_default=True,
                           help="Largest orientation change of a station still treated as a pure translation.")(command)
    return click.option("--position-tol-mm", type=NON_NEGATIVE, default=POSITION_TOLERANCE_MM, show_default=True,
                        help="Largest flange-origin displacement of a station still treated as a pure "
                             "rotation.")(command)


def prior_options(command):
    """``--prior-intrinsics`` and ``--prior-mount``."""
    command = click.option("--prior-mount", default=None, metavar="CONVENTION:VALUES|RESULT.json",
                           help="Start from this T_flange_camera: a pose in any pose convention (session length "
                                "unit, degrees), e.g. xyz_rotvec:57.7,-33.9,-42.3,0.1,0.5,90.6, or a selfcal "
                                "result file.")(command)
    return click.option("--prior-intrinsics", default=None, metavar="FU,FV,U0,V0",
                        help="Start from these intrinsics (with --prior-mount), e.g. without pure "
                             "translations.")(command)


def pixel_noise_option(help_text: str):
    return click.option("--pixel-noise", type=PIXEL_NOISE, default=PIXEL_NOISE_PX,
                        show_default=True, metavar="PX", help=help_text)


def robot_noise(ctx, param, value):
    """``MM,DEG`` (millimetres and degrees whatever the command's length unit), ``auto`` or ``none``: a
    :class:`~selfcal.noise.RobotNoise`, ``"auto"`` or None (:meth:`~selfcal.noise.RobotNoise.parse`)."""
    try:
        return RobotNoise.parse(value)
    except InputError as error:
        raise click.BadParameter(str(error).removeprefix("robot noise ")) from None


def pose_convention(ctx, param, value):
    """Check a pose convention name."""
    try:
        parse_pose_convention(value)
    except SelfcalError as error:
        raise click.BadParameter(str(error)) from None
    return value


#: The options only method ``refined`` takes.
REFINED_ONLY = ("skew", "distortion", "loss", "loss_scale", "robot_noise", "prior_intrinsics", "prior_mount")


@dataclass(frozen=True)
class Settings:
    """The calibration settings a command was given (:func:`calibration_options`)."""

    method: Method
    skew: str
    distortion: str
    loss: str
    loss_scale: float
    pixel_noise: float
    robot_noise: RobotNoise | str | None
    prior_intrinsics: str | None
    prior_mount: str | None
    tolerances: Tolerances
    folds: int | None

    def options(self, length_unit: str) -> Options:
        """The method's options for a session in ``length_unit`` (the prior mount's unit)."""
        shared = dict(pixel_noise_px=self.pixel_noise, tolerances=self.tolerances, folds=self.folds)
        if self.method != Method.REFINED:
            return Options(**shared)
        return RefineOptions(**shared, skew=self.skew == "free", distortion=self.distortion, loss=self.loss,
                             loss_scale_px=self.loss_scale, robot_noise=self.robot_noise,
                             prior=parse_prior(length_unit, self.prior_intrinsics, self.prior_mount))


def calibration_options(command):
    """The calibration settings (method, lens, noise, loss, priors, tolerances, folds), given to the command as
    ``settings`` (:class:`Settings`); an option of ``refined`` given with another method is refused."""
    def to_settings(function):
        def wrapper(*args, method, skew, distortion, loss, loss_scale, pixel_noise, robot_noise, prior_intrinsics,
                    prior_mount, tolerances, folds, no_validate, **kwargs):
            _refuse_options_of_refined(click.get_current_context(), method)
            settings = Settings(Method(method), skew, distortion, loss, loss_scale, pixel_noise, robot_noise,
                                prior_intrinsics, prior_mount, tolerances, None if no_validate else folds)
            return function(*args, settings=settings, **kwargs)
        wrapper.__name__, wrapper.__doc__ = function.__name__, function.__doc__
        return wrapper

    command = to_settings(command)
    for decorator in reversed([
        click.option("--method", type=click.Choice([m.value for m in Method]), default=Method.REFINED.value,
                     show_default=True, help="sun2017: the paper's linear method; linear: without its equal-depth "
                                             "assumption; refined: maximum likelihood with standard errors."),
        click.option("--skew", type=click.Choice(["zero", "free"]), default="zero", show_default=True,
                     help="refined: fix the skew at 0 or estimate it."),
        click.option("--distortion", type=click.Choice(["auto", *(m.value for m in DistortionModel)]), default="auto",
                     show_default=True, help="refined: lens distortion coefficients to estimate (OpenCV's model); "
                                             "auto: of the models the data determine, the one that predicts "
                                             "held-out stations best."),
        click.option("--loss", type=click.Choice([loss.value for loss in Loss]), default="linear", show_default=True,
                     help="refined: robust loss."),
        click.option("--loss-scale", type=POSITIVE, default=1.0, show_default=True, metavar="PX",
                     help="refined: scale of the robust loss in pixels."),
        pixel_noise_option("Expected image noise: weighs the refinement and sets the verdict's expectations "
                           "(refined with the default --robot-noise auto: the start of the noise estimated from "
                           "the data)."),
        click.option("--robot-noise", callback=robot_noise, default="auto", show_default=True,
                     metavar="MM,DEG|auto|none",
                     help="refined: noise of the recorded flange poses (position mm, orientation deg, whatever the "
                          "session's length unit), put into the weighting and the covariance; auto: exact poses or "
                          "the noise estimated from the data, whichever predicts held-out stations better; none: the "
                          "poses taken as exact."),
        click.option("--folds", type=click.IntRange(2, 100), default=FOLDS, show_default=True,
                     help="Folds of the cross-validation by station that predicts the error at a new pose (and "
                          "chooses the automatic settings)."),
        click.option("--no-validate", "no_validate", is_flag=True,
                     help="Skip the cross-validation (faster): no expected error at a new pose, and the automatic "
                          "settings chosen in-sample (information criterion, estimated noise)."),
        prior_options,
        tolerance_options,
    ]):
        command = decorator(command)
    return command


def _refuse_options_of_refined(ctx: click.Context, method: str) -> None:
    """An option of ``refined`` given with another method is an error, not silently ignored."""
    if method == Method.REFINED:
        return
    given = [name for name in REFINED_ONLY
             if ctx.get_parameter_source(name) not in (None, click.core.ParameterSource.DEFAULT)]
    if given:
        flags = ", ".join("--" + name.replace("_", "-") for name in given)
        raise InputError(f"{flags}: only method refined takes {'it' if len(given) == 1 else 'them'}; drop "
                         f"{'it' if len(given) == 1 else 'them'} or use --method refined")
