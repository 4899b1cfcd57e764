"""Output paths: checked before a command does any work, written through unique temp names.

Every command checks the files and folders it will write with :func:`check_file` and
:func:`check_dir` before it starts, so that a wrong ``--out`` costs nothing: the folder a file
goes in must already exist (no folder is created that the user did not name), a file's path
must not be a folder, a folder's path must not be a file, and the folder must be writable.

Writers go through :func:`atomic_path`: the content is written to a temp file with a unique
name (``tempfile.mkstemp``) in the target's folder, renamed over the target when complete
(``os.replace``, atomic on one file system) and removed on any failure, so that a reader never
sees half a file and two writers never share a temp file.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np

__all__ = [
    "OutputPathError",
    "atomic_path",
    "check_dir",
    "check_file",
    "json_clean",
    "make_dir",
    "sha256_file",
    "write_bytes",
    "write_json",
    "write_text",
]


class OutputPathError(ValueError):
    """An output path that cannot be written: its folder is missing or read-only, or it names a
    folder where a file goes (or a file where a folder goes)."""


def _writable_folder(folder: Path, what: str, path: Path) -> None:
    if not folder.exists():
        raise OutputPathError(f"cannot write {what} {path}: folder {folder} does not exist")
    if not folder.is_dir():
        raise OutputPathError(f"cannot write {what} {path}: {folder} is not a folder")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise OutputPathError(f"cannot write {what} {path}: folder {folder} is not writable")


def check_file(path: str | os.PathLike, what: str = "output file") -> Path:
    """Check that ``path`` can be written as a file; returns it as a Path.

    Raises
    ------
    OutputPathError
        When ``path`` is a folder, its folder does not exist or is not writable, or an existing
        ``path`` is not writable.
    """
    path = Path(path)
    if path.is_dir():
        raise OutputPathError(f"cannot write {what} {path}: it is a folder")
    _writable_folder(path.parent, what, path)
    if path.exists() and not os.access(path, os.W_OK):
        raise OutputPathError(f"cannot write {what} {path}: the file is read-only")
    return path


def check_dir(path: str | os.PathLike, what: str = "output folder") -> Path:
    """Check that ``path`` is, or can be made as, a writable folder; returns it as a Path.

    A missing folder is not created here (:func:`make_dir` does, when there is something to
    write), but its parent must exist: only the folder the user named is ever created.

    Raises
    ------
    OutputPathError
        When ``path`` is a file, or is (or would be made in) a folder that is missing or not
        writable.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise OutputPathError(f"cannot write {what} {path}: it is a file, not a folder")
    if path.is_dir():
        if not os.access(path, os.W_OK | os.X_OK):
            raise OutputPathError(f"cannot write {what} {path}: it is not writable")
    else:
        _writable_folder(path.parent, what, path)
    return path


def make_dir(path: str | os.PathLike) -> Path:
    """Create the folder ``path`` when missing (never its parents); returns it as a Path."""
    path = Path(path)
    path.mkdir(exist_ok=True)
    return path


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Context: a unique temp path in ``path``'s folder, renamed to ``path`` on success.

    The body writes the temp path (any writer that takes a file name); on a clean exit it
    replaces ``path``, with the permissions a plain ``open(path, "w")`` would have given
    (``mkstemp`` makes it 0600). On an exception the temp file is removed.
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    tmp = Path(tmp)
    try:
        yield tmp
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` through :func:`atomic_path`; returns the path."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` through :func:`atomic_path`; returns the path."""
    return write_bytes(path, text.encode("utf-8"))


def write_json(path: str | os.PathLike, obj) -> Path:
    """Write ``obj`` as indented JSON with sorted keys through :func:`atomic_path`, creating
    the folder; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return write_text(path, json.dumps(obj, indent=2, sort_keys=True) + "\n")


def sha256_file(path: str | os.PathLike) -> str:
    """SHA-256 (hex) of a file's bytes, read in 1 MiB blocks."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def json_clean(x):
    """``x`` with numpy scalars as Python numbers, tuples as lists and non-finite floats as
    None, so that it is valid JSON (``json.dumps`` would write ``NaN``)."""
    if isinstance(x, dict):
        return {str(k): json_clean(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [json_clean(v) for v in x]
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not np.isfinite(x):
        return None
    return x
