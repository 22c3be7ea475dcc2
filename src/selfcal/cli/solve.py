"""``selfcal solve``: calibrate session files and print a table or JSON."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import click

from selfcal.cli.app import FAILED_VERDICT_EXIT, INPUT_ERROR_EXIT, INTERNAL_ERROR_EXIT
from selfcal.cli.options import calibration_options
from selfcal.cli.text import format_calibration
from selfcal.errors import SelfcalError, one_line
from selfcal.io.result_file import result_to_dict
from selfcal.io.session_file import load_session
from selfcal.result import Verdict
from selfcal.solvers import calibrate


@click.command()
@click.argument("sessions", nargs=-1, required=True, type=click.Path(dir_okay=False))
@click.option("--json", "as_json", is_flag=True,
              help="Print one selfcal-result/1 JSON object per session, one per line.")
@click.option("--report", "report_dir", type=click.Path(file_okay=False, path_type=Path), default=None,
              metavar="DIR", help="Also write an HTML report (DIR/index.html; with several sessions DIR/<name>/).")
@calibration_options
def solve(sessions, as_json, report_dir, settings):
    """Calibrate from one or more session files (selfcal-session/1, JSON or YAML).

    Exit code 0 when every calibration is good or poor, 1 when one has the verdict failed, 2 on bad input.

    \b
    Examples:
      selfcal solve cell.yaml
      selfcal solve cell.yaml --distortion k1k2 --robot-noise 0.5,0.05 --pixel-noise 0.2
      selfcal solve a.yaml b.json --json --method linear
      selfcal solve cell.yaml --report cell-report
    """
    input_failed = verdict_failed = internal_failed = False
    report_names = _report_names(sessions) if report_dir is not None and len(sessions) > 1 else None
    for index, path in enumerate(sessions):
        try:
            session = load_session(path)
            calibration = calibrate(session, settings.method, settings.options(session.length_unit))
        except SelfcalError as error:
            message = str(error)
            if not message.startswith(str(path)):
                message = f"{path}: {message}"
            click.echo(f"selfcal: error: {one_line(message)}", err=True)
            input_failed = True
            continue
        except Exception as error:  # noqa: BLE001 - a bug on one file must not hide the others' results
            if os.environ.get("SELFCAL_DEBUG"):
                raise
            click.echo(f"selfcal: internal error: {one_line(path)}: {type(error).__name__}: {one_line(error)} (run with "
                       "SELFCAL_DEBUG=1 for the traceback, and please report it)", err=True)
            internal_failed = True
            continue
        verdict_failed |= calibration.verdict == Verdict.FAILED
        if report_dir is not None:
            from selfcal.cli.report import write_session_report
            from selfcal.planning.plan_file import load_plan

            folder = report_dir if report_names is None else report_dir / report_names[index]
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


def _report_names(sessions) -> list[str]:
    """The report folder of each session: its file stem, numbered where two sessions share one (a/cell.yaml and
    b/cell.yaml would otherwise write one report over the other)."""
    stems = [Path(path).stem for path in sessions]
    return [stem if stems.count(stem) == 1 else f"{stem}-{i + 1}" for i, stem in enumerate(stems)]
