"""The peak memory of this process, for benchmarks and the memory test."""

from __future__ import annotations

import resource
from pathlib import Path


def peak_memory_gb() -> float:
    """Peak resident memory of this process in GB.

    Linux's ``VmHWM`` where it exists: ``getrusage``'s ``ru_maxrss`` survives ``exec``, so a process started
    by a large one (a test runner) would report its parent's peak.
    """
    status = Path("/proc/self/status")
    if status.exists():
        for line in status.read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) * 1024 / 1e9  # kB
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6
