"""Plain JSON values from typed records and back, generated from the dataclass fields and their types.

A record is a frozen dataclass whose fields are numbers, strings, booleans, string enumerations, other records,
tuples of them (``tuple[X, ...]``), mappings by name (``dict[str, X]``) or optional ones (``X | None``).
:func:`to_plain` writes one as JSON values (NaN and infinity as ``null``); :func:`from_plain` reads it back,
checking every value against its field's type: a string where a number belongs, a list where a mapping
belongs or an unknown enumeration value raises :class:`RecordError` naming the field.

>>> from dataclasses import dataclass
>>> @dataclass(frozen=True)
... class Point:
...     name: str
...     xy: tuple[float, ...]
...     weight: float | None = None
>>> to_plain(Point("a", (1.0, float("nan"))))
{'name': 'a', 'xy': [1.0, None], 'weight': None}
>>> from_plain(Point, {"name": "a", "xy": [1, None]})
Point(name='a', xy=(1.0, nan), weight=None)
"""

from __future__ import annotations

import dataclasses
import enum
import math
import types
import typing

import numpy as np


class RecordError(ValueError):
    """A plain value that does not fit its record field: ``args`` are the dotted field name and what it must
    be (``"a number, got 'x'"``)."""


def to_plain(value):
    """JSON values of a record, a container of them or a scalar (NaN and infinity written ``None``)."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: to_plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, enum.Enum):
        return value.value
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, dict):
        return {str(k): to_plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [to_plain(v) for v in value]
    return value


def from_plain(cls: type, data: object, where: str = ""):
    """The record ``cls`` from JSON values (missing fields take their defaults).

    Raises
    ------
    RecordError
        Naming the field (``where`` is the prefix of the dotted name) whose value does not fit its type, or a
        required field that is missing.
    """
    if not isinstance(data, dict):
        raise RecordError(where or cls.__name__, f"a mapping, got {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    values = {}
    for f in dataclasses.fields(cls):
        name = f"{where}.{f.name}" if where else f.name
        if f.name in data:
            values[f.name] = _read(hints[f.name], data[f.name], name)
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise RecordError(name, "given (it is missing)")
    return cls(**values)


def _read(kind, value, where: str):
    origin, args = typing.get_origin(kind), typing.get_args(kind)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        options = [a for a in args if a is not type(None)]
        for option in options[:-1]:
            try:
                return _read(option, value, where)
            except RecordError:
                continue
        return _read(options[-1], value, where)
    if origin is tuple:
        if not isinstance(value, list):
            raise RecordError(where, f"a list, got {type(value).__name__}")
        return tuple(_read(args[0], v, f"{where}[{i}]") for i, v in enumerate(value))
    if origin is dict:
        if not isinstance(value, dict):
            raise RecordError(where, f"a mapping, got {type(value).__name__}")
        return {str(k): _read(args[1], v, f"{where}.{k}") for k, v in value.items()}
    if dataclasses.is_dataclass(kind):
        return from_plain(kind, value, where)
    if isinstance(kind, type) and issubclass(kind, enum.Enum):
        try:
            return kind(value)
        except ValueError:
            raise RecordError(where, f"one of {', '.join(str(m.value) for m in kind)}, got {value!r}") from None
    if kind is bool:
        if not isinstance(value, bool):
            raise RecordError(where, f"true or false, got {value!r}")
        return value
    if kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise RecordError(where, f"a whole number, got {value!r}")
        return value
    if kind is float:
        if value is None:
            return float("nan")
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise RecordError(where, f"a number, got {value!r}")
        try:
            return float(value)
        except OverflowError:
            raise RecordError(where, f"a number a float can hold, got one of {len(str(value))} digits") from None
    if kind is str:
        if not isinstance(value, str):
            raise RecordError(where, f"a string, got {value!r}")
        return value
    raise TypeError(f"{where}: no plain form for {kind!r}")
