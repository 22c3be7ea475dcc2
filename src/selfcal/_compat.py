"""What Python 3.10 lacks of the standard library selfcal uses (ROS 2 Humble ships Python 3.10)."""

from __future__ import annotations

import enum

if hasattr(enum, "StrEnum"):
    StrEnum = enum.StrEnum
else:  # Python 3.10
    class StrEnum(str, enum.Enum):
        """A string enumeration whose members print as their values (``enum.StrEnum`` of Python 3.11)."""

        def __str__(self) -> str:
            return str(self.value)

        def __format__(self, spec: str) -> str:
            return format(str(self.value), spec)

__all__ = ["StrEnum"]
