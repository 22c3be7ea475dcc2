"""``selfcal simulate``: a simulated session and its truth file; optionally its rendered images (OpenCV)."""

from __future__ import annotations

import os
import shlex
from pathlib import Path

import click
import numpy as np

from selfcal.cli.options import NON_NEGATIVE, FiniteFloat, pose_convention
from selfcal.errors import InputError
from selfcal.io.output import refuse_overwriting_inputs
from selfcal.io.pose_files import pose_csv_text
from selfcal.planning.plan_file import load_plan
from selfcal.session import Setup
from selfcal.sim.fixed_camera import gripper_world
from selfcal.sim.scenes import FEATURES, SCENES, scene_world, world_of_session
from selfcal.sim.truth_file import write_simulation
from selfcal.io.output import write_text


@click.command()
@click.option("--scene", type=click.Choice(SCENES), default=None,
              help="paper (the default): Sun et al. 2017, Section IV and Table II; rich: 8 points, 6 translations "
                   "and 4 general motions that keep the points in view.")
@click.option("--setup", type=click.Choice([str(s) for s in Setup]), default=str(Setup.EYE_IN_HAND), show_default=True,
              help="eye-to-hand: a camera fixed in the cell and 8 marks on the gripper (8 translations, 3 rotations "
                   "of the flange, 9 turns; the session says setup: eye-to-hand).")
@click.option("--plan", "plan_path", type=click.Path(dir_okay=False), default=None,
              help="Simulate a plan file of 'selfcal plan' instead of a scene: its guesses as the truth, its poses "
                   "as the stations (the plan block is kept in the session).")
@click.option("--image-noise", type=NON_NEGATIVE, default=0.0, show_default=True, metavar="PX",
              help="Standard deviation of Gaussian noise on each image coordinate.")
@click.option("--motion-noise", type=NON_NEGATIVE, default=0.0, show_default=True, metavar="MM",
              help="Standard deviation of Gaussian noise on each recorded flange position coordinate.")
@click.option("--depth-offset", type=FiniteFloat(), default=0.0, show_default=True, metavar="MM",
              help="Added to the depth of P1 in the reference view (breaks the paper's equal-depth assumption).")
@click.option("--seed", type=click.IntRange(0, 2**32 - 1), default=0, show_default=True, help="Seed of the noise generator.")
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), required=True,
              help="Session file to write (.json for JSON, else YAML).")
