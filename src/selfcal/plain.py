"""Plain JSON values from numbers and arrays: what every selfcal file writes through.

JSON has no NaN: a quantity the data do not determine is written ``null`` and read back as NaN.
"""

from __future__ import annotations

import numpy as np


def matrix_to_list(a: np.ndarray) -> list:
    """A matrix as nested lists of floats, for JSON."""
    return np.asarray(a, dtype=float).tolist()


def finite(value):
    """Replace NaN and infinities by None, recursively (JSON has no NaN)."""
    if isinstance(value, float):
        return value if np.isfinite(value) else None
    if isinstance(value, dict):
        return {k: finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite(v) for v in value]
    return value


def number(value) -> float:
    """A float from a JSON number, NaN from ``null``."""
    return float("nan") if value is None else float(value)


def array(value) -> np.ndarray:
    """A float array from nested JSON lists, NaN where ``null``."""
    return np.array(_nan_for_none(value), dtype=float)


def _nan_for_none(value):
    if isinstance(value, list):
        return [_nan_for_none(v) for v in value]
    return np.nan if value is None else value
