"""Markdown tables of experiment results (``tables.md``), and the paper's numbers beside ours."""

from __future__ import annotations

from selfcal.lab.series import PAPER_TABLE_III, SERIES

INTRINSICS = ("fu", "fv", "skew", "u0", "v0")
HAND_EYE = ("rotation_deg", "translation")


def _index(rows):
    return {(r["experiment"], r["level"], r["method"], r["parameter"]): r for r in rows}


def _cell(row, statistic="rms"):
    if row is None or row[statistic] != row[statistic]:
        return "-"
    value, bound = row[statistic], row["crlb"]
    if bound == bound and bound > 0 and statistic == "rms":
        return f"{value:.3g} ({value / bound:.2f})"
    return f"{value:.3g}"


def series_table(rows: list[dict], series: str) -> str:
    """RMS per level, method and parameter, with the bound; in brackets RMS / bound."""
    index = _index(rows)
    levels = sorted({r["level"] for r in rows if r["experiment"] == series})
    methods = list(dict.fromkeys(r["method"] for r in rows if r["experiment"] == series))
    parameters = (*INTRINSICS, *HAND_EYE)
    lines = [f"| {SERIES[series].label} | method | " + " | ".join(parameters) + " | trials (failed) |",
             "|---|---|" + "---|" * (len(parameters) + 1)]
    for level in levels:
        bounds = [index.get((series, level, methods[0], p)) for p in parameters]
        if any(b is not None and b["crlb"] == b["crlb"] for b in bounds):
            lines.append(f"| {level:g} | Cramér-Rao bound | " + " | ".join(
                f"{b['crlb']:.3g}" if b is not None and b["crlb"] == b["crlb"] else "-" for b in bounds) + " | |")
        for method in methods:
            cells = [_cell(index.get((series, level, method, p))) for p in parameters]
            any_row = index.get((series, level, method, parameters[0]))
            count = "" if any_row is None else f"{any_row['trials']} ({any_row['failures']})"
            lines.append(f"| {level:g} | {method} | " + " | ".join(cells) + f" | {count} |")
    return "\n".join(lines)


def paper_table_iii(rows: list[dict]) -> str:
    """The paper's Table III beside our mean absolute errors of ``sun2017`` and the bound, at its levels."""
    index = _index(rows)
    lines = ["| image noise (px) | " + " | ".join(f"{p}: paper / sun2017 / bound" for p in INTRINSICS) + " |",
             "|---|" + "---|" * len(INTRINSICS)]
    for level, paper in PAPER_TABLE_III.items():
        cells = []
        for parameter, value in zip(INTRINSICS, paper):
            ours = index.get(("image-noise", level, "sun2017", parameter))
            if ours is None:
                cells.append(f"{value:g} / - / -")
            else:
                # The bound is a standard deviation; a mean absolute error of a Gaussian is 0.80 of it.
                cells.append(f"{value:g} / {ours['mean_abs']:.3g} / {0.798 * ours['crlb']:.3g}")
        lines.append(f"| {level:g} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def tables_markdown(rows: list[dict], series_run: list[str], figures: str = ".") -> str:
    """All tables of a run; figures are linked from the folder ``figures``."""
    parts = []
    for series in series_run:
        parts.append(f"### {series}\n\nRMS error (RMS / Cramér-Rao bound); intrinsics in px, rotation angle in "
                     f"deg, translation length in mm.\n\n{series_table(rows, series)}\n\n"
                     f"![{series}]({figures}/{series}.png)\n")
        if series == "image-noise":
            parts.append("The paper's Table III (absolute errors of the intrinsics, px) beside the mean absolute "
                         "error of `sun2017` here and the bound's mean absolute error (0.8 of its standard "
                         f"deviation):\n\n{paper_table_iii(rows)}\n")
    return "\n".join(parts)


def paper_figure_points() -> dict:
    """The paper's Table III as plot points ``{parameter: [(level, value)]}``."""
    return {p: [(level, values[i]) for level, values in PAPER_TABLE_III.items()]
            for i, p in enumerate(INTRINSICS) if p in ("fu", "fv", "u0", "v0")}
