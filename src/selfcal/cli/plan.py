"""``selfcal plan``: the stations to visit, checked and predicted before the robot moves; ``--check`` predicts
a pose list the user already has."""

from __future__ import annotations

from pathlib import Path

import click
import numpy as np

from selfcal.camera import Distortion, DistortionModel
from selfcal.cli.options import (NON_NEGATIVE, PIXEL_NOISE, POSITIVE, existing_file, parse_numbers, parse_pose_option,
                                 parse_prior_intrinsics, pose_convention, robot_noise)
from selfcal.errors import InputError
from selfcal.session import Setup
from selfcal.geometry import invert_transform, transform_to_pose
from selfcal.noise import AUTO, NoiseModel, RobotNoise
from selfcal.planning.plan_file import PlanFile, guesses_in_mm, guesses_to_dict, load_plan, write_plan
from selfcal.io.pose_files import pose_csv_text
from selfcal.planning.candidates import Bounds
from selfcal.planning.check import check_poses
from selfcal.planning.design import PROTOCOLS
from selfcal.planning.guesses import DEPTH_ERROR, FOCAL_ERROR, MOUNT_ERROR_DEG, Guesses
from selfcal.planning.information import DEFAULT_TARGET, Target
from selfcal.planning.planned import Plan, make_plan
from selfcal.solvers import calibrate
from selfcal.solvers.engine.model import ModelSpec
from selfcal.solvers.options import PIXEL_NOISE_PX
from selfcal.units import length_to_mm, mm_to_length
from selfcal.io.output import refuse_overwriting_inputs, write_text

#: Parameters printed, with their unit.
#: The flange's largest displacement from the reference pose when --max-translation is not given.
MAX_TRANSLATION_MM = Bounds.max_translation_mm
SHOWN = (("fu", "px"), ("fv", "px"), ("skew", "px"), ("u0", "px"), ("v0", "px"), ("rotation_deg", "deg"),
         ("translation", None), ("k1", ""), ("k2", ""), ("p1", ""), ("p2", ""))


def _guesses(intrinsics, image_size, mount, points, reference_T, units, angle_unit, distortion,
             setup: Setup) -> Guesses:
    missing = [flag for flag, value in (("--intrinsics-guess", intrinsics), ("--image-size", image_size),
                                        ("--mount-guess", mount), ("--points-camera", points)) if value is None]
    if missing:
        raise InputError(f"{', '.join(missing)}: the planner needs guesses of the camera, its mount and the points; "
                         "give them (see selfcal plan --help)")
    width, height = parse_numbers(image_size, 2, "--image-size")
    if not (width >= 1 and height >= 1 and width == int(width) and height == int(height)):
        raise InputError(f"--image-size: {image_size!r}: give W,H in whole pixels")
    values = parse_numbers(points, None, "--points-camera")
    if len(values) % 3:
        raise InputError(f"--points-camera: {len(values)} numbers; write X,Y,Z for every point, points separated by ';'")
    scale = length_to_mm(1.0, units)
    T_mount_camera = parse_pose_option(mount, "--mount-guess", units, angle_unit)
    T_mount_camera[:3, 3] *= scale
    reference_T = reference_T.copy()
    reference_T[:3, 3] *= scale
    return Guesses(K=parse_prior_intrinsics(intrinsics, "--intrinsics-guess"), image_size=(int(width), int(height)),
                   T_mount_camera=T_mount_camera, points_camera=np.reshape(values, (-1, 3)) * scale,
                   T_base_flange_reference=reference_T, distortion=distortion, setup=setup)


def _bounds(max_translation, max_rotation, workspace, margin, units) -> Bounds:
    box = None
    if workspace is not None:
        box = np.reshape(parse_numbers(workspace, 6, "--workspace"), (3, 2)) * length_to_mm(1.0, units)
    max_translation_mm = MAX_TRANSLATION_MM if max_translation is None else length_to_mm(max_translation, units)
    return Bounds(max_translation_mm=max_translation_mm, max_rotation_deg=max_rotation, workspace_mm=box,
                  margin_px=margin)


