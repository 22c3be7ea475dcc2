"""``selfcal report``: an HTML page of a calibration (imports matplotlib, and OpenCV for image overlays)."""

from __future__ import annotations

from pathlib import Path

import click

from selfcal.cli.options import pixel_noise_option
from selfcal.errors import InputError, one_line
from selfcal.io.result_file import file_sha256, result_from_dict
from selfcal.io.structured import read_structured_file
from selfcal.planning.plan_file import load_plan
from selfcal.result import Calibration
from selfcal.session import Session
from selfcal.solvers import calibrate


def write_session_report(path: Path, session: Session, calibration: Calibration, out: Path,
                         plan: dict | None) -> Path:
    """The report of the session file ``path`` into ``out``, with the file's ``plan`` block when it has one."""
    from selfcal.report import write_report

    return write_report(session, calibration, out, session_dir=Path(path).parent, plan=plan)


@click.command()
@click.argument("session_path", metavar="SESSION", type=click.Path(dir_okay=False, path_type=Path))
@click.argument("result_path", metavar="[RESULT]", required=False, type=click.Path(dir_okay=False, path_type=Path))
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), required=True,
              help="Folder to write index.html and its pictures into.")
@pixel_noise_option("Without RESULT: the expected image noise of the calibration made for the report.")
def report(session_path, result_path, out, pixel_noise):
    """Write an HTML report of a calibration: parameters, verdict, residuals, overlays, a 3-D sketch.

    Without RESULT the session is calibrated with the defaults of 'selfcal solve'; for other options use
    'selfcal solve SESSION ... --report DIR'.

    \b
    Examples:
      selfcal report cell.yaml --out cell-report
      selfcal report cell.yaml cell.result.json --out cell-report
      selfcal solve cell.yaml --distortion k1k2 --report cell-report
    """
    planned = load_plan(session_path)  # the session, and the plan block it may carry
    session = planned.session
    if result_path is None:
        calibration = calibrate(session, pixel_noise_px=pixel_noise)
    else:
        data = read_structured_file(result_path)
        calibration = result_from_dict(data, source=str(result_path))
        stations = set(calibration.residuals.per_station) if calibration.residuals else set()
        if not stations <= set(session.names) or (calibration.points_scene is not None
                                                  and len(calibration.points_scene) != session.n_points):
            raise InputError(f"{result_path}: this result is not of {session_path} (its stations or points differ)")
        if calibration.setup != session.setup:
            raise InputError(f"{result_path}: an {calibration.setup} result, but {session_path} is an {session.setup} "
                             "session")
        recorded = data.get("session_sha256")
        if recorded and recorded != file_sha256(session_path):
            click.echo(one_line(f"selfcal: note: {result_path} was computed from another version of {session_path} "
                                "(the checksum differs)"), err=True)
    page = write_session_report(session_path, session, calibration, out, planned.plan)
    click.echo(f"wrote {page} (verdict {calibration.verdict})")
