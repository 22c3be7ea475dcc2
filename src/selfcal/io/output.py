"""Every file selfcal writes goes through here: whole or not at all.

A file is written to a temporary file in its target folder and renamed over the target (``os.replace``, atomic on
POSIX and Windows within one file system), so a full disk, a kill or an error mid-way leaves the previous file as
it was and no partial file that reads as valid. A folder of outputs (a report: its page, figures and overlays) is
built beside the target and its entries swapped in when it is complete, the page last. An output that is one of the command's inputs is refused before
anything is read or written, and a path that cannot be written is an :class:`~selfcal.errors.InputError` naming it.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path

from selfcal.errors import InputError


def refuse_overwriting_inputs(output: str | Path, inputs: Iterable[str | Path], option: str = "--out") -> None:
    """Refuse an ``output`` that is the same file as one of ``inputs`` (a result exported over itself)."""
    target = Path(output)
    for source in inputs:
        source = Path(source)
        same = os.path.samefile(target, source) if target.exists() and source.exists() else \
            target.resolve() == source.resolve()
        if same:
            raise InputError(f"{option} {output}: that is the input {source}; write the output to another file")


def write_text(path: str | Path, text: str, *, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` atomically (the module docstring); the folder is made when missing."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".partial")
    except OSError as error:
        raise InputError(f"{path}: cannot write the file ({error.strerror or error})") from None
    try:
        with os.fdopen(handle, "w", encoding=encoding, newline="") as file:
            file.write(text)
            file.flush()
            os.fsync(file.fileno())
        if path.exists():
            os.chmod(temporary, path.stat().st_mode & 0o777)
        else:
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(temporary, 0o666 & ~umask)
        os.replace(temporary, path)
    except OSError as error:
        Path(temporary).unlink(missing_ok=True)
        raise InputError(f"{path}: cannot write the file ({error.strerror or error})") from None
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise
    return path


@contextmanager
def building(folder: str | Path, entries: tuple[str, ...]) -> Iterator[Path]:
    """Build the ``entries`` (files or folders, the last one the one that refers to the others, e.g. a page) of
    ``folder`` in a staging folder beside it, yielded; when the block ends without error each entry replaces the
    old one (a folder is renamed over, the last entry with ``os.replace``), and only then is the old one removed.
    Anything else in ``folder`` is left alone; on an error the staging folder goes and ``folder`` is untouched."""
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        staging = Path(tempfile.mkdtemp(dir=folder, prefix=".building-"))
    except OSError as error:
        raise InputError(f"{folder}: cannot write the folder ({error.strerror or error})") from None
    try:
        yield staging
        retired = Path(tempfile.mkdtemp(dir=folder, prefix=".replaced-"))
        for name in entries:
            new, old = staging / name, folder / name
            if old.is_dir() and not old.is_symlink():
                os.rename(old, retired / name)
            if new.exists():
                os.replace(new, old)
            elif old.exists() or old.is_symlink():
                os.replace(old, retired / name)  # an entry this build has not (overlays of a session without images)
        shutil.rmtree(retired, ignore_errors=True)
    except OSError as error:
        raise InputError(f"{folder}: cannot write the folder ({error.strerror or error})") from None
    finally:
        shutil.rmtree(staging, ignore_errors=True)
