"""Figures of the experiments, in the manner of the paper's Fig. 3-5, with the Cramér-Rao bound drawn.

Only this module imports matplotlib; :mod:`selfcal.lab.run` draws with it, and nothing outside the lab loads it.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

PANELS = (("focal lengths (px)", ("fu", "fv")), ("principal point (px)", ("u0", "v0")),
          ("hand-eye rotation (deg)", ("rotation_deg",)), ("hand-eye translation (mm)", ("translation",)))
_STYLES = {"sun2017": "tab:red", "linear": "tab:orange", "refined": "tab:blue", "opencv-tsai": "tab:gray",
           "opencv-park": "tab:green", "opencv-horaud": "tab:olive", "opencv-andreff": "tab:purple",
           "opencv-daniilidis": "tab:brown"}
_MARKERS = {"fu": "o", "fv": "s", "u0": "^", "v0": "v", "rotation_deg": "o", "translation": "o"}


def plot_series(rows: list[dict], series: str, label: str, path: Path, paper_points=None) -> Path:
    """RMS error against the level for every method and parameter, the bound dashed in black.

    ``paper_points``: optional ``{parameter: [(level, value), ...]}`` the paper reports, drawn as crosses.
    """
    rows = [r for r in rows if r["experiment"] == series]
    methods = list(dict.fromkeys(r["method"] for r in rows))
    figure, axes = plt.subplots(1, len(PANELS), figsize=(18, 4.5))
    for axis, (title, parameters) in zip(axes, PANELS):
        for parameter in parameters:
            bound = sorted({(r["level"], r["crlb"]) for r in rows if r["parameter"] == parameter
                            and r["crlb"] == r["crlb"] and r["crlb"] > 0})
            if bound:
                axis.plot(*zip(*bound), "k--", lw=1.5, marker=_MARKERS[parameter], mfc="none",
                          label=f"bound {parameter}" if len(parameters) > 1 else "Cramér-Rao bound")
            for method in methods:
                points = sorted((r["level"], r["rms"]) for r in rows if r["method"] == method
                                and r["parameter"] == parameter and r["rms"] == r["rms"] and r["rms"] > 0)
                if points:
                    axis.plot(*zip(*points), color=_STYLES.get(method, "k"), marker=_MARKERS[parameter], ms=4,
                              lw=1, label=f"{method} {parameter}" if len(parameters) > 1 else method)
            for level, value in (paper_points or {}).get(parameter, []):
                axis.plot(level, value, "x", color="k", ms=7)
        if paper_points and any(p in paper_points for p in parameters):
            axis.plot([], [], "x", color="k", label="paper, Table III")
        axis.set_yscale("log")
        axis.set_xlabel(label)
        axis.set_ylabel(f"RMS error, {title}")
        axis.grid(True, which="both", alpha=0.3)
        axis.legend(fontsize=6, ncol=2)
    figure.suptitle(f"{series}: RMS error of each method against the Cramér-Rao bound")
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return Path(path)
