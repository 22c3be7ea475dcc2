"""The ``selfcal`` command group, its error mapping and the console entry point.

Exit codes: 0 success, 1 a calibration whose verdict is ``failed``, 2 bad input or a calibration that cannot
be computed (one line on stderr), 3 an internal error.
"""

from __future__ import annotations

import importlib
import os
import re
import sys
import warnings

import click

from selfcal.errors import InputWarning, SelfcalError, one_line

INPUT_ERROR_EXIT = 2
FAILED_VERDICT_EXIT = 1
INTERNAL_ERROR_EXIT = 3

#: The optional libraries some commands import when they run, and the extra of selfcal that brings each.
OPTIONAL_LIBRARIES = {"cv2": ("OpenCV", "vision"), "matplotlib": ("matplotlib", "report"), "tqdm": ("tqdm", "vision"),
                      "rosbags": ("rosbags", "ros")}
#: Commands whose optional libraries one extra brings together (pyproject.toml).
COMMAND_EXTRAS = {"experiment": "lab", "report": "report"}


class CommandError(click.ClickException):
    """A one-line error for the user, exit code 2."""

    exit_code = INPUT_ERROR_EXIT

    def show(self, file=None):
        click.echo(f"selfcal: error: {one_line(self.format_message())}", err=True)


def _show_warning(message, category, filename, lineno, file=None, line=None):
    """selfcal's own warnings as one line on stderr; anything else as Python shows it."""
    if issubclass(category, InputWarning):
        click.echo(f"selfcal: warning: {one_line(message)}", err=True)
    else:
        _python_show_warning(message, category, filename, lineno, file, line)


_python_show_warning = warnings.showwarning


#: Every command, in the order ``selfcal --help`` lists them, with the one line it shows. A command's module is
#: imported only when the command runs or is asked for its help, so that ``selfcal --help`` and a command that
#: needs little (``export``) do not pay for scipy, OpenCV and the solvers (docs/benchmarks.md, the CLI start).
COMMANDS = {
    "solve": "Calibrate from one or more session files.",
    "validate": "Predict held-out stations: cross-validation by station.",
    "export": "Write a calibration for OpenCV, ROS, MoveIt, Kalibr or mrcal.",
    "report": "Write an HTML report: parameters, verdict, residuals, pictures.",
    "plan": "Plan and check the robot's stations before it moves.",
    "extract": "Detect and track points in images or a ROS bag; write a session.",
    "simulate": "Write a simulated session and its true calibration.",
    "demo": "Solve the paper's scene, then a rendered cell from its images.",
    "experiment": "Reproduce the paper's experiments against the Cramér-Rao bound.",
}


class _Group(click.Group):
    def list_commands(self, ctx):
        return list(COMMANDS)

    def get_command(self, ctx, name):
        if name not in COMMANDS:
            return None
        command = getattr(importlib.import_module(f"selfcal.cli.{name}"), name)
        command.short_help = COMMANDS[name]
        return command

    def format_commands(self, ctx, formatter):
        """The command list from :data:`COMMANDS`, without importing any command."""
        with formatter.section("Commands"):
            formatter.write_dl(list(COMMANDS.items()))

    def invoke(self, ctx):
        for stream in (sys.stdout, sys.stderr):  # a file name that is not UTF-8 (or not the terminal's encoding) is
            if hasattr(stream, "reconfigure"):  # printed with escapes, never an encoding error after the work is done
                stream.reconfigure(errors="backslashreplace")
        try:
            with warnings.catch_warnings():
                warnings.showwarning = _show_warning
                warnings.simplefilter("always", InputWarning)
                return super().invoke(ctx)
        except SelfcalError as error:
            raise CommandError(str(error)) from None
        except click.UsageError as error:  # one line, as every error (click's own is usage, hint and error)
            command = f"selfcal {ctx.invoked_subcommand}" if ctx.invoked_subcommand else "selfcal"
            message, hint = error.format_message(), ""
            extra = re.fullmatch(r"Got unexpected extra arguments? \((.*)\)", message, re.S)
            if extra:  # most often the shell expanded an unquoted glob into hundreds of names
                names = extra.group(1).split(" ")
                shown = " ".join(names) if len(names) <= 3 else f"{names[0]} {names[1]} ... {names[-1]}"
                message = f"got unexpected extra arguments ({shown})"  # no count: a name may hold spaces
                hint = ("; if the shell expanded a glob, quote it so that selfcal does: --images 'cell/*.png', "
                        "--poses 'poses/*.yaml'")
            if isinstance(error, click.NoSuchOption):  # a file named -x.yaml reads as options
                files = [a for a in sys.argv[1:] if a.startswith(error.option_name) and os.path.isfile(a)]
                if files:
                    hint = (f"; {files[0]!r} is a file whose name starts with '-': write ./{files[0]}, or put -- "
                            "before the file names")
            raise CommandError(f"{message.rstrip('.') if hint else message}{hint} (see '{command} --help')") from None
        except OSError as error:  # a path that cannot be read or written (a figure, an image, a folder)
            if error.filename is None:
                raise
            raise CommandError(f"{error.filename}: cannot write or read it ({error.strerror or error}); check the "
                               "path and its permissions") from None
        except ModuleNotFoundError as error:
            if error.name not in OPTIONAL_LIBRARIES:
                raise
            library, extra = OPTIONAL_LIBRARIES[error.name]
            extra = COMMAND_EXTRAS.get(ctx.invoked_subcommand, extra)  # the extra that brings all the command needs
            alternative = " (or any OpenCV wheel >= 4.10)" if error.name == "cv2" else ""
            raise CommandError(f"'selfcal {ctx.invoked_subcommand}' needs {library}, which is not installed; "
                               f"pip install 'selfcal[{extra}]' brings it{alternative}") from None


@click.group(cls=_Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="selfcal")
def cli():
    """Target-free calibration of a robot camera, on the flange (eye-in-hand) or fixed in the cell (eye-to-hand):
    intrinsics and hand-eye transform together."""


def main() -> None:
    """Console entry point: no Python traceback reaches the user unless SELFCAL_DEBUG is set."""
    try:
        cli(prog_name="selfcal")
    except Exception as error:  # noqa: BLE001 - the last line of defence of a command-line tool
        if os.environ.get("SELFCAL_DEBUG"):
            raise
        click.echo(f"selfcal: internal error: {type(error).__name__}: {one_line(error)} "
                   "(run with SELFCAL_DEBUG=1 for the traceback, and please report it)", err=True)
        sys.exit(INTERNAL_ERROR_EXIT)
