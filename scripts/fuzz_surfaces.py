#!/usr/bin/env python3
"""Fuzz selfcal's command line, one input surface at a time, against the project's rule (docs/errors.md).

Every command must end in exit 0 (ok), 1 (a calibration that is poor or failed, or a drift found) or 2 (bad input:
one line ``selfcal: error: ...`` on stderr that names the file, field or option); never in an internal error
(exit 3, or an exception escaping the command), never with a Python traceback, never with NaN or infinity
written into an output file, and never with a generated file (launch file, YAML, URDF, XML, HTML) whose
structure an input changed.

Surfaces (``--surface``), each a generator of inputs mutated from a valid base and of hostile strings (line
breaks, quotes, backslashes, ``$``, ``*``, ``&``, brackets, ``<script>``, ``$x$``, control characters, very
long strings, unicode, NaN/inf/1e308/huge integers, wrong types and shapes, deep nesting):

``export``   result files -> ``selfcal export RESULT --to F`` for every format (and ``pose:...``). On exit 0 the
             file holds no NaN/inf, parses with its consumer (PyYAML, OpenCV, ElementTree, ``ast``) into the
             structure of the unmutated base's export (or of the same calibration with benign free text), and
             no value changes type (a number written so that PyYAML reads text, a name it reads as a boolean).
``report``   result and session files -> ``selfcal report`` / ``solve --report``: the page holds only the tags,
             attributes and the one script the renderer writes, finite numbers, and every picture it links.
``prior``    prior files and strings -> ``selfcal solve SESSION --prior-intrinsics .. --prior-mount FILE``.
``plan``     plan blocks -> ``plan --check FILE`` and ``simulate --plan FILE``; ``selfcal plan`` options.
``paths``    hostile output paths (--out, --report, --csv, --truth, --overlays, --render) in every command:
             exit 2 naming the path (or exit 0 where the path is legal), the inputs byte for byte unchanged and
             no staging file left behind.
``names``    station, point and session-file names, and ``export --parent/--child/--camera-name``, through
             every export and the report.
``images``   ``selfcal extract --images`` on truncated, garbage and lying (huge declared size) image files.
``bags``     ``selfcal extract --bag`` on ROS 1/ROS 2 bags written with rosbags, with mutated messages,
             metadata and bytes, and hostile topic and frame options.

Commands run in-process (``click.testing.CliRunner`` on ``selfcal.cli.cli``), each case in a child forked from
the harness: a command that crashes the interpreter (a segfault in a C extension) is a failure ``crash``, one
stuck past ``--timeout`` in Python a failure ``timeout`` (an alarm), one stuck in C code (where no alarm reaches)
a failure ``hang`` (the child killed); faulthandler gives their stacks. ``selfcal solve`` catches a bug on one
file itself and exits 3; to get that exception's traceback without changing what the command does, the harness
replaces ``os`` in ``selfcal.cli.solve`` by a proxy whose ``environ.get("SELFCAL_DEBUG")`` records the
exception being handled (and answers as the real environment does). Failures are deduplicated by kind,
exception type and innermost traceback frame (and innermost frame inside selfcal), or by kind and a template of
the message; each is shrunk to one mutation where one suffices, saved with the folder its command ran in, run
once more with the installed console script (its real exit code), and reported with the command line and input.
Findings beside the rule's failures: ``python-warning`` (a Python warning on stderr), ``unnamed-error`` (an
exit-2 message that names none of the case's files or options), ``type-drift`` (a value PyYAML reads as another
type than in the base's export), ``input-changed`` and ``leftover`` (paths).

To fuzz another state of the library than the installed one (a snapshot of a working tree), put its ``src`` first
on ``PYTHONPATH``.

Run (from the repository, one process; the slow surfaces stop at their time budget)::

    .venv/bin/python scripts/fuzz_surfaces.py                          # every surface, 10 000 cases each
    .venv/bin/python scripts/fuzz_surfaces.py --surface export --cases 2000 --seed 7
    .venv/bin/python scripts/fuzz_surfaces.py --json-report fuzz.json --artifacts fuzz-failures/

Exit code 0 when nothing was found, 1 when a failure was (the project's code for "a drift found"), 2 on a bad
option of this script.
"""

from __future__ import annotations

import argparse
import ast
import copy
import csv
import dataclasses
import faulthandler
import importlib
import io
import json
import math
import os
import pickle
import re
import select
import shlex
import shutil
import signal
import struct
import subprocess
import sys
import tempfile
import threading
import time
import traceback
import xml.etree.ElementTree as ElementTree
import zlib
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from html.parser import HTMLParser
from pathlib import Path

os.environ.setdefault("OPENCV_LOG_LEVEL", "ERROR")  # OpenCV's C++ log lines bypass the captured streams

import numpy as np
import yaml
from click.testing import CliRunner

from selfcal.cli import cli
from selfcal.errors import SelfcalError
from selfcal.exports import FORMATS, ExportOptions, export as export_text
from selfcal.io.result_file import load_result

SURFACES = ("export", "report", "prior", "plan", "paths", "names", "images", "bags")
#: Time budgets (seconds) of the slow surfaces; the others run all their cases.
DEFAULT_SECONDS = {"report": 600, "images": 600, "bags": 600, "plan": 900, "paths": 1200}
#: The export formats, with pose conventions of every kind.
EXPORT_FORMATS = [*FORMATS, "pose:kuka_abc", "pose:ur_rotvec", "pose:xyz_quat_xyzw", "pose:matrix",
                  "pose:xyz_euler_ZYX"]
YAML_FORMATS = {"opencv-yaml", "ros-camera-info", "ros-tf", "easy-handeye", "easy-handeye2", "kalibr"}

# ----------------------------------------------------------------------------------------------- hostile values

#: Text that ends a line, a comment, a string or an element in one language or another, or that a shell, YAML,
#: a format string, matplotlib (mathtext) or a terminal reads as something else.
HOSTILE_TEXT = [
    "", " ", "\n", "a\nb", "cell\r\nkey: injected", "x\u2028y: 1", "x\x85y: 2", "'", '"', "\\", "\\n", "a'b\"c",
    "$HOME", "${IFS}", "$(touch pwned)", "`touch pwned`", "*alias", "&anchor", "[1, 2]", "{a: b}", "? key",
    "<script>alert(1)</script>", "<img src=x onerror=alert(1)>", "</joint><joint name='x'>", "-->", "<!--",
    "]]>", '"""', "'''", "\"\"\"; import os; os.system('id') #", "$x$", "$\\frac{1}{0}$", "$\\undefinedmacro$",
    "\x00", "\x07", "\x1b[2J", "\x7f", "\ufeff", "\u202etxt.exe", "\ud800", "é", "日本語", "🙂", "a" * 300,
    "a" * 5000, "x" * 100_000, "nan", "NaN", "inf", "-inf", "1e308", "null", "true", "yes", "off", "~",
    "%s%n%x", "{0}{1}", "../../etc/passwd", "-", "--force", "#comment", "key: value", "- item",
    "!!python/object/apply:os.system ['id']", "tool0", "s0", "ref", "0", "1", " leading", "trailing ",
]
HOSTILE_NUMBERS = [math.nan, math.inf, -math.inf, 1e308, -1e308, 1.7976931348623157e308, 5e-324, 1e-320, 0, -0.0,
                   0.0, 1, -1, 10**20, 10**400, -(10**400), 2**63, 2**64, 1e300, -1e300, 1e16, 1e-16, 3.14, 1e-5,
                   True, False]
HOSTILE_SHAPES = [None, [], {}, [1, 2], [[1, 2], [3, 4]], [[0.0] * 4] * 4,
                  [[1.0, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0]], [[[1]]], {"a": [1, {"b": None}]}, [None] * 4,
                  [[None] * 4] * 4, [["a"] * 4] * 4, [0] * 1000, [1.0, "x", None, [], {}],
                  {"fu": "800"}, {"length": "inch", "angle": "deg"}, [640, -480], [0, 0], ["a", "b"]]
#: Number texts for options and CSV fields: what float() takes that a person would not write, and worse.
HOSTILE_NUMBER_TEXT = ["nan", "NaN", "inf", "-inf", "1e308", "1e400", "-1e400", "0", "-0", "-1", "1e-320",
                       "0x10", "1_000", "\uff18\uff10\uff10", "\u0663", "+5", ".5", "5.", "", " ", "a", "1,2",
                       "\x00", "1" + "0" * 400, "1" + "0" * 5000, "1e3", "-1e3", "1e-9", "1e7", "1e9", "true"]
#: Raw byte strings spliced into a file.
RAW_TOKENS = [b"NaN", b"Infinity", b"-Infinity", b"1e999", b"[" * 100_000, b"{" * 5000, b'"format": "x", ',
              b"\x00", b"\xff\xfe", b"\xb0", b"&a", b"*a", b"!!python/object/apply:os.system ['id']", b"<<: *a",
              b"\n  - ", b": ", b"\t", b"\r", b"'", b'"', b"#", b"\\u0000", b"\\ud800", b"1" * 5000, b"---\n"]


def hostile_value(rng: np.random.Generator):
    """A value of any kind: hostile text, a hostile number, a wrong shape, a long or deep structure."""
    kind = rng.random()
    if kind < 0.35:
        return str(rng.choice(HOSTILE_TEXT))
    if kind < 0.65:
        return HOSTILE_NUMBERS[int(rng.integers(len(HOSTILE_NUMBERS)))]
    if kind < 0.9:
        return copy.deepcopy(HOSTILE_SHAPES[int(rng.integers(len(HOSTILE_SHAPES)))])
    if kind < 0.95:
        depth = int(rng.choice([20, 200, 900]))
        value: object = 1.0
        for _ in range(depth):
            value = [value] if rng.random() < 0.5 else {"a": value}
        return value
    return [float(rng.normal())] * int(rng.choice([10_000, 100_000])) if rng.random() < 0.5 else \
        {f"k{i}": 1.0 for i in range(int(rng.choice([1000, 20_000])))}


def hostile_name(rng: np.random.Generator) -> str:
    """A name for a station, a point, a frame or a file: hostile text, or a near-legal ROS name."""
    legal = ["tool0", "ur/tool0", "camera_link", "a", "A1", "x_y", "nan", "inf", "true", "yes", "on", "off",
             "null", "NULL", "No", "y", "e5", "tool0/camera", "a" * 300, "Infinity", "True", "ON", "base_link",
             "camera_optical_frame"]
    near = ["0tool", "_a", "a//b", "/tool0", "tool0/", "a b", "a-b", "a.b", "caméra", "a\nb", "tool0\n",
            "a$b", "a*b", "a&b", "a<b", "a'b", 'a"b', "a:b", "a\tb"]
    pick = rng.random()
    if pick < 0.35:
        return str(rng.choice(legal))
    if pick < 0.55:
        return str(rng.choice(near))
    return str(rng.choice(HOSTILE_TEXT))


def number_text(rng: np.random.Generator, good: list[float], separator: str = ",") -> str:
    """``good`` as option text, one field mutated (a hostile number, dropped, added, the separators broken)."""
    fields = [repr(float(v)) if not float(v).is_integer() else str(int(v)) for v in good]
    kind = rng.random()
    if kind < 0.5 and fields:
        fields[int(rng.integers(len(fields)))] = str(rng.choice(HOSTILE_NUMBER_TEXT))
    elif kind < 0.6 and fields:
        del fields[int(rng.integers(len(fields)))]
    elif kind < 0.7:
        fields.append(str(rng.choice(HOSTILE_NUMBER_TEXT)))
    elif kind < 0.8:
        separator = str(rng.choice([";", " ", ",,", ", ", "\t", "\n"]))
    elif kind < 0.9:
        return str(rng.choice(HOSTILE_TEXT))
    else:
        fields = fields * int(rng.choice([2, 100]))
    return separator.join(fields)


# ------------------------------------------------------------------------------------------------ mutations


@dataclass(frozen=True)
class Op:
    """One mutation, drawn in full beforehand (so that a case can be rebuilt from any subset of its ops):
    ``stage`` ``data`` changes the parsed content, ``bytes`` the written file."""

    description: str
    stage: str
    apply: Callable


def _paths(value, prefix=()):
    """Every path into a JSON value (keys and the first few and last list indices), depth first."""
    yield prefix
    if isinstance(value, dict):
        for key, item in value.items():
            yield from _paths(item, (*prefix, key))
    elif isinstance(value, list):
        indices = sorted(set(range(min(len(value), 3))) | ({len(value) - 1} if value else set()))
        for index in indices:
            yield from _paths(value[index], (*prefix, index))


def _get(data, path):
    for key in path:
        data = data[key]
    return data


def _set(data, path, value):
    if not path:
        return value
    try:
        _get(data, path[:-1])[path[-1]] = value
    except (KeyError, IndexError, TypeError):
        pass
    return data


def _delete(data, path):
    try:
        del _get(data, path[:-1])[path[-1]]
    except (KeyError, IndexError, TypeError):
        pass
    return data


def _short(value, limit: int = 80) -> str:
    """A value for a reproducer line: long strings and lists said by their length."""
    if isinstance(value, str) and len(value) > 40:
        return f"{value[:12]!r}...({len(value)} chars)"
    if isinstance(value, (list, dict)) and len(value) > 8:
        return f"<{type(value).__name__} of {len(value)}: {json.dumps(value[:2] if isinstance(value, list) else dict(list(value.items())[:2]), default=str)[:40]}...>"
    text = repr(value) if not isinstance(value, (list, dict)) else json.dumps(value, default=str)
    return text if len(text) <= limit else text[:limit] + f"...({len(text)} chars)"


