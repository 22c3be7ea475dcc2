"""The ``selfcal`` command line: a thin layer that parses options, calls the library and prints.

Exit codes: 0 success, 1 a calibration whose verdict is ``failed``, 2 bad input or a calibration that cannot
be computed (one line on stderr), 3 an internal error.
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
from pathlib import Path

import click
import numpy as np

from selfcal.errors import SelfcalError
from selfcal.geometry import parse_pose_convention
from selfcal.io.result_file import result_to_dict, truth_to_dict
from selfcal.io.session_file import load_session, write_session, write_structured_file
from selfcal.session import Session, Station
from selfcal.motions import ORIENTATION_TOLERANCE_DEG, POSITION_TOLERANCE_MM
from selfcal.cli.text import format_calibration, format_comparison
from selfcal.camera import DISTORTION_MODELS
from selfcal.cli.options import parse_prior
from selfcal.sim.paper import paper_world
from selfcal.sim.render import FEATURES, render_world
from selfcal.sim.scenes import SCENES, rich_world, scene_world
from selfcal.solvers import DEFAULT_METHOD, METHODS, calibrate
from selfcal.solvers.refine import LOSSES, PIXEL_NOISE_PX

INPUT_ERROR_EXIT = 2
FAILED_VERDICT_EXIT = 1


class CommandError(click.ClickException):
    """A one-line error for the user, exit code 2."""

    exit_code = INPUT_ERROR_EXIT

    def show(self, file=None):
        click.echo(f"selfcal: error: {self.format_message()}", err=True)


class _Group(click.Group):
    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except SelfcalError as error:
            raise CommandError(str(error)) from None


@click.group(cls=_Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="selfcal")
def cli():
    """Target-free calibration of an eye-in-hand camera: intrinsics and hand-eye transform together."""


def _tolerance_options(command):
    command = click.option("--orientation-tol-deg", type=float, default=ORIENTATION_TOLERANCE_DEG,
                           show_default=True,
                           help="Largest orientation change of a station still treated as a pure translation.")(command)
    command = click.option("--position-tol-mm", type=float, default=POSITION_TOLERANCE_MM, show_default=True,
                           help="Largest flange-origin displacement of a station still treated as a pure "
                                "rotation.")(command)
    return command


def _robot_noise(ctx, param, value):
    if value is None:
        return None
    try:
        mm, deg = (float(v) for v in value.split(","))
    except ValueError:
        raise click.BadParameter(f"{value!r}: write MM,DEG, for example 0.05,0.01") from None
    if not (mm > 0 and deg > 0):
        raise click.BadParameter(f"{value!r}: both numbers must be positive")
    return mm, deg


@cli.command()
@click.argument("sessions", nargs=-1, required=True, type=click.Path(dir_okay=False))
@click.option("--method", type=click.Choice(sorted(METHODS)), default=DEFAULT_METHOD, show_default=True,
              help="sun2017: the paper's linear method; linear: without its equal-depth assumption; "
                   "refined: maximum likelihood with standard errors.")
@click.option("--json", "as_json", is_flag=True,
              help="Print one selfcal-result/1 JSON object per session, one per line.")
@click.option("--skew", type=click.Choice(["zero", "free"]), default="zero", show_default=True,
              help="refined: fix the skew at 0 or estimate it.")
@click.option("--distortion", type=click.Choice(list(DISTORTION_MODELS)), default="none", show_default=True,
              help="refined: lens distortion coefficients to estimate (OpenCV's model).")
@click.option("--loss", type=click.Choice(LOSSES), default="linear", show_default=True,
              help="refined: robust loss.")
@click.option("--loss-scale", type=click.FloatRange(min=0, min_open=True), default=1.0, show_default=True,
              metavar="PX", help="refined: scale of the robust loss in pixels.")
@click.option("--pixel-noise", type=click.FloatRange(min=0, min_open=True), default=PIXEL_NOISE_PX,
              show_default=True, metavar="PX",
              help="Expected image noise: weighs the refinement and sets the verdict's expectations.")
@click.option("--robot-noise", callback=_robot_noise, default=None, metavar="MM,DEG",
              help="refined: noise of the recorded flange poses (position mm, orientation deg), put into the "
                   "weighting and the covariance.")
@click.option("--prior-intrinsics", default=None, metavar="FU,FV,U0,V0",
              help="refined: start from these intrinsics (with --prior-mount), e.g. without pure translations.")
@click.option("--prior-mount", default=None, metavar="CONVENTION:VALUES|RESULT.json",
              help="refined: start from this T_flange_camera: a pose in any pose convention (session length "
                   "unit, degrees), e.g. xyz_rotvec:57.7,-33.9,-42.3,0.1,0.5,90.6, or a selfcal result file.")
@_tolerance_options
def solve(sessions, method, as_json, skew, distortion, loss, loss_scale, pixel_noise, robot_noise,
          prior_intrinsics, prior_mount, orientation_tol_deg, position_tol_mm):
    """Calibrate from one or more session files (selfcal-session/1, JSON or YAML).

    Exit code 0 when every calibration is good or poor, 1 when one has the verdict failed, 2 on bad input.
    """
    input_failed = verdict_failed = False
    for index, path in enumerate(sessions):
        try:
            session = load_session(path)
            options = {}
            if method == "refined":
                options = {"skew": skew, "distortion": distortion, "loss": loss, "loss_scale_px": loss_scale,
                           "robot_noise": robot_noise,
                           "prior": parse_prior(session, prior_intrinsics, prior_mount)}
            calibration = calibrate(session, method, pixel_noise_px=pixel_noise,
                                    orientation_tol_deg=orientation_tol_deg, position_tol_mm=position_tol_mm,
                                    **options)
        except SelfcalError as error:
            message = str(error)
            if not message.startswith(str(path)):
                message = f"{path}: {message}"
            click.echo(f"selfcal: error: {message}", err=True)
            input_failed = True
            continue
        verdict_failed |= calibration.verdict == "failed"
        if as_json:
            click.echo(json.dumps(result_to_dict(calibration, session=str(path), point_names=session.point_names)))
        else:
            if index:
                click.echo("")
            click.echo(format_calibration(calibration, session=str(path)))
    if input_failed:
        sys.exit(INPUT_ERROR_EXIT)
    if verdict_failed:
        sys.exit(FAILED_VERDICT_EXIT)


def _pair_images_with_poses(image_glob: str, poses_source: str, pose_format: str, angle_unit):
    """Images sorted naturally; poses in file order, or by the CSV's image column."""
    from glob import glob

    from selfcal.io.pose_files import natural_key, read_poses

    images = sorted((Path(p) for p in glob(image_glob)), key=natural_key)
    if not images:
        raise CommandError(f"--images {image_glob!r}: no file matches")
    poses, names, unit = read_poses(poses_source, pose_format, angle_unit=angle_unit)
    if names is not None:
        by_name = {name: i for i, name in enumerate(names)}
        missing = [p.name for p in images if p.name not in by_name and p.stem not in by_name]
        if missing:
            raise CommandError(f"{poses_source}: no pose row names image {missing[0]} (column 'image')")
        poses = np.array([poses[by_name.get(p.name, by_name.get(p.stem))] for p in images])
    elif len(poses) != len(images):
        raise CommandError(f"{len(images)} images match {image_glob!r} but {poses_source} holds {len(poses)} poses; "
                           "images pair with poses by sorted file name and line order, so the counts must match")
    return images, poses, unit


