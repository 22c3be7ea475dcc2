"""The report page: one self-contained ``index.html`` (inline style, no network) with its pictures beside it."""

from __future__ import annotations

import html

import numpy as np

from selfcal.geometry import log_so3, transform_to_pose
from selfcal.report.observations import Observations
from selfcal.result import Calibration, Verdict
from selfcal.session import Session

STYLE = """
body { font-family: system-ui, sans-serif; margin: 2em auto; max-width: 72em; color: #222; line-height: 1.4; }
h1 { margin-bottom: 0.2em; } h2 { border-bottom: 1px solid #ccc; padding-bottom: 0.2em; margin-top: 1.6em; }
table { border-collapse: collapse; margin: 0.6em 0; } td, th { border: 1px solid #ddd; padding: 0.25em 0.6em; }
th { background: #f4f4f4; text-align: left; } td.num { text-align: right; font-variant-numeric: tabular-nums; }
.verdict { display: inline-block; padding: 0.2em 0.8em; border-radius: 0.3em; color: white; font-weight: bold; }
.good { background: #2e7d32; } .poor { background: #ef6c00; } .failed { background: #c62828; }
.none { background: #777; }
figure { display: inline-block; margin: 0.5em; vertical-align: top; } figcaption { font-size: 0.85em; }
.overlays img { width: 46em; max-width: 100%; } .note { color: #555; font-size: 0.9em; }
figure a img { cursor: zoom-in; }
#image-check { font-size: 0.85em; color: #555; }
"""

#: Counts the pictures that loaded; a page moved without its folder says so instead of showing holes.
IMAGE_CHECK = """
window.addEventListener("load", function () {
  var images = Array.prototype.slice.call(document.images);
  var broken = images.filter(function (i) { return !(i.complete && i.naturalWidth > 0); });
  var line = document.getElementById("image-check");
  line.textContent = broken.length ? broken.length + " of " + images.length + " pictures failed to load "
    + "(keep index.html in its folder)" : "all " + images.length + " pictures loaded";
  line.dataset.broken = String(broken.length);
  line.hidden = !broken.length;  // said only when something is missing
});
"""


def _e(value) -> str:
    return html.escape(str(value))


def _table(header: list[str], rows: list[list], numeric_from: int = 1) -> str:
    head = "".join(f"<th>{_e(h)}</th>" for h in header)
    body = "".join("<tr>" + "".join(f'<td class="num">{_e(c)}</td>' if i >= numeric_from else f"<td>{_e(c)}</td>"
                                     for i, c in enumerate(row)) + "</tr>" for row in rows)
    return f"<table><tr>{head}</tr>{body}</table>"