def _path_text(path) -> str:
    return "".join(f"[{k}]" if isinstance(k, int) else (f".{k}" if i else str(k)) for i, k in enumerate(path)) or "<root>"


def perturbed(value, rng: np.random.Generator):
    """A mutation of ``value`` that keeps something of it: a number scaled or broken, a string extended."""
    if isinstance(value, bool):
        return not value
    if isinstance(value, (int, float)):
        choice = rng.random()
        if choice < 0.15:  # valid, but awkward to print: 1e-05 has no dot, which YAML 1.1 needs in a float
            return float(rng.choice([1e-05, -2e-07, 1e-4, 1e16, 3e-300, 5e+20])) * (1 if value >= 0 else -1)
        if choice < 0.3:
            return value * float(rng.choice([1e300, -1, 1e-300, 1e6, 1 + 1e-9, 0]))
        if choice < 0.5:
            return float(rng.choice([math.nan, math.inf, -math.inf]))
        if choice < 0.7:
            return str(value)
        return int(value) * 10**400 + 1 if math.isfinite(value) else value
    if isinstance(value, str):
        return value + str(rng.choice(HOSTILE_TEXT)) if rng.random() < 0.6 else str(rng.choice(HOSTILE_TEXT))
    if isinstance(value, list):
        items = copy.deepcopy(value)
        choice = rng.random()
        if choice < 0.25 and items:
            del items[int(rng.integers(len(items)))]
        elif choice < 0.5 and items:
            items.insert(int(rng.integers(len(items))), copy.deepcopy(items[int(rng.integers(len(items)))]))
        elif choice < 0.65:
            return [items]
        elif choice < 0.8:
            items.append(hostile_value(rng))
        else:
            return items * int(rng.choice([2, 50, 2000]))
        return items
    if isinstance(value, dict):
        items = copy.deepcopy(value)
        if items and rng.random() < 0.5:
            del items[list(items)[int(rng.integers(len(items)))]]
        else:
            items[str(rng.choice(HOSTILE_TEXT))] = hostile_value(rng)
        return items
    return hostile_value(rng)


def data_ops(rng: np.random.Generator, data, count: int, within: tuple = ()) -> list[Op]:
    """``count`` mutations of parsed content (under the path ``within``): replace, perturb, delete, add, grow."""
    paths = [p for p in _paths(data) if p[:len(within)] == within and p != () and p[:1] != ("format",)]
    ops = []
    for _ in range(count):
        path = paths[int(rng.integers(len(paths)))]
        kind = rng.random()
        if kind < 0.4:
            value = hostile_value(rng)
            ops.append(Op(f"{_path_text(path)} = {_short(value)}", "data",
                          lambda d, p=path, v=value: _set(d, p, _clone(v))))
        elif kind < 0.7:
            value = perturbed(_get(data, path), rng)
            ops.append(Op(f"{_path_text(path)} = {_short(value)}", "data",
                          lambda d, p=path, v=value: _set(d, p, _clone(v))))
        elif kind < 0.8:
            ops.append(Op(f"del {_path_text(path)}", "data", lambda d, p=path: _delete(d, p)))
        else:
            parent = path[:-1]
            target = _get(data, parent)
            if isinstance(target, dict):
                key, value = str(rng.choice(HOSTILE_TEXT + ["extra", "units", "format"])), hostile_value(rng)
                ops.append(Op(f"{_path_text((*parent, key))} = {_short(value)} (added)", "data",
                              lambda d, p=parent, k=key, v=value: _set(d, (*p, k), _clone(v))))
            else:
                value = hostile_value(rng)
                ops.append(Op(f"{_path_text(parent)}.append({_short(value)})", "data",
                              lambda d, p=parent, v=value: (_get(d, p).append(_clone(v)), d)[1]
                              if isinstance(_safe_get(d, p), list) else d))
    return ops


def _clone(value):
    """A copy of a value, also of one nested deeper than ``copy.deepcopy`` recurses."""
    try:
        return copy.deepcopy(value)
    except RecursionError:
        return json.loads(json.dumps(value))


def _safe_get(data, path):
    try:
        return _get(data, path)
    except (KeyError, IndexError, TypeError):
        return None


def bytes_ops(rng: np.random.Generator, size: int, count: int) -> list[Op]:
    """``count`` mutations of a file's bytes: a byte replaced, removed or inserted, a token spliced in, the file
    cut, re-encoded or given a BOM."""
    ops = []
    for _ in range(count):
        where = int(rng.integers(max(size, 1)))
        kind = rng.random()
        if kind < 0.25:
            byte = int(rng.integers(256))
            ops.append(Op(f"byte {where} = 0x{byte:02x}", "bytes",
                          lambda b, w=where, x=byte: b[:w] + bytes([x]) + b[w + 1:]))
        elif kind < 0.35:
            ops.append(Op(f"delete byte {where}", "bytes", lambda b, w=where: b[:w] + b[w + 1:]))
        elif kind < 0.65:
            token = RAW_TOKENS[int(rng.integers(len(RAW_TOKENS)))]
            ops.append(Op(f"insert {_short(token)} at byte {where}", "bytes", lambda b, w=where, t=token: b[:w] + t + b[w:]))
        elif kind < 0.8:
            ops.append(Op(f"truncate at byte {where}", "bytes", lambda b, w=where: b[:w]))
        elif kind < 0.87:
            ops.append(Op("prefix a UTF-8 BOM", "bytes", lambda b: b"\xef\xbb\xbf" + b))
        elif kind < 0.92:
            ops.append(Op("re-encode as UTF-16", "bytes", lambda b: b.decode("utf-8", "replace").encode("utf-16")))
        else:
            ops.append(Op("line ends as CRLF", "bytes", lambda b: b.replace(b"\n", b"\r\n")))
    return ops


def serialize(data, kind: str) -> bytes:
    """Content as JSON (NaN and infinity as JSON's non-standard literals, as Python writes them) or YAML."""
    if kind == "yaml":
        try:
            return yaml.safe_dump(data, allow_unicode=True, sort_keys=False, width=120).encode("utf-8", "surrogatepass")
        except (yaml.YAMLError, RecursionError, UnicodeError, ValueError, TypeError):
            pass  # what YAML cannot write is written as JSON, which YAML also reads
    try:
        return json.dumps(data, indent=1).encode("utf-8", "surrogatepass")
    except (RecursionError, ValueError, TypeError):
        return json.dumps(str(data)).encode()


def mutated_file(base, ops: list[Op], kind: str) -> bytes:
    """The bytes of ``base`` content with the ``ops`` applied, written as ``kind`` (json or yaml)."""
    data = copy.deepcopy(base)
    for op in ops:
        if op.stage == "data":
            data = op.apply(data)
    raw = serialize(data, kind)
    for op in ops:
        if op.stage == "bytes":
            raw = op.apply(raw)
    return raw


def file_ops(rng: np.random.Generator, base, *, within: tuple = (), clean: float = 0.05,
             byte_share: float = 0.2) -> list[Op]:
    """The mutations of one case of a structured file: mostly content, sometimes bytes too, rarely none."""
    if rng.random() < clean:
        return []
    ops = data_ops(rng, base, int(rng.integers(1, 4)), within)
    if rng.random() < byte_share:
        ops += bytes_ops(rng, len(serialize(base, "json")), int(rng.integers(1, 3)))
    return ops


# ------------------------------------------------------------------------------------------------ running


class _EnvironSpy:
    """``os.environ`` for ``selfcal.cli.solve``: it asks for SELFCAL_DEBUG inside the ``except`` block that turns a
    bug into exit 3, so the exception being handled then is the internal error; recorded for its traceback."""

    def __init__(self):
        self.caught: BaseException | None = None

    def get(self, key, default=None):
        if key == "SELFCAL_DEBUG":
            self.caught = sys.exc_info()[1]
        return os.environ.get(key, default)

    def __getitem__(self, key):
        return os.environ[key]

    def __contains__(self, key):
        return key in os.environ

    def __getattr__(self, name):
        return getattr(os.environ, name)


class _OsProxy:
    def __init__(self, environ):
        self.environ = environ

    def __getattr__(self, name):
        return getattr(os, name)


class CaseTimeout(BaseException):
    """A command that ran longer than ``--timeout`` (a BaseException: nothing in the library catches it)."""


@dataclass
class Outcome:
    args: list[str]
    code: int
    stdout: str
    stderr: str
    error: BaseException | None  # an internal error: an escaping exception, or what solve turned into exit 3
    frames: list
    seconds: float


class Runner:
    """Runs ``selfcal ARGS`` in-process, with a time limit, recording internal errors with their traceback."""

    def __init__(self, timeout: float):
        os.environ.pop("SELFCAL_DEBUG", None)
        self.timeout = timeout
        self.runner = CliRunner()
        self.spy = _EnvironSpy()
        importlib.import_module("selfcal.cli.solve").os = _OsProxy(self.spy)
        signal.signal(signal.SIGALRM, self._alarm)

    @staticmethod
    def _alarm(signum, frame):
        raise CaseTimeout()

    def run(self, args: list[str]) -> Outcome:
        self.spy.caught = None
        start = time.perf_counter()
        signal.setitimer(signal.ITIMER_REAL, self.timeout)
        try:
            result = self.runner.invoke(cli, args, catch_exceptions=True)
        except CaseTimeout as error:
            signal.setitimer(signal.ITIMER_REAL, 0)
            return Outcome(args, -1, "", "", error, traceback.extract_tb(error.__traceback__),
                           time.perf_counter() - start)
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0)
        error, frames = None, []
        if result.exception is not None and not isinstance(result.exception, SystemExit):
            error, frames = result.exception, traceback.extract_tb(result.exc_info[2])
        elif self.spy.caught is not None:
            error, frames = self.spy.caught, traceback.extract_tb(self.spy.caught.__traceback__)
        code = 3 if error is not None and not isinstance(result.exception, SystemExit) else result.exit_code
        return Outcome(args, code, result.stdout, result.stderr, error, frames, time.perf_counter() - start)


@dataclass
class Problem:
    kind: str
    key: str
    detail: str
    frames: list = field(default_factory=list)


@dataclass
class Step:
    """One command of a case: its arguments, the exit codes it may end with, what an exit-2 message must name
    (any of), a check of what it wrote, and what to do with its outcome before the next step."""

    args: list[str]
    allowed: tuple = (0, 1, 2)
    named: tuple = ()
    check: Callable[[Outcome], list[Problem]] | None = None
    then: Callable[[Outcome], bool] | None = None  # False: stop the case here


@dataclass
class Case:
    """A fuzz case: ``build(ops)`` writes its inputs into the working folder and returns its steps and the
    names of its input files (for the reproducer); ``ops`` are its mutations, by which it is shrunk."""

    build: Callable[[list[Op]], tuple[list[Step], list[str]]]
    ops: list[Op]
    note: str = ""


PYTHON_WARNING = re.compile(r"^\S.*:\d+: \w*Warning: ")


def _error_template(text: str) -> str:
    """A message with its particulars (quoted text, numbers, paths) replaced, for deduplication."""
    text = re.sub(r"'(?:[^'\\]|\\.)*'|\"(?:[^\"\\]|\\.)*\"", "'…'", text)
    text = re.sub(r"(?:/[^\s:;,()]+)+", "PATH", text)
    text = re.sub(r"[-+]?\d+(?:\.\d+)?(?:e[-+]?\d+)?", "N", text)
    text = re.sub(r"N(?:[,;] ?N){2,}", "N,...", text)  # a list of numbers, whatever its length
    text = re.sub(r"(\S)\1{20,}", r"\1…", text)
    return text[:160]


def _frame_text(frame) -> str:
    filename = frame.filename
    for marker in ("/site-packages/", "/src/"):
        if marker in filename:
            filename = filename.split(marker, 1)[1]
    return f"{filename}:{frame.lineno} in {frame.name}"


def exception_problem(outcome: Outcome) -> Problem:
    error = outcome.error
    frames = outcome.frames
    innermost = _frame_text(frames[-1]) if frames else "?"
    own = [f for f in frames if "/selfcal/" in f.filename and "/cli/app.py" not in f.filename]
    own_text = _frame_text(own[-1]) if own else "-"
    kind = "timeout" if isinstance(error, CaseTimeout) else "internal-error"
    return Problem(kind, f"{type(error).__name__} @ {innermost} (selfcal: {own_text})",
                   f"{type(error).__name__}: {str(error)[:300]}", [_frame_text(f) + "\n      " + (f.line or "")
                                                                     for f in frames[-3:]])


