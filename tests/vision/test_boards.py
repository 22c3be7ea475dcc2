"""Board specifications and detection: ChArUco with its marker size and OpenCV's legacy layout."""

from __future__ import annotations

import numpy as np
import pytest

cv2 = pytest.importorskip("cv2", reason="OpenCV is not installed (pip install opencv-python-headless)")
pytestmark = pytest.mark.needs_cv2

from selfcal.errors import InputError
from selfcal.vision.boards import BoardDetector, parse_board


def _board_image(cols, rows, square, marker, dictionary, legacy):
    board = cv2.aruco.CharucoBoard((cols, rows), square, marker, cv2.aruco.getPredefinedDictionary(
        getattr(cv2.aruco, dictionary)))
    board.setLegacyPattern(legacy)
    image = board.generateImage((cols * 80, rows * 80), marginSize=40)
    return cv2.GaussianBlur(image, (3, 3), 0.8)


def test_charuco_specs_with_marker_size_and_legacy_layout():
    spec = parse_board("charuco:5x7:36.195:DICT_6X6_250:18.256")
    assert (spec.cols, spec.rows, spec.square, spec.marker, spec.legacy) == (5, 7, 36.195, 18.256, False)
    assert parse_board("charuco:6x6:40:DICT_4X4_50:legacy").legacy
    assert parse_board("charuco:6x6:40:DICT_4X4_50:20:legacy").marker == 20
    for bad in ("charuco:6x6:40:DICT_4X4_50:50", "charuco:6x6:40:DICT_4X4_50:20:30", "charuco:6x6:40:DICT_4X4_50:x"):
        with pytest.raises(InputError, match=r"DICT\[:MARKER\]\[:legacy\]"):
            parse_board(bad)


def test_a_legacy_board_with_even_rows_is_found_only_as_legacy():
    image = _board_image(6, 6, 40.0, 20.0, "DICT_4X4_50", legacy=True)
    found = {legacy: np.all(np.isfinite(BoardDetector(parse_board(
        f"charuco:6x6:40:DICT_4X4_50:20{':legacy' if legacy else ''}")).detect(image)), axis=1).sum()
        for legacy in (True, False)}
    assert found[True] == 25 and found[False] < 25, found
