"""Overlay images for a person to check the detections: every candidate, every point with its name."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from selfcal.io.images import write_image

_COLOURS = {"ok": (60, 200, 60), "reference": (60, 200, 60), "lost": (40, 40, 230), "ambiguous": (0, 160, 255),
            "unmatched": (40, 40, 230)}


def draw_overlay(image: np.ndarray, points: np.ndarray, names, status, candidates: np.ndarray,
                 predicted: np.ndarray | None = None) -> np.ndarray:
    """A colour image: candidates as small grey circles, found points as green circles with their names,
    and, where a point is lost or ambiguous, its predicted position as a red or orange cross."""
    canvas = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    scale = max(1, int(round(max(image.shape) / 1000)))
    for x, y in candidates:
        cv2.circle(canvas, (int(round(x)), int(round(y))), 3 * scale, (160, 160, 160), 1, cv2.LINE_AA)
    for k, (name, state) in enumerate(zip(names, status)):
        colour = _COLOURS.get(state, (40, 40, 230))
        if np.all(np.isfinite(points[k])):
            x, y = (int(round(v)) for v in points[k])
            cv2.circle(canvas, (x, y), 6 * scale, colour, 2, cv2.LINE_AA)
            cv2.putText(canvas, name, (x + 8 * scale, y - 8 * scale), cv2.FONT_HERSHEY_SIMPLEX, 0.5 * scale, colour,
                        scale, cv2.LINE_AA)
        elif predicted is not None and np.all(np.isfinite(predicted[k])):
            x, y = (int(round(v)) for v in predicted[k])
            cv2.drawMarker(canvas, (x, y), colour, cv2.MARKER_TILTED_CROSS, 12 * scale, 2)
            cv2.putText(canvas, f"{name} {state}", (x + 8 * scale, y - 8 * scale), cv2.FONT_HERSHEY_SIMPLEX,
                        0.5 * scale, colour, scale, cv2.LINE_AA)
    return canvas


def write_overlays(folder: Path, gray: list[np.ndarray], extraction) -> list[Path]:
    """Write one overlay PNG per image of an :class:`~selfcal.vision.extract.Extraction` into ``folder``."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    session = extraction.session
    stations = {station.name: station for station in session.stations}
    written = []
    for s, (path, name, image) in enumerate(zip(extraction.images, extraction.names, gray)):
        predicted = None if extraction.predicted is None else extraction.predicted[s]
        canvas = draw_overlay(image, stations[name].points_px, session.point_names, extraction.status[s],
                              extraction.candidates[s], predicted)
        target = folder / f"{Path(path).stem}.overlay.png"
        write_image(target, canvas)
        written.append(target)
    return written
