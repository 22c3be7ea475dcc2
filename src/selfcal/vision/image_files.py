"""Reading an image file: OpenCV's reader, with what it refuses said in one line.

OpenCV checks the size an image file declares before it decodes it (at most ``CV_IO_MAX_IMAGE_PIXELS``, 2^30
pixels unless ``OPENCV_IO_MAX_IMAGE_PIXELS`` says otherwise), so a PNG that claims 60000 x 60000 costs no memory:
it is refused, and the refusal is an :class:`~selfcal.errors.InputError` naming the file.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from selfcal.errors import InputError


def read_image(path: str | Path, flags: int = cv2.IMREAD_GRAYSCALE, what: str = "the image") -> np.ndarray:
    """The image at ``path`` (8-bit gray by default), or an InputError naming the file and the reason."""
    try:
        image = cv2.imread(str(path), flags)
    except cv2.error as error:
        reason = "it declares more pixels than OpenCV decodes" if "MAX_IMAGE_PIXELS" in str(error) else \
            str(error).strip().splitlines()[-1]
        raise InputError(f"{path}: cannot read {what} ({reason})") from None
    if image is None:
        raise InputError(f"{path}: cannot read {what} (missing file or not an image)")
    return image