@cli.command()
@click.option("--images", "image_glob", required=True, metavar="GLOB",
              help="Image files, e.g. 'data/*.png' (sorted by name, digits as numbers).")
@click.option("--poses", "poses_source", required=True, metavar="FILE",
              help="Robot poses (T_base_flange); for visp_yaml a glob of per-pose files.")
@click.option("--pose-format", required=True, metavar="FORMAT",
              help="rowmajor4x4 (16 numbers a line), visp_yaml, or csv:CONVENTION (a CSV with a header).")
@click.option("--units", type=click.Choice(["mm", "m"]), default=None,
              help="Length unit of the poses (required unless the format defines it).")
@click.option("--angle-unit", type=click.Choice(["deg", "rad"]), default=None,
              help="Angle unit of CSV poses with Euler angles or rotation vectors.")
@click.option("--detector", required=True, metavar="D",
              help="circles, crosses, template, chessboard:COLSxROWS or charuco:COLSxROWS:SQUARE_MM:DICT.")
@click.option("--points", default=None, metavar="SPEC",
              help="auto:N, board corner ids (0,475) or pixel seeds in the reference image (u,v;u,v) "
                   "[default: every board corner; auto:8 for other detectors].")
@click.option("--reference", default=None, metavar="NAME",
              help="Reference image [default: the one whose orientation the most images share].")
