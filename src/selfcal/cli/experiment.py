"""``selfcal experiment``: the paper's experiments against the Cramér-Rao bound, and OpenCV beside them."""

from __future__ import annotations

from pathlib import Path

import click

from selfcal.errors import InputError
from selfcal.parallel import available_cores
from selfcal.solvers.options import Method

#: The keys of ``selfcal.lab.series.EXPERIMENTS`` (a test keeps them equal), written here so that loading the
#: command line does not load the lab and OpenCV.
EXPERIMENT_NAMES = ("image-noise", "motion-noise", "depth-offset", "vs-opencv", "all")


@click.command()
@click.argument("name", type=click.Choice(EXPERIMENT_NAMES))
@click.option("--trials", type=click.IntRange(min=2), default=200, show_default=True, help="Trials per level.")
@click.option("--methods", default="sun2017,linear,refined", show_default=True,
              help="Comma-separated selfcal methods (vs-opencv adds OpenCV's five hand-eye methods; name "
                   "'opencv' to keep them when you list methods).")
@click.option("--seed", type=click.IntRange(0, 2**32 - 1), default=0, show_default=True, help="Seed of every noise generator.")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), required=True,
              help="Folder for results.csv, tables.md and the plots.")
@click.option("--update-doc", type=click.Path(dir_okay=False, exists=True, path_type=Path), default=None,
              help="Also replace the generated tables of this Markdown file (docs/experiments.md).")
@click.option("--jobs", type=click.IntRange(min=1), default=None,
              help="Processes that calibrate the trials (the numbers do not change with it). [default: the cores "
                   "available]")
@click.option("--no-progress", is_flag=True, help="No progress bar.")
def experiment(name, trials, methods, seed, out, update_doc, jobs, no_progress):
    """Reproduce the paper's experiments against the Cramér-Rao bound, and compare with OpenCV.

    \b
    Examples:
      selfcal experiment image-noise --trials 200 --out results/
      selfcal experiment all --trials 200 --out docs/experiments --update-doc docs/experiments.md
    """
    from selfcal.lab.run import run_experiments

    known = [m.value for m in Method]
    chosen = tuple(m.strip() for m in methods.split(",") if m.strip())
    unknown = [m for m in chosen if m not in (*known, "opencv")]
    if unknown:
        raise InputError(f"--methods: unknown method(s) {', '.join(unknown)}; use {', '.join(known)}, opencv")
    if name in ("vs-opencv", "all") and "opencv" not in chosen:
        chosen = (*chosen, "opencv")
    rows = run_experiments(name, trials=trials, methods=chosen, seed=seed, out=out, progress=not no_progress,
                           document=update_doc, jobs=jobs or available_cores())
    click.echo(f"wrote {out / 'results.csv'} ({len(rows)} rows), {out / 'tables.md'} and the plots"
               + (f"; updated {update_doc}" if update_doc else ""))