@click.option("--truth", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Truth file to write [default: OUT with the suffix .truth.json].")
@click.option("--units", type=click.Choice(["mm", "m"]), default="mm", show_default=True,
              help="Length unit of the written poses.")
@click.option("--pose-convention", default="xyz_quat_wxyz", show_default=True, callback=pose_convention,
              help="How the flange poses are written (any pose_convention of the session format).")
@click.option("--angle-unit", type=click.Choice(["deg", "rad"]), default="deg", show_default=True,
              help="Angle unit for Euler and rotation-vector poses.")
@click.option("--render", "render_dir", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Also render an image per station into this folder (a sticker at every point, a textured "
                   "wall behind) and name the images in the session.")
@click.option("--feature", type=click.Choice(FEATURES), default="rings", show_default=True,
              help="With --render: the sticker drawn at each point.")
@click.option("--image-format", type=click.Choice(["png", "jpg"]), default="png", show_default=True,
              help="With --render: PNG, or JPEG at quality 90 (a third of the size).")
@click.option("--blur", type=NON_NEGATIVE, default=0.7, show_default=True, metavar="PX",
              help="With --render: Gaussian blur of the images.")
@click.option("--gray-noise", type=NON_NEGATIVE, default=1.0, show_default=True, metavar="LEVELS",
              help="With --render: Gaussian noise of the images in gray levels.")
def simulate(scene, setup, plan_path, image_noise, motion_noise, depth_offset, seed, out, truth, units, pose_convention,
             angle_unit, render_dir, feature, image_format, blur, gray_noise):
    """Write a simulated session (absolute flange poses) and its truth file; optionally render its images.

    \b
    Examples:
      selfcal simulate --scene paper --image-noise 0.5 --seed 1 --out paper.yaml
      selfcal simulate --scene rich --render images/ --feature rings --out rich.yaml
      selfcal simulate --plan plan.yaml --image-noise 0.5 --out planned.yaml
      selfcal simulate --setup eye-to-hand --image-noise 0.3 --render gripper/ --out gripper.yaml
    """
    if not out.name or out.name in (".", ".."):
        raise InputError(f"--out {out}: give a file name for the session, e.g. --out sim.yaml")
    refuse_overwriting_inputs(out, [plan_path])
    plan = None
    if plan_path is not None:
        ctx = click.get_current_context()
        given = [f"--{n.replace('_', '-')}" for n in ("scene", "setup", "depth_offset")
                 if ctx.get_parameter_source(n) not in (None, click.core.ParameterSource.DEFAULT)]
        if given:
            raise InputError(f"{', '.join(given)}: a plan brings its own scene; drop {' and '.join(given)} or --plan")
        planned = load_plan(plan_path)
        guesses = planned.guesses()  # taken as the truth
        world = world_of_session(planned.session, guesses.K, guesses.T_mount_camera, guesses.points_scene,
                                 distortion=guesses.distortion.as_dict(), kinds=(planned.plan or {}).get("kinds"))
        plan = planned.plan
        units = units if ctx.get_parameter_source("units") not in (None, click.core.ParameterSource.DEFAULT) \
            else planned.session.length_unit
    elif setup == Setup.EYE_TO_HAND:
        if scene is not None or depth_offset:
            raise InputError("--setup eye-to-hand simulates its own scene (a fixed camera, marks on the gripper); "
                             "drop --scene and --depth-offset")
        world = gripper_world()
    else:
        world = scene_world(scene or "paper", depth_offset_mm=depth_offset)
    truth_option = "--truth" if truth else "the truth file (--out with .truth.json)"
    truth = truth or out.with_suffix(".truth.json")
    refuse_overwriting_inputs(truth, [plan_path, out], truth_option, "the input or the session")
    if render_dir is not None:  # the pose file written beside the images
        refuse_overwriting_inputs(render_dir / "poses.csv", [plan_path, out, truth], "--render",
                                  "the input or another output")
    rng = np.random.default_rng(seed)
    images = None
    if render_dir is not None:
        from selfcal.sim.render import render_world

        paths = render_world(world, render_dir, feature=feature, blur_px=blur, noise=gray_noise, rng=rng,
                             image_format=image_format)
        images = [Path(os.path.relpath(p.resolve(), out.parent.resolve())).as_posix() for p in paths]
    session = write_simulation(world, out, truth, rng=rng, image_noise_px=image_noise, motion_noise_mm=motion_noise,
                     length_unit=units, pose_convention=pose_convention, angle_unit=angle_unit, seed=seed,
                     images=images, plan=plan)
    click.echo(f"wrote {out} ({len(world.names)} stations, {session.n_points} points) and {truth}"
               + (f"; images in {render_dir}" if render_dir else ""))
    if render_dir is not None:
        poses = _write_pose_csv(session.T_base_flange, render_dir, paths, pose_convention, angle_unit)
        click.echo(f"wrote {poses}, the recorded flange poses by image; detect and track the points with\n"
                   f"  selfcal extract --images '{render_dir}/*.{image_format}' --poses {poses} --pose-format csv:{pose_convention} "
                   f"--units {units} --angle-unit {angle_unit} --detector {DETECTOR_OF_FEATURE[feature]} "
                   + (f"--setup {setup} " if setup == Setup.EYE_TO_HAND else "")
                   + f"--out {shlex.quote(str(out.with_name(out.stem + '-extracted.yaml')))}")


#: The extract detector that finds each rendered sticker.
DETECTOR_OF_FEATURE = {"rings": "circles", "circles": "circles", "crosses": "crosses"}


def _write_pose_csv(T_base_flange: np.ndarray, render_dir: Path, images: list[Path], convention: str,
                    angle_unit: str) -> Path:
    """``render_dir/poses.csv``: the recorded flange poses ``(S, 4, 4)`` (the session's length unit) with an
    ``image`` column, as ``selfcal extract --pose-format csv:CONVENTION`` reads them."""
    path = render_dir / "poses.csv"
    write_text(path, pose_csv_text([Path(p).name for p in images], T_base_flange, convention,
                                  degrees=angle_unit == "deg", name_column="image"))
    return path