@click.option("--overlays", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Write a PNG per image with every detection and its id drawn.")
@click.option("--pixel-noise", type=click.FloatRange(min=0, min_open=True), default=PIXEL_NOISE_PX,
              show_default=True, metavar="PX", help="Expected noise of the points (for the correspondence checks).")
@click.option("--prior-intrinsics", default=None, metavar="FU,FV,U0,V0",
              help="With --prior-mount: predict points from the start (sessions without pure translations).")
@click.option("--prior-mount", default=None, metavar="CONVENTION:VALUES|RESULT.json", help="See solve.")
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), required=True,
              help="Session file to write (.json for JSON, else YAML).")
def extract(image_glob, poses_source, pose_format, units, angle_unit, detector, points, reference, overlays,
            pixel_noise, prior_intrinsics, prior_mount, out):
    """Detect and track feature points in images and write a session with the robot poses."""
    from selfcal.vision.extract import extract as run_extract
    from selfcal.vision.extract import load_gray
    from selfcal.vision.overlays import write_overlays

    images, poses, format_unit = _pair_images_with_poses(image_glob, poses_source, pose_format, angle_unit)
    if format_unit is not None and units not in (None, format_unit):
        raise CommandError(f"--units {units}: {pose_format} poses are in {format_unit}")
    length_unit = units or format_unit
    if length_unit is None:
        raise CommandError(f"{pose_format} poses carry no unit: give --units m or --units mm")
    stations = tuple(Station(str(i), T, np.zeros((1, 2))) for i, T in enumerate(poses))
    prior = parse_prior(Session(stations, "0", length_unit, (1, 1)), prior_intrinsics, prior_mount)
    extraction = run_extract(images, poses, length_unit=length_unit, detector=detector, points=points,
                             reference=reference, session_dir=out.parent, pixel_noise_px=pixel_noise, prior=prior)
    write_session(extraction.session, out)
    session = extraction.session
    seen = np.all(np.isfinite(session.points_px), axis=2)
    click.echo(f"wrote {out}: {len(session.stations)} stations, {session.n_points} points, "
               f"{int(seen.sum())} of {seen.size} observations found (reference {session.reference})")
    for note in extraction.notes[:20]:
        click.echo(f"  - {note}")
    if len(extraction.notes) > 20:
        click.echo(f"  ... and {len(extraction.notes) - 20} more")
    if overlays:
        written = write_overlays(overlays, [load_gray(p) for p in images], extraction)
        click.echo(f"overlays: {len(written)} images in {overlays}")


def _write_simulation(world, out: Path, truth: Path, *, rng, image_noise, motion_noise, units,
                      pose_convention, angle_unit, seed, images=None):
    session = world.to_session(rng=rng, image_noise_px=image_noise, motion_noise_mm=motion_noise,
                               length_unit=units)
    if images is not None:
        session = Session(tuple(Station(s.name, s.T_base_flange, s.points_px, Path(i).as_posix())
                                for s, i in zip(session.stations, images)), session.reference, session.length_unit,
                          session.image_size, session.point_names)
    write_session(session, out, pose_convention=pose_convention, angle_unit=angle_unit)
    write_structured_file(truth_to_dict(world, length_unit=units, extra={
        "session": out.name, "image_noise_px": image_noise, "motion_noise_mm": motion_noise, "seed": seed}),
        truth)
    return session


def _pose_convention(ctx, param, value):
    try:
        parse_pose_convention(value)
    except SelfcalError as error:
        raise click.BadParameter(str(error)) from None
    return value


@cli.command()
@click.option("--scene", type=click.Choice(SCENES), default="paper", show_default=True,
              help="paper: Sun et al. 2017, Section IV and Table II; rich: 8 points, 6 translations and 4 "
                   "general motions that keep the points in view.")
