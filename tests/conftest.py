"""Shared fixtures. Tests that read ../shared/data skip when the folder is absent; tests that read or draw
images (marked ``needs_cv2``; the modules of tests/vision, tests/lab and tests/sim/test_render.py as a
whole) skip where OpenCV is not installed."""

from __future__ import annotations

import pytest
from threadpoolctl import threadpool_limits

from helpers import HAS_CV2


def pytest_configure(config):
    """One BLAS thread per test process: the suite runs a process per core (pytest-xdist), and threads beside
    them only contend; the systems are small anyway (``selfcal.solvers.calibrate`` limits itself the same way)."""
    threadpool_limits(1, user_api="blas")


#: Modules that hold the longest tests of the default run (real images, the regression cases' one fixture, the
#: README's commands), run first: pytest-xdist hands out tests in collection order, and one of them starting last
#: left the other core idle for up to a minute at the end.
LONG_MODULES = ("tests/vision/test_real_data.py", "tests/regression/test_regression.py",
                "tests/cli/test_readme_export.py")


def pytest_collection_modifyitems(config, items):
    """The long modules first (whole, so that a module's fixtures are made once); tests marked ``needs_cv2`` are
    skipped, saying why, where OpenCV is not installed."""
    items.sort(key=lambda item: not item.nodeid.startswith(LONG_MODULES))
    if HAS_CV2:
        return
    skip = pytest.mark.skip(reason="OpenCV is not installed (pip install opencv-python-headless)")
    for item in items:
        if "needs_cv2" in item.keywords:
            item.add_marker(skip)