def standard_problems(outcome: Outcome, step: Step) -> list[Problem]:
    """The rule every command keeps, whatever it was given."""
    problems = []
    if outcome.error is not None:
        problems.append(exception_problem(outcome))
        return problems
    if outcome.code not in step.allowed:
        problems.append(Problem("exit-code", f"{outcome.args[0]}: exit {outcome.code}", outcome.stderr[-300:]))
    text = outcome.stdout + outcome.stderr
    if "Traceback (most recent call last)" in text:
        problems.append(Problem("traceback", f"{outcome.args[0]}: traceback", text[-500:]))
    lines = [line for line in re.split(r"\r\n|\n|\r", outcome.stderr) if line.strip()]
    python_warnings = [line for line in lines if PYTHON_WARNING.match(line)]
    for line in python_warnings[:1]:
        location, category = re.match(r"^(\S.*:\d+): (\w*Warning): ", line).groups()
        location = location.split("/src/", 1)[-1].split("/site-packages/", 1)[-1]
        problems.append(Problem("python-warning", f"{outcome.args[0]}: {category} @ {location}", line[:300]))
    if outcome.code == 2:
        # a Python warning is a finding of its own; its source line (indented) is not part of the message
        own = [line for line in lines if not PYTHON_WARNING.match(line) and not (python_warnings and line.startswith(" "))]
        errors = [line for line in own if line.startswith("selfcal: error: ")]
        stray = [line for line in own if not line.startswith("selfcal: ")]
        if len(errors) != 1 or stray:
            problems.append(Problem("error-message", f"{outcome.args[0]}: not one 'selfcal: error:' line: "
                                    f"{_error_template((stray or errors or ['(nothing)'])[0])}",
                                    outcome.stderr[-400:]))
        elif step.named and not any(name and name in errors[0] for name in step.named):
            problems.append(Problem("unnamed-error", f"{outcome.args[0]}: {_error_template(errors[0])}",
                                    f"{errors[0][:300]}  (expected one of {[n[:60] for n in step.named]})"))
    return problems


def names_of(path: str, option: str | None = None) -> tuple[str, ...]:
    """The ways a message may name a path: as given, escaped, normalised, any of its folders, its option."""
    names = {path, path.encode("unicode_escape").decode("ascii"), repr(path)[1:-1]}
    try:
        names.add(str(Path(path)))
        names.update(str(p) for p in Path(path).parents if str(p) != ".")
    except (ValueError, RuntimeError):
        pass
    if option:
        names.add(option)
    return tuple(n for n in names if n)


# ---------------------------------------------------------------------------------------- checks of outputs

NONFINITE = re.compile(r"(?i)(?<![\w.])[-+]?(?:nan|inf(?:inity)?)(?![\w])")


def _finite_numbers(value, path=()):
    """Paths of the non-finite numbers in parsed content."""
    if isinstance(value, float) and not math.isfinite(value):
        yield path
    elif isinstance(value, dict):
        for key, item in value.items():
            yield from _finite_numbers(item, (*path, key))
    elif isinstance(value, list):
        for index, item in enumerate(value):
            yield from _finite_numbers(item, (*path, index))


def skeleton(value):
    """The structure a consumer reads: mappings' keys and lists' lengths, recursively, leaves as their kind."""
    if isinstance(value, dict):
        return {str(k): skeleton(v) for k, v in value.items()}
    if isinstance(value, list):
        return [skeleton(v) for v in value]
    return "leaf"


def leaves(value, path=()):
    if isinstance(value, dict):
        for key, item in value.items():
            yield from leaves(item, (*path, key))
    elif isinstance(value, list):
        for index, item in enumerate(value):
            yield from leaves(item, (*path, index))
    else:
        yield path, value


def _kind(value) -> str:
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, (int, float)):
        return "number"
    if value is None:
        return "null"
    return type(value).__name__


def _opencv_text(text: str) -> str:
    lines = text.splitlines()
    if lines and lines[0].startswith("%YAML"):
        lines = lines[1:]
    return "\n".join(lines).replace("!!opencv-matrix", "")


class ExportReading:
    """What a consumer reads from an export: its structure, its numbers and (YAML) its typed leaves."""

    def __init__(self, format_name: str, text: str):
        self.format_name, self.text = format_name, text
        self.numbers: list[float] = []
        self.typed: dict = {}
        self.structure = self._read(format_name, text)

    def _read(self, format_name, text):
        if format_name in YAML_FORMATS:
            data = yaml.safe_load(_opencv_text(text) if format_name == "opencv-yaml" else text)
            if format_name == "opencv-yaml":
                import cv2

                storage = cv2.FileStorage(text, cv2.FILE_STORAGE_READ | cv2.FILE_STORAGE_MEMORY)
                keys = storage.root().keys()
                storage.release()
                if isinstance(data, dict) and sorted(keys) != sorted(map(str, data)):
                    raise ValueError(f"OpenCV reads the keys {keys}, PyYAML {list(data)}")
            self.typed = dict(leaves(data))
            self.numbers = [v for v in self.typed.values() if isinstance(v, float)]
            return skeleton(data)
        if format_name in ("urdf", "moveit1"):
            parser = ElementTree.XMLParser(target=ElementTree.TreeBuilder(insert_comments=True))
            root = ElementTree.fromstring(text, parser=parser)
            structure = []
            for element in root.iter():
                tag = "!comment" if element.tag is ElementTree.Comment else element.tag
                structure.append((tag, tuple(sorted(element.attrib))))
                if element.tag == "origin":
                    self.numbers += [float(v) for k in ("xyz", "rpy") for v in element.attrib.get(k, "").split()]
                if element.tag == "node":
                    self.numbers += [float(v) for v in element.attrib.get("args", "").split()[:7]]
            return structure
        if format_name == "moveit":
            tree = ast.parse(text)
            strings = [node.value for node in ast.walk(tree) if isinstance(node, ast.Constant)
                       and isinstance(node.value, str)]
            flags = ("--x", "--y", "--z", "--qx", "--qy", "--qz", "--qw")
            self.numbers = [float(strings[i + 1]) for i, s in enumerate(strings[:-1]) if s in flags]
            for node in ast.walk(tree):
                if isinstance(node, ast.Constant):
                    node.value = None
            return ast.dump(tree)
        if format_name == "mrcal":
            body = "\n".join(line for line in text.splitlines() if not line.lstrip().startswith("#"))
            data = ast.literal_eval(body)
            self.typed = dict(leaves(data))
            self.numbers = [float(v) for v in self.typed.values() if isinstance(v, (int, float))]
            return skeleton(data)
        rows = list(csv.reader(io.StringIO(text)))  # pose:CONVENTION
        self.numbers = [float(v) for row in rows[1:] for v in row[1:]]
        return [len(row) for row in rows] + [rows[0] if rows else None]


def export_problems(format_name: str, text: str, base: ExportReading | None, benign: ExportReading | None,
                    names: tuple[str, ...]) -> list[Problem]:
    """An export as its consumer reads it: parsable, finite, of the base's structure (or of the same calibration
    with benign text), every leaf of the base's kind."""
    try:
        reading = ExportReading(format_name, text)
    except Exception as error:  # noqa: BLE001 - whatever the consumer's parser raises
        return [Problem("unparsable-output", f"{format_name}: {type(error).__name__}", f"{error}"[:300] + "\n" + text[:600])]
    problems = []
    body = "\n".join(line for line in text.splitlines() if not re.match(r"\s*(#|<!--)", line))
    for name in sorted(names, key=len, reverse=True):
        if name:
            body = body.replace(name, "NAME")
    if any(not math.isfinite(v) for v in reading.numbers) or NONFINITE.search(body) \
            or list(_finite_numbers(reading.typed)):
        match = NONFINITE.search(body)
        problems.append(Problem("nan-in-output", f"{format_name}: NaN/inf written",
                                (match.group(0) if match else "a non-finite number") + " in\n" + text[-600:]))
    references = [r for r in (base, benign) if r is not None]
    if references and all(reading.structure != r.structure for r in references):
        problems.append(Problem("injected-structure", f"{format_name}: structure differs from the base's",
                                text[:1200]))
    elif base is not None and reading.structure == base.structure and reading.typed and format_name != "opencv-yaml":
        # (OpenCV, not PyYAML, reads opencv-yaml: its reader takes 1e-05 as the number it is)
        for path, value in reading.typed.items():
            expected = base.typed.get(path)
            if path in base.typed and _kind(value) != _kind(expected):
                problems.append(Problem("type-drift", f"{format_name}: a {_kind(expected)} PyYAML reads as "
                                        f"{_kind(value)}", f"{_path_text(path)}: {value!r} (the base: {expected!r})"))
                break
    return problems


def structured_file_problems(path: Path, what: str) -> list[Problem]:
    """A written JSON/YAML file (a session, a plan, a truth file): it parses, and holds no NaN or infinity."""
    if not path.is_file():
        return [Problem("missing-output", f"{what}: exit 0 without the file", str(path))]
    text = path.read_text(encoding="utf-8", errors="replace")
    try:
        data = json.loads(text) if path.suffix == ".json" else yaml.safe_load(text)
    except Exception as error:  # noqa: BLE001
        return [Problem("unparsable-output", f"{what}: {type(error).__name__}", f"{error}"[:300])]
    bad = list(_finite_numbers(data))  # YAML's .nan and .inf, JSON's NaN and Infinity, parse as such
    if bad:
        where = str(bad[0][0]) if bad and bad[0] else "?"  # by top-level field: a block copied whole is one finding
        return [Problem("nan-in-output", f"{what}: NaN/inf written at {where}",
                        f"at {[_path_text(p) for p in bad[:3]]}")]
    return []


def csv_problems(path: Path, what: str) -> list[Problem]:
    if not path.is_file():
        return [Problem("missing-output", f"{what}: exit 0 without the file", str(path))]
    rows = list(csv.reader(io.StringIO(path.read_text(errors="replace"))))
    for row in rows[1:]:
        for value in row[1:]:
            try:
                if not math.isfinite(float(value)):
                    return [Problem("nan-in-output", f"{what}: NaN/inf written", ",".join(row)[:300])]
            except ValueError:
                return [Problem("unparsable-output", f"{what}: a field is not a number", ",".join(row)[:300])]
    return []


ALLOWED_TAGS = {"html", "head", "meta", "title", "style", "body", "h1", "h2", "h3", "p", "code", "b", "span", "ul",
                "li", "table", "tr", "th", "td", "figure", "img", "figcaption", "a", "div", "script"}
ALLOWED_ATTRIBUTES = {"lang", "charset", "class", "id", "src", "alt", "href", "style"}
NUMBER_CELL = re.compile(r"^(?:|-|[-+]?\d+(?:\.\d+)?(?:e[-+]?\d+)?|used|left out \(outlier\)|px|deg|mm|m)$")


class _Page(HTMLParser):
    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.tags: Counter = Counter()
        self.attributes: set = set()
        self.links: list[str] = []
        self.scripts: list[str] = []
        self.cells: list[str] = []
        self.prediction: list[str] = []
        self.paragraphs: list[str] = []
        self._in: list[str] = []

    def handle_starttag(self, tag, attrs):
        self.tags[tag] += 1
        self.attributes.update(name for name, _ in attrs)
        attributes = dict(attrs)
        self.links += [v for k, v in attrs if k in ("src", "href") and v is not None]
        if tag == "script":
            self.scripts.append("")
        state = "cell" if tag == "td" and attributes.get("class") == "num" else \
            "prediction" if attributes.get("id") == "prediction" else tag
        if tag not in ("img", "meta"):
            self._in.append(state)

    def handle_endtag(self, tag):
        if self._in:
            self._in.pop()

    def handle_data(self, data):
        where = self._in[-1] if self._in else ""
        if where == "script":
            self.scripts[-1] += data
        elif where == "cell":
            self.cells.append(data)
        elif where == "prediction":
            self.prediction.append(data)
        elif where == "p":
            self.paragraphs.append(data)


def report_problems(folder: Path) -> list[Problem]:
    """A report page: only the renderer's tags and attributes, its one script, finite numbers, its pictures."""
    from selfcal.report.page import IMAGE_CHECK

    page = folder / "index.html"
    if not page.is_file():
        return [Problem("missing-output", "report: exit 0 without index.html", str(folder))]
    text = page.read_text(encoding="utf-8", errors="replace")
    parser = _Page()
    parser.feed(text)
    parser.close()
    problems = []
    tags = set(parser.tags) - ALLOWED_TAGS
    attributes = parser.attributes - ALLOWED_ATTRIBUTES
    if tags or attributes or parser.tags["script"] != 1 or len(re.findall(r"(?i)<script", text)) != 1 \
            or (parser.scripts and parser.scripts[0] != IMAGE_CHECK):
        problems.append(Problem("injected-structure", f"report: tags {sorted(tags)}, attributes {sorted(attributes)}, "
                                f"{parser.tags['script']} script(s)", text[:300]))
    for link in parser.links:
        if re.match(r"(?i)\s*(javascript|data|https?):", link) or link.startswith(("/", "..")):
            problems.append(Problem("injected-structure", "report: a link out of the report's folder", link[:200]))
        elif not (folder / link).is_file():
            problems.append(Problem("report-missing-file", "report: a picture it links is not there", link[:200]))
            break
    bad_cells = [c for c in parser.cells if not NUMBER_CELL.match(c.strip())]
    rms = re.findall(r"RMS (\S+) px over", " ".join(parser.paragraphs))
    if bad_cells or any(NONFINITE.search(p) for p in parser.prediction) or any(NONFINITE.search(v) for v in rms):
        problems.append(Problem("nan-in-output", "report: a number cell is not a finite number",
                                str((bad_cells or parser.prediction or rms)[:3])[:300]))
    return problems


def json_lines_problems(stdout: str, what: str) -> list[Problem]:
    """``--json`` output: every line parses without NaN/Infinity literals."""
    for line in stdout.splitlines():
        if not line.startswith("{"):
            continue
        try:
            json.loads(line, parse_constant=lambda c: (_ for _ in ()).throw(ValueError(c)))
        except ValueError as error:
            return [Problem("nan-in-output", f"{what}: --json holds {error}", line[:300])]
    return []


# --------------------------------------------------------------------------------------------- the harness


@dataclass
class Failure:
    surface: str
    kind: str
    key: str
    detail: str
    frames: list
    command: str
    inputs: dict
    mutations: list
    count: int = 1
    args: list = field(default_factory=list)
    folder: str = ""
    real: str = ""  # what the installed command does with the same inputs (Harness.verify)


