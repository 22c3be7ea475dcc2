"""A progress bar on stderr for the per-image steps of a long extraction (tqdm's, when it is installed; nothing
when the output is not a terminal or the images are few)."""

from __future__ import annotations

from collections.abc import Iterable

#: Fewer images than this get no progress bar: they take seconds.
PROGRESS_MIN_IMAGES = 20


def progress(items: Iterable, what: str, count: int | None = None):
    """``items`` (``count`` of them: ``len(items)`` when not given), iterated with a progress bar labelled
    ``what`` on long runs."""
    try:
        from tqdm import tqdm
    except ImportError:
        return items
    count = len(items) if count is None else count
    return tqdm(items, desc=what, unit="image", leave=False, total=count,
                disable=None if count >= PROGRESS_MIN_IMAGES else True)