@click.option("--image-noise", type=click.FloatRange(min=0), default=0.0, show_default=True, metavar="PX",
              help="Standard deviation of Gaussian noise on each image coordinate.")
@click.option("--motion-noise", type=click.FloatRange(min=0), default=0.0, show_default=True, metavar="MM",
              help="Standard deviation of Gaussian noise on each recorded flange position coordinate.")
@click.option("--depth-offset", type=float, default=0.0, show_default=True, metavar="MM",
              help="Added to the depth of P1 in the reference view (breaks the paper's equal-depth assumption).")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the noise generator.")
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), required=True,
              help="Session file to write (.json for JSON, else YAML).")
@click.option("--truth", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Truth file to write [default: OUT with the suffix .truth.json].")
@click.option("--units", type=click.Choice(["mm", "m"]), default="mm", show_default=True,
              help="Length unit of the written poses.")
@click.option("--pose-convention", default="xyz_quat_wxyz", show_default=True, callback=_pose_convention,
              help="How the flange poses are written (any pose_convention of the session format).")
@click.option("--angle-unit", type=click.Choice(["deg", "rad"]), default="deg", show_default=True,
              help="Angle unit for Euler and rotation-vector poses.")
@click.option("--render", "render_dir", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Also render an image per station into this folder (a sticker at every point, a textured "
                   "wall behind) and name the images in the session.")
@click.option("--feature", type=click.Choice(FEATURES), default="rings", show_default=True,
              help="With --render: the sticker drawn at each point.")
@click.option("--blur", type=click.FloatRange(min=0), default=0.7, show_default=True, metavar="PX",
              help="With --render: Gaussian blur of the images.")
@click.option("--gray-noise", type=click.FloatRange(min=0), default=1.0, show_default=True, metavar="LEVELS",
              help="With --render: Gaussian noise of the images in gray levels.")
def simulate(scene, image_noise, motion_noise, depth_offset, seed, out, truth, units, pose_convention,
             angle_unit, render_dir, feature, blur, gray_noise):
    """Write a simulated session (absolute flange poses) and its truth file; optionally render its images."""
    world = scene_world(scene, depth_offset_mm=depth_offset)
    truth = truth or out.with_suffix(".truth.json")
    rng = np.random.default_rng(seed)
    images = None
    if render_dir is not None:
        paths = render_world(world, render_dir, feature=feature, blur_px=blur, noise=gray_noise, rng=rng)
        images = [os.path.relpath(p.resolve(), out.parent.resolve()) for p in paths]
    _write_simulation(world, out, truth, rng=rng, image_noise=image_noise, motion_noise=motion_noise, units=units,
                      pose_convention=pose_convention, angle_unit=angle_unit, seed=seed, images=images)
    click.echo(f"wrote {out} ({len(world.names)} stations, {len(world.points_base)} points) and {truth}"
               + (f"; images in {render_dir}" if render_dir else ""))


@cli.command()
@click.option("--image-noise", type=click.FloatRange(min=0), default=0.0, show_default=True, metavar="PX",
              help="Gaussian noise on the image points of the paper's scene.")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the noise generators.")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Keep the simulated sessions, truths and images in this folder [default: a temporary folder].")
@click.option("--no-images", is_flag=True, help="Skip the second part (rendered images -> extract -> solve).")
def demo(image_noise, seed, out, no_images):
    """Two demonstrations: the paper's scene solved exactly, then rendered images -> extract -> solve."""
    from selfcal.vision.extract import extract as run_extract

    with tempfile.TemporaryDirectory(prefix="selfcal-demo-") as scratch:
        folder = out or Path(scratch)
        session_path, truth_path = folder / "paper.yaml", folder / "paper.truth.json"
        world = paper_world()
        _write_simulation(world, session_path, truth_path, rng=np.random.default_rng(seed),
                          image_noise=image_noise, motion_noise=0.0, units="mm",
                          pose_convention="xyz_quat_wxyz", angle_unit="deg", seed=seed)
        session = load_session(session_path)
        click.echo("selfcal demo, part 1: the simulated scene of Sun et al. (2017), two points, three translations, "
                   f"two rotations, image noise {image_noise:g} px")
        if out:
            click.echo(f"session {session_path}, truth {truth_path}")
        click.echo("")
        for method, options in (("sun2017", {}), ("linear", {}), ("refined", {"skew": "free"})):
            calibration = calibrate(session, method, pixel_noise_px=max(image_noise, 0.1), **options)
            note = " (skew free: the paper's camera has skew 0.01 px)" if method == "refined" else ""
            click.echo(f"method {method}{note}: verdict {calibration.verdict}")
            click.echo(format_comparison(calibration, K_true=world.K, T_flange_camera_true=world.T_flange_camera))
            click.echo("")
        click.echo("warnings: the paper's rotations carry the points out of its 1000 x 1000 image:\n"
                   + "\n".join(f"  - {w}" for w in calibration.warnings if "outside" in w))
        if no_images:
            return
        click.echo("\nselfcal demo, part 2: rendered images of 8 ring stickers at 400-600 mm, 6 translations and 4 "
                   "general motions -> extract (circles) -> solve (refined)")
        rich = rich_world()
        image_dir = folder / "rich-images"
        paths = render_world(rich, image_dir, feature="rings", rng=np.random.default_rng(seed))
        extraction = run_extract(paths, rich.T_base_flange, length_unit="mm", detector="circles", points="auto:8",
                                 session_dir=folder)
        write_session(extraction.session, folder / "rich.yaml")
        seen = np.all(np.isfinite(extraction.session.points_px), axis=2)
        click.echo(f"extracted {int(seen.sum())} of {seen.size} observations from {len(paths)} images"
                   + (f" (images and session kept in {folder})" if out else ""))
        calibration = calibrate(extraction.session, "refined", skew="free", pixel_noise_px=0.1)
        click.echo(f"method refined: verdict {calibration.verdict}")
        click.echo(format_comparison(calibration, K_true=rich.K, T_flange_camera_true=rich.T_flange_camera))


@cli.command()
@click.argument("name", type=click.Choice(["image-noise", "motion-noise", "depth-offset", "vs-opencv", "all"]))
@click.option("--trials", type=click.IntRange(min=2), default=200, show_default=True, help="Trials per level.")
@click.option("--methods", default="sun2017,linear,refined", show_default=True,
              help="Comma-separated selfcal methods (vs-opencv adds OpenCV's five hand-eye methods; name "
                   "'opencv' to keep them when you list methods).")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of every noise generator.")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), required=True,
              help="Folder for results.csv, tables.md and the plots.")