@dataclass
class SurfaceStats:
    cases: int = 0
    commands: int = 0
    codes: Counter = field(default_factory=Counter)
    seconds: float = 0.0
    stopped_by_time: bool = False


def _quote_args(args: list[str]) -> str:
    shown = []
    for a in args:
        a = a if len(a) <= 120 else f"{a[:40]}...({len(a)} chars)"
        shown.append(shlex.quote(a) if a.isprintable() else repr(a))
    return "selfcal " + " ".join(shown)


class Harness:
    def __init__(self, work: Path, runner: Runner, artifacts: Path | None):
        self.work, self.runner, self.artifacts = work, runner, artifacts
        self.failures: dict[tuple, Failure] = {}
        self.stats: dict[str, SurfaceStats] = {}
        self.case_dir = work / "case"

    def fresh_case_dir(self) -> Path:
        os.chdir(self.work)
        if self.case_dir.exists():
            for path in self.case_dir.rglob("*"):  # a test may leave a folder read-only
                if path.is_dir() and not path.is_symlink():
                    path.chmod(0o755)
            shutil.rmtree(self.case_dir, ignore_errors=True)
        self.case_dir.mkdir()
        os.chdir(self.case_dir)
        return self.case_dir

    def execute(self, case: Case, ops: list[Op], stop_before: int | None = None, notify=None):
        """Build the case with ``ops`` and run its steps (up to step ``stop_before``, which is not run); returns
        the problems (each with its step's index and arguments), the bytes of the case's input files and the
        exit code of every command run. ``notify`` is told of each command before it runs."""
        self.fresh_case_dir()
        steps, inputs = case.build(ops)
        snapshot = {name: Path(name).read_bytes() for name in inputs if Path(name).is_file()}
        found, codes = [], []
        for index, step in enumerate(steps):
            if index == stop_before:
                break
            if any("\x00" in a for a in step.args):  # no command line can hold a NUL byte (execve refuses it)
                step = dataclasses.replace(step, args=[a.replace("\x00", "\x01") for a in step.args])
            if notify is not None:
                notify(("start", index, step.args))
            outcome = self.runner.run(step.args)
            codes.append(outcome.code)
            problems = standard_problems(outcome, step)
            if outcome.error is None and step.check is not None:
                try:
                    problems += step.check(outcome)
                except Exception as error:  # noqa: BLE001 - a check that fails is reported, not fatal
                    problems.append(Problem("harness-check", f"{type(error).__name__} in a check", repr(error)[:300],
                                            [_frame_text(f) for f in traceback.extract_tb(error.__traceback__)[-3:]]))
            found += [(problem, index, step.args) for problem in problems]
            if step.then is not None and outcome.error is None and not step.then(outcome):
                break
        return found, snapshot, codes

    def isolated(self, case: Case, ops: list[Op], stop_before: int | None = None):
        """:meth:`execute` in a forked child, so that a command that crashes the interpreter (a segfault in a
        C extension) or hangs in C code (where no alarm interrupts it) is a finding, not the end of the run. The
        child sends each command's start and its results through a pipe; the parent kills it when a command runs
        past ``--timeout`` + GRACE_S (after asking faulthandler for its stack)."""
        fault_log = self.work / "fault.log"
        read_end, write_end = os.pipe()
        sys.stdout.flush()
        sys.stderr.flush()
        pid = os.fork()
        if pid == 0:  # the child: run the case, send the results, leave without cleaning up the parent's state
            os.close(read_end)
            try:
                with open(fault_log, "w") as log, os.fdopen(write_end, "wb") as pipe:
                    faulthandler.enable(log)  # every thread's stack: the crashing one is "Current thread"
                    faulthandler.register(signal.SIGUSR1, log)

                    def send(message):
                        data = pickle.dumps(message)
                        pipe.write(struct.pack(">Q", len(data)) + data)
                        pipe.flush()
                    try:
                        send(("result", *self.execute(case, ops, stop_before, send)))
                    except BaseException:  # noqa: BLE001 - a bug of the harness, told to the parent
                        send(("error", traceback.format_exc()))
            finally:
                os._exit(0)
        os.close(write_end)
        buffer, messages, started = bytearray(), [], None
        deadline = time.monotonic() + self.runner.timeout + self.GRACE_S
        killed = None
        while True:
            ready, _, _ = select.select([read_end], [], [], max(0.0, deadline - time.monotonic()))
            if not ready:
                os.kill(pid, signal.SIGUSR1)  # faulthandler writes the stuck stack to the log
                time.sleep(1.0)
                os.kill(pid, signal.SIGKILL)
                killed = "hang"
                break
            chunk = os.read(read_end, 1 << 20)
            if not chunk:
                break
            buffer += chunk
            while len(buffer) >= 8 and len(buffer) >= 8 + struct.unpack(">Q", buffer[:8])[0]:
                size = struct.unpack(">Q", buffer[:8])[0]
                message = pickle.loads(bytes(buffer[8:8 + size]))
                del buffer[:8 + size]
                messages.append(message)
                if message[0] == "start":
                    started = message
                    deadline = time.monotonic() + self.runner.timeout + self.GRACE_S
        os.close(read_end)
        _, status = os.waitpid(pid, 0)
        result = next((m for m in messages if m[0] == "result"), None)
        error = next((m for m in messages if m[0] == "error"), None)
        if error is not None:
            raise RuntimeError(f"the harness failed in the case: {error[1]}")
        if result is not None and killed is None:
            return result[1:]
        # the child died (a signal) or was killed (a hang) in the middle of the command it said it started
        signal_number = os.WTERMSIG(status) if os.WIFSIGNALED(status) else None
        log = fault_log.read_text(errors="replace") if fault_log.exists() else ""
        # the crashing thread (faulthandler calls it "Current thread"), or for a hang the main thread, whose
        # identity the child shares with this process
        blocks = re.split(r"\n(?=(?:Current thread|Thread) 0x)", log)
        main = f"0x{threading.get_ident():016x}"
        chosen = next((b for b in blocks if b.startswith("Current thread") and not killed), None) or \
            next((b for b in blocks if main in b.split("\n", 1)[0]), log)
        frames = re.findall(r'File "([^"]+)", line (\d+) in (\S+)', chosen)  # innermost first
        own = [f for f in frames if "/selfcal/" in f[0] and "/cli/app.py" not in f[0]]
        where = (lambda f: f"{f[0].split('/src/', 1)[-1].split('/site-packages/', 1)[-1]}:{f[1]} in {f[2]}")
        index, arguments = (started[1], started[2]) if started else (0, [])
        what = "hang" if killed else "crash"
        cause = f"no return after {self.runner.timeout + self.GRACE_S:g} s" if killed else \
            f"killed by {signal.Signals(signal_number).name}" if signal_number else f"exit status {status}"
        problem = Problem(what, f"{arguments[0] if arguments else '?'}: {cause.split(' after')[0]} under "
                          f"{where(own[0]) if own else (where(frames[0]) if frames else '?')}",
                          f"{cause} (the interpreter's stack, innermost first, from faulthandler)",
                          [where(f) for f in frames[:3]])
        codes = [-(signal_number or signal.SIGKILL)]
        snapshot = {}
        return [(problem, index, arguments)], snapshot, codes

    #: How long past ``--timeout`` a command may run (stuck in C code, where the alarm cannot stop it) before its
    #: child process is killed.
    GRACE_S = 30.0

    def run_case(self, surface: str, case: Case, stats: SurfaceStats):
        found, snapshot, codes = self.isolated(case, case.ops)
        stats.commands += len(codes)
        stats.codes.update(codes)
        for problem, index, args in found:
            key = (surface, problem.kind, problem.key)
            if key in self.failures:
                self.failures[key].count += 1
                continue
            ops, inputs, detail, frames = case.ops, snapshot, problem.detail, problem.frames
            if len(case.ops) > 1:  # shrink: the first single mutation that still shows the problem
                for op in case.ops:
                    again, again_inputs, _ = self.isolated(case, [op])
                    same = [(p, i, a) for p, i, a in again if (p.kind, p.key) == (problem.kind, problem.key)]
                    if same:
                        ops, inputs = [op], again_inputs
                        (found_problem, index, args), = same[:1]
                        detail, frames = found_problem.detail, found_problem.frames
                        break
            failure = Failure(surface, problem.kind, problem.key, detail, frames, _quote_args(args), inputs,
                              [op.description for op in ops] + ([case.note] if case.note else []), args=list(args))
            self.failures[key] = failure
            self._save(failure, len(self.failures), case, ops, index)
            print(f"  [{surface}] NEW {problem.kind}: {problem.key}", file=sys.stderr, flush=True)

    def _save(self, failure: Failure, number: int, case: Case, ops: list[Op], index: int):
        """The failure's folder: ``inputs/`` (the working folder as the failing command found it), the command
        and what was found."""
        folder = (self.artifacts or self.work / "failures") / f"{number:03d}-{failure.surface}-{failure.kind}"
        shutil.rmtree(folder, ignore_errors=True)
        folder.mkdir(parents=True)
        self.isolated(case, ops, stop_before=index)
        os.chdir(self.work)
        shutil.copytree(self.case_dir, folder / "inputs", symlinks=True)
        failure.folder = str(folder)
        (folder / "failure.txt").write_text(
            f"{failure.kind}: {failure.key}\n\ncommand (in inputs/):\n  {failure.command}\n\n"
            f"mutations:\n" + "".join(f"  {m}\n" for m in failure.mutations) + f"\ndetail:\n{failure.detail}\n\n"
            "last frames:\n" + "".join(f"  {f}\n" for f in failure.frames), encoding="utf-8")

    def write_json(self, args: argparse.Namespace, partial: bool):
        if not args.json_report:
            return
        args.json_report.write_text(json.dumps({
            "seed": args.seed, "cases": args.cases, "partial": partial,
            "surfaces": {name: {"cases": s.cases, "commands": s.commands, "codes": dict(s.codes), "seconds": s.seconds,
                                "stopped_by_time": s.stopped_by_time} for name, s in self.stats.items()},
            "failures": [{**dataclasses.asdict(f), "inputs": {k: v[:4000].decode("utf-8", "backslashreplace")
                                                              for k, v in f.inputs.items()}}
                         for f in self.failures.values()]}, indent=1))

    def verify(self, timeout: float):
        """Each failure's command again, as a user runs it: the installed ``selfcal`` in a copy of its inputs."""
        program = Path(sys.executable).with_name("selfcal")
        for failure in self.failures.values():
            if not failure.folder or any("\x00" in a for a in failure.args) or not program.exists():
                continue
            with tempfile.TemporaryDirectory(prefix="selfcal-verify-") as scratch:
                place = Path(scratch) / "inputs"
                shutil.copytree(Path(failure.folder) / "inputs", place, symlinks=True)
                environment = {k: v for k, v in os.environ.items() if k != "SELFCAL_DEBUG"}
                try:
                    done = subprocess.run([os.fsencode(program), *(os.fsencode(a) for a in failure.args)], cwd=place,
                                          capture_output=True, timeout=timeout, env=environment)
                except subprocess.TimeoutExpired:
                    failure.real = "timed out"
                    continue
                lines = done.stderr.decode("utf-8", "backslashreplace").strip().splitlines()
                failure.real = f"exit {done.returncode}" + (f": {lines[-1][:300]}" if lines else "")

    def surface(self, name: str, generate: Callable[[np.random.Generator, int], Case], cases: int,
                seconds: float | None, rng: np.random.Generator):
        stats = self.stats.setdefault(name, SurfaceStats())
        start = last = time.perf_counter()
        for number in range(cases):
            if seconds is not None and time.perf_counter() - start > seconds:
                stats.stopped_by_time = True
                break
            try:
                case = generate(rng, number)
                self.run_case(name, case, stats)
            except Exception as error:  # noqa: BLE001 - a bug of this harness is reported, and the run goes on
                frames = traceback.extract_tb(error.__traceback__)
                key = (name, "harness-error", f"{type(error).__name__} @ {_frame_text(frames[-1])}")
                if key not in self.failures:
                    print(f"  [{name}] harness error {key[2]}: {error}", file=sys.stderr, flush=True)
                    self.failures[key] = Failure(name, "harness-error", key[2], repr(error)[:300],
                                                 [_frame_text(f) for f in frames[-3:]], "", {}, [])
                else:
                    self.failures[key].count += 1
            stats.cases += 1
            if time.perf_counter() - last > 30:
                last = time.perf_counter()
                print(f"  [{name}] {stats.cases} cases, {time.perf_counter() - start:.0f} s, codes "
                      f"{dict(sorted(stats.codes.items()))}", file=sys.stderr, flush=True)
        stats.seconds = time.perf_counter() - start
        os.chdir(self.work)


# ---------------------------------------------------------------------------------------------- the bases


def _link(source: Path, name: str | None = None) -> str:
    """``source`` hard-linked into the working folder (the case's own copy, at no cost)."""
    target = Path(name or source.name)
    try:
        os.link(source, target)
    except OSError:
        shutil.copy(source, target)
    return str(target)


PLAN_OPTIONS = {"--intrinsics-guess": "800,600,400,280", "--image-size": "1000,1000",
                "--mount-guess": "xyz_rotvec:13.79,-13.10,-23.43,0.728,-80.04,-2.332",
                "--points-camera": "200,200,500;-200,-200,500;150,-100,520",
                "--reference-pose": "xyz_euler_xyz:600,0,800,180,0,90", "--stations": "6"}
FAST_SOLVE = ["--method", "refined", "--no-validate", "--robot-noise", "none", "--distortion", "none"]


