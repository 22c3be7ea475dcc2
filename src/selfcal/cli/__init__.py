"""The ``selfcal`` command line: one module per command, each parsing its options, calling one library
function and printing. Only ``extract``, ``simulate --render``, ``demo`` and ``report`` import OpenCV (and ``report`` and
``experiment`` matplotlib), when they run.

Exit codes: 0 success, 1 a calibration whose verdict is ``failed``, 2 bad input or a calibration that cannot
be computed (one line on stderr), 3 an internal error.

The commands (:data:`selfcal.cli.app.COMMANDS`) are imported when they run.
"""

from selfcal.cli.app import cli, main

__all__ = ["cli", "main"]