def _format_std(std: dict, unit: str, target: Target | None = None) -> list[str]:
    lines = []
    aims = {} if target is None else {Target.reported_name(k): v for k, v in target.std.items()}
    for name, shown_unit in SHOWN:
        if name not in std:
            continue
        value = std[name] if name != "translation" else mm_to_length(std[name], unit)
        aim = aims.get(name)
        if aim is not None and name == "translation":
            aim = mm_to_length(aim, unit)
        suffix = f"   (target {aim:.3g})" if aim is not None else ""
        lines.append(f"  {name:<14} +-{value:.3g} {shown_unit if shown_unit is not None else unit}{suffix}")
    return lines


def _plan_block(plan: Plan, spec: ModelSpec, units: str, robot: RobotNoise | None, names: list[str]) -> dict:
    def lengths(std: dict) -> dict:
        return {k: (mm_to_length(v, units) if k.startswith("translation") else v) for k, v in std.items()}

    bounds = plan.bounds
    block = {
        "protocol": plan.protocol,
        "method": "sun2017" if plan.protocol == "sun2017" else "refined",
        "pixel_noise_px": spec.pixel_noise_px,
        "robot_noise": None if robot is None else {"position": mm_to_length(robot.position_mm, units),
                                                   "rotation_deg": robot.rotation_deg},
        "model": {"skew": spec.skew, "distortion": str(spec.distortion)},
        "bounds": {"max_translation": mm_to_length(bounds.max_translation_mm, units),
                   "max_rotation_deg": bounds.max_rotation_deg, "margin_px": bounds.margin_px,
                   "workspace": None if bounds.workspace_mm is None
                   else (bounds.workspace_mm / length_to_mm(1.0, units)).tolist()},
        "robust_to": {"focal_length": FOCAL_ERROR, "mount_rotation_deg": MOUNT_ERROR_DEG, "point_depth": DEPTH_ERROR},
        "target_std": {k: (mm_to_length(v, units) if k == "t" else v) for k, v in plan.target.std.items()},
        "target_met": plan.target_met,
        "guesses": guesses_to_dict(plan.guesses, units),
        "kinds": dict(zip(names, plan.design.kinds)),
        "predicted_std": lengths(plan.design.std),
    }
    if plan.sun2017_std is not None:
        block["predicted_std_sun2017"] = lengths(plan.sun2017_std)
    return block


def _write_csv(path: Path, names: list[str], poses: np.ndarray, convention: str, angle_unit: str) -> None:
    write_text(path, pose_csv_text(names, poses, convention, degrees=angle_unit == "deg"))


@click.command()
@click.option("--intrinsics-guess", metavar="FU,FV,U0,V0", help="Guessed intrinsics in pixels.")
@click.option("--image-size", metavar="W,H", help="Image width and height in pixels.")
@click.option("--mount-guess", metavar="CONVENTION:VALUES|RESULT.json",
              help="Guessed T_flange_camera, written as --prior-mount of solve takes it (lengths in --units); "
                   "T_base_camera with --check of an eye-to-hand session.")
@click.option("--points-camera", metavar="X,Y,Z;X,Y,Z",
              help="Guessed scene points in the camera frame at the reference pose (--units), at least two.")
@click.option("--reference-pose", metavar="CONVENTION:VALUES",
              help="The reference flange pose T_base_flange, where the points are guessed (--units).")
@click.option("--pose-convention", default="xyz_quat_wxyz", show_default=True, callback=pose_convention,
              help="How the planned poses are written (the plan file and --csv).")
@click.option("--angle-unit", type=click.Choice(["deg", "rad"]), default="deg", show_default=True,
              help="Angle unit of the poses given and written.")
@click.option("--units", type=click.Choice(["mm", "m"]), default="mm", show_default=True,
              help="Length unit of the guesses, the workspace and the written poses.")
