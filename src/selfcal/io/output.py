"""Every file selfcal writes goes through here: whole or not at all.

A file is written to a temporary file in its target folder and renamed over the target (``os.replace``, atomic on
POSIX and Windows within one file system), so a full disk, a kill or an error mid-way leaves the previous file as
it was and no partial file that reads as valid. A page with its files (a report: its figures and overlays) writes
its files under new names first and the page last, so the page on disk always shows its own run's files
(:func:`page_and_files`); a folder that replaces another (extract's images) is built beside it and swapped in
when complete (:func:`swap_in`). An output that is one of the command's inputs is refused before
anything is read or written, and a path that cannot be written is an :class:`~selfcal.errors.InputError` naming it.
"""

from __future__ import annotations

import errno
import os
import shutil
import tempfile
import uuid
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path

from selfcal.errors import InputError


def refuse_overwriting_inputs(output: str | Path | None, inputs: Iterable[str | Path | None], option: str = "--out",
                              what: str = "the input") -> None:
    """Refuse an ``output`` that is the same file as one of ``inputs`` (a result exported over itself, a session
    extracted over its pose file); None entries are skipped."""
    if output is None:
        return
    target = Path(output)
    for source in inputs:
        if source is None:
            continue
        if _same_path(target, Path(source), option):
            raise InputError(f"{option} {output}: that is {what} {source}; write the output to another file")


def _same_path(a: Path, b: Path, option: str) -> bool:
    """Whether the output ``a`` and the input ``b`` name one file (the same inode where both exist, else the same
    resolved path); an InputError naming ``option`` when the output cannot be resolved. An input that cannot be
    resolved is no output's file (reading it fails later, naming it)."""
    try:
        source = b.resolve()
    except (OSError, RuntimeError):
        return False
    try:
        target = a.resolve()
        return os.path.samefile(a, b) if a.exists() and b.exists() else target == source
    except RuntimeError:  # a symbolic link loop (before Python 3.13; an OSError since)
        raise InputError(f"{option} {a}: cannot resolve the path (a loop of symbolic links); fix the links") from None
    except OSError as error:
        hint = "fix the links" if error.errno == errno.ELOOP else "give another path"
        raise InputError(f"{option} {a}: cannot resolve the path ({error.strerror or error}); {hint}") from None


def write_text(path: str | Path, text: str, *, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` atomically (the module docstring); the folder is made when missing."""
    return write_bytes(path, text.encode(encoding))


def write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (the module docstring); the folder is made when missing."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".partial")
    except OSError as error:
        raise InputError(f"{path}: cannot write the file ({error.strerror or error})") from None
    try:
        with os.fdopen(handle, "wb") as file:
            file.write(data)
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


def swap_in(new: Path, target: Path) -> None:
    """Put ``new`` (a file or a folder, beside ``target``) in ``target``'s place; the previous ``target`` is removed
    only once ``new`` stands there, and stays as it was if the swap fails. A file replaces a file atomically
    (``os.replace``); a folder is renamed over after the old one is moved aside. Without ``new``, ``target`` goes
    (an entry a new build has not)."""
    if not new.exists():
        if target.is_dir() and not target.is_symlink():
            shutil.rmtree(target)
        elif target.exists() or target.is_symlink():
            target.unlink()
        return
    if not (target.is_dir() and not target.is_symlink()):
        os.replace(new, target)
        return
    retired = Path(tempfile.mkdtemp(dir=target.parent, prefix=f".{target.name}.replaced-"))
    try:
        os.rename(target, retired / target.name)
        try:
            os.rename(new, target)
        except OSError:
            os.rename(retired / target.name, target)
            raise
    finally:
        shutil.rmtree(retired, ignore_errors=True)


@contextmanager
def page_and_files(folder: str | Path, subfolders: tuple[str, ...]) -> Iterator[str]:
    """Publish a page and its files in ``folder`` so that the page on disk always shows files of its own run.

    Yields a tag, new for this run: the block writes its files into ``folder/<subfolder>/`` under names that hold
    the tag (no page refers to them yet) and its page last, with :func:`write_text` (one atomic rename). When the
    block ends without error the files of earlier runs (names without the tag) go, and subfolders left empty;
    on an error this run's files go and the previous page and files stand as they were. A kill at any moment
    leaves at most unreferenced files, which the next run removes. Anything else in ``folder`` is left alone.
    """
    folder = Path(folder)
    tag = uuid.uuid4().hex[:10]
    try:
        for name in subfolders:
            (folder / name).mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise InputError(f"{folder}: cannot write the folder ({error.strerror or error})") from None

    def remove(condition) -> None:
        for name in subfolders:
            sub = folder / name
            for entry in sub.iterdir():
                if not condition(tag in entry.name):
                    continue
                if entry.is_dir() and not entry.is_symlink():
                    shutil.rmtree(entry)
                else:
                    entry.unlink()
            if not any(sub.iterdir()):
                sub.rmdir()

    try:
        yield tag
    except OSError as error:
        remove(lambda ours: ours)
        raise InputError(f"{folder}: cannot write the folder ({error.strerror or error})") from None
    except BaseException:
        remove(lambda ours: ours)
        raise
    remove(lambda ours: not ours)
