"""PoCL's per-user kernel cache, kept from turning a good build into a broken one.

PoCL keeps each built program in an entry folder, cache/XX/HASH/, holding program.bc (LLVM
bitcode) and a shared object per kernel and work-group shape (KERNEL/SHAPE/KERNEL.so). An entry
cut short (a full disk, a killed build) is read back without its kernels by PoCL 3.0 and aborts
PoCL 3.1; so before PoCL first reads the cache, entries whose files are not whole are removed,
and an entry that a build used and that gave no kernels is removed after it. Removing an entry
costs only its rebuild. Symbolic links are never followed.
"""
from __future__ import annotations

import os
import shutil
import struct
from pathlib import Path

BITCODE_MAGIC = b"BC\xc0\xde"
ELF_MAGIC = b"\x7fELF"
ENTER_SUBBLOCK = 1     # the only abbreviation id at the top level of a bitcode file


def cache_folder() -> Path:
    """The folder PoCL caches kernels in: $POCL_CACHE_DIR, else $XDG_CACHE_HOME/pocl/kcache,
    else ~/.cache/pocl/kcache."""
    if os.environ.get("POCL_CACHE_DIR"):
        return Path(os.environ["POCL_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "pocl" / "kcache"


def entries() -> list[Path]:
    """The cache's entry folders, cache/XX/HASH, that are folders and not links."""
    root = cache_folder()
    try:
        groups = [g for g in root.iterdir() if g.is_dir() and not g.is_symlink()]
        return [e for g in groups for e in g.iterdir() if e.is_dir() and not e.is_symlink()]
    except OSError:
        return []


def bitcode_is_whole(data: bytes) -> bool:
    """Whether `data` is a bitcode file whose top-level blocks end exactly where it ends: each
    block says its length in 32-bit words, so a file cut short, or holding anything else,
    fails."""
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


ELF_HEADER = 64


def _bits(data: bytes, position: int, width: int) -> int:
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


def file_is_whole(path: Path) -> bool:
    """Whether a cached program.bc or shared object is whole (other files are not checked)."""
    try:
        if path.suffix == ".bc":
            return bitcode_is_whole(path.read_bytes())
        if path.suffix == ".so":
            with path.open("rb") as file:
                return elf_is_whole(file.read(ELF_HEADER), os.fstat(file.fileno()).st_size)
    except OSError:
        return False
    return True


def entry_is_whole(entry: Path) -> bool:
    """Whether every program.bc and shared object in the entry is whole."""
    return all(file_is_whole(Path(folder, name))
               for folder, _, names in os.walk(entry)          # does not follow links
               for name in names if not Path(folder, name).is_symlink())


def remove_damaged_entries() -> None:
    """Remove the entries that are not whole."""
    for entry in entries():
        if not entry_is_whole(entry):
            shutil.rmtree(entry, ignore_errors=True)


def remove_entries_used_since(seconds: float) -> None:
    """Remove the entries PoCL used since `seconds` (time.time()): it touches an entry's
    last_accessed file as it reads the entry."""
    for entry in entries():
        try:
            used = (entry / "last_accessed").stat().st_mtime >= seconds - 1
        except OSError:
            continue
        if used:
            shutil.rmtree(entry, ignore_errors=True)