@click.option("--stations", type=click.IntRange(6, 200), default=12, show_default=True,
              help="Stations of a free design, the reference included.")
@click.option("--protocol", type=click.Choice(PROTOCOLS), default="free", show_default=True,
              help="free: any motions, for method refined; sun2017: three pure translations and two rotations "
                   "(the paper's method).")
@click.option("--max-translation", type=POSITIVE, default=None, metavar="LENGTH",
              help="Largest flange displacement from the reference pose (--units) [default: 50 mm].")
@click.option("--max-rotation", type=POSITIVE, default=30.0, show_default=True, metavar="DEG",
              help="Largest flange orientation change from the reference pose (at most 90).")
@click.option("--workspace", metavar="XMIN,XMAX,YMIN,YMAX,ZMIN,ZMAX",
              help="Box the flange origin must stay in, base frame (--units).")
@click.option("--margin", type=NON_NEGATIVE, default=20.0, show_default=True, metavar="PX",
              help="Every point stays this far inside the image at every station.")
@click.option("--pixel-noise", type=PIXEL_NOISE, default=PIXEL_NOISE_PX, show_default=True, metavar="PX",
              help="Expected image noise the accuracy is predicted at.")
@click.option("--robot-noise", callback=robot_noise, default="none", show_default=True, metavar="MM,DEG|none",
              help="Noise of the robot's pose readings put into the prediction: position in millimetres and "
                   "rotation in degrees, whatever --units says (as solve reads it).")
@click.option("--skew", type=click.Choice(["zero", "free"]), default=None,
              help="Whether the skew is estimated [default: free for sun2017, zero otherwise].")
@click.option("--distortion", type=click.Choice([m.value for m in DistortionModel]), default="none", show_default=True,
              help="Lens distortion coefficients estimated (zero in the guesses).")
@click.option("--target-std", metavar="SPEC", default=None,
              help="Find the fewest stations that reach these standard errors, e.g. rot=0.05deg,t=1mm,fu=0.2% "
                   "(quantities rot, t, fu, fv, u0, v0).")
@click.option("--max-stations", type=click.IntRange(6, 200), default=40, show_default=True,
              help="With --target-std: the most stations tried.")