def _g(value, digits: int = 4) -> str:
    """A number for the page; "-" for a missing or non-finite one, or anything that is not a number."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        return "-"
    try:
        number = float(value)
    except OverflowError:  # an integer of hundreds of digits
        return "-"
    return f"{number:.{digits}g}" if np.isfinite(number) else "-"


def _parameters(calibration: Calibration, unit: str) -> str:
    std = calibration.uncertainty.std if calibration.uncertainty else {}
    i = calibration.intrinsics
    rows = [[name, _g(getattr(i, name), 8), _g(std.get(name), 3), "px"] for name in ("fu", "fv", "skew", "u0", "v0")]
    for name in calibration.distortion.model.names:
        rows.append([name, _g(getattr(calibration.distortion, name), 6), _g(std.get(name), 3), ""])
    T, mount = calibration.T_mount_camera, calibration.mount_frame
    for axis, value in zip("xyz", T[:3, 3]):
        rows.append([f"hand-eye translation {axis} ({mount} axes)", _g(value, 7), _g(std.get(f"translation_{axis}"), 3),
                     unit])
    rotvec = np.degrees(log_so3(T[:3, :3]))
    for axis, value in zip("xyz", rotvec):
        rows.append([f"hand-eye rotation vector {axis}", _g(value, 7), "", "deg"])
    for axis in "xyz":  # the rotation's uncertainty is about the camera's axes, not per rotation-vector component
        rows.append([f"hand-eye rotation about the camera's {axis} axis", "", _g(std.get(f"rotation_{axis}_deg"), 3),
                     "deg"])
    q = transform_to_pose(T, "xyz_quat_xyzw", degrees=True)[3:]
    return (_table(["parameter", "value", "standard error", "unit"], rows)
            + f"<p>T_{mount}_camera (p_{mount} = T p_camera): quaternion x y z w = {', '.join(f'{v:.6f}' for v in q)}; "
              "the camera frame is the optical frame (z forward, x right, y down).</p>")


def _plan(plan: dict | None, calibration: Calibration) -> str:
    if not isinstance(plan, dict) or not isinstance(plan.get("predicted_std"), dict) or calibration.uncertainty is None:
        return ""
    achieved = dict(calibration.uncertainty.std)
    achieved["rotation_deg"] = calibration.uncertainty.rotation_std_deg
    achieved["translation"] = calibration.uncertainty.translation_std
    rows = [[name, _g(value, 3), _g(achieved.get(name), 3)] for name, value in plan["predicted_std"].items()
            if name in achieved]
    return ("<h2>Planned against achieved</h2><p>The session came from <code>selfcal plan</code>: the standard errors "
            f"it predicted at {_e(plan.get('pixel_noise_px', '?'))} px beside those of this calibration.</p>"
            + _table(["parameter", "predicted", "achieved"], rows))


def render_page(session: Session, calibration: Calibration, observations: Observations, figures: dict[str, str],
                overlays: dict[str, str], arrow_scale: float, *, plan: dict | None = None,
                overlay_note: str = "") -> str:
    """The HTML of the report; ``figures`` and ``overlays`` map names to files beside the page."""
    verdict = str(calibration.verdict) if calibration.verdict else "none"
    unit = calibration.length_unit
    residuals = calibration.residuals
    fit = calibration.fit
    expected = fit.pixel_noise_px if fit else None
    parts = [f"<h1>selfcal calibration report</h1><p>session <code>{_e(session.label())}</code>, method "
             f"<b>{_e(calibration.method)}</b>, {len(session.stations)} stations, {session.n_points} points, "
             f"lengths in {_e(unit)}</p>",
             f'<p>verdict <span class="verdict {verdict}" id="verdict">{_e(verdict)}</span></p>']
    if calibration.verdict_reasons:
        parts.append("<ul>" + "".join(f"<li>{_e(r)}</li>" for r in calibration.verdict_reasons) + "</ul>")
    if calibration.verdict != Verdict.GOOD:
        parts.append('<p class="note">poor: usable with care, read the reasons; failed: do not use it '
                     "(docs/errors.md says what each reason asks you to do).</p>")
    if calibration.warnings:
        parts.append("<h2>Warnings</h2><ul>" + "".join(f"<li>[{_e(w.kind)}] {_e(w.message)}</li>"
                                                     for w in calibration.warnings) + "</ul>")
    prediction = calibration.prediction
    if prediction is not None:
        parts.append("<h2>At a new pose</h2><p>What a calibration is for: predicting what the camera sees at poses it "
                     f"was not calibrated on. A {prediction.folds}-fold cross-validation by station (each fold "
                     "calibrates on the other stations, locates the points from them alone and predicts the held-out "
                     f"stations from their recorded poses) puts the expected error at a new pose at "
                     f'<b id="prediction">{prediction.rms_px:.3g} +- {prediction.rms_px_std:.2g} px</b> RMS; a point '
                     f"located from a new pose lies {prediction.distance_mm:.3g} mm from where the other stations put "
                     "it.</p>" + _table(["station", "held-out RMS (px)"],
                                         [[name, _g(value, 3)] for name, value in prediction.per_station.items()]))
    parts.append("<h2>Parameters</h2>" + _parameters(calibration, unit))
    if fit and fit.automatic_settings():
        parts.append("<h2>Chosen automatically</h2><ul>" + "".join(f"<li>{_e(line)}</li>"
                                                                  for line in fit.automatic_settings()) + "</ul>")
    parts.append("<h2>Residuals</h2><p>A residual is the distance in the image between where a point was seen "
                 "and where the calibration puts it. With a good calibration they look like the detection noise: "
                 "about the same size at every station and point, with no direction preferred. A station or point "
                 "that stands out is worth a look (a wrong correspondence, a point that moved, a pose read wrong).</p>")
    if residuals is not None:
        corrected = fit is not None and fit.robot_noise is not None
        parts.append(f"<p>RMS {residuals.rms_px:.3g} px over {residuals.count} image points (each coordinate), "
                     f"largest {residuals.max_px:.3g} px" + (f"; expected noise {expected:.3g} px" if expected else "")
                     + (" (after the fit's corrections of the recorded poses, within the robot noise it models; the "
                        "table below is through the recorded poses)" if corrected else "") + ".</p>")
    for key, caption in (("stations", "RMS residual by station"), ("points", "RMS residual by point"),
                         ("scatter", "every residual vector")):
        if key in figures:
            parts.append(f'<figure><img src="{_e(figures[key])}" alt="{_e(caption)}"><figcaption>{_e(caption)}'
                         "</figcaption></figure>")
    worst = observations.worst(10)
    rows = [[session.names[observations.station[m]], session.point_names[observations.point[m]],
             _g(observations.error_px[m], 3), "left out (outlier)" if observations.left_out[m] else "used"]
            for m in worst if np.isfinite(observations.error_px[m])]
    parts.append("<h3>Largest residuals through the recorded poses</h3>"
                 + _table(["station", "point", "residual (px)", ""], rows, numeric_from=2)
                 + '<p class="note">Reprojected through the recorded flange poses, as a new pose would be (without the '
                   "fit's pose corrections, when robot noise is modelled: larger than the residuals above).</p>")
    parts.append("<h2>Images</h2>")
    if overlays:
        per_station = residuals.per_station if residuals else {}
        parts.append(f"<p>Green circles: the points as observed (red: left out as outliers); red crosses: where the "
                     f"calibration puts them; orange arrows: the residuals drawn {arrow_scale:.3g} times longer "
                     "than they are.</p><div class='overlays'>")
        for name, file in overlays.items():
            rms = per_station.get(name)
            parts.append(f'<figure><a href="{_e(file)}"><img src="{_e(file)}" alt="station {_e(name)}"></a>'
                         f"<figcaption>station {_e(name)}" + (f", RMS {rms:.3g} px" if rms is not None else "")
                         + " (click for full size)</figcaption></figure>")
        parts.append("</div>")
    else:
        parts.append(f"<p class='note'>{_e(overlay_note or 'The session names no images.')}</p>")
    if "scene" in figures:
        parts.append("<h2>Stations, points and the camera " + ("in the cell" if calibration.mount_frame == "base"
                                                               else "on the flange") + "</h2>"
                     f'<figure><a href="{_e(figures["scene"])}"><img src="{_e(figures["scene"])}" '
                     'alt="3-D sketch of stations, points and camera" style="width: 46em; max-width: 100%"></a>'
                     "<figcaption>the reference station's flange and camera frames drawn larger</figcaption></figure>")
    parts.append(_plan(plan, calibration))
    parts.append('<p id="image-check">pictures not checked (scripts are off)</p>')
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>selfcal report: "
            f"{_e(session.label())}</title><style>{STYLE}</style></head><body>" + "\n".join(parts)
            + f"<script>{IMAGE_CHECK}</script></body></html>\n")
