"""The folder PoCL caches vbao's kernel builds in, and the little vbao may do there.

PoCL reads POCL_CACHE_DIR once, when the ICD loader loads it (the first clGetPlatformIDs), and
keeps each built program in an entry folder named for its hash, two then 37 letters A-P
(XX/YYY...), holding program.bc (LLVM bitcode), a shared object per kernel and work-group
shape (KERNEL/SHAPE/KERNEL.so) and small text files. An entry cut short (a full disk, a killed
build) is read back without its kernels by PoCL 3.0 and aborts PoCL 3.1. Where POCL_CACHE_DIR
is unset PoCL uses $XDG_CACHE_HOME/pocl/kcache or $HOME/.cache/pocl/kcache, or, without HOME,
/tmp/pocl/kcache, which every user may write; an empty one fails an assertion and aborts.

So vbao keeps its builds in a folder of its own, $XDG_CACHE_HOME/vbao-mesh/pocl (an absolute
XDG_CACHE_HOME, as the XDG rules ask, else ~/.cache/vbao-mesh/pocl), which it sets as
POCL_CACHE_DIR for its own process before PoCL starts (`prepare`), wherever POCL_CACHE_DIR is
unset or empty. PoCL keys each entry by its version, LLVM, build and device, so one folder
serves every PoCL a process loads. There, and only there, vbao removes an entry of PoCL's
layout whose files are not whole, or that gave a build no kernels (it costs a rebuild), and
the temporary files PoCL leaves after its builds once they are a day old; it leaves anything
else alone. In a folder the user names in POCL_CACHE_DIR vbao deletes
nothing: a damaged entry there is named in one warning line, and every build of the run goes
past the cache (an option of vbao's own changes the program's hash, so PoCL builds it afresh
in an entry of its own, which the next run meeting the same damage reuses). With
POCL_KERNEL_CACHE off (anything but a leading "1", as PoCL reads it) PoCL reads no entry and
none is checked.

No file in a cache is opened unless the open descriptor is a regular file (O_NOFOLLOW and
O_NONBLOCK: a FIFO named program.bc cannot hold the check), and no link is followed.
"""
from __future__ import annotations

import hashlib
import mmap
import os
import re
import shutil
import stat
import struct
import sys
import time
from dataclasses import dataclass
from pathlib import Path

BITCODE_MAGIC = b"BC\xc0\xde"
ELF_MAGIC = b"\x7fELF"
ELF_HEADER = 64
ENTER_SUBBLOCK = 1     # the only abbreviation id at the top level of a bitcode file
GROUP_NAME = re.compile(r"[A-P]{2}")    # PoCL's entry folders: XX/YYY..., of a SHA-1's
ENTRY_NAME = re.compile(r"[A-P]{37}")   # 40 nibbles as letters A-P, the third one a '/'
TEMPFILE_NAME = re.compile(r"tempfile_[A-Za-z0-9]{6}(\.cl|\.so\.o|\.spirv)?")  # mkstemp's
STALE_TEMPFILE_SECONDS = 86400  # a tempfile PoCL left behind this long ago is no build's now
BYPASS_MACRO = "UNCACHED_BUILD"   # -D option of a build past the cache: only its hash changes
SAFE_OPEN = os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC


class CacheFolderError(ValueError):
    """The kernel cache folder cannot be used; its message, one line, names the folder and
    what to do."""


@dataclass(frozen=True)
class KernelCache:
    """The folder PoCL caches builds in for this process: vbao's own (`owned`), which vbao
    may repair, or one the user named; whether PoCL caches at all; and where a damaged entry
    of the user's was found, the tag of the builds past the cache."""

    folder: Path
    owned: bool
    enabled: bool
    bypass: str | None = None

    def build_options(self) -> list[str]:
        """Options every build of this run takes: past the cache, where it is damaged."""
        return [f"-D{BYPASS_MACRO}={self.bypass}"] if self.bypass else []


