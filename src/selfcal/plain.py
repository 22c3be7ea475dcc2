"""Plain JSON values from numbers and arrays: what every selfcal file writes through.

JSON has no NaN: a quantity the data do not determine is written ``null`` and read back as NaN.
"""

from __future__ import annotations

import math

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


def _walk(value, path: str):
    """Every ``(path, depth, item)`` in nested mappings and lists, depth first, without recursion (a parser may hand
    over values nested thousands deep)."""
    stack = [(path, 0, value)]
    while stack:
        where, depth, item = stack.pop()
        yield where, depth, item
        if isinstance(item, dict):
            children = [(f"{where}.{key}" if where else str(key), item[key]) for key in item]
        elif isinstance(item, list):
            children = [(f"{where}[{index}]", child) for index, child in enumerate(item)]
        else:
            continue
        stack.extend((child_path, depth + 1, child) for child_path, child in reversed(children))


def number_problem(value, path: str = "", *, finite: bool = False) -> str | None:
    """The path (``a.b[2]``) of the first number in ``value`` (nested mappings and lists, as a parser gives them)
    that no float can hold (an integer of hundreds of digits), or, with ``finite``, that is NaN or infinite; None
    if there is none."""
    for where, _, item in _walk(value, path):
        if isinstance(item, (int, float)) and not isinstance(item, bool):
            try:
                number = float(item)
            except OverflowError:
                return where
            if finite and not math.isfinite(number):
                return where
    return None


def nesting_problem(value, limit: int, path: str = "") -> str | None:
    """The path of the first value nested deeper than ``limit`` levels in ``value``, or None."""
    return next((where for where, depth, _ in _walk(value, path) if depth > limit), None)
