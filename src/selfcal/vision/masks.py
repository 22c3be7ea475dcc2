"""``--mask FILE``: image regions where no natural feature may be taken (the robot itself, moving parts).

Two forms:

* an image of the images' size: black (0) pixels are excluded, any other value allowed (OpenCV's
  convention for detection masks);
* a JSON or YAML file ``{"exclude_px": [[[u, v], [u, v], ...], ...]}``: polygons in pixels to exclude,
  each with three or more vertices.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from selfcal.errors import InputError
from selfcal.io.structured import read_structured_file
from selfcal.io.images import read_image

STRUCTURED_SUFFIXES = (".json", ".yaml", ".yml")
#: The farthest a mask polygon's vertex may lie from the image origin, in pixels.
MASK_LIMIT_PX = 1e6


def load_mask(path: Path, size: tuple[int, int]) -> np.ndarray:
    """The mask ``(H, W)`` uint8 for images of ``size (width, height)``: 255 allowed, 0 excluded."""
    path = Path(path)
    width, height = size
    if path.suffix.lower() in STRUCTURED_SUFFIXES:
        data = read_structured_file(path)
        polygons = data.get("exclude_px") if isinstance(data, dict) else None
        if not isinstance(polygons, list):
            raise InputError(f"{path}: a mask file needs a list 'exclude_px' of polygons [[u, v], ...] in pixels")
        mask = np.full((height, width), 255, np.uint8)
        for i, polygon in enumerate(polygons):
            try:
                vertices = np.array(polygon, float)
            except (TypeError, ValueError):
                vertices = np.zeros((0, 0))
            if vertices.ndim != 2 or vertices.shape[1] != 2 or len(vertices) < 3 or not np.all(np.isfinite(vertices)):
                raise InputError(f"{path}: exclude_px[{i}] must be three or more finite [u, v] pixel pairs")
            if np.abs(vertices).max() > MASK_LIMIT_PX:  # OpenCV fills polygons in 32-bit coordinates
                raise InputError(f"{path}: exclude_px[{i}] has a vertex beyond {MASK_LIMIT_PX:.0e} px; keep the "
                                 "polygon near the image")
            cv2.fillPoly(mask, [np.round(vertices).astype(np.int32)], 0)
        return mask
    image = read_image(path, what="the mask (an image, or a .json/.yaml file of polygons)")
    if image.shape != (height, width):
        raise InputError(f"{path}: the mask is {image.shape[1]} x {image.shape[0]}, the images {width} x {height}")
    return np.where(image > 0, 255, 0).astype(np.uint8)
