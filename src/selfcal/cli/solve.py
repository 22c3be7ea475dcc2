"""``selfcal solve``: calibrate session files and print a table or JSON."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import click

from selfcal.camera import DistortionModel
from selfcal.cli.app import FAILED_VERDICT_EXIT, INPUT_ERROR_EXIT, INTERNAL_ERROR_EXIT
from selfcal.cli.options import (POSITIVE, parse_prior, pixel_noise_option, prior_options, robot_noise,
                                 tolerance_options)
from selfcal.cli.text import format_calibration
from selfcal.errors import InputError, SelfcalError
from selfcal.io.result_file import result_to_dict
from selfcal.io.session_file import load_session
from selfcal.result import Verdict
from selfcal.solvers import DEFAULT_METHOD, calibrate
from selfcal.solvers.options import Loss, Method, Options, RefineOptions


@click.command()
@click.argument("sessions", nargs=-1, required=True, type=click.Path(dir_okay=False))
@click.option("--method", type=click.Choice([m.value for m in Method]), default=DEFAULT_METHOD.value,
              show_default=True, help="sun2017: the paper's linear method; linear: without its equal-depth "
                                      "assumption; refined: maximum likelihood with standard errors.")
@click.option("--json", "as_json", is_flag=True,
              help="Print one selfcal-result/1 JSON object per session, one per line.")
@click.option("--skew", type=click.Choice(["zero", "free"]), default="zero", show_default=True,
              help="refined: fix the skew at 0 or estimate it.")
@click.option("--distortion", type=click.Choice(["auto", *(m.value for m in DistortionModel)]), default="auto", show_default=True,
              help="refined: lens distortion coefficients to estimate (OpenCV's model); auto: the model the "
                   "data determine, by an information criterion.")
@click.option("--loss", type=click.Choice([loss.value for loss in Loss]), default="linear", show_default=True,
              help="refined: robust loss.")
@click.option("--loss-scale", type=POSITIVE, default=1.0, show_default=True,
              metavar="PX", help="refined: scale of the robust loss in pixels.")
@pixel_noise_option("Expected image noise: weighs the refinement and sets the verdict's expectations.")
@click.option("--robot-noise", callback=robot_noise, default="auto", show_default=True, metavar="MM,DEG|auto|none",
              help="refined: noise of the recorded flange poses (position mm, orientation deg), put into the "
                   "weighting and the covariance; auto: it and the image noise estimated from the data; none: "
                   "the poses taken as exact.")
@click.option("--report", "report_dir", type=click.Path(file_okay=False, path_type=Path), default=None,
              metavar="DIR", help="Also write an HTML report (DIR/index.html; with several sessions DIR/<name>/).")
@prior_options
@tolerance_options
def solve(sessions, method, as_json, skew, distortion, loss, loss_scale, pixel_noise, robot_noise,
          prior_intrinsics, prior_mount, tolerances, report_dir):
    """Calibrate from one or more session files (selfcal-session/1, JSON or YAML).

    Exit code 0 when every calibration is good or poor, 1 when one has the verdict failed, 2 on bad input.

    \b
    Examples:
      selfcal solve cell.yaml
      selfcal solve cell.yaml --distortion k1k2 --robot-noise 0.5,0.05 --pixel-noise 0.2
      selfcal solve a.yaml b.json --json --method linear
      selfcal solve cell.yaml --report cell-report
    """
    _refuse_options_of_refined(click.get_current_context(), method)
    input_failed = verdict_failed = internal_failed = False
    for index, path in enumerate(sessions):
        try:
            session = load_session(path)
            options = Options(pixel_noise_px=pixel_noise, tolerances=tolerances)
            if method == Method.REFINED:
                options = RefineOptions(pixel_noise_px=pixel_noise, tolerances=tolerances, skew=skew == "free",
                                        distortion=distortion, loss=loss, loss_scale_px=loss_scale,
                                        robot_noise=robot_noise,
                                        prior=parse_prior(session.length_unit, prior_intrinsics, prior_mount))
            calibration = calibrate(session, method, options)
        except SelfcalError as error:
            message = str(error)
            if not message.startswith(str(path)):
                message = f"{path}: {message}"
            click.echo(f"selfcal: error: {message}", err=True)
            input_failed = True
            continue
        except Exception as error:  # noqa: BLE001 - a bug on one file must not hide the others' results
            if os.environ.get("SELFCAL_DEBUG"):
                raise
            click.echo(f"selfcal: internal error: {path}: {type(error).__name__}: {error} (run with "
                       "SELFCAL_DEBUG=1 for the traceback, and please report it)", err=True)
            internal_failed = True
            continue
        verdict_failed |= calibration.verdict == Verdict.FAILED
        if report_dir is not None:
            from selfcal.cli.report import write_session_report
            from selfcal.planning.plan_file import load_plan

            folder = report_dir if len(sessions) == 1 else report_dir / Path(path).stem
            page = write_session_report(Path(path), session, calibration, folder, load_plan(path).plan)
            click.echo(f"wrote {page}", err=True)
        if as_json:
            click.echo(json.dumps(result_to_dict(calibration, session=str(path))))
        else:
            if index:
                click.echo("")
            click.echo(format_calibration(calibration, session=str(path)))
    if internal_failed:
        sys.exit(INTERNAL_ERROR_EXIT)
    if input_failed:
        sys.exit(INPUT_ERROR_EXIT)
    if verdict_failed:
        sys.exit(FAILED_VERDICT_EXIT)


#: The options only method ``refined`` takes.
REFINED_ONLY = ("skew", "distortion", "loss", "loss_scale", "robot_noise", "prior_intrinsics", "prior_mount")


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
