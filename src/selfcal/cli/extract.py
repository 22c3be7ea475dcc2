"""``selfcal extract``: images and robot poses to a session (imports OpenCV)."""

from __future__ import annotations

import shutil
import tempfile
from dataclasses import replace
from glob import glob
from pathlib import Path

import click
import numpy as np

from selfcal.cli.options import FiniteFloat, existing_file, parse_numbers, parse_prior, pixel_noise_option, prior_options
from selfcal.errors import InputError
from selfcal.io.output import refuse_overwriting_inputs, swap_in
from selfcal.io.pose_files import pair_images_with_poses, pair_list_with_poses
from selfcal.io.session_file import write_session
from selfcal.parallel import available_cores

#: Notes printed in full before the rest is counted.
NOTES_SHOWN = 20


@click.command()
@click.option("--images", "image_glob", default=None, metavar="GLOB",
              help="Image files, e.g. 'data/*.png' (quoted; sorted by name, digits as numbers), or a folder.")
@click.option("--poses", "poses_source", default=None, metavar="FILE",
              help="Robot poses (T_base_flange): a file, or a glob of one file per image.")
@click.option("--pairs", "pair_list", type=click.Path(dir_okay=False, path_type=Path), default=None, metavar="FILE",
              help="Instead of --images and --poses: a list of 'IMAGE POSE_FILE' lines.")
@click.option("--pose-format", default=None, metavar="FORMAT",
              help="rowmajor4x4, colmajor4x4, rowmajor3x4, colmajor3x4 (text matrices), visp_yaml, "
                   "csv:CONVENTION (a CSV with a header), yaml:CONVENTION (key-value YAML), opencv_yaml[:KEY], "
                   "npz[:KEY]; add :inverse for poses written as T_flange_base.")
@click.option("--bag", type=click.Path(path_type=Path), default=None, metavar="FILE",
              help="Instead of --images and --poses: a ROS 1 bag or a ROS 2 bag folder (sqlite3 or MCAP); the flange "
                   "pose of each image from /tf and /tf_static at its stamp (metres).")
@click.option("--image-topic", default=None, metavar="TOPIC", help="--bag: the sensor_msgs Image or CompressedImage topic.")
@click.option("--base-frame", default=None, metavar="FRAME", help="--bag: the robot's base frame, e.g. base_link.")
@click.option("--flange-frame", default=None, metavar="FRAME", help="--bag: the flange frame, e.g. tool0.")
@click.option("--every", type=click.IntRange(min=1), default=1, show_default=True, metavar="N",
              help="--bag: keep every N-th usable image.")
@click.option("--stationary", is_flag=True, help="--bag: one image per stop of the robot (the middle of each still run).")
@click.option("--max-speed", default="5,0.5", show_default=True, metavar="MM_S,DEG_S",
              help="--bag: images taken while the flange moved faster are left out.")
@click.option("--tf-tolerance", type=FiniteFloat(0.0, open_low=True, high=86400.0), default=0.05, show_default=True,
              metavar="S", help="--bag: largest gap between an image's stamp and the nearest tf record of a moving "
                                "link (at most a day).")
@click.option("--units", type=click.Choice(["mm", "m"]), default=None,
              help="Length unit of the poses (required unless the format defines it).")
@click.option("--angle-unit", type=click.Choice(["deg", "rad"]), default=None,
              help="Angle unit of CSV poses with Euler angles or rotation vectors.")
@click.option("--detector", required=True, metavar="D",
              help="features (natural scene points), circles, crosses, template, chessboard:COLSxROWS, "
                   "charuco:COLSxROWS:SQUARE_MM:DICT (then :MARKER_MM, :legacy or both), circlegrid:COLSxROWS "
                   "(dots, dark or bright), aruco:DICT or apriltag:FAMILY "
                   "(marker corners, id 4 * marker + corner; Kalibr's AprilGrid is apriltag:36h11).")
@click.option("--points", default=None, metavar="SPEC",
              help="auto:N, board or marker corner ids (0,475) or pixel seeds in the reference image (u,v;u,v) "
                   "[default: every board corner; auto:200 for features; auto:8 for other detectors].")
@click.option("--mask", type=click.Path(dir_okay=False, path_type=Path), default=None, metavar="FILE",
              help="features: regions to leave out, an image (black = excluded) or a .json/.yaml file "
                   "{exclude_px: [[[u, v], ...], ...]}.")
