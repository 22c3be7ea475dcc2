"""``selfcal demo``: the paper's scene solved exactly, then rendered images -> extract -> solve (OpenCV)."""

from __future__ import annotations

import importlib.util
import tempfile
from pathlib import Path

import click
import numpy as np

from selfcal.cli.options import NON_NEGATIVE
from selfcal.cli.text import format_comparison
from selfcal.io.session_file import load_session, write_session
from selfcal.result import WarningKind
from selfcal.sim.paper import paper_world
from selfcal.sim.scenes import rich_world
from selfcal.sim.truth_file import write_simulation
from selfcal.solvers import calibrate


@click.command()
@click.option("--image-noise", type=NON_NEGATIVE, default=0.0, show_default=True, metavar="PX",
              help="Gaussian noise on the image points of the paper's scene.")
@click.option("--seed", type=click.IntRange(0, 2**32 - 1), default=0, show_default=True, help="Seed of the noise generators.")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Keep the simulated sessions, truths and images in this folder [default: a temporary folder].")
@click.option("--no-images", is_flag=True, help="Skip the second part (rendered images -> extract -> solve).")
def demo(image_noise, seed, out, no_images):
    """Two demonstrations: the paper's scene solved exactly, then rendered images -> extract -> solve.

    \b
    Examples:
      selfcal demo
      selfcal demo --image-noise 0.5 --out demo/
    """
    with tempfile.TemporaryDirectory(prefix="selfcal-demo-") as scratch:
        folder = out or Path(scratch)
        session_path, truth_path = folder / "paper.yaml", folder / "paper.truth.json"
        world = paper_world()
        write_simulation(world, session_path, truth_path, rng=np.random.default_rng(seed), image_noise_px=image_noise,
                         seed=seed)
        session = load_session(session_path)
        click.echo("selfcal demo, part 1: the simulated scene of Sun et al. (2017), two points, three translations, "
                   f"two rotations, image noise {image_noise:g} px")
        if out:
            click.echo(f"session {session_path}, truth {truth_path}")
        click.echo("")
        # refined: skew free (the paper's camera has skew 0.01 px) and the poses exact, as the simulated robot's are
        # (six stations cannot estimate a robot's noise; the default would assume 0.5 mm / 0.05 deg)
        for method, options in (("sun2017", {}), ("linear", {}), ("refined", {"skew": True, "robot_noise": None})):
            calibration = calibrate(session, method, pixel_noise_px=max(image_noise, 0.1), **options)
            note = (" (skew free: the paper's camera has skew 0.01 px; --robot-noise none: the simulated robot is "
                    "exact)" if method == "refined" else "")
            click.echo(f"method {method}{note}: verdict {calibration.verdict}")
            click.echo(format_comparison(calibration, K_true=world.K, T_flange_camera_true=world.T_flange_camera))
            click.echo("")
        outside = [w for w in calibration.warnings if w.kind == WarningKind.OUTSIDE_IMAGE]
        click.echo("warnings: the paper's rotations carry the points out of its 1000 x 1000 image:\n"
                   + "\n".join(f"  - {w}" for w in outside))
        if no_images:
            return
        if importlib.util.find_spec("cv2") is None:
            click.echo("\nselfcal demo, part 2 (rendered images -> extract -> solve) needs OpenCV, which is not "
                       "installed: pip install 'selfcal[vision]' brings it")
            return
        _rendered_part(folder, seed, keep=bool(out))


def _rendered_part(folder: Path, seed: int, *, keep: bool) -> None:
    from selfcal.sim.render import render_world
    from selfcal.vision.extract import extract

    click.echo("\nselfcal demo, part 2: rendered images of 8 ring stickers at 400-600 mm, 6 translations and 4 "
               "general motions -> extract (circles) -> solve (refined)")
    rich = rich_world()
    paths = render_world(rich, folder / "rich-images", feature="rings", rng=np.random.default_rng(seed))
    extraction = extract(paths, rich.T_base_flange, length_unit="mm", detector="circles", points="auto:8",
                         session_dir=folder)
    write_session(extraction.session, folder / "rich.yaml")
    seen = np.all(np.isfinite(extraction.session.points_px), axis=2)
    click.echo(f"extracted {int(seen.sum())} of {seen.size} observations from {len(paths)} images"
               + (f" (images and session kept in {folder})" if keep else ""))
    calibration = calibrate(extraction.session, "refined", skew=True, pixel_noise_px=0.1)
    click.echo(f"method refined: verdict {calibration.verdict}")
    click.echo(format_comparison(calibration, K_true=rich.K, T_flange_camera_true=rich.T_flange_camera))