@click.option("--update-doc", type=click.Path(dir_okay=False, exists=True, path_type=Path), default=None,
              help="Also replace the generated tables of this Markdown file (docs/experiments.md).")
@click.option("--no-progress", is_flag=True, help="No progress bar.")
def experiment(name, trials, methods, seed, out, update_doc, no_progress):
    """Reproduce the paper's experiments against the Cramér-Rao bound, and compare with OpenCV."""
    from selfcal.lab.run import run_experiments

    chosen = tuple(m.strip() for m in methods.split(",") if m.strip())
    unknown = [m for m in chosen if m not in (*METHODS, "opencv")]
    if unknown:
        raise CommandError(f"--methods: unknown method(s) {', '.join(unknown)}; use {', '.join(METHODS)}, opencv")
    if name in ("vs-opencv", "all") and "opencv" not in chosen:
        chosen = (*chosen, "opencv")
    try:
        rows = run_experiments(name, trials=trials, methods=chosen, seed=seed, out=out, progress=not no_progress,
                               document=update_doc)
    except ValueError as error:
        raise CommandError(str(error)) from None
    click.echo(f"wrote {out / 'results.csv'} ({len(rows)} rows), {out / 'tables.md'} and the plots"
               + (f"; updated {update_doc}" if update_doc else ""))


def main() -> None:
    """Console entry point: no Python traceback reaches the user unless SELFCAL_DEBUG is set."""
    try:
        cli(prog_name="selfcal")
    except Exception as error:  # noqa: BLE001 - the last line of defence of a command-line tool
        if os.environ.get("SELFCAL_DEBUG"):
            raise
        click.echo(f"selfcal: internal error: {type(error).__name__}: {error} "
                   "(run with SELFCAL_DEBUG=1 for the traceback, and please report it)", err=True)
        sys.exit(3)
