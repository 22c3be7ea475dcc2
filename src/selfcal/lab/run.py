"""Run experiments and write their results: ``results.csv``, ``tables.md`` and a PNG per series."""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np
from tqdm import tqdm

from selfcal.errors import InputError
from selfcal.lab.montecarlo import trial_pool
from selfcal.lab.plotting import plot_series
from selfcal.lab.tables import paper_figure_points, tables_markdown
from selfcal.lab.series import EXPERIMENTS, SERIES, rows_of, run_level, write_csv

GENERATED = re.compile(r"(<!-- generated: start -->\n).*?(<!-- generated: end -->)", re.S)


def run_experiments(name: str, *, trials: int, methods, seed: int, out: Path, progress: bool = True,
                    document: Path | None = None, jobs: int = 1) -> list[dict]:
    """Run experiment ``name`` (a key of :data:`EXPERIMENTS`) and write its results into ``out``.

    Every (series, level) draws from its own generator, seeded by ``seed`` and its position, so a series
    gives the same numbers whether it runs alone or within ``all``, and whatever ``jobs``, the processes that
    calibrate the trials (:func:`~selfcal.lab.montecarlo.trial_pool`). With ``document``, the tables between
    the ``<!-- generated: start -->`` and ``<!-- generated: end -->`` markers of that Markdown file are
    replaced.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    series_run = list(EXPERIMENTS[name])
    rows = []
    total = sum(len(SERIES[s].levels) for s in series_run) * trials
    with (tqdm(total=total, disable=not progress, desc=f"selfcal experiment {name}", unit="trial") as bar,
          trial_pool(jobs) as pool):
        for series in series_run:
            series_index = list(SERIES).index(series)
            for level_index, level in enumerate(SERIES[series].levels):
                ticks = [0]

                def tick():
                    ticks[0] += 1
                    bar.update(1)

                rng = np.random.default_rng([seed, series_index, level_index])
                result = run_level(series, level, trials=trials, methods=methods, rng=rng, progress=tick, pool=pool)
                bar.update(trials - ticks[0])
                rows += rows_of(series, float(level), result)
    write_csv(rows, out / "results.csv")
    for series in series_run:
        plot_series(rows, series, SERIES[series].label, out / f"{series}.png",
                    paper_figure_points() if series == "image-noise" else None)
    (out / "tables.md").write_text(tables_markdown(rows, series_run) + "\n")
    if document is not None:
        document = Path(document)
        figures = os.path.relpath(out.resolve(), document.parent.resolve())
        text = document.read_text()
        if not GENERATED.search(text):
            raise InputError(f"{document} has no <!-- generated: start --> ... <!-- generated: end --> markers")
        tables = tables_markdown(rows, series_run, figures=Path(figures).as_posix())
        document.write_text(GENERATED.sub(lambda m: m.group(1) + tables + "\n" + m.group(2), text))
    return rows
