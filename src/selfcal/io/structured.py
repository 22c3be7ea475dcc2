"""JSON and YAML files with located errors: what every selfcal file format reads and writes through."""

from __future__ import annotations

import functools
import json
import re
from pathlib import Path

from selfcal.errors import InputError
from selfcal.io.output import write_text


@functools.cache
def _strict_loader() -> type:
    """YAML's safe loader (libyaml's C parser where available) that refuses a key given twice in one mapping
    (plain YAML keeps the last) and a key that is not text (every key of a selfcal file is a name, as in JSON).
    Made on first use, so that reading JSON does not import YAML."""
    import yaml

    class StrictLoader(getattr(yaml, "CSafeLoader", yaml.SafeLoader)):
        def construct_mapping(self, node, deep=False):
            seen = set()
            for key_node, _ in node.value:
                key = self.construct_object(key_node, deep=deep)
                if not isinstance(key, str):
                    raise yaml.constructor.ConstructorError(None, None, f"the key {key!r} is not text; quote it "
                                                            f"('{key}') or use a name", key_node.start_mark)
                if key in seen:
                    raise yaml.constructor.ConstructorError(None, None, f"the key {key!r} is given twice in one "
                                                            "mapping", key_node.start_mark)
                seen.add(key)
            return super().construct_mapping(node, deep=deep)

    # YAML 1.1 reads 1e-3 (an exponent without a dot) as a string; read it as the number it is (YAML 1.2, JSON).
    StrictLoader.add_implicit_resolver(
        "tag:yaml.org,2002:float", re.compile(r"^[-+]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)[eE][-+]?[0-9]+$"),
        list("-+0123456789."))
    return StrictLoader


def _unique_keys(pairs: list[tuple]) -> dict:
    """A JSON object, refusing a key given twice (plain JSON keeps the last)."""
    seen = set()
    for key, _ in pairs:
        if key in seen:
            raise ValueError(f"the key {key!r} is given twice in one object")
        seen.add(key)
    return dict(pairs)


def _value_error(error: ValueError) -> str:
    """What a parser's ValueError says, for people: Python refuses integers of more than 4300 digits."""
    if "integer string conversion" in str(error):
        return "a number of thousands of digits; write numbers as a controller does"
    return str(error)


def read_structured_file(path: str | Path) -> object:
    """Parse a JSON or YAML file (by suffix; anything else is tried as JSON, then YAML).

    Raises
    ------
    InputError
        If the file cannot be read or parsed; the message names the file and, where known, the line.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as error:
        raise InputError(f"{path}: cannot read the file ({error.strerror or error})") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as error:
        line = data[: error.start].count(b"\n") + 1
        raise InputError(f"{path}: line {line}: byte 0x{data[error.start]:02x} is not UTF-8 (a file saved in "
                         "another encoding, e.g. a degree sign from Windows); save the file as UTF-8") from None
    suffix = path.suffix.lower()
    if suffix != ".yaml" and suffix != ".yml":
        try:
            return json.loads(text, object_pairs_hook=_unique_keys)
        except json.JSONDecodeError as error:
            if suffix == ".json":
                raise InputError(
                    f"{path}: not valid JSON (line {error.lineno}, column {error.colno}: {error.msg})"
                ) from None
        except ValueError as error:  # a key twice, or an integer of thousands of digits
            raise InputError(f"{path}: {_value_error(error)}") from None
        except RecursionError:
            raise InputError(f"{path}: nested too deeply to be a selfcal file") from None
    import yaml

    try:
        return yaml.load(text, Loader=_strict_loader())  # noqa: S506 - a safe loader, see _strict_loader
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark else ""
        problem = getattr(error, "problem", None) or str(error).splitlines()[0]
        raise InputError(f"{path}: not valid YAML{where}: {problem}") from None
    except RecursionError:
        raise InputError(f"{path}: nested too deeply to be a selfcal file") from None
    except ValueError as error:
        raise InputError(f"{path}: {_value_error(error)}") from None


def write_structured_file(data: object, path: str | Path) -> None:
    """Write ``data`` as JSON (``.json``) or YAML (anything else)."""
    path = Path(path)
    if path.suffix.lower() == ".json":
        text = json.dumps(data, indent=1) + "\n"
    else:
        import yaml

        text = yaml.safe_dump(data, default_flow_style=None, sort_keys=False, width=120)
    write_text(path, text)