_prepared: KernelCache | None = None


def vbao_folder() -> Path:
    """vbao's own cache folder: $XDG_CACHE_HOME/vbao-mesh (where it is an absolute path),
    else vbao-mesh in the .cache of the home folder ($HOME, else the password database's)."""
    base = os.environ.get("XDG_CACHE_HOME", "")
    if not os.path.isabs(base):
        try:
            base = str(Path.home() / ".cache")
        except RuntimeError:   # no HOME and no entry in the password database
            raise CacheFolderError("no home folder to keep vbao's kernel cache in; set "
                                   "XDG_CACHE_HOME to a folder this user can write") from None
    return Path(base) / "vbao-mesh"


def own_folder() -> Path:
    """The folder vbao keeps its PoCL builds in, vbao_folder()/pocl."""
    return vbao_folder() / "pocl"


def pocl_caches() -> bool:
    """Whether PoCL caches builds: POCL_KERNEL_CACHE unset or starting with "1"."""
    value = os.environ.get("POCL_KERNEL_CACHE")
    return value is None or value.startswith("1")


def prepare() -> KernelCache:
    """This process's kernel cache, settled once, before PoCL starts: POCL_CACHE_DIR set to
    vbao's own folder where it is unset or empty, that folder made and repaired, or the
    user's checked. CacheFolderError where the folder cannot be used."""
    global _prepared
    if _prepared is None:
        named, loaded = os.environ.get("POCL_CACHE_DIR", ""), pocl_loaded()
        if named:
            cache = KernelCache(Path(named), _is_own(named), pocl_caches())
        elif loaded:   # PoCL settled its folder without vbao: its own default
            cache = KernelCache(pocl_default_folder(), False, pocl_caches())
        else:
            cache = KernelCache(own_folder(), True, pocl_caches())
        usable(cache)
        if cache.enabled:
            cache = repaired(cache)
        if not loaded:
            os.environ["POCL_CACHE_DIR"] = str(cache.folder)
        _prepared = cache
    return _prepared


def _is_own(named: str) -> bool:
    """Whether the folder POCL_CACHE_DIR names is vbao's own (set so by vbao for itself, and
    inherited by a process it started)."""
    try:
        return os.path.abspath(named) == os.path.abspath(own_folder())
    except CacheFolderError:
        return False


def pocl_loaded() -> bool:
    """Whether a PoCL library is loaded in this process already (someone asked the ICD loader
    for platforms before vbao did), so that its cache folder is settled."""
    try:
        with open("/proc/self/maps") as maps:
            return any("libpocl" in line for line in maps)
    except OSError:
        return False


def pocl_default_folder() -> Path:
    """The folder PoCL caches in where POCL_CACHE_DIR is unset (pocl_cache.c)."""
    tail = "pocl/kcache" if pocl_caches() else "pocl/uncached"
    if os.environ.get("XDG_CACHE_HOME"):
        return Path(os.environ["XDG_CACHE_HOME"], tail)
    if "HOME" in os.environ:
        return Path(os.environ["HOME"], ".cache", tail)
    return Path("/tmp", tail)


def usable(cache: KernelCache) -> None:
    """CacheFolderError unless the cache folder is (or can be made) a folder this user can
    write, not a link where it is vbao's own."""
    if cache.owned:
        advice = ("set XDG_CACHE_HOME to a folder this user can write (vbao keeps its builds "
                  "in vbao-mesh/pocl there), or POCL_CACHE_DIR to one")
    else:
        advice = ("set POCL_CACHE_DIR to a folder this user can write, or unset it (vbao then "
                  "keeps its builds in its own folder, vbao-mesh/pocl in the XDG cache)")
    reason = _unusable_because(cache.folder, cache.owned)
    if reason:
        raise CacheFolderError(f"the kernel cache folder {cache.folder} cannot be used "
                               f"({reason}); {advice}")


