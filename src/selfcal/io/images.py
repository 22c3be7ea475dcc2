"""Reading and writing image files: OpenCV's codecs (imported where used: the image commands' library), with what
they refuse said in one line.

The bytes go through Python's file functions and OpenCV decodes or encodes them in memory: a path that is not
UTF-8 (``\\xff.png``) crashed OpenCV's own file functions (a segmentation fault), and a written image goes
through :func:`selfcal.io.output.write_bytes` (whole or not at all).

OpenCV checks the size an image file declares before it decodes it (at most ``CV_IO_MAX_IMAGE_PIXELS``, 2^30
pixels unless ``OPENCV_IO_MAX_IMAGE_PIXELS`` says otherwise), so a PNG that claims 60000 x 60000 costs no memory:
it is refused, and the refusal is an :class:`~selfcal.errors.InputError` naming the file.
"""

from __future__ import annotations

import os
import sys
import tempfile
import threading
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from selfcal.errors import InputError, InputWarning
from selfcal.io.output import write_bytes

#: One decode at a time redirects the process's standard error (file descriptor 2 is shared by the threads).
_STDERR = threading.Lock()


@contextmanager
def decoder_messages() -> Iterator[list[str]]:
    """What libpng and libjpeg write on standard error while the block runs ("libpng error: IDAT: CRC error",
    "Corrupt JPEG data: ..."), collected into the list it yields instead of reaching the terminal, so that a
    damaged image is one selfcal line, not a library's line and then selfcal's. File descriptor 2 is the process's:
    what another thread writes there meanwhile is collected too (extract reads its images on one thread)."""
    said: list[str] = []
    with _STDERR:
        try:
            capture = tempfile.TemporaryFile()
            saved = os.dup(2)
        except OSError:  # no standard error to redirect, or no temporary file: decode without capturing
            yield said
            return
        try:
            if sys.stderr is not None:
                sys.stderr.flush()
            os.dup2(capture.fileno(), 2)
            yield said
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            capture.seek(0)
            said += [line.strip() for line in capture.read().decode("utf-8", "replace").splitlines() if line.strip()]
            capture.close()


def decode(data: np.ndarray, flags: int) -> tuple[np.ndarray | None, str | None]:
    """The image OpenCV decodes from encoded bytes ``data`` (``flags`` as ``cv2.imdecode`` takes them), or None, and
    what the decoders said meanwhile (or why OpenCV refused), or None."""
    import cv2  # the image commands' library, not the core's

    with decoder_messages() as said:
        try:
            image = cv2.imdecode(data, flags) if data.size else None
        except cv2.error as error:
            return None, ("it declares more pixels than OpenCV decodes" if "MAX_IMAGE_PIXELS" in str(error)
                          else str(error).strip().splitlines()[-1])
    return image, "; ".join(said) or None


def read_image(path: str | Path, flags: int | None = None, what: str = "the image") -> np.ndarray:
    """The image at ``path`` (OpenCV's ``flags``; 8-bit gray by default), or an InputError naming the file and the
    reason."""
    import cv2

    try:
        data = np.fromfile(path, dtype=np.uint8)
    except OSError as error:
        raise InputError(f"{path}: cannot read {what} ({error.strerror or error})") from None
    image, said = decode(data, cv2.IMREAD_GRAYSCALE if flags is None else flags)
    if image is None:
        raise InputError(f"{path}: cannot read {what} "
                         f"({said or 'not an image OpenCV can decode: damaged, truncated or empty?'})")
    if said:
        warnings.warn(f"{path}: {said} (read all the same)", InputWarning, stacklevel=2)
    return image


def write_image(path: str | Path, image: np.ndarray, params: tuple[int, ...] = ()) -> Path:
    """Write ``image`` to ``path`` in the format its suffix names (``.png``, ``.jpg``; OpenCV's ``params``),
    atomically."""
    import cv2

    path = Path(path)
    done, data = cv2.imencode(path.suffix or ".png", image, list(params))
    if not done:
        raise InputError(f"{path}: OpenCV could not encode the image as {path.suffix or '.png'}")
    return write_bytes(path, data.tobytes())
