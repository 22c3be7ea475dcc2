"""How many processors the work of one command may use (``--jobs``' default)."""

from __future__ import annotations

import os


def available_cores() -> int:
    """The processors this process may run on (its affinity where the system says, else all of them)."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