class Bases:
    """Valid inputs made once by the command line itself: sessions, their results, a plan, rendered images."""

    def __init__(self, folder: Path, runner: Runner):
        self.folder, self.runner = folder, runner
        folder.mkdir(parents=True, exist_ok=True)
        os.chdir(folder)
        self._run("simulate", "--scene", "rich", "--out", "rich.yaml")
        self._run("simulate", "--scene", "paper", "--image-noise", "0.3", "--out", "paper.yaml")
        self._run("simulate", "--setup", "eye-to-hand", "--image-noise", "0.3", "--out", "e2h.yaml")
        self._run("plan", *[x for kv in {**PLAN_OPTIONS, "--stations": "8"}.items() for x in kv],
                  "--out", "plan.yaml", "--csv", "plan.csv")
        self._run("simulate", "--plan", "plan.yaml", "--image-noise", "0.3", "--out", "planned.yaml")
        self._result("rich.result.json", "solve", "rich.yaml", "--json")
        self._result("paper.sun2017.json", "solve", "paper.yaml", "--json", "--method", "sun2017")
        self._result("e2h.result.json", "solve", "e2h.yaml", "--json")
        self._result("rich.k1k2.json", "solve", "rich.yaml", "--json", "--distortion", "k1k2", "--robot-noise",
                     "0.5,0.05", "--no-validate")
        self._result("planned.result.json", "solve", "planned.yaml", "--json")
        self.session_of = {"rich.result.json": "rich.yaml", "paper.sun2017.json": "paper.yaml",
                           "e2h.result.json": "e2h.yaml", "rich.k1k2.json": "rich.yaml",
                           "planned.result.json": "planned.yaml"}
        self.results = {name: json.loads((folder / name).read_text()) for name in self.session_of}
        self.sessions = {name: yaml.safe_load((folder / name).read_text())
                         for name in ("rich.yaml", "paper.yaml", "e2h.yaml", "plan.yaml", "planned.yaml")}
        self._exports: dict = {}
        self._images: Path | None = None

    def _run(self, *args):
        outcome = self.runner.run(list(args))
        if outcome.code != 0:
            raise SystemExit(f"making a base failed: selfcal {' '.join(args)}: exit {outcome.code}\n{outcome.stderr}")
        return outcome

    def _result(self, name, *args):
        (self.folder / name).write_text(self._run(*args).stdout.splitlines()[0] + "\n")

    def path(self, name: str) -> Path:
        return self.folder / name

    def export_reading(self, result: str, format_name: str, options: ExportOptions) -> ExportReading | None:
        """How the consumer reads the export of an unmutated base result with ``options``."""
        key = (result, format_name, options)
        if key not in self._exports:
            try:
                self._exports[key] = ExportReading(format_name, export_text(load_result(self.path(result)),
                                                                            format_name, options))
            except SelfcalError:
                self._exports[key] = None
        return self._exports[key]

    def images(self) -> Path:
        """Rendered images of the rich scene (circles), with a CSV of their poses: made on first use."""
        if self._images is None:
            here = Path.cwd()
            os.chdir(self.folder)
            try:
                self._run("simulate", "--scene", "rich", "--render", "img", "--feature", "circles", "--out", "rr.yaml")
            finally:
                os.chdir(here)
            self._images = self.folder / "img"
        return self._images


def benign_reading(result_file: str, format_name: str, options: ExportOptions) -> ExportReading | None:
    """The export of the mutated result as the library reads it, its free text made benign: a calibration whose
    numbers legitimately change the structure (another setup, no standard errors) has this structure."""
    try:
        calibration = load_result(result_file)
        benign = dataclasses.replace(calibration, session_source="cell.yaml" if calibration.session_source else None,
                                     verdict_reasons=tuple("a reason" for _ in calibration.verdict_reasons))
        return ExportReading(format_name, export_text(benign, format_name, options))
    except Exception:  # noqa: BLE001 - no benign reference: the base's alone is used
        return None


def export_check(bases: Bases, base_result: str, result_file: str, format_name: str, options: ExportOptions,
                 out: str, names: tuple[str, ...] = ()) -> Callable[[Outcome], list[Problem]]:
    def check(outcome: Outcome) -> list[Problem]:
        if outcome.code != 0:
            return []
        if out == "-":
            text = outcome.stdout
        elif Path(out).is_file():
            text = Path(out).read_text(encoding="utf-8")
        else:
            return [Problem("missing-output", f"export {format_name}: exit 0 without the file", out)]
        base = bases.export_reading(base_result, format_name, options)
        benign = benign_reading(result_file, format_name, options)
        frame_names = (options.parent_frame, options.child_frame, options.camera_name, "base_link", *names)
        return export_problems(format_name, text, base, benign, frame_names)
    return check


def _export_options(arguments: list[str]) -> ExportOptions | None:
    values = dict(parent=None, child=None, mount_frame="--mount-frame" in arguments, camera_name="camera",
                  length_unit=None, force="--force" in arguments)
    for flag, key in (("--parent", "parent"), ("--child", "child"), ("--camera-name", "camera_name"),
                      ("--length-unit", "length_unit")):
        if flag in arguments:
            values[key] = arguments[arguments.index(flag) + 1]
    try:
        return ExportOptions(**values)
    except SelfcalError:
        return None


# --------------------------------------------------------------------------------------------- surfaces


#: Valid numbers that are awkward to print: without a dot (1e-05), which YAML 1.1 (PyYAML) then reads as text.
AWKWARD_NUMBERS = [1e-05, -2e-07, 1e-12, 3e-300, 1e16, 5e+20, 0.1 + 0.2, 123456789.123456789]


def awkward_number_ops(rng: np.random.Generator, data: dict) -> list[Op]:
    """A number every export prints (an intrinsic, a distortion coefficient, the hand-eye translation) set to a
    valid value that is awkward to print (the distortion model made k1k2p1p2 so that all four are written)."""
    mount = "T_base_camera" if data.get("setup") == "eye-to-hand" else "T_flange_camera"
    value = float(rng.choice(AWKWARD_NUMBERS))
    pick = int(rng.integers(3))
    if pick == 0:
        key = str(rng.choice(["k1", "k2", "p1", "p2"]))

        def apply(d, k=key, v=value):
            if isinstance(d.get("distortion"), dict):
                d["distortion"]["model"], d["distortion"][k] = "k1k2p1p2", v
            return d
        return [Op(f"distortion.model = 'k1k2p1p2', distortion.{key} = {value!r}", "data", apply)]
    if pick == 1:
        key = str(rng.choice(["fu", "fv", "u0", "v0"]))
        value = abs(value) if value > 1e-3 else 800 + value
        return [Op(f"intrinsics.{key} = {value!r}", "data", lambda d, k=key, v=value: _set(d, ("intrinsics", k), v))]
    row = int(rng.integers(3))
    return [Op(f"{mount}[{row}][3] = {value!r}", "data", lambda d, r=row, v=value: _set(d, (mount, r, 3), v))]


def export_case(bases: Bases, rng: np.random.Generator, number: int) -> Case:
    """A mutated result file exported to a format, with or without options."""
    base = str(rng.choice(list(bases.results)))
    kind = "yaml" if rng.random() < 0.25 else "json"
    format_name = str(rng.choice(EXPORT_FORMATS))
    ops = awkward_number_ops(rng, bases.results[base]) if rng.random() < 0.1 else file_ops(rng, bases.results[base])
    extra = []
    if rng.random() < 0.5:
        extra.append("--force")
    if rng.random() < 0.1:
        extra.append("--mount-frame")
    if rng.random() < 0.1:
        extra += ["--length-unit", str(rng.choice(["mm", "m"]))]
    if rng.random() < 0.1:
        extra += ["--parent", str(rng.choice(["tool0", "base_link", "flange", "ur/tool0"]))]
    if rng.random() < 0.1:
        extra += ["--child", str(rng.choice(["camera_link", "cam0", "camera_optical_frame"]))]
    out = "-" if rng.random() < 0.15 else f"out/export.{format_name.replace(':', '_')}"
    name = f"result.{kind}"
    args = ["export", name, "--to", format_name, "--out", out, *extra]
    options = _export_options(extra)

    def build(ops):
        Path(name).write_bytes(mutated_file(bases.results[base], ops, kind))
        check = export_check(bases, base, name, format_name, options, out) if options else None
        return [Step(args, (0, 2), names_of(name) + ("--mount-frame", "--length-unit", "--parent", "--child"),
                     check)], [name]
    return Case(build, ops, f"base {base} as {kind}")


def session_name_ops(rng: np.random.Generator, session: dict, count: int) -> list[Op]:
    """Hostile names for stations (the reference follows), points and image files."""
    ops = []
    stations = session["stations"]
    for _ in range(count):
        pick = rng.random()
        if pick < 0.45:
            index, name = int(rng.integers(len(stations))), hostile_name(rng)

            def rename(d, i=index, n=name):
                old = d["stations"][i]["name"]
                d["stations"][i]["name"] = n
                if d.get("reference") == old:
                    d["reference"] = n
                if isinstance(d.get("plan"), dict) and isinstance(d["plan"].get("kinds"), dict):
                    d["plan"]["kinds"] = {(n if k == old else k): v for k, v in d["plan"]["kinds"].items()}
                return d
            ops.append(Op(f"stations[{index}].name = {_short(name)}", "data", rename))
        elif pick < 0.85:
            count_points = len(stations[0]["points"])
            index, name = int(rng.integers(count_points)), hostile_name(rng) if rng.random() < 0.9 else int(rng.integers(-5, 99))

            def point(d, i=index, n=name):
                names = d.get("point_names") or [str(k) for k in range(len(d["stations"][0]["points"]))]
                names[i] = n
                d["point_names"] = names
                return d
            ops.append(Op(f"point_names[{index}] = {_short(name)}", "data", point))
        else:
            index, image = int(rng.integers(len(stations))), hostile_name(rng)
            ops.append(Op(f"stations[{index}].image = {_short(image)}", "data",
                          lambda d, i=index, v=image: _set(d, ("stations", i, "image"), v)))
    return ops


REPORT_BASES = [("rich.yaml", "rich.result.json"), ("planned.yaml", "planned.result.json"),
                ("e2h.yaml", "e2h.result.json"), ("paper.yaml", "paper.sun2017.json")]


def report_case(bases: Bases, rng: np.random.Generator, number: int) -> Case:
    """The report of a session with a mutated result, of a session with hostile names or a mutated plan block
    (solved first), or of a session alone, or ``solve --report``."""
    session_name, result_name = REPORT_BASES[int(rng.integers(len(REPORT_BASES)))]
    session = bases.sessions[session_name]
    variant = rng.random()
    kind = "yaml" if rng.random() < 0.3 else "json"
    if variant < 0.55:  # a mutated result of the session
        ops = file_ops(rng, bases.results[result_name])

        def build(ops):
            _link(bases.path(session_name))
            Path(f"result.{kind}").write_bytes(mutated_file(bases.results[result_name], ops, kind))
            return [Step(["report", session_name, f"result.{kind}", "--out", "report"],
                         named=names_of(f"result.{kind}") + names_of(session_name),
                         check=lambda o: report_problems(Path("report")) if o.code in (0, 1) else [])], \
                [session_name, f"result.{kind}"]
        return Case(build, ops, f"session {session_name}, result {result_name} mutated as {kind}")
    # a mutated session: hostile names, or its plan block
    if session_name == "planned.yaml" and rng.random() < 0.4:
        ops = file_ops(rng, session, within=("plan",), clean=0.0, byte_share=0.0)
    else:
        ops = session_name_ops(rng, session, int(rng.integers(1, 4)))
    how = "solve-then-report" if variant < 0.85 else ("report-alone" if variant < 0.93 else "solve-report")

    def build(ops):
        Path("session.yaml").write_bytes(mutated_file(session, ops, "yaml"))
        report = Step(["report", "session.yaml", "result.json", "--out", "report"],
                      named=("session.yaml", "result.json"),
                      check=lambda o: report_problems(Path("report")) if o.code in (0, 1) else [])
        if how == "solve-then-report":
            def keep(outcome):
                if outcome.code in (0, 1) and outcome.stdout.startswith("{"):
                    Path("result.json").write_text(outcome.stdout.splitlines()[0])
                    return True
                return False
            return [Step(["solve", "session.yaml", "--json", *FAST_SOLVE], named=("session.yaml",),
                         check=lambda o: json_lines_problems(o.stdout, "solve"), then=keep), report], ["session.yaml"]
        if how == "report-alone":
            return [dataclasses.replace(report, args=["report", "session.yaml", "--out", "report"])], ["session.yaml"]
        return [Step(["solve", "session.yaml", *FAST_SOLVE, "--report", "report"], named=("session.yaml",),
                     check=lambda o: report_problems(Path("report")) if o.code in (0, 1) else [])], ["session.yaml"]
    return Case(build, ops, f"session {session_name} mutated, then {how}")


PRIOR_SESSIONS = [("rich.yaml", "rich.result.json"), ("e2h.yaml", "e2h.result.json"),
                  ("rich.yaml", "rich.k1k2.json"), ("rich.yaml", "e2h.result.json")]


