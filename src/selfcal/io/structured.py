"""JSON and YAML files with located errors: what every selfcal file format reads and writes through."""

from __future__ import annotations

import json
from pathlib import Path

import yaml

from selfcal.errors import InputError


def read_structured_file(path: str | Path) -> object:
    """Parse a JSON or YAML file (by suffix; anything else is tried as JSON, then YAML).

    Raises
    ------
    InputError
        If the file cannot be read or parsed; the message names the file and, where known, the line.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as error:
        raise InputError(f"{path}: cannot read the file ({error.strerror or error})") from None
    suffix = path.suffix.lower()
    if suffix != ".yaml" and suffix != ".yml":
        try:
            return json.loads(text)
        except json.JSONDecodeError as error:
            if suffix == ".json":
                raise InputError(
                    f"{path}: not valid JSON (line {error.lineno}, column {error.colno}: {error.msg})"
                ) from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark else ""
        problem = getattr(error, "problem", None) or str(error).splitlines()[0]
        raise InputError(f"{path}: not valid YAML{where}: {problem}") from None


def write_structured_file(data: object, path: str | Path) -> None:
    """Write ``data`` as JSON (``.json``) or YAML (anything else)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix.lower() == ".json":
        text = json.dumps(data, indent=1) + "\n"
    else:
        text = yaml.safe_dump(data, default_flow_style=None, sort_keys=False, width=120)
    path.write_text(text, encoding="utf-8")