def _unusable_because(folder: Path, owned: bool) -> str | None:
    if folder.exists() and not folder.is_dir():
        return "not a folder"
    try:
        os.makedirs(folder, mode=0o700, exist_ok=True)
        if owned and folder.is_symlink():
            return "a symbolic link"
        if not os.access(folder, os.W_OK | os.X_OK):
            return ("on a read-only file system" if os.statvfs(folder).f_flag & os.ST_RDONLY
                    else "not writable by this user")
    except OSError as error:
        return error.strerror or str(error)
    return None


def repaired(cache: KernelCache) -> KernelCache:
    """`cache` once its damaged entries are dealt with: removed from vbao's own folder (with
    the temporary files PoCL leaves there, a few a process, once a day old), or, in the
    user's, named in a warning line and built past for the run."""
    damaged = [entry for entry in entries(cache.folder) if not entry_is_whole(entry)]
    if cache.owned:
        for entry in damaged:
            shutil.rmtree(entry, ignore_errors=True)
        remove_stale_tempfiles(cache.folder)
        return cache
    if not damaged:
        return cache
    warn(damaged, cache.folder, "damaged")
    return KernelCache(cache.folder, False, True, bypass_tag(damaged))


def remove_stale_tempfiles(folder: Path) -> None:
    """Remove the files of PoCL's tempfile_XXXXXX names in `folder` (regular files, not
    links) last changed STALE_TEMPFILE_SECONDS ago or more: PoCL leaves some after every
    build, and they would pile up."""
    old = time.time() - STALE_TEMPFILE_SECONDS
    try:
        with os.scandir(folder) as inside:
            for item in inside:
                if (TEMPFILE_NAME.fullmatch(item.name) and item.is_file(follow_symlinks=False)
                        and item.stat(follow_symlinks=False).st_mtime < old):
                    os.unlink(item.path)
    except OSError:
        pass


def entries(folder: Path) -> list[Path]:
    """The entry folders of PoCL's layout in the cache `folder`, XX/YYY... (letters A-P), that
    are folders and not links."""
    found = []
    try:
        with os.scandir(folder) as groups:
            for group in groups:
                if GROUP_NAME.fullmatch(group.name) and group.is_dir(follow_symlinks=False):
                    with os.scandir(group.path) as inside:
                        found += [Path(entry.path) for entry in inside
                                  if ENTRY_NAME.fullmatch(entry.name)
                                  and entry.is_dir(follow_symlinks=False)]
    except OSError:
        pass
    return sorted(found)


def entry_is_whole(entry: Path) -> bool:
    """Whether everything in the entry, at any depth, is a folder or a regular file (no link,
    FIFO, socket or device), and every program.bc and shared object is whole."""
    try:
        with os.scandir(entry) as inside:
            for item in inside:
                if item.is_dir(follow_symlinks=False):
                    if not entry_is_whole(Path(item.path)):
                        return False
                elif not (item.is_file(follow_symlinks=False) and file_is_whole(Path(item.path))):
                    return False
    except OSError:
        return False
    return True


def file_is_whole(path: Path) -> bool:
    """Whether `path` is a regular file (checked on the open descriptor) and, where it is
    bitcode (.bc) or a shared object (.so), whole."""
    try:
        descriptor = os.open(path, SAFE_OPEN)
    except OSError:
        return False
    try:
        status = os.fstat(descriptor)
        if not stat.S_ISREG(status.st_mode):
            return False
        if path.suffix == ".bc":
            if status.st_size == 0:
                return False
            with mmap.mmap(descriptor, 0, access=mmap.ACCESS_READ) as data:
                return bitcode_is_whole(data)
        if path.suffix == ".so":
            return elf_is_whole(os.pread(descriptor, ELF_HEADER, 0), status.st_size)
        return True
    except (OSError, ValueError):
        return False
    finally:
        os.close(descriptor)