def prior_case(bases: Bases, rng: np.random.Generator, number: int) -> Case:
    """``solve`` (sometimes ``validate``) with a mutated prior result file and prior intrinsics text."""
    session_name, prior_name = PRIOR_SESSIONS[int(rng.integers(len(PRIOR_SESSIONS)))]
    kind = "yaml" if rng.random() < 0.3 else "json"
    prior_file = f"prior.{kind}"
    ops = file_ops(rng, bases.results[prior_name], clean=0.1)
    intrinsics = "800,600,400,280" if rng.random() < 0.6 else number_text(rng, [800, 600, 400, 280])
    if rng.random() < 0.03:
        intrinsics = prior_file  # a file where the numbers belong
    mount = prior_file
    if rng.random() < 0.05:  # a path that is no result file: a folder, an empty device, a name too long
        mount = str(rng.choice([".", "/dev/null", "a" * 5000, "missing.json", prior_file + "/x", "~/prior.json"]))
    elif rng.random() < 0.15:
        mount = str(rng.choice(["xyz_rotvec:", "matrix:", "kuka_abc:", "nope:", ""])) + \
            number_text(rng, [13.79, -13.1, -23.43, 0.728, -80.04, -2.332])
    priors = ["--prior-intrinsics", intrinsics, "--prior-mount", mount]
    if rng.random() < 0.05:
        priors = priors[:2] if rng.random() < 0.5 else priors[2:]
    if rng.random() < 0.05:
        args = ["validate", session_name, "--folds", "3", "--robot-noise", "none", "--distortion", "none", *priors]
    else:
        args = ["solve", session_name, "--json", *FAST_SOLVE, *priors]
    named = names_of(prior_file) + ("--prior-intrinsics", "--prior-mount", session_name, mount[:40], intrinsics[:40])

    def build(ops):
        _link(bases.path(session_name))
        Path(prior_file).write_bytes(mutated_file(bases.results[prior_name], ops, kind))
        return [Step(args, named=named, check=lambda o: json_lines_problems(o.stdout, args[0]))], [prior_file]
    return Case(build, ops, f"session {session_name}, prior {prior_name} as {kind}")


#: Values of ``selfcal plan``'s options, besides the number lists: what the option takes and what it must refuse.
PLAN_CHOICES = {
    "--pose-convention": ["xyz_quat_wxyz", "kuka_abc", "ur_rotvec", "matrix", "xyz_euler_ZYX", "nope", "xyz_euler_xyx",
                          "", "xyz_quat_wxyz\n"],
    "--angle-unit": ["deg", "rad"], "--units": ["mm", "m"], "--protocol": ["free", "sun2017"],
    "--skew": ["zero", "free"], "--distortion": ["none", "k1", "k1k2", "k1k2p1p2"],
    "--setup": ["eye-in-hand", "eye-to-hand"],
    "--robot-noise": ["none", "0.5,0.05", "0,0", "nan,1", "1", "a,b", "auto", "1e308,1e308", "-1,1"],
    "--target-std": ["rot=0.05deg,t=1mm,fu=0.2%", "rot=1", "t=1m", "fu=0%", "fu=nan%", "x=1", "", "t=-1mm",
                     "rot=1e308deg", "fu=0.0000001%", "rot=0.5deg,rot=0.1deg", "t=1mm,,"],
    "--max-stations": ["6", "8", "12", "5", "201", "-1", "x"], "--stations": ["6", "7", "12", "5", "201", "x"],
    "--seed": ["0", "1", "4294967295", "-1", "4294967296", "x"],
}
PLAN_NUMBERS = {"--intrinsics-guess": [800, 600, 400, 280], "--image-size": [1000, 1000],
                "--points-camera": [200, 200, 500, -200, -200, 500, 150, -100, 520], "--max-translation": [40],
                "--max-rotation": [30], "--margin": [20], "--pixel-noise": [0.5],
                "--workspace": [400, 800, -200, 200, 600, 1000]}


def plan_option_args(rng: np.random.Generator) -> list[str]:
    options = dict(PLAN_OPTIONS)
    for _ in range(int(rng.integers(1, 4))):
        flag = str(rng.choice([*PLAN_NUMBERS, *PLAN_CHOICES, "--mount-guess", "--reference-pose", "drop"]))
        if flag == "drop":
            options.pop(str(rng.choice(list(options))), None)
        elif flag in PLAN_NUMBERS:
            options[flag] = number_text(rng, PLAN_NUMBERS[flag], ";" if flag == "--points-camera" and rng.random() < 0.5 else ",")
        elif flag in PLAN_CHOICES:
            options[flag] = str(rng.choice(PLAN_CHOICES[flag]))
        else:
            convention, _, values = PLAN_OPTIONS[flag].partition(":")
            numbers = [float(v) for v in values.split(",")]
            options[flag] = (str(rng.choice([convention, "nope", "matrix", "kuka_abc"])) if rng.random() < 0.3
                             else convention) + ":" + number_text(rng, numbers)
    if options.get("--target-std") and "--max-stations" not in options:
        options["--max-stations"] = "10"  # keep a search for the fewest stations short
    return [x for kv in options.items() for x in kv]


def plan_case(bases: Bases, rng: np.random.Generator, number: int) -> Case:
    """``plan --check`` and ``simulate --plan`` on a mutated plan file, or ``selfcal plan`` with mutated options."""
    variant = rng.random()
    if variant < 0.7:
        base_name = "planned.yaml" if rng.random() < 0.5 else "plan.yaml"
        base = bases.sessions[base_name]
        within = ("plan",) if rng.random() < 0.75 else ()
        ops = file_ops(rng, base, within=within, clean=0.03, byte_share=0.1)
        kind = "json" if rng.random() < 0.2 else "yaml"
        name = f"plan.{kind}"
        extra = []
        if rng.random() < 0.2:
            flag = str(rng.choice(["--pixel-noise", "--robot-noise", "--target-std", "--margin", "--max-rotation"]))
            extra = [flag, str(rng.choice(PLAN_CHOICES.get(flag, HOSTILE_NUMBER_TEXT)))]
        simulate = variant >= 0.5

        def build(ops):
            Path(name).write_bytes(mutated_file(base, ops, kind))
            if simulate:
                return [Step(["simulate", "--plan", name, "--image-noise", "0.3", "--out", "sim.yaml"],
                             named=names_of(name) + ("--plan",),
                             check=lambda o: (structured_file_problems(Path("sim.yaml"), "simulate --plan")
                                              + structured_file_problems(Path("sim.truth.json"), "simulate --plan truth"))
                             if o.code == 0 else [])], [name]
            return [Step(["plan", "--check", name, *extra], named=names_of(name) + tuple(extra[:1]))], [name]
        return Case(build, ops, f"base {base_name} as {kind}" + (", simulate --plan" if simulate else ", plan --check"))
    arguments = plan_option_args(rng)
    chain = rng.random() < 0.3

    def build(ops):
        steps = [Step(["plan", *arguments, "--out", "p.yaml", "--csv", "p.csv"],
                      named=(*PLAN_OPTIONS, *PLAN_NUMBERS, *PLAN_CHOICES, "--out", "--csv"),
                      check=lambda o: (structured_file_problems(Path("p.yaml"), "plan --out")
                                       + csv_problems(Path("p.csv"), "plan --csv")) if o.code in (0, 1) else [],
                      then=lambda o: o.code in (0, 1))]
        if chain:
            steps.append(Step(["plan", "--check", "p.yaml"], named=("p.yaml",)))
        return steps, []
    return Case(build, [], "plan " + " ".join(_short(a, 60) for a in arguments))


def hostile_paths(rng: np.random.Generator, input_name: str | None) -> tuple[str, Callable[[], None]]:
    """An output path that is legal-but-odd or that cannot be written, and what to prepare for it."""
    def nothing():
        pass

    def make_dir():
        Path("d").mkdir()

    def make_file():
        Path("f").write_text("x")

    def make_links():
        if input_name:
            os.symlink(input_name, "link-to-input")
        os.symlink("nowhere/x", "dangling")
        os.symlink("loop2", "loop1")
        os.symlink("loop1", "loop2")
        Path("d").mkdir(exist_ok=True)
        os.symlink("d", "link-to-dir")

    choices = [("d", make_dir), ("d/", make_dir), ("f/x.yaml", make_file), ("f/", make_file), ("f", make_file),
               ("/proc/x", nothing), ("/proc/x/y.yaml", nothing), ("", nothing), (" ", nothing), ("-", nothing),
               (".", nothing), ("a" * 300 + ".yaml", nothing), (("d" * 200 + "/") * 21 + "x.yaml", nothing),
               ("new\nline.yaml", nothing), ("tab\t.yaml", nothing), ("q'\"uote.yaml", nothing),
               ("$(touch pwned).yaml", nothing), ("<script>.yaml", nothing), ("é日本.yaml", nothing),
("\udcff.yaml", nothing), ("dangling", make_links),
               ("loop1", make_links), ("link-to-dir", make_links), ("deep/new/folder/x.yaml", nothing),
               ("x.yaml", nothing), ("--out", nothing), ("~/x.yaml", nothing)]
    if input_name:
        choices += [(input_name, nothing), ("link-to-input", make_links), (f"./{input_name}", nothing),
                    (str(Path.cwd() / input_name), nothing)]
    path, prepare = choices[int(rng.integers(len(choices)))]
    return path, prepare


def _leftovers() -> list[str]:
    """Staging files and folders the atomic writes leave behind when they fail."""
    return [str(p) for p in Path(".").rglob(".*") if re.search(r"\.partial$|^\.building-|\.replaced-|-images\.", p.name)]


def paths_case(bases: Bases, rng: np.random.Generator, number: int) -> Case:
    """One command with a hostile path as one of its outputs."""
    weights = {"export": 0.35, "simulate": 0.17, "simulate-truth": 0.05, "simulate-render": 0.015, "plan-out": 0.08,
               "plan-csv": 0.06, "report": 0.1, "solve-report": 0.1, "extract-out": 0.03, "extract-overlays": 0.035}
    command = str(rng.choice(list(weights), p=np.array(list(weights.values())) / sum(weights.values())))
    inputs_of = {"export": ["rich.result.json"], "report": ["rich.yaml", "rich.result.json"],
                 "solve-report": ["rich.yaml"], "extract-out": ["poses.csv"], "extract-overlays": ["poses.csv"]}
    inputs = inputs_of.get(command, [])
    if "poses.csv" in inputs:
        bases.images()  # rendered once, here in the parent, not in every case's child
    path, prepare = hostile_paths(rng, inputs[0] if inputs else None)
    format_name = str(rng.choice(EXPORT_FORMATS))

    def build(ops):
        for name in inputs:
            if name == "poses.csv":
                images = bases.images()
                Path("img").mkdir()
                for image in sorted(images.glob("*.png")):
                    _link(image, f"img/{image.name}")
                _link(images / "poses.csv", "poses.csv")
            else:
                _link(bases.path(name))
        prepare()
        extract = ["extract", "--images", "img/*.png", "--poses", "poses.csv", "--pose-format", "csv:xyz_quat_wxyz",
                   "--units", "mm", "--angle-unit", "deg", "--detector", "circles"]
        args, option, check = {
            "export": (["export", "rich.result.json", "--to", format_name, "--out", path], "--out", None),
            "simulate": (["simulate", "--scene", "rich", "--out", path], "--out", None),
            "simulate-truth": (["simulate", "--scene", "rich", "--out", "s.yaml", "--truth", path], "--truth", None),
            "simulate-render": (["simulate", "--scene", "paper", "--out", "s.yaml", "--render", path], "--render", None),
            "plan-out": (["plan", *[x for kv in PLAN_OPTIONS.items() for x in kv], "--out", path], "--out", None),
            "plan-csv": (["plan", *[x for kv in PLAN_OPTIONS.items() for x in kv], "--out", "p.yaml", "--csv", path],
                         "--csv", None),
            "report": (["report", "rich.yaml", "rich.result.json", "--out", path], "--out", None),
            "solve-report": (["solve", "rich.yaml", *FAST_SOLVE, "--report", path], "--report", None),
            "extract-out": ([*extract, "--out", path], "--out", None),
            "extract-overlays": ([*extract, "--out", "x.yaml", "--overlays", path], "--overlays", None),
        }[command]

        def check(outcome):
            problems = []
            for name, data in before.items():
                if not Path(name).is_file() or Path(name).read_bytes() != data:
                    problems.append(Problem("input-changed", f"{command}: the input {name} changed",
                                            f"output path {path!r}"))
            left = _leftovers()
            if left:
                problems.append(Problem("leftover", f"{command}: staging files left behind", str(left[:3])))
            return problems
        before = {name: Path(name).read_bytes() for name in inputs}
        allowed = (0, 2) if command.startswith(("export", "simulate")) else (0, 1, 2)
        return [Step(args, allowed, names_of(path, option) if path not in ("", " ") else (option, "''", "' '", "."),
                     check)], inputs
    return Case(build, [], f"{command} with output {path!r}")


