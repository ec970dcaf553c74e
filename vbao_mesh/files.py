"""Reading the files users name, safely: a regular file or one clear ValueError, checked on the
open file itself so that no check can be raced. Used by every layer; imports nothing of
vbao_mesh."""
from __future__ import annotations

import os
import stat
from pathlib import Path
from typing import BinaryIO


def existing_file(path: str | Path) -> Path:
    """`path` as a Path if it names a regular file (through links), else ValueError saying
    what it names instead; for readers that open files by name (pymeshlab)."""
    path = Path(path)
    try:
        mode = path.stat().st_mode
    except OSError as error:
        raise _unopenable(path, error) from None
    _check_regular(path, mode)
    return path


def opened_file(path: str | Path) -> BinaryIO:
    """The regular file at `path` opened for reading in binary, or ValueError as
    `existing_file` says. Checked on the open file itself, so what is read is what was
    checked, whatever replaces the path meanwhile (a pipe does not block the opening)."""
    path = Path(path)
    try:
        descriptor = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    except OSError as error:
        raise _unopenable(path, error) from None
    try:
        _check_regular(path, os.fstat(descriptor).st_mode)
        return os.fdopen(descriptor, "rb")   # regular: reads block as usual
    except BaseException:
        os.close(descriptor)
        raise


def read_at_most(path: str | Path, limit: int, what: str) -> bytes:
    """The bytes of the regular file at `path` (`opened_file`), or ValueError if it holds more
    than `limit` bytes, found from the open file and never read past limit + 1."""
    with opened_file(path) as file:
        size = os.fstat(file.fileno()).st_size
        if size <= limit:
            data = file.read(limit + 1)   # a byte more where it grew since
            size = len(data)
    if size > limit:
        raise ValueError(f"{path}: {size:,} bytes, too large for {what} (at most {limit:,})")
    return data


def _unopenable(path: Path, error: OSError) -> ValueError:
    if isinstance(error, FileNotFoundError):
        return ValueError(f"{path}: no such file")
    return ValueError(f"{path}: cannot be read ({error.strerror or type(error).__name__})")


def _check_regular(path: Path, mode: int) -> None:
    if stat.S_ISDIR(mode):
        raise ValueError(f"{path}: is a folder, not a file")
    if not stat.S_ISREG(mode):
        raise ValueError(f"{path}: not a regular file (a device, pipe or socket)")
