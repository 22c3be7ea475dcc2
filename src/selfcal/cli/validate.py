"""``selfcal validate``: how well a calibration predicts poses it was not fitted on; with ``--calibration``, whether a
stored calibration still predicts a new session (or the camera has moved on its mount)."""

from __future__ import annotations

import json
import sys

import click

from selfcal.cli.app import FAILED_VERDICT_EXIT
from selfcal.cli.options import calibration_options
from selfcal.cli.text import format_prediction
from selfcal.errors import DegenerateError, InputError
from selfcal.io.result_file import load_result
from selfcal.io.session_file import load_session
from selfcal.records import to_plain
from selfcal.result import Verdict
from selfcal.solvers import calibrate
from selfcal.solvers.refined.drift import ALPHA, check_drift

#: Of the calibration settings, those a check of a stored calibration takes.
DRIFT_TAKES = ("pixel_noise", "orientation_tol_deg", "position_tol_mm")


@click.command()
@click.argument("session_path", metavar="SESSION", type=click.Path(dir_okay=False))
@click.option("--calibration", "result_path", type=click.Path(dir_okay=False), default=None, metavar="RESULT",
              help="Check this stored calibration (a selfcal-result/1 file) against SESSION: does it still predict "
                   "it, or has the camera moved on its mount?")
@click.option("--json", "as_json", is_flag=True, help="Print the findings as one JSON object.")
@calibration_options
def validate(session_path, result_path, as_json, settings):
    """Predict stations a calibration was not fitted on: each fold of a cross-validation by station calibrates on
    the other stations, locates the points from them alone and predicts every held-out observation from its
    recorded pose. With --calibration, a stored calibration is tested against a new session instead.

    Exit code 0; 1 when the calibration's verdict is failed, or (--calibration) the stored calibration no longer
    predicts the session; 2 on bad input.

    \b
    Examples:
      selfcal validate cell.yaml
      selfcal validate cell.yaml --folds 10 --json
      selfcal validate --calibration cell.result.json today.yaml
    """
    if settings.folds is None:
        raise InputError("--no-validate: validate is the cross-validation; drop --no-validate")
    session = load_session(session_path)
    if result_path is not None:
        ctx = click.get_current_context()
        given = [name for name in ctx.params if name not in (*DRIFT_TAKES, "session_path", "result_path", "as_json")
                 and ctx.get_parameter_source(name) not in (None, click.core.ParameterSource.DEFAULT)]
        if given:
            raise InputError(f"{', '.join('--' + n.replace('_', '-') for n in given)}: a stored calibration is checked "
                             "with its own settings; drop them or --calibration")
        _check_stored(result_path, session_path, session, settings.pixel_noise, as_json)
        return
    calibration = calibrate(session, settings.method, settings.options(session.length_unit))
    prediction = calibration.prediction
    if prediction is None:
        raise DegenerateError("too few stations to predict held-out ones: each fold's other stations must "
                              "determine the calibration; add stations")
    if as_json:
        click.echo(json.dumps({"format": "selfcal-validation/1", "session": str(session_path),
                               "method": str(calibration.method), "verdict": str(calibration.verdict),
                               "settings": [] if calibration.fit is None else list(calibration.fit.automatic_settings()),
                               "prediction": to_plain(prediction)}))
    else:
        click.echo(f"session  {session_path}\nmethod   {calibration.method}\nverdict  {calibration.verdict}")
        for line in format_prediction(prediction):
            click.echo(line)
    if calibration.verdict == Verdict.FAILED:
        sys.exit(FAILED_VERDICT_EXIT)


def _check_stored(result_path: str, session_path: str, session, pixel_noise_px: float, as_json: bool) -> None:
    stored = load_result(result_path)
    if stored.verdict == Verdict.FAILED:
        raise InputError(f"{result_path}: the stored calibration's verdict is failed "
                         f"({'; '.join(stored.verdict_reasons) or 'see selfcal solve'}): it predicts nothing to check")
    found = check_drift(stored, session, pixel_noise_px=pixel_noise_px)
    if as_json:
        click.echo(json.dumps({"format": "selfcal-drift/1", "calibration": str(result_path), "session": str(session_path),
                               "predicts": found.predicts, "moved": found.moved, "statistic": found.statistic,
                               "lens_changed": found.lens_changed, "lens_p_value": found.lens_p_value,
                               "focal_change": found.focal_change,
                               "p_value": found.p_value, "alpha": ALPHA, "expected_px": found.expected_px,
                               "prediction": to_plain(found.prediction),
                               "change": {"translation_mm": found.translation_mm,
                                          "translation_mm_std": found.translation_mm_std,
                                          "rotation_deg": found.rotation_deg, "rotation_deg_std": found.rotation_deg_std},
                               f"T_{stored.mount_frame}_camera": to_plain(found.T_mount_camera)}))
    else:
        click.echo(f"calibration  {result_path} ({stored.method}"
                   + (f", expected error at a new pose {found.expected_px:.3g} px" if found.expected_px else "") + ")")
        click.echo(f"session      {session_path}: {len(session.stations)} stations")
        if found.prediction is not None:
            p = found.prediction
            click.echo(f"held-out prediction of the session with the stored calibration: {p.rms_px:.3g} +- "
                       f"{p.rms_px_std:.2g} px RMS, a point {p.distance_mm:.3g} mm from where the other stations put "
                       f"it ({p.folds}-fold cross-validation by station)")
        change = (f"{found.translation_mm:.3g} +- {found.translation_mm_std:.2g} mm, {found.rotation_deg:.3g} +- "
                  f"{found.rotation_deg_std:.2g} deg (chi-square {found.statistic:.3g} of 6, p = {found.p_value:.2g})")
        if found.lens_changed:
            click.echo(f"the lens or the camera changed (focus, zoom, a new camera): fu {100 * found.focal_change:+.2g} %, "
                       f"intrinsics freed fit the session better (p = {found.lens_p_value:.2g}); the stored intrinsics "
                       f"moved the camera on its mount by {change}: recalibrate (selfcal solve {session_path})")
        elif found.moved:
            click.echo(f"the camera moved on its mount by {change}: recalibrate (selfcal solve {session_path})")
        else:
            click.echo(f"the camera did not move on its mount: the change of {change} is within the two calibrations' "
                       "errors")
        if not found.moved and not found.lens_changed and not found.predicts:
            click.echo(f"but the stored calibration predicts this session {found.prediction.rms_px / found.expected_px:.2g} "
                       "times worse than it expected: the lens or the camera changed (focus, zoom, a new camera); "
                       "recalibrate")
        click.echo("verdict: " + ("still valid" if found.predicts else "no longer valid"))
    if not found.predicts:
        sys.exit(FAILED_VERDICT_EXIT)


# validate is the cross-validation: the calibration options' --no-validate is refused here, and not offered
next(p for p in validate.params if p.name == "no_validate").hidden = True