def names_case(bases: Bases, rng: np.random.Generator, number: int, report_budget: Callable[[], bool]) -> Case:
    """Hostile frame names in ``export``; hostile station, point and session-file names through ``solve``, every
    export and the report."""
    variant = rng.random()
    format_name = str(rng.choice(EXPORT_FORMATS))
    if variant < 0.6:
        base = str(rng.choice(list(bases.results)))
        extra = []
        for flag in ("--parent", "--child", "--camera-name"):
            if rng.random() < 0.5:
                extra += [flag, hostile_name(rng)]
        if not extra:
            extra = ["--parent", hostile_name(rng)]
        if rng.random() < 0.3:
            extra.append("--force")
        options = _export_options(extra)
        out = f"out.{format_name.replace(':', '_')}"

        def build(ops):
            _link(bases.path(base))
            check = None
            if options is not None:
                default = dataclasses.replace(options, parent=None, child=None, camera_name="camera")
                inner = export_check(bases, base, base, format_name, options, out)

                def check(outcome):  # the base is exported with the default names: the structure is the same
                    problems = inner(outcome)
                    reading = bases.export_reading(base, format_name, default)
                    if outcome.code == 0 and reading is not None and not problems:
                        problems += export_problems(format_name, Path(out).read_text(), reading, None,
                                                    (options.parent_frame, options.child_frame, options.camera_name))
                    return problems
            return [Step(["export", base, "--to", format_name, "--out", out, *extra], (0, 2),
                         ("--parent", "--child", "--camera-name", base), check)], [base]
        return Case(build, [], f"export {base} " + " ".join(map(_short, extra)))
    session_name = str(rng.choice(["rich.yaml", "e2h.yaml", "planned.yaml"]))
    session = bases.sessions[session_name]
    ops = session_name_ops(rng, session, int(rng.integers(1, 4)))
    file_name = (hostile_name(rng).replace("/", "_").replace("\x00", "_")[:200] or "x") + ".yaml" \
        if rng.random() < 0.4 else "session.yaml"
    try:
        os.fsencode(file_name)
    except UnicodeError:  # a lone surrogate no file system takes
        file_name = "surrogate.yaml"
    report = variant >= 0.85 and report_budget()

    def build(ops):
        Path(file_name).write_bytes(mutated_file(session, ops, "yaml"))

        def keep(outcome):
            if outcome.code in (0, 1) and outcome.stdout.startswith("{"):
                Path("result.json").write_text(outcome.stdout.splitlines()[0])
                return True
            return False
        steps = [Step(["solve", file_name, "--json", *FAST_SOLVE], named=names_of(file_name),
                      check=lambda o: json_lines_problems(o.stdout, "solve"), then=keep)]
        if report:
            steps.append(Step(["report", file_name, "result.json", "--out", "report"],
                              named=names_of(file_name) + ("result.json",),
                              check=lambda o: report_problems(Path("report")) if o.code in (0, 1) else []))
        else:
            out = f"out.{format_name.replace(':', '_')}"
            options = ExportOptions(force=True)
            check = export_check(bases, "e2h.result.json" if session_name == "e2h.yaml" else "rich.result.json",
                                 "result.json", format_name, options, out, (file_name,))
            steps.append(Step(["export", "result.json", "--to", format_name, "--out", out, "--force"], (0, 2),
                              ("result.json",), check))
        return steps, [file_name]
    return Case(build, ops, f"session {session_name} as {file_name!r}, then {'report' if report else format_name}")


# -------------------------------------------------------------------------------------- images and bags


def _png_chunk(tag: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)


def lying_png(width: int, height: int, depth: int = 8, colour: int = 0, idat: bytes = b"") -> bytes:
    """A PNG whose header claims ``width x height`` (valid CRCs), with ``idat`` as its only data."""
    header = struct.pack(">IIBBBBB", width, height, depth, colour, 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + _png_chunk(b"IHDR", header) + _png_chunk(b"IDAT", idat or zlib.compress(b"\x00" * 64))
            + _png_chunk(b"IEND", b""))


def lying_jpeg(data: bytes, width: int, height: int) -> bytes:
    """A JPEG with its frame header (SOF0/SOF2) changed to claim ``width x height``."""
    for marker in (b"\xff\xc0", b"\xff\xc2"):
        at = data.find(marker)
        if at >= 0:
            return data[:at + 5] + struct.pack(">HH", height, width) + data[at + 9:]
    return data


def image_mutation(rng: np.random.Generator, original: bytes) -> tuple[str, bytes]:
    """A damaged or lying image file: (what was done, its bytes)."""
    import cv2

    kind = int(rng.integers(12))
    if kind == 0:
        at = int(rng.integers(len(original)))
        return f"truncated at byte {at}", original[:at]
    if kind == 1:
        return "zero bytes", b""
    if kind == 2:
        size = int(rng.choice([1, 100, 10_000, 300_000]))
        return f"{size} random bytes", rng.bytes(size)
    if kind == 3:
        width, height = (int(v) for v in rng.choice([[65535, 65535], [2**31 - 1, 1], [1, 2**31 - 1], [0, 0],
                                                       [40000, 40000], [1, 1], [100000, 5]]))
        return f"PNG header claiming {width} x {height}", lying_png(width, height)
    if kind == 4:
        gray = cv2.imdecode(np.frombuffer(original, np.uint8), cv2.IMREAD_GRAYSCALE)
        jpeg = cv2.imencode(".jpg", gray)[1].tobytes()
        width, height = (int(v) for v in rng.choice([[65535, 65535], [0, 0], [1, 1], [20000, 1]]))
        return f"JPEG (as .png) claiming {width} x {height}", lying_jpeg(jpeg, width, height)
    if kind == 5:
        data = bytearray(original)
        for _ in range(int(rng.integers(1, 50))):
            data[int(rng.integers(len(data)))] = int(rng.integers(256))
        return "bytes flipped", bytes(data)
    if kind == 6:
        gray = cv2.imdecode(np.frombuffer(original, np.uint8), cv2.IMREAD_GRAYSCALE)
        size = [(1, 1), (3, 2), (5000, 10), (10, 5000), (500, 500), (1000, 999)][int(rng.integers(6))]
        return f"a valid PNG of {size[0]} x {size[1]}", cv2.imencode(".png", cv2.resize(gray, size))[1].tobytes()
    if kind == 7:
        gray = cv2.imdecode(np.frombuffer(original, np.uint8), cv2.IMREAD_GRAYSCALE)
        return "a 16-bit PNG", cv2.imencode(".png", gray.astype(np.uint16) * 257)[1].tobytes()
    if kind == 8:
        colour = cv2.imdecode(np.frombuffer(original, np.uint8), cv2.IMREAD_COLOR)
        return "an RGBA PNG", cv2.imencode(".png", cv2.cvtColor(colour, cv2.COLOR_BGR2BGRA))[1].tobytes()
    if kind == 9:
        return "a text file", b"not an image\n" * 10
    if kind == 10:
        gray = cv2.imdecode(np.frombuffer(original, np.uint8), cv2.IMREAD_GRAYSCALE)
        value = int(rng.choice([0, 255]))
        return f"a PNG all {value}", cv2.imencode(".png", np.full_like(gray, value))[1].tobytes()
    return "a PNG of the wrong station (the next one's)", b"SWAP"


def images_case(bases: Bases, rng: np.random.Generator, number: int) -> Case:
    """``extract --images`` on rendered images, one to three of them damaged, sometimes with odd options."""
    folder = bases.images()
    names = sorted(p.name for p in folder.glob("*.png"))
    chosen = sorted(set(int(i) for i in rng.integers(len(names), size=int(rng.integers(1, 4)))))
    damage = [(names[i], *image_mutation(rng, (folder / names[i]).read_bytes())) for i in chosen]
    options = ["--detector", "circles"]
    pick = rng.random()
    if pick < 0.08:
        options = ["--detector", str(rng.choice(["crosses", "chessboard:9x6", "circlegrid:4x4", "aruco:DICT_4X4_50",
                                                 "template", "charuco:5x5:10:DICT_4X4_50", "circles"]))]
    elif pick < 0.16:
        options += ["--points", str(rng.choice(["auto:8", "auto:0", "auto:-1", "auto:1e9", "500,500;400,400",
                                                "nan,nan", "0,87", "auto:x", "1e308,1e308", "500,500"]))]
    elif pick < 0.2:
        options += ["--reference", hostile_name(rng)]
    elif pick < 0.24:
        options += ["--mask", "mask.png"]
    overlays = rng.random() < 0.1
    # a file name that is not UTF-8 (a glob hands it over with a lone surrogate), poses then paired by order
    undecodable = names[int(rng.integers(len(names)))] if rng.random() < 0.05 else None

    def build(ops):
        Path("img").mkdir()
        damaged = {name: data for name, _, data in damage}
        for index, name in enumerate(names):
            target = os.fsdecode(b"\xff" + name.encode()) if name == undecodable else name
            if name in damaged:
                data = damaged[name]
                if data == b"SWAP":
                    data = (folder / names[(index + 1) % len(names)]).read_bytes()
                Path("img", target).write_bytes(data)
            else:
                _link(folder / name, f"img/{target}")
        if undecodable:
            rows = (folder / "poses.csv").read_text().splitlines()
            Path("poses.csv").write_text("".join(row.split(",", 1)[1] + "\n" for row in rows))
        else:
            _link(folder / "poses.csv", "poses.csv")
        if "--mask" in options:
            Path("mask.png").write_bytes(damage[0][2] if damage[0][2] != b"SWAP" else b"")
        args = ["extract", "--images", "img/*.png", "--poses", "poses.csv", "--pose-format", "csv:xyz_quat_wxyz",
                "--units", "mm", "--angle-unit", "deg", *options, "--out", "out.yaml",
                *(["--overlays", "overlays"] if overlays else [])]
        return [Step(args, check=lambda o: structured_file_problems(Path("out.yaml"), "extract") if o.code in (0, 1) else [])], \
            [f"img/{n}" for n, _, _ in damage] + (["mask.png"] if "--mask" in options else [])
    return Case(build, [], "; ".join(f"img/{n}: {what}" for n, what, _ in damage) + f"; options {options}"
                + (f"; img/{undecodable} renamed b'\\xff{undecodable}', poses by order" if undecodable else ""))


START_NS = 1_700_000_000 * 10**9