@click.option("--jobs", type=click.IntRange(min=1), default=None,
              help="features: threads that find, match and align the keypoints (the session is the same for any "
                   "number). [default: the cores available]")
@click.option("--setup", type=click.Choice(["eye-in-hand", "eye-to-hand"]), default="eye-in-hand", show_default=True,
              help="eye-to-hand: the camera is fixed and the points are on the gripper (the session says so; the "
                   "static background is left out of circles and crosses; --prior-mount is T_base_camera).")
@click.option("--reference", default=None, metavar="NAME",
              help="Reference image [default: the one whose orientation the most images share].")
@click.option("--overlays", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Write a PNG per image with every detection and its id drawn.")
@pixel_noise_option("Expected noise of the points (for the correspondence checks).")
@prior_options
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), required=True,
              help="Session file to write (.json for JSON, else YAML).")
def extract(image_glob, poses_source, pair_list, pose_format, bag, image_topic, base_frame, flange_frame, every, stationary,
            max_speed, tf_tolerance, units, angle_unit, detector, points, mask, jobs, setup, reference, overlays, pixel_noise,
            prior_intrinsics, prior_mount, out):
    """Detect and track feature points in images and write a session with the robot poses.

    \b
    Examples:
      selfcal extract --images 'cell/*.png' --poses cell/poses.txt --pose-format rowmajor4x4 --units m \\
          --detector charuco:12x9:60:DICT_5X5_1000 --points 0,87 --out cell.json
      selfcal extract --images 'run/*.png' --poses run/poses.csv --pose-format csv:kuka_abc --units mm \\
          --angle-unit deg --detector circles --points auto:8 --out run.yaml
      selfcal extract --images 'room/*.png' --poses room/poses.txt --pose-format rowmajor4x4 --units m \\
          --detector features --out room.json
      selfcal extract --bag cell.mcap --image-topic /camera/image_raw --base-frame base_link \\
          --flange-frame tool0 --stationary --detector circles --out cell.yaml
    """
    from selfcal.vision.extract import extract as run_extract
    from selfcal.vision.extract import load_gray
    from selfcal.vision.overlays import write_overlays

    staging, pairing = None, None
    refuse_overwriting_inputs(out, [bag, pair_list, mask, existing_file(prior_mount), *_pose_files(poses_source)])
    if bag is not None:
        images, poses, format_unit, staging = _from_bag(bag, image_topic, base_frame, flange_frame, every, stationary,
                                                        max_speed, tf_tolerance, pair_list, image_glob, poses_source,
                                                        pose_format, out)
    elif pair_list is not None:
        mixed = [name for name, value in (("--images", image_glob), ("--poses", poses_source)) if value is not None]
        if mixed or pose_format is None:
            raise InputError(f"--pairs lists the images and their pose files: "
                             f"{'drop ' + ' and '.join(mixed) if mixed else 'give --pose-format'}")
        images, poses, format_unit, pairing = pair_list_with_poses(pair_list, pose_format, angle_unit=angle_unit)
    else:
        given = [name for name, value in (("--images", image_glob), ("--poses", poses_source),
                                          ("--pose-format", pose_format)) if value is None]
        if given:
            raise InputError(f"give {', '.join(given)} (images and a pose file), or --pairs, or --bag")
        images, poses, format_unit, pairing = pair_images_with_poses(image_glob, poses_source, pose_format,
                                                                     angle_unit=angle_unit)
    if pairing is not None:
        click.echo(f"{len(images)} images paired with their poses {pairing}")
    if format_unit is not None and units not in (None, format_unit):
        raise InputError(f"--units {units}: {pose_format or 'tf'} poses are in {format_unit}")
    length_unit = units or format_unit
    if length_unit is None:
        raise InputError(f"{pose_format} poses carry no unit: give --units m or --units mm")
    if staging is None:
        refuse_overwriting_inputs(out, images, what="the image")
        not_text = next((p for p in images if not _is_utf8(str(p))), None)
        if not_text is not None:
            raise InputError(f"{not_text}: the file name is not UTF-8, and the session records it as text; rename the "
                             "file")
    try:
        prior = parse_prior(length_unit, prior_intrinsics, prior_mount)
        extraction = run_extract(images, poses, length_unit=length_unit, detector=detector, points=points,
                                 reference=reference, session_dir=out.parent, pixel_noise_px=pixel_noise, prior=prior,
                                 mask=mask, setup=setup, jobs=jobs or available_cores())
        if staging is not None:  # the bag's images replace the previous ones only now that the session is made
            extraction, images = _images_in_place(extraction, images, staging, _bag_images(out))
    finally:
        if staging is not None:
            shutil.rmtree(staging, ignore_errors=True)
    write_session(extraction.session, out)
    session = extraction.session
    seen = np.all(np.isfinite(session.points_px), axis=2)
    click.echo(f"wrote {out}: {len(session.stations)} stations, {session.n_points} points, "
               f"{int(seen.sum())} of {seen.size} observations found (reference {session.reference})")
    if extraction.dropped:
        click.echo(f"dropped {len(extraction.dropped)} track(s) the robust solve found wrong: "
                   f"{', '.join(extraction.dropped[:NOTES_SHOWN])}")
    for note in extraction.notes[:NOTES_SHOWN]:
        click.echo(f"  - {note}")
    if len(extraction.notes) > NOTES_SHOWN:
        click.echo(f"  ... and {len(extraction.notes) - NOTES_SHOWN} more")
    if overlays:
        written = write_overlays(overlays, [load_gray(p) for p in images], extraction)
        click.echo(f"overlays: {len(written)} images in {overlays}")


