"""--mask: an image or polygons; bad mask files are one-line errors."""

from __future__ import annotations

import json

import numpy as np
import pytest

cv2 = pytest.importorskip("cv2", reason="OpenCV is not installed (pip install opencv-python-headless)")
pytestmark = pytest.mark.needs_cv2

from selfcal.errors import InputError
from selfcal.vision.masks import load_mask


def test_polygons_exclude_their_inside(tmp_path):
    path = tmp_path / "mask.yaml"
    path.write_text("exclude_px:\n  - [[10, 10], [50, 10], [50, 40], [10, 40]]\n")
    mask = load_mask(path, (100, 60))
    assert mask.shape == (60, 100)
    assert mask[20, 20] == 0 and mask[5, 5] == 255 and mask[50, 90] == 255


def test_an_image_mask_is_black_where_excluded(tmp_path):
    image = np.full((60, 100), 200, np.uint8)
    image[:, :30] = 0
    cv2.imwrite(str(tmp_path / "mask.png"), image)
    mask = load_mask(tmp_path / "mask.png", (100, 60))
    assert mask[:, :30].max() == 0 and mask[:, 30:].min() == 255


@pytest.mark.parametrize("content, message", [
    ({"exclude": []}, "exclude_px"),
    ({"exclude_px": [[[0, 0], [1, 1]]]}, r"exclude_px\[0\]"),
    ({"exclude_px": [[[0, 0], [1, "a"], [2, 2]]]}, r"exclude_px\[0\]"),
    ({"exclude_px": [[[0, 0], [1, None], [2, 2]]]}, r"exclude_px\[0\]"),
    ({"exclude_px": [[[0, 0], [5e9, 0], [0, 50]]]}, r"exclude_px\[0\] has a vertex beyond 1e\+06 px"),
])
def test_bad_polygon_files_are_refused(tmp_path, content, message):
    path = tmp_path / "mask.json"
    path.write_text(json.dumps(content))
    with pytest.raises(InputError, match=message):
        load_mask(path, (100, 60))


def test_a_mask_of_another_size_or_not_an_image_is_refused(tmp_path):
    cv2.imwrite(str(tmp_path / "small.png"), np.zeros((10, 10), np.uint8))
    with pytest.raises(InputError, match="10 x 10"):
        load_mask(tmp_path / "small.png", (100, 60))
    (tmp_path / "text.png").write_text("not an image")
    with pytest.raises(InputError, match="cannot read the mask"):
        load_mask(tmp_path / "text.png", (100, 60))


def test_a_mask_with_another_detector_is_a_one_line_error(tmp_path):
    from helpers import run_cli

    for i in range(2):
        cv2.imwrite(str(tmp_path / f"{i}.png"), np.full((60, 100), 128, np.uint8))
    (tmp_path / "poses.txt").write_text("\n".join("\t".join(["1", "0", "0", str(i), "0", "1", "0", "0", "0", "0", "1",
                                                             "0", "0", "0", "0", "1"]) for i in range(2)))
    (tmp_path / "mask.json").write_text(json.dumps({"exclude_px": [[[0, 0], [10, 0], [10, 10]]]}))
    code, _, stderr = run_cli("extract", "--images", tmp_path / "*.png", "--poses", tmp_path / "poses.txt",
                              "--pose-format", "rowmajor4x4", "--units", "mm", "--detector", "circles",
                              "--mask", tmp_path / "mask.json", "--out", tmp_path / "s.json")
    assert code == 2 and stderr.strip().count("\n") == 0
    assert "--mask applies to --detector features" in stderr