def bitcode_is_whole(data: bytes | mmap.mmap) -> bool:
    """Whether `data` is a bitcode file whose top-level blocks end exactly where it ends: each
    block says its length in 32-bit words, so a file cut short, or holding anything else,
    fails. Only the blocks' headers are read."""
    if len(data) < 8 or data[:4] != BITCODE_MAGIC or len(data) % 4:
        return False
    bits, position = 8 * len(data), 32
    while position < bits:
        if _bits(data, position, 2) != ENTER_SUBBLOCK:
            return False
        position += 2
        for width in (8, 4):        # the block's id and its abbreviation width, variable-width
            while _bits(data, position, width) & (1 << (width - 1)):
                position += width
            position += width
        position = -(-position // 32) * 32
        if position + 32 > bits:
            return False
        position += 32 + 32 * _bits(data, position, 32)
    return position == bits


def _bits(data: bytes | mmap.mmap, position: int, width: int) -> int:
    """The `width` bits (at most 32) of `data` from bit `position` on, least significant first,
    as bitcode packs them; bits past the end read as 0."""
    first = position // 8
    return (int.from_bytes(data[first:first + 5], "little") >> (position % 8)) & ((1 << width) - 1)


def elf_is_whole(header: bytes, size: int) -> bool:
    """Whether a file of `size` bytes that starts with `header` is a 64-bit little-endian ELF
    file that holds its program and section header tables (the section headers come last: a
    file cut short loses them)."""
    if len(header) < ELF_HEADER or header[:4] != ELF_MAGIC or header[4:6] != b"\x02\x01":
        return False
    program_offset, section_offset = struct.unpack_from("<QQ", header, 0x20)
    program_size, program_count, section_size, section_count = struct.unpack_from("<HHHH",
                                                                                 header, 0x36)
    return (program_offset + program_size * program_count <= size
            and section_offset + section_size * section_count <= size)


def past_stale_entries(cache: KernelCache, began: int) -> tuple[list[str], list[Path]]:
    """After a build that gave no kernels (an entry whole but stale, say): the options of a
    build past it, and the entries the build used (PoCL touches an entry's last_accessed as it
    reads it; `began` is time.time_ns() before the build). They are removed from vbao's own
    folder, so that PoCL rebuilds them; in the user's they are built past (the caller names
    them, once for all its builds)."""
    used = _touched_since(cache.folder, began) or _touched_since(cache.folder, began - 2 * 10**9)
    if cache.owned:
        for entry in used:
            shutil.rmtree(entry, ignore_errors=True)
        return cache.build_options(), []
    return [f"-D{BYPASS_MACRO}={bypass_tag(used or [cache.folder])}"], used


def _touched_since(folder: Path, nanoseconds: int) -> list[Path]:
    """The entries whose last_accessed was touched at or after `nanoseconds` (a file system
    that keeps coarser times needs some seconds of slack)."""
    used = []
    for entry in entries(folder):
        try:
            if (entry / "last_accessed").lstat().st_mtime_ns >= nanoseconds:
                used.append(entry)
        except OSError:
            continue
    return used


def bypass_tag(entries: list[Path]) -> str:
    """A tag for builds past these entries, the same while they are."""
    return hashlib.sha1("\n".join(map(str, entries)).encode()).hexdigest()[:16]


def warn(entries: list[Path], folder: Path, what: str) -> None:
    """One warning line on stderr: the `what` (damaged, stale) entries of the user's cache."""
    named = f"{entries[0]}" + (f" and {len(entries) - 1} more" if len(entries) > 1 else "") \
        if entries else "an entry"
    where = ("POCL_CACHE_DIR" if os.path.abspath(os.environ.get("POCL_CACHE_DIR", "")) ==
             os.path.abspath(folder) else "PoCL's cache")
    print(f"vbao: warning: {what} PoCL kernel cache entry {named} in {where} {folder} is left "
          f"as it is and built past for this run (remove it to let PoCL rebuild it)",
          file=sys.stderr)
