"""The report of `vbao batch`: one JSON line per input, in a file that is no input and no
output, held under an exclusive lock while the batch runs, and written so that every output
that landed gets its record (docs/cluster.md, rule 3)."""
from __future__ import annotations

import argparse
import contextlib
import errno
import fcntl
import json
import os
import stat
import sys
from collections.abc import Iterator
from pathlib import Path

from tqdm import tqdm

from ..meshlab.meshfile import load_meshset
from ..meshlab.output import resolved
from .options import one_line


def inode(path: Path, follow: bool = True) -> tuple[int, int] | None:
    """(device, inode) of the file `path` names (through links, unless not `follow`), None if
    it names none."""
    try:
        found = path.stat() if follow else path.lstat()
    except OSError:
        return None
    return found.st_dev, found.st_ino


def placed_since(target: Path, before: tuple[int, int] | None) -> bool:
    """Whether `target` is a regular file (no link) placed there since `before`, the (device,
    inode) it named then (None: none): every output is placed as a new inode (a hard link or
    a rename of its staged file), so another inode there was placed since; the same inode,
    even modified, was not."""
    return target.is_file() and not target.is_symlink() and inode(target, follow=False) != before


def check_report(report: Path, inputs: list[Path], outputs: list[Path]) -> None:
    """ValueError unless `report` may be written: no output's name, and what it names now no
    link, no special file, no input (by inode, so a hard link counts); and no output is an
    input."""
    resolved_inputs = {resolved(source) for source in inputs}  # sets: 10^5 inputs in O(n)
    resolved_outputs = {resolved(target) for target in outputs}
    for target in outputs:
        if resolved(target) in resolved_inputs:
            raise ValueError(f"{target}: is an input; refusing to write over it")
    if resolved(report) in resolved_outputs:
        raise ValueError(f"{report}: is an output of the batch; name another report")
    try:
        found = report.lstat()
    except FileNotFoundError:
        return
    except OSError as error:
        raise ValueError(f"{report}: cannot write the report ({error.strerror})") from None
    refuse_report_file(report, found, inputs)


def refuse_report_file(report: Path, found: os.stat_result, inputs: list[Path]) -> None:
    """ValueError if `found`, what the report names (not followed), is a link, a special
    file or an input's inode."""
    if stat.S_ISLNK(found.st_mode):
        raise ValueError(f"{report}: is a symbolic link; refusing to write the report through it")
    if not stat.S_ISREG(found.st_mode):
        raise ValueError(f"{report}: not a regular file (a folder, device, pipe or socket); "
                         "name a file for the report")
    if (found.st_dev, found.st_ino) in {inode(source) for source in inputs}:
        raise ValueError(f"{report}: is an input; refusing to write the report over it")


class Report:
    """The JSON-lines report, one record a line, each written at once. A write that fails (a
    full disk) is said once on stderr; the batch goes on (its exit code says so: `failed`)."""

    def __init__(self, path: Path, descriptor: int):
        self.path, self.descriptor, self.failed = path, descriptor, ""
        self.written = 0

    def append(self, record: dict) -> None:
        if self.failed:
            return
        line = (json.dumps(record) + "\n").encode("utf-8", "backslashreplace")
        try:
            while line:
                line = line[os.write(self.descriptor, line):]
            self.written += 1
        except OSError as error:
            self.failed = (f"{self.path}: cannot write the report ({error.strerror}); the "
                           "batch went on without it: --resume records what landed")
            tqdm.write(f"vbao: error: {one_line(self.failed)}", file=sys.stderr)


@contextlib.contextmanager
def opened_report(path: Path, args: argparse.Namespace,
                  inputs: list[Path]) -> Iterator[Report]:
    """The report, appended to with --resume (from a fresh line), else new (or emptied with
    --force); held under an exclusive lock, so a second batch on it is refused. Checked on
    the open file: no link, no special file (a FIFO does not block), no input's inode. A
    report this run made and left empty goes again."""
    flags = os.O_RDWR | os.O_APPEND | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC
    try:
        try:
            descriptor, made = os.open(path, flags | os.O_CREAT | os.O_EXCL, 0o644), True
        except FileExistsError:
            descriptor, made = os.open(path, flags), False
    except OSError as error:
        reason = ("is a symbolic link" if error.errno == errno.ELOOP
                  else f"cannot write the report ({error.strerror})")
        raise ValueError(f"{path}: {reason}") from None
    try:
        opened = os.fstat(descriptor)
        refuse_report_file(path, opened, inputs)
        try:
            fcntl.flock(descriptor, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise ValueError(f"{path}: in use by another batch (locked); wait for it, or "
                             "name another report") from None
        os.set_blocking(descriptor, True)
        if not made and not (args.resume or args.force):
            raise ValueError(f"{path}: exists; use --resume to add to it or --force to "
                             "replace it")
        if not args.resume:
            os.ftruncate(descriptor, 0)
        elif opened.st_size and os.pread(descriptor, 1, opened.st_size - 1) != b"\n":
            os.write(descriptor, b"\n")   # a cut last line stays alone on its line
        report = Report(path, descriptor)
        try:
            yield report
        except BaseException:
            if made and not report.written and inode(path) == (opened.st_dev, opened.st_ino):
                path.unlink()
            raise
    finally:
        os.close(descriptor)


def recorded_outputs(path: Path) -> set[str]:
    """The outputs that records of the report at `path` say were written ("ok")."""
    try:
        lines = path.read_bytes().splitlines()
    except OSError:
        return set()
    found = set()
    for line in lines:
        try:
            record = json.loads(line)
        except ValueError:
            continue
        if isinstance(record, dict) and record.get("status") == "ok":
            found.add(str(record.get("output")))
    return found


def landed_record(source: Path, target: Path) -> dict:
    """The record of an output that landed without one (its run killed between the two):
    status "ok", its faces read from the output itself, no seconds and no worker."""
    record = {"input": str(source), "output": str(target), "status": "ok", "error": None,
              "seconds": None, "faces": None, "worker": None, "from_output": True}
    if target.suffix.lower() == ".png":   # a baked texture alone holds no faces to count
        return record
    try:
        meshset = load_meshset(target)   # kept alive while its mesh is read
        record["faces"] = meshset.current_mesh().face_number()
    except ValueError as error:
        record.update(status="failed", error=str(error))
    return record