class BagWriter:
    """Small ROS 1 / ROS 2 bags of the rendered images and their tf, as tests/vision/test_rosbag.py writes them,
    with hooks that damage the messages."""

    def __init__(self, bases: Bases):
        import cv2
        from rosbags.typesys import Stores, get_types_from_msg, get_typestore

        folder = bases.images()
        session = yaml.safe_load((bases.folder / "rr.yaml").read_text())
        from selfcal.io.session_file import session_from_dict

        loaded = session_from_dict(session, source="rr.yaml")
        self.poses_m = loaded.T_base_flange.copy()
        self.poses_m[:, :3, 3] /= 1000.0
        self.gray = [cv2.imread(str(folder.parent / s.image), cv2.IMREAD_GRAYSCALE) for s in loaded.stations]
        self.encoded = {fmt: [cv2.imencode(f".{fmt}", g)[1].tobytes() for g in self.gray] for fmt in ("png", "jpg")}
        self.stores = {}
        for kind, store_kind in (("ros1", Stores.ROS1_NOETIC), ("ros2", Stores.ROS2_HUMBLE)):
            store = get_typestore(store_kind)
            if "tf2_msgs/msg/TFMessage" not in store.types:
                store.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"))
            self.stores[kind] = store

    def write(self, path: Path, kind: str, tweak: dict) -> Path:
        from scipy.spatial.transform import Rotation

        ros1 = kind == "ros1"
        store = self.stores["ros1" if ros1 else "ros2"]
        types = store.types
        serialize = store.serialize_ros1 if ros1 else store.serialize_cdr

        def header(stamp_ns, frame):
            sec, nanosec = tweak.get("stamp", lambda s: (s // 10**9, s % 10**9))(stamp_ns)
            time_ = types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec)
            return types["std_msgs/msg/Header"](seq=0, stamp=time_, frame_id=frame) if ros1 else \
                types["std_msgs/msg/Header"](stamp=time_, frame_id=frame)

        def transform(stamp_ns, parent, child, T, index):
            q = Rotation.from_matrix(T[:3, :3]).as_quat()
            t = T[:3, 3].astype(float).copy()
            if "tf_values" in tweak and index in tweak["tf_values"][0]:
                t, q = tweak["tf_values"][1](t, q)
            return types["geometry_msgs/msg/TransformStamped"](
                header=header(stamp_ns, parent), child_frame_id=child,
                transform=types["geometry_msgs/msg/Transform"](
                    translation=types["geometry_msgs/msg/Vector3"](x=float(t[0]), y=float(t[1]), z=float(t[2])),
                    rotation=types["geometry_msgs/msg/Quaternion"](x=float(q[0]), y=float(q[1]), z=float(q[2]),
                                                                   w=float(q[3]))))

        if ros1:
            from rosbags.rosbag1 import Writer
            writer = Writer(path)
        else:
            from rosbags.rosbag2 import StoragePlugin, Writer
            writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP if kind == "mcap" else StoragePlugin.SQLITE3)
        compressed = kind != "sqlite3"
        image_type = "sensor_msgs/msg/CompressedImage" if compressed else "sensor_msgs/msg/Image"
        fmt = "jpg" if kind == "mcap" else "png"
        parent, mount, child = tweak.get("frames", ("base_link", "mount", "tool0"))
        with writer:
            tf = writer.add_connection(tweak.get("tf_topic", "/tf"), "tf2_msgs/msg/TFMessage", typestore=store)
            tf_static = writer.add_connection("/tf_static", "tf2_msgs/msg/TFMessage", typestore=store)
            camera = writer.add_connection(tweak.get("image_topic", "/camera/image"), image_type, typestore=store)
            if not tweak.get("no_static"):
                message = types["tf2_msgs/msg/TFMessage"](transforms=[transform(START_NS, parent, mount, np.eye(4), -1)])
                writer.write(tf_static, START_NS, serialize(message, "tf2_msgs/msg/TFMessage"))
            hz, index, t_ns = 20, 0, START_NS
            shots = []
            for station, T in enumerate(self.poses_m):
                for k in range(hz):  # one second still at each station, an image in the middle
                    moving = transform(t_ns, mount, child, T, index)
                    writer.write(tf, t_ns, serialize(types["tf2_msgs/msg/TFMessage"](transforms=[moving]),
                                                     "tf2_msgs/msg/TFMessage"))
                    if k == hz // 2:
                        shots.append((t_ns, station))
                    index += 1
                    t_ns += 10**9 // hz
                shots.append((t_ns + 10**9 // 2, station))  # an image of the move, without tf: left out
                t_ns += 10**9  # the move to the next station
            for number, (stamp, station) in enumerate(shots):
                if compressed:
                    data = np.frombuffer(self.encoded[fmt][station], np.uint8)
                    fields = {"format": "jpeg" if fmt == "jpg" else "png", "data": data}
                else:
                    image = self.gray[station]
                    fields = {"height": image.shape[0], "width": image.shape[1], "encoding": "mono8",
                              "is_bigendian": 0, "step": image.shape[1], "data": image.reshape(-1)}
                if "image" in tweak and number in tweak["image"][0]:
                    fields = tweak["image"][1](dict(fields))
                message = types[image_type](header=header(stamp, tweak.get("camera_frame", "camera")), **fields)
                writer.write(camera, stamp, serialize(message, image_type))
        return path


def bag_tweak(rng: np.random.Generator) -> tuple[str, dict]:
    """Damage to the messages of a bag: non-finite or broken transforms, frame ids, stamps, image fields."""
    tweak: dict = {}
    said = []
    pick = int(rng.integers(8))
    some = set(int(i) for i in rng.integers(0, 11 * 20, size=int(rng.choice([1, 5, 220]))))
    shots = set(int(i) for i in rng.integers(0, 22, size=int(rng.choice([1, 3, 22]))))
    if pick == 0:
        value = float(rng.choice([math.nan, math.inf, -math.inf, 1e308, -1e308, 0.0, 1e6]))
        axis = int(rng.integers(3))

        def tf_values(t, q, v=value, a=axis):
            t = t.copy()
            t[a] = v
            return t, q
        tweak["tf_values"] = (some, tf_values)
        said.append(f"tf translation[{axis}] = {value} in {len(some)} message(s)")
    elif pick == 1:
        quaternion = [[0, 0, 0, 0], [math.nan, 0, 0, 1], [2, 0, 0, 0], [1e-300, 0, 0, 0], [1, 1, 1, 1],
                      [math.inf, 0, 0, 1]][int(rng.integers(6))]
        tweak["tf_values"] = (some, lambda t, q, v=quaternion: (t, np.array(v, float)))
        said.append(f"tf quaternion = {quaternion} in {len(some)} message(s)")
    elif pick == 2:
        frames = ["base_link", "mount", "tool0"]
        frames[int(rng.integers(3))] = hostile_name(rng) if rng.random() < 0.8 else frames[int(rng.integers(3))]
        tweak["frames"] = tuple(frames)
        said.append(f"frames {frames}")
    elif pick == 3:
        stamp = [lambda s: (0, 0), lambda s: (2**31 - 1, 999_999_999), lambda s: (s // 10**9, 10**9 + 5),
                 lambda s: (s // 10**9, 4294967295), lambda s: (-(s // 10**9), 0)][int(rng.integers(5))]
        tweak["stamp"] = stamp
        said.append("stamps rewritten")
    elif pick == 4:
        change = int(rng.integers(9))

        def image(fields, c=change):
            if "encoding" in fields:  # a raw Image
                if c == 0:
                    fields["encoding"] = str(rng.choice(["rgb8", "bgra8", "mono16", "32FC1", "bayer_rggb8", "", "x" * 300]))
                elif c == 1:
                    fields["width"] = int(rng.choice([0, 1, 4294967295, 2000]))
                elif c == 2:
                    fields["height"] = int(rng.choice([0, 1, 4294967295, 2000]))
                elif c == 3:
                    fields["step"] = int(rng.choice([0, 1, 4294967295, 999]))
                elif c == 4:
                    fields["data"] = fields["data"][: int(rng.integers(0, len(fields["data"])))]
                elif c == 5:
                    fields["is_bigendian"] = 1
                    fields["encoding"] = "mono16"
                else:
                    fields["data"] = np.frombuffer(rng.bytes(len(fields["data"])), np.uint8)
            else:
                if c < 3:
                    fields["format"] = str(rng.choice(["", "bmp", "jpeg; compressedDepth", "x" * 300, "png\n"]))
                if c in (3, 4):
                    fields["data"] = fields["data"][: int(rng.integers(0, len(fields["data"])))]
                elif c in (5, 6):
                    fields["data"] = np.frombuffer(lying_png(65535, 65535) if c == 5 else rng.bytes(5000), np.uint8)
                elif c >= 7:
                    fields["data"] = np.zeros(0, np.uint8)
            return fields
        tweak["image"] = (shots, image)
        said.append(f"image change {change} in {len(shots)} image(s)")
    elif pick == 5:
        tweak["no_static"] = True
        said.append("no /tf_static")
    elif pick == 6:
        tweak["image_topic"] = str(rng.choice(["/camera/image", "camera/image", "/cam era", "/" + "x" * 300,
                                               "/camera/image\n", "/ü"]))
        said.append(f"image topic {tweak['image_topic']!r}")
    else:
        tweak["camera_frame"] = hostile_name(rng)
        said.append(f"camera frame {tweak['camera_frame']!r}")
    return "; ".join(said), tweak


def bags_case(bases: Bases, writer_box: list, rng: np.random.Generator, number: int) -> Case:
    """``extract --bag`` on a bag with damaged messages, damaged bytes or metadata, or hostile options."""
    if not writer_box:
        writer_box.append(BagWriter(bases))
    writer = writer_box[0]
    kind = str(rng.choice(["mcap", "sqlite3", "ros1"]))
    said, tweak = bag_tweak(rng) if rng.random() < 0.5 else ("clean messages", {})
    damage = rng.random()
    file_damage = None
    if damage < 0.2:
        file_damage = (str(rng.choice(["truncate", "flip", "zero"])), float(rng.random()))
    elif damage < 0.3 and kind != "ros1":
        file_damage = ("metadata", int(rng.integers(1 << 30)))
    options = {"--image-topic": "/camera/image", "--base-frame": "base_link", "--flange-frame": "tool0"}
    extra = ["--stationary"]
    if rng.random() < 0.25:
        flag = str(rng.choice(["--image-topic", "--base-frame", "--flange-frame", "--every", "--max-speed",
                               "--tf-tolerance", "--stationary"]))
        if flag in options:
            options[flag] = hostile_name(rng) if rng.random() < 0.7 else str(rng.choice(["mount", "camera", "/tf"]))
        elif flag == "--stationary":
            extra = []
        else:
            extra = [flag, number_text(rng, [5, 0.5] if flag == "--max-speed" else [1] if flag == "--every" else [0.05])]
    bag = "cell.bag" if kind == "ros1" else "cell"

    def build(ops):
        path = writer.write(Path(bag), kind, tweak)
        inputs = []
        if file_damage is not None:
            target = path if kind == "ros1" else next(p for p in path.iterdir() if p.suffix in (".mcap", ".db3"))
            if file_damage[0] == "metadata":
                target = path / "metadata.yaml"
                local = np.random.default_rng(file_damage[1])
                target.write_bytes(mutated_file(yaml.safe_load(target.read_text()),
                                                file_ops(local, yaml.safe_load(target.read_text()), clean=0.0), "yaml"))
            else:
                data = bytearray(target.read_bytes())
                at = int(file_damage[1] * len(data))
                if file_damage[0] == "truncate":
                    data = data[:at]
                elif file_damage[0] == "flip":
                    local = np.random.default_rng(at)
                    for _ in range(20):
                        data[int(local.integers(len(data)))] = int(local.integers(256))
                else:
                    data[at:at + 4096] = bytes(min(4096, len(data) - at))
                target.write_bytes(bytes(data))
            inputs = [str(target)]
        args = ["extract", "--bag", bag, *[x for kv in options.items() for x in kv], *extra, "--detector", "circles",
                "--out", "out.yaml"]
        return [Step(args, check=lambda o: structured_file_problems(Path("out.yaml"), "extract --bag") if o.code in (0, 1) else [])], \
            inputs
    return Case(build, [], f"{kind} bag: {said}; file damage {file_damage}; options {options} {extra}")


# ------------------------------------------------------------------------------------------------ the end


def summary(harness: Harness) -> str:
    lines = ["", "surface  | cases | commands | exit codes (per command)          | seconds | failures",
             "---------|-------|----------|-----------------------------------|---------|---------"]
    for name, stats in harness.stats.items():
        codes = ", ".join(f"{code}: {count}" for code, count in sorted(stats.codes.items()))
        failures = sum(1 for f in harness.failures.values() if f.surface == name)
        lines.append(f"{name:<8} | {stats.cases:>5} | {stats.commands:>8} | {codes:<33} | {stats.seconds:>7.0f} | "
                     f"{failures}{' (time budget reached)' if stats.stopped_by_time else ''}")
    lines.append("")
    for number, failure in enumerate(harness.failures.values(), 1):
        lines.append(f"#{number} [{failure.surface}] {failure.kind}: {failure.key}  (x{failure.count})")
        lines.append(f"    command: {failure.command}")
        for mutation in failure.mutations:
            lines.append(f"    input:   {mutation}")
        for name, data in failure.inputs.items():
            shown = data[:200]
            lines.append(f"    {name} ({len(data)} bytes): {shown!r}{'...' if len(data) > 200 else ''}")
        lines.append("    detail:  " + failure.detail.replace("\n", "\n             ")[:600])
        for frame in failure.frames:
            lines.append(f"    at {frame}")
        if failure.real:
            lines.append(f"    the installed selfcal: {failure.real}")
        if failure.folder:
            lines.append(f"    inputs:  {failure.folder}/inputs")
        lines.append("")
    return "\n".join(lines)


def finish(harness: Harness, args: argparse.Namespace, work: Path) -> None:
    """Check the failures with the console script, print the table and the failures, write the JSON report, and
    remove the temporary working folder (but for the failures' inputs when there is no --artifacts)."""
    harness.verify(args.timeout)
    print(summary(harness), flush=True)
    harness.write_json(args, partial=False)
    os.chdir(work.parent)
    if args.work is None:
        for entry in work.iterdir():
            if entry.name != "failures":
                shutil.rmtree(entry, ignore_errors=True) if entry.is_dir() else entry.unlink()
        if not (work / "failures").exists():
            work.rmdir()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--cases", type=int, default=10_000, help="cases per surface (default 10000)")
    parser.add_argument("--surface", choices=SURFACES, action="append",
                        help="run this surface (may be given more than once; default all)")
    parser.add_argument("--seed", type=int, default=0, help="seed of every generator (default 0)")
    parser.add_argument("--max-seconds", type=float, default=None,
                        help="time budget of every surface [default: 600 s for report, images and bags, 900 s "
                             "for plan, 1200 s for paths, none for the others]")
    parser.add_argument("--timeout", type=float, default=120.0, help="longest a command may run (default 120 s)")
    parser.add_argument("--work", type=Path, default=None, help="working folder [default: a new temporary one]")
    parser.add_argument("--artifacts", type=Path, default=None,
                        help="folder to save every distinct failure's inputs and command into")
    parser.add_argument("--json-report", type=Path, default=None, help="write the table and failures as JSON here")
    args = parser.parse_args(argv)
    if args.cases < 0:
        parser.error("--cases must be at least 0")

    work = (args.work or Path(tempfile.mkdtemp(prefix="selfcal-fuzz-"))).resolve()
    work.mkdir(parents=True, exist_ok=True)
    artifacts = args.artifacts.resolve() if args.artifacts else None
    import warnings

    warnings.simplefilter("always")  # every case shows its warnings, not only the first of the process
    import matplotlib

    matplotlib.use("Agg")
    runner = Runner(args.timeout)
    print(f"working in {work}", file=sys.stderr)
    bases = Bases(work / "base", runner)
    harness = Harness(work, runner, artifacts)
    report_start: list[float] = []

    def names_report_budget() -> bool:  # the report branch of 'names' gets at most 480 s of its surface
        return sum(report_start) < 480

    writer_box: list = []
    generators = {
        "export": lambda rng, n: export_case(bases, rng, n),
        "report": lambda rng, n: report_case(bases, rng, n),
        "prior": lambda rng, n: prior_case(bases, rng, n),
        "plan": lambda rng, n: plan_case(bases, rng, n),
        "paths": lambda rng, n: paths_case(bases, rng, n),
        "names": lambda rng, n: names_case(bases, rng, n, names_report_budget),
        "images": lambda rng, n: images_case(bases, rng, n),
        "bags": lambda rng, n: bags_case(bases, writer_box, rng, n),
    }
    original_run_case = harness.run_case

    def timed_run_case(surface, case, stats):  # the time the names surface spends on reports
        start = time.perf_counter()
        original_run_case(surface, case, stats)
        if surface == "names" and "then report" in case.note:
            report_start.append(time.perf_counter() - start)
    harness.run_case = timed_run_case

    for name in args.surface or SURFACES:
        seconds = args.max_seconds if args.max_seconds is not None else DEFAULT_SECONDS.get(name)
        print(f"surface {name}: up to {args.cases} cases" + (f" or {seconds:g} s" if seconds else ""), file=sys.stderr)
        rng = np.random.default_rng([args.seed, SURFACES.index(name)])
        harness.surface(name, generators[name], args.cases, seconds, rng)
        harness.write_json(args, partial=True)  # what a run that dies later would otherwise lose

    finish(harness, args, work)
    return 1 if harness.failures else 0


if __name__ == "__main__":
    sys.exit(main())
