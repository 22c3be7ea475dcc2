"""The ``selfcal`` command line: one module per command, each parsing its options, calling one library
function and printing. Only ``extract``, ``simulate --render``, ``demo`` and ``report`` import OpenCV (and ``report`` and
``experiment`` matplotlib), when they run.

Exit codes: 0 success, 1 a calibration whose verdict is ``failed``, 2 bad input or a calibration that cannot
be computed (one line on stderr), 3 an internal error.
"""

from selfcal.cli.app import cli, main
from selfcal.cli.demo import demo
from selfcal.cli.experiment import experiment
from selfcal.cli.export import export
from selfcal.cli.extract import extract
from selfcal.cli.plan import plan
from selfcal.cli.report import report
from selfcal.cli.simulate import simulate
from selfcal.cli.solve import solve
from selfcal.cli.validate import validate

for _command in (solve, validate, export, report, plan, extract, simulate, demo, experiment):
    cli.add_command(_command)

__all__ = ["cli", "main"]