@click.option("--seed", type=click.IntRange(0, 2**32 - 1), default=2017, show_default=True, help="Seed of the candidate draws.")
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Plan file to write (a selfcal-session/1 file with the poses and a plan block).")
@click.option("--csv", "csv_path", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Also write the poses as CSV in --pose-convention, for a robot program.")
@click.option("--setup", type=click.Choice([str(s) for s in Setup]), default=str(Setup.EYE_IN_HAND), show_default=True,
              help="eye-to-hand: a camera fixed in the cell and marks on the gripper; --mount-guess is then "
                   "T_base_camera, --points-camera the marks in the camera frame at --reference-pose.")
@click.option("--check", "check_path", type=click.Path(dir_okay=False), default=None,
              help="Predict the accuracy of this session's poses instead (guesses from its plan block unless given).")
def plan(intrinsics_guess, image_size, mount_guess, points_camera, reference_pose, pose_convention, angle_unit,
         units, stations, protocol, max_translation, max_rotation, workspace, margin, pixel_noise, robot_noise,
         skew, distortion, target_std, max_stations, seed, setup, out, csv_path, check_path):
    """Plan the robot's stations before it moves: every point kept in view (also when the guesses are wrong
    by 10 % in focal length, 5 deg in mount rotation and 20 % in depth), no degenerate motion, and the
    accuracy predicted (Cramér-Rao bound at --pixel-noise). With --setup eye-to-hand the camera is fixed and
    the marks on the gripper: the bounds hold for the flange, the guessed mount is T_base_camera.

    Exit code 0; 1 when --target-std is not met within --max-stations (the best plan is written all the same);
    2 on bad input.

    \b
    Examples:
      selfcal plan --intrinsics-guess 800,600,400,280 --image-size 1000,1000 \\
        --mount-guess xyz_rotvec:13.79,-13.10,-23.43,0.728,-80.04,-2.332 \\
        --points-camera '200,200,500;-200,-200,500' --reference-pose xyz_euler_xyz:600,0,800,180,0,90 \\
        --max-translation 40 --max-rotation 30 --out plan.yaml --csv poses.csv
      selfcal plan --check plan.yaml
    """
    ctx = click.get_current_context()
    if protocol == "sun2017" and ctx.get_parameter_source("stations") not in (None, click.core.ParameterSource.DEFAULT):
        raise InputError("--stations: the sun2017 protocol always has six stations (the reference, three translations "
                         "and two rotations); drop --stations or --protocol")
    if robot_noise == AUTO:
        raise InputError("--robot-noise auto: a plan predicts the accuracy at a stated noise; give MM,DEG or none")
    spec_skew = (protocol == "sun2017") if skew is None else skew == "free"
    # the planner works in millimetres: the noise converted once, as solve converts it to the session's unit
    spec = ModelSpec.of(NoiseModel(pixel_noise, robot_noise), "mm", skew=spec_skew, distortion=distortion)
    bounds = _bounds(max_translation, max_rotation, workspace, margin, units)
    if check_path is not None:
        if ctx.get_parameter_source("setup") not in (None, click.core.ParameterSource.DEFAULT):
            raise InputError("--setup: with --check the setup is the session's (its field 'setup'); drop --setup")
        _check(check_path, spec, bounds, target_std, seed, dict(intrinsics=intrinsics_guess, image_size=image_size,
               mount=mount_guess, points=points_camera, reference=reference_pose, angle_unit=angle_unit))
        return
    if out is None:
        raise InputError("--out: say where to write the plan (or give --check SESSION)")
    refuse_overwriting_inputs(out, [csv_path], what="the --csv file")
    for option, path in (("--out", out), ("--csv", csv_path)):
        refuse_overwriting_inputs(path, [existing_file(mount_guess)], option)
    if reference_pose is None:
        raise InputError("--reference-pose: the planner needs the reference flange pose (where the points are guessed)")
    reference_T = parse_pose_option(reference_pose, "--reference-pose", units, angle_unit, result_file=False)
    setup = Setup(setup)
    if setup == Setup.EYE_TO_HAND and protocol == "sun2017":
        raise InputError("--protocol sun2017: its pure rotations would be rotations of the flange about the robot "
                         "base's origin for a fixed camera; use --protocol free (method refined)")
    guesses = _guesses(intrinsics_guess, image_size, mount_guess, points_camera, reference_T, units, angle_unit,
                       Distortion(), setup)
    target = Target.parse(target_std or DEFAULT_TARGET, guesses.K[0, 0])
    made = make_plan(guesses, bounds, spec, target, protocol=protocol, stations=stations,
                     search_target=target_std is not None, max_stations=max_stations, rng=np.random.default_rng(seed))
    session = made.session(units)
    write_plan(session, _plan_block(made, spec, units, robot_noise, made.names), out,
               pose_convention=pose_convention, angle_unit=angle_unit)
    if csv_path is not None:
        _write_csv(csv_path, made.names, session.T_base_flange, pose_convention, angle_unit)
    kinds = made.design.kinds
    click.echo(f"wrote {out}: {len(kinds)} stations (the reference, {kinds.count('translation')} pure translations, "
               f"{len(kinds) - 1 - kinds.count('translation')} rotating motions) for method "
               f"{'sun2017' if protocol == 'sun2017' else 'refined'}" + (f"; poses also in {csv_path}" if csv_path else ""))
    click.echo(f"every point stays {margin:g} px inside the image at every station, also with the focal length "
               f"{FOCAL_ERROR:.0%} off, the mount {MOUNT_ERROR_DEG:g} deg off and the depths {DEPTH_ERROR:.0%} off")
    click.echo(f"predicted standard errors (Cramér-Rao, {pixel_noise:g} px"
               + ("" if robot_noise is None else f", robot {robot_noise}") + "):")
    for line in _format_std(made.design.std, units, made.target if target_std else None):
        click.echo(line)
    if made.sun2017_std is not None:
        click.echo("method sun2017 (its own equations, linearised):")
        for line in _format_std(made.sun2017_std, units):
            click.echo(line)
    if made.target_met is False:
        click.echo(f"selfcal: warning: no plan of up to {max_stations} stations within the bounds reaches --target-std "
                   f"{target_std}; the plan written has {len(kinds)} stations and reaches the above", err=True)
        raise SystemExit(1)
    if made.target_met:
        click.echo(f"the fewest stations that reach --target-std {target_std}: {len(kinds)}")


def _check(path: str, spec: ModelSpec, bounds: Bounds, target_std: str | None, seed: int, given: dict) -> None:
    planned: PlanFile = load_plan(path)
    session = planned.session
    unit = session.length_unit
    poses = session.T_base_flange.copy()
    poses[:, :3, 3] = length_to_mm(poses[:, :3, 3], unit)
    if any(given[k] is not None for k in ("intrinsics", "image_size", "mount", "points")):
        if given["reference"] is not None:
            raise InputError("--reference-pose: with --check the reference is the session's reference station")
        guesses = _guesses(given["intrinsics"], given["image_size"] or ",".join(map(str, session.image_size)),
                           given["mount"], given["points"], session.stations[session.reference_index].T_base_flange,
                           unit, given["angle_unit"], Distortion(), session.setup)
    elif planned.plan is None and np.isfinite(session.points_px).any():
        guesses = _guesses_of_calibration(session)
        click.echo(f"{path}: not a plan; the guesses are the session's own calibration (selfcal solve)")
    else:
        guesses = planned.guesses()
    target = Target.parse(target_std or DEFAULT_TARGET, guesses.K[0, 0])
    found = check_poses(guesses, poses, session.points_px, spec, target, bounds, np.random.default_rng(seed))
    unseen = int((~found.visible).sum())
    click.echo(f"{path}: {len(poses)} stations, {session.n_points} points"
               + (f" ({unseen} observations predicted outside the image or behind the camera, left out)" if unseen else ""))
    click.echo(f"predicted standard errors (Cramér-Rao, {spec.pixel_noise_px:g} px):")
    for line in _format_std(found.std, unit, target if target_std else None):
        click.echo(line)
    click.echo(f"weakest directions (unit vectors, each parameter over its target {target_std or DEFAULT_TARGET}):")
    for direction in found.weak:
        click.echo(f"  {direction.describe()}")
    if found.best_motion is not None:
        best = found.best_motion.copy()
        best[:3, 3] = mm_to_length(best[:3, 3], unit)
        pose = ",".join(f"{v:.6g}" for v in transform_to_pose(best, "xyz_quat_wxyz", degrees=True))
        after = found.std_with_best
        click.echo(f"the motion that would help most: a {'pure translation' if found.best_motion_kind == 'translation' else 'rotation with translation'} "
                   f"to xyz_quat_wxyz:{pose}; then fu +-{after['fu']:.3g} px, rotation +-{after['rotation_deg']:.3g} deg, "
                   f"translation +-{mm_to_length(after['translation'], unit):.3g} {unit}")
    else:
        click.echo("no motion within the bounds keeps every point in view; allow larger motions or lower --margin")


def _guesses_of_calibration(session) -> Guesses:
    """The planner's guesses, in millimetres, from a calibration of a session with observations: its camera, lens
    and mount, and its scene points seen from the reference station."""
    calibration = calibrate(session, folds=None)
    T_scene_camera = session.T_scene_mount[session.reference_index] @ calibration.T_mount_camera
    points = invert_transform(T_scene_camera) @ np.column_stack([calibration.points_scene,
                                                                 np.ones(len(calibration.points_scene))]).T
    return guesses_in_mm(session, calibration.K, calibration.T_mount_camera, points[:3].T, calibration.distortion)
