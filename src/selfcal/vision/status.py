"""The state of one point at one image after tracking."""

from __future__ import annotations

from selfcal._compat import StrEnum


class TrackStatus(StrEnum):
    """How a point fared at an image."""

    OK = "ok"  # found
    LOST = "lost"  # nothing acceptable near its prediction
    AMBIGUOUS = "ambiguous"  # two or more equally good matches
    UNMATCHED = "unmatched"  # no prediction to look near
    REFERENCE = "reference"  # the reference image, where the point was chosen

    @property
    def is_failure(self) -> bool:
        """Lost, ambiguous or unmatched: reported in the extraction's notes."""
        return self in (TrackStatus.LOST, TrackStatus.AMBIGUOUS, TrackStatus.UNMATCHED)
