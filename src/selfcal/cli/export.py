"""``selfcal export``: a result file into the files OpenCV, ROS, MoveIt, easy_handeye, kalibr, mrcal and robot
controllers read."""

from __future__ import annotations

from pathlib import Path

import click

from selfcal.errors import InputError, one_line
from selfcal.exports import FORMATS, ExportOptions, export as export_text, format_names, writer_for
from selfcal.io.output import refuse_overwriting_inputs, write_text
from selfcal.io.result_file import load_result
from selfcal.result import Verdict

_FORMAT_HELP = "; ".join(f"{name}: {description}" for name, (_, description) in FORMATS.items())


@click.command()
@click.argument("result", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--to", "format_name", required=True, metavar="FORMAT",
              help=f"One of {', '.join(format_names())}. {_FORMAT_HELP}; pose:CONVENTION: T_flange_camera in a "
                   "pose convention (kuka_abc, ur_rotvec, xyz_quat_xyzw, ...), one CSV row.")
@click.option("--out", default="-", show_default=True, metavar="FILE|-", help="File to write, or - for stdout.")
@click.option("--parent", default=None, metavar="FRAME", help="Flange frame name [default: tool0], or the base frame's of an eye-to-hand calibration "
                   "[default: base_link].")
@click.option("--child", default=None, metavar="FRAME",
              help="Camera frame name [default: camera_optical_frame; camera_link with --mount-frame].")
@click.option("--mount-frame", is_flag=True,
              help="Export the camera's body frame (REP 103: x forward, y left, z up) instead of its optical frame "
                   "(z forward, x right, y down).")
@click.option("--camera-name", default="camera", show_default=True,
              help="Camera name (ros-camera-info) and topic namespace (kalibr).")
@click.option("--units", "--length-unit", "length_unit", type=click.Choice(["mm", "m"]), default=None,
              help="opencv-yaml and pose: lengths in this unit [default: the result's]; the ROS formats, kalibr "
                   "and mrcal are in metres.")
@click.option("--force", is_flag=True, help="Export a calibration whose verdict is failed.")
def export(result, format_name, out, parent, child, mount_frame, camera_name, length_unit, force):
    """Write a calibration (a file of 'selfcal solve --json' output, or of save_result) in another tool's format.

    Standard errors, verdict and frames go into the file as comments where the format allows.

    \b
    Examples:
      selfcal solve cell.yaml --json > cell.result.json
      selfcal export cell.result.json --to ros-tf --parent tool0 --child camera_color_optical_frame
      selfcal export cell.result.json --to opencv-yaml --out camera.yaml
      selfcal export cell.result.json --to pose:kuka_abc --units mm
    """
    options = ExportOptions(parent=parent, child=child, mount_frame=mount_frame, camera_name=camera_name,
                            length_unit=length_unit, force=force)
    writer_for(format_name, options)  # a wrong format or option is reported before the file is read
    if out != "-":
        refuse_overwriting_inputs(out, [result])
    calibration = load_result(result)
    try:
        text = export_text(calibration, format_name, options)
    except InputError as error:
        raise InputError(f"{result}: {error}") from None
    if calibration.verdict == Verdict.POOR:
        click.echo(one_line(f"selfcal: note: {result}: the calibration's verdict is poor "
                            f"({'; '.join(calibration.verdict_reasons)}); exported, and said so in the file"), err=True)
    if out == "-":
        click.echo(text, nl=False)
        return
    write_text(out, text)
    click.echo(f"wrote {out} ({format_name})", err=True)