def _is_utf8(text: str) -> bool:
    """Whether a path (with the bytes that are not UTF-8 as surrogates, as Python reads them) is UTF-8 text."""
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        return False
    return True


def _pose_files(source: str | None) -> list[str]:
    """The files ``--poses`` names: one file, or a glob's matches."""
    if source is None:
        return []
    return sorted(glob(source)) if any(c in source for c in "*?[") else [source]


def _from_bag(bag, image_topic, base_frame, flange_frame, every, stationary, max_speed, tf_tolerance, pair_list,
              image_glob, poses_source, pose_format, out):
    """Images (written beside the session) and poses (metres) from a ROS bag."""
    from selfcal.vision.rosbag import read_bag, write_frames

    mixed = [name for name, value in (("--pairs", pair_list), ("--images", image_glob), ("--poses", poses_source),
                                      ("--pose-format", pose_format)) if value is not None]
    if mixed:
        raise InputError(f"{', '.join(mixed)}: a bag brings its own images and poses; drop {' and '.join(mixed)} or --bag")
    missing = [name for name, value in (("--image-topic", image_topic), ("--base-frame", base_frame),
                                        ("--flange-frame", flange_frame)) if not value]
    if missing:
        raise InputError(f"--bag needs {', '.join(missing)}")
    if stationary and every != 1:
        raise InputError("--every and --stationary choose the images in two ways; give one")
    mm_s, deg_s = parse_numbers(max_speed, 2, "--max-speed")
    if mm_s <= 0 or deg_s <= 0:
        raise InputError(f"--max-speed {max_speed}: both speeds must be positive")
    frames = read_bag(bag, image_topic, base_frame, flange_frame, every=every, stationary=stationary,
                      tf_tolerance_s=tf_tolerance, max_speed=(mm_s / 1000.0, deg_s))
    for note in frames.notes:
        click.echo(f"  - {note}")
    try:  # written beside the previous images, which stay until this extraction has made its session
        out.parent.mkdir(parents=True, exist_ok=True)
        staging = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.stem}-images."))
    except OSError as error:
        raise InputError(f"{out.parent}: cannot write the images ({error.strerror or error})") from None
    try:
        images = write_frames(frames, staging)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    click.echo(f"{len(images)} images from {bag} written to {_bag_images(out)}")
    return images, frames.T_base_flange, "m", staging


def _bag_images(out: Path) -> Path:
    """Where the images of a bag extracted into the session ``out`` go: ``<out>-images/`` beside it."""
    return out.parent / f"{out.stem}-images"


def _images_in_place(extraction, images: list[Path], staging: Path, final: Path):
    """Swap the folder of images written to ``staging`` in as ``final`` (:func:`~selfcal.io.output.swap_in`) and
    point the extraction's session at them."""
    swap_in(staging, final)
    session = extraction.session  # its image paths are relative to its folder, which holds both
    prefix = f"{staging.name}/"
    stations = tuple(replace(s, image=f"{final.name}/{s.image[len(prefix):]}")
                     if s.image and s.image.startswith(prefix) else s for s in session.stations)
    return replace(extraction, session=replace(session, stations=stations)), [final / p.name for p in images]
