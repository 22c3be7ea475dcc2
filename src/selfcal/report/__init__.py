"""``selfcal report``: a calibration as a page to look at: parameters, verdict, residuals by station and point,
overlays on the images, a 3-D sketch, and the plan's prediction beside the result.

Imports matplotlib (and OpenCV for the overlays, when the session has images); nothing in the core imports it.
"""

from __future__ import annotations

from pathlib import Path

from selfcal.report.observations import observations_of
from selfcal.result import Calibration
from selfcal.session import Session
from selfcal.io.output import page_and_files, write_text


def write_report(session: Session, calibration: Calibration, folder: str | Path, *, session_dir: Path | None = None,
                 plan: dict | None = None) -> Path:
    """Write ``folder/index.html`` with its pictures in ``folder/figures`` and ``folder/overlays``.

    Parameters
    ----------
    session : Session
        The calibrated session (its images are read relative to ``session_dir``).
    calibration : Calibration
        Its calibration (``selfcal.calibrate``'s or a loaded result of the same session).
    session_dir : pathlib.Path, optional
        The session file's folder [default: the folder of ``session.source``, else the working folder].
    plan : dict, optional
        The session file's ``plan`` block, for the predicted standard errors.

    Returns
    -------
    pathlib.Path
        The page.
    """
    folder = Path(folder)
    with page_and_files(folder, ("figures", "overlays")) as tag:
        return _build(session, calibration, folder, tag, session_dir, plan)


def _build(session: Session, calibration: Calibration, folder: Path, tag: str, session_dir: Path | None,
           plan: dict | None) -> Path:
    """The report's page and pictures, written into ``folder``, the pictures' names holding ``tag``
    (:func:`~selfcal.io.output.page_and_files`)."""
    from selfcal.report import figures as plots
    from selfcal.report.page import render_page

    def figure(name: str) -> Path:
        return folder / "figures" / f"{name}.{tag}.png"

    if session_dir is None:
        session_dir = Path(session.source).parent if session.source else Path(".")
    observations = observations_of(session, calibration)
    drawn = {}
    expected = calibration.fit.pixel_noise_px if calibration.fit else None
    with plots.plain_text():  # station and point names are drawn as the text they are
        if calibration.residuals is not None:
            drawn["stations"] = plots.residual_bars(calibration.residuals.per_station, "RMS residual by station",
                                                    expected, figure("stations"))
            drawn["points"] = plots.residual_bars(calibration.residuals.per_point, "RMS residual by point", expected,
                                                  figure("points"))
        drawn["scatter"] = plots.residual_scatter(observations, figure("residuals"))
        drawn["scene"] = plots.scene_sketch(session, calibration, figure("scene"))
    figures = {key: path.relative_to(folder).as_posix() for key, path in drawn.items()}
    overlays, scale, note = {}, 1.0, ""
    if any(station.image for station in session.stations):
        try:
            from selfcal.report import overlays as drawing
        except ImportError:
            note = "The session names images, but OpenCV is not installed to draw on them (pip install 'selfcal[vision]')."
        else:
            scale = drawing.arrow_scale(observations)
            written = drawing.write_overlays(session, observations, Path(session_dir), folder / "overlays", scale, tag)
            overlays = {name: f"overlays/{file}" for name, file in written.items()}
            if not written:
                note = f"The session names images, but none could be read from {session_dir}."
    return write_text(folder / "index.html", render_page(session, calibration, observations, figures, overlays, scale,
                                                         plan=plan, overlay_note=note))
