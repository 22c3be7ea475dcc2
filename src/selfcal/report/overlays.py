"""Overlay images for the report (OpenCV): each station's image with the observed points (green circles), where
the calibration puts them (red crosses) and the residual vectors scaled up so that they can be seen."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from selfcal.errors import InputError
from selfcal.io.images import read_image, write_image
from selfcal.report.observations import Observations
from selfcal.session import Session

#: The largest residual is drawn this long, in pixels of the image (at least its true length).
LONGEST_ARROW_PX = 40.0
#: Points beyond this many pixels from the image origin are not drawn (OpenCV draws in 32-bit coordinates).
DRAWABLE_PX = 1e5


def arrow_scale(observations: Observations) -> float:
    """The factor residual vectors are drawn at: the largest one LONGEST_ARROW_PX long, never shrunk."""
    error = observations.error_px
    largest = np.nanmax(error) if np.isfinite(error).any() else 0.0
    return max(1.0, LONGEST_ARROW_PX / largest) if largest > 0 else 1.0


def write_overlays(session: Session, observations: Observations, session_dir: Path, folder: Path,
                   scale: float, tag: str = "") -> dict[str, str]:
    """One JPEG per station whose image can be read, into ``folder``, residuals drawn ``scale`` times
    (:func:`arrow_scale`), each name ending in ``tag``; returns ``{station: file name}`` and leaves out stations
    without a readable image."""
    folder.mkdir(parents=True, exist_ok=True)
    written = {}
    for s, station in enumerate(session.stations):
        if station.image is None:
            continue
        try:
            image = read_image(session_dir / station.image, cv2.IMREAD_COLOR)
        except InputError:  # missing, not an image, more pixels than OpenCV decodes: left out
            continue
        thick = max(2, int(round(max(image.shape[:2]) / 600)))
        for m in np.flatnonzero(observations.station == s):
            observed, predicted = observations.observed[m], observations.predicted[m]
            if not np.all(np.abs(observed) < DRAWABLE_PX):  # far outside any image: nothing to draw
                continue
            u, v = (int(round(c)) for c in observed)
            colour = (40, 40, 230) if observations.left_out[m] else (60, 200, 60)
            cv2.circle(image, (u, v), 7 * thick, colour, thick, cv2.LINE_AA)
            if np.all(np.abs(predicted) < DRAWABLE_PX):
                tip = np.clip(observed + scale * (predicted - observed), -DRAWABLE_PX, DRAWABLE_PX)
                cv2.arrowedLine(image, (u, v), (int(round(tip[0])), int(round(tip[1]))), (0, 200, 255), thick,
                                cv2.LINE_AA, tipLength=0.25)
                cv2.drawMarker(image, (int(round(predicted[0])), int(round(predicted[1]))), (40, 40, 230),
                               cv2.MARKER_CROSS, 10 * thick, thick)
            cv2.putText(image, session.point_names[observations.point[m]], (u + 9 * thick, v - 9 * thick),
                        cv2.FONT_HERSHEY_SIMPLEX, 0.45 * thick, colour, thick, cv2.LINE_AA)
        # a file name of letters, digits and _, bounded (a file system allows 255 bytes)
        stem = "".join(c if c.isascii() and c.isalnum() else "_" for c in station.name)[:64]
        name = f"{len(written):03d}-{stem}{'.' + tag if tag else ''}.jpg"
        write_image(folder / name, image, (cv2.IMWRITE_JPEG_QUALITY, 85))
        written[station.name] = name
    return written
