"""Exceptions that the command line turns into one-line messages and exit codes, and the one check of a
named choice.

Every message is meant to be read by a person on its own: it names the file, station and field that are
wrong and says what to do about it.
"""

from __future__ import annotations

from selfcal._compat import StrEnum


class SelfcalError(Exception):
    """Base class of every error selfcal raises on purpose (CLI exit code 2)."""


class InputError(SelfcalError, ValueError):
    """Malformed or inconsistent input: a file, a field, a value."""


class InputWarning(UserWarning):
    """Input taken with a repair the user should know of (the command line prints it as one line)."""


class DegenerateError(SelfcalError):
    """The motions or points cannot determine the calibration (the problem is singular)."""


def parse_choice(choices: type[StrEnum], value, what: str):
    """The member of ``choices`` named ``value``; an :class:`InputError` listing the choices otherwise."""
    try:
        return choices(value)
    except ValueError:
        raise InputError(f"unknown {what} {value!r}; use one of {', '.join(m.value for m in choices)}") from None


def one_line(text: str) -> str:
    """``text`` as one line of printable characters: every line break or other control character (YAML and
    Python end a comment at \\n, \\r, U+0085, U+2028 and U+2029) written as its escape, e.g. ``\\n``."""
    return "".join(c if c.isprintable() else c.encode("unicode_escape").decode("ascii") for c in str(text))
