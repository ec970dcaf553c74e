"""Writing results safely: never over an input, never over an existing file without `force`,
never through a symbolic link, never a partial file, and no check that another process can
race. Everything is written into a hidden staging folder beside the target,
`.vbao-<host>-<pid>-*`, and placed by one atomic step each: a hard link that fails if the name
exists (or, with `force`, a rename over it). SIGTERM and SIGHUP during the write are turned
into KeyboardInterrupt so the staging folder goes too; one left by a run that was killed
outright is removed by the next run on the same host in that folder (on a shared file system
another host's pid says nothing here, so another host's folders are never touched)."""
from __future__ import annotations

import ctypes
import errno
import filecmp
import os
import re
import shutil
import socket
import tempfile
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path

import pymeshlab

from ..signals import terminations_as_interrupts
from . import textures
from .meshfile import is_utf8

# The mesh formats that keep the result, and what each keeps of it (docs/cli.md, "vbao ao, the
# converter").
MESH_FORMATS = {
    ".ply": "face quality (PMI), vertex quality (AO), vertex colour, normals, UVs, textures",
    ".obj": "vertex colour, normals, UVs, materials and textures; no quality",
    ".off": "vertex colour, normals; no quality",
}
# Formats pymeshlab writes whole, for outputs that need not hold the map (`vbao clean`).
WRITABLE_FORMATS = (*MESH_FORMATS, ".stl", ".wrl", ".x3d", ".dae", ".dxf", ".3ds", ".ctm")
STAGING_PREFIX = ".vbao-"
HOST_CHARACTERS = 63  # a DNS label's length: the staging name stays short
_RENAME_NOREPLACE = 1


def refuse_standard_output(output: Path) -> None:
    """ValueError for '-': only `vbao ao` and the picture commands write to standard output."""
    if str(output) == "-":
        raise ValueError("-: standard output is taken only by `vbao ao` (one input) and the "
                         "picture commands; give a file")


def check_mesh_format(output: Path) -> None:
    """ValueError unless the output's extension names a format that keeps the result."""
    refuse_standard_output(output)
    if Path(output).suffix.lower() not in MESH_FORMATS:
        kept = "; ".join(f"{suffix} ({kept})" for suffix, kept in MESH_FORMATS.items())
        raise ValueError(f"{output}: {Path(output).suffix or 'no extension'} cannot hold the "
                         f"occlusion map; write one of {kept}")


def check_writable_format(output: Path) -> None:
    """ValueError unless pymeshlab writes the output's format whole (not .u3d, .e57, .xyz)."""
    refuse_standard_output(output)
    suffix = Path(output).suffix.lower()
    if suffix not in WRITABLE_FORMATS:
        raise ValueError(f"{output}: cannot write {suffix or 'a file without an extension'}; "
                         f"write one of {' '.join(WRITABLE_FORMATS)}")


def resolved(path: Path) -> Path:
    """`path` made absolute with every symbolic link followed (a missing tail kept), or
    ValueError for a loop of links or a name longer than the system takes."""
    try:
        return Path(path).resolve()
    except RuntimeError:   # Python 3.11's word for a loop
        raise ValueError(f"{path}: a loop of symbolic links") from None
    except OSError as error:
        raise ValueError(f"{path}: cannot be followed ({error.strerror})") from None


def check_utf8_name(path: Path) -> None:
    """ValueError for a path holding bytes that are no UTF-8: pymeshlab cannot name it."""
    if not is_utf8(str(path)):
        raise ValueError(f"{path}: the name is not UTF-8, which pymeshlab cannot write; "
                         "choose another name")


def check_target(output: Path, inputs: Iterable[Path], force: bool) -> Path:
    """The output path (its folder resolved, its own name not followed), or ValueError when
    it may not be written."""
    refuse_standard_output(output)
    output = Path(output)
    if output.name in ("", ".", ".."):
        raise ValueError(f"{output}: not a file name")
    check_utf8_name(output)
    folder = resolved(output.parent)
    target = folder / output.name
    try:
        os.lstat(target)
    except FileNotFoundError:
        pass
    except OSError as error:   # a name too long, a loop in the folder's links
        raise ValueError(f"{output}: cannot be written ({error.strerror})") from None
    if not folder.is_dir():
        raise ValueError(f"{output}: folder {folder} does not exist")
    if target.is_symlink():
        if not force:
            raise ValueError(f"{output}: is a symbolic link; refusing to follow it (--force "
                             "replaces the link itself)")
    elif target.is_dir():
        raise ValueError(f"{output}: is a folder")
    elif target.exists() and not force:
        raise ValueError(f"{output}: exists; use --force to replace it")
    for source in inputs:
        source = Path(source)
        if target == resolved(source) or (target.exists() and not target.is_symlink()
                                          and source.exists() and target.samefile(source)):
            raise ValueError(f"{output}: is an input; refusing to write over it")
    return target


def write_atomically(output: Path, write: Callable[[Path], None], *,
                     inputs: Iterable[Path] = (), force: bool = False,
                     companions: Iterable[Path] = (), own: Iterable[str] = ()) -> list[Path]:
    """Call write(staged_path) and place what it wrote beside `output`; returns the files placed.

    `write` may add companion files (an OBJ's .mtl); `companions` are files to copy beside the
    output byte for byte (textures). A companion that exists with the same bytes is left
    alone; one with other content is refused, except with `force` the output's own files: its
    material file (named from it, x.obj.mtl) and those `own` names (a baked texture), never an
    input. The output itself is placed last: if that fails, the companions placed go too.
    """
    inputs = [Path(source) for source in inputs]
    target = check_target(output, inputs, force)
    remove_stale_staging(target.parent)
    try:
        staging = Path(tempfile.mkdtemp(dir=target.parent,
                                        prefix=f"{STAGING_PREFIX}{staging_host()}-{os.getpid()}-"))
    except OSError as error:
        raise ValueError(f"{output}: cannot write in {target.parent} ({error.strerror})") from None
    try:
        with terminations_as_interrupts():
            staged = staging / target.name
            write(staged)
            if not staged.is_file():
                raise ValueError(f"{output}: the writer wrote no {target.suffix} file")
            for companion in companions:
                shutil.copyfile(companion, staging / companion.name)
            return _place_all(staging, staged, target, inputs, force, set(own))
    except OSError as error:
        raise ValueError(f"{output}: cannot write ({error.strerror or error})") from None
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def _place_all(staging: Path, staged: Path, target: Path, inputs: list[Path],
               force: bool, own_names: set[str]) -> list[Path]:
    resolved_inputs = {source.resolve() for source in inputs}
    moves = []
    for written in sorted(path for path in staging.iterdir() if path != staged):
        destination = target.parent / written.name
        own = (written.name.startswith(target.name) or written.name in own_names) and force
        if destination.is_symlink() or destination.exists():
            if destination.is_file() and filecmp.cmp(written, destination, shallow=False):
                continue
            if destination.resolve() in resolved_inputs or not own or destination.is_dir():
                raise ValueError(f"{destination}: exists with other content; refusing to "
                                 "replace it (another file may use it)")
        moves.append((written, destination, own))
    placed: list[Path] = []
    try:
        for written, destination, own in moves:
            _place(written, destination, replace=own)
            placed.append(destination)
        _place(staged, target, replace=force)
    except BaseException:
        for destination in placed:
            destination.unlink(missing_ok=True)
        raise
    return placed + [target]


def _place(staged: Path, destination: Path, replace: bool) -> None:
    """Move one staged file to `destination` in one atomic step; without `replace` the step
    fails if the name exists (so no other process can take it between a check and the move)."""
    if replace:
        os.replace(staged, destination)
        return
    try:
        try:
            os.link(staged, destination, follow_symlinks=False)
        except OSError as error:
            if error.errno not in (errno.EPERM, errno.EOPNOTSUPP, errno.EXDEV, errno.EMLINK):
                raise
            _rename_no_replace(staged, destination)  # a file system without hard links
    except FileExistsError:
        raise ValueError(f"{destination}: exists (written by another run meanwhile); use "
                         "--force to replace it") from None
    staged.unlink(missing_ok=True)


def _rename_no_replace(source: Path, destination: Path) -> None:
    libc = ctypes.CDLL(None, use_errno=True)
    if not hasattr(libc, "renameat2"):
        raise OSError(errno.EOPNOTSUPP, "this file system cannot place a file atomically "
                      "without replacing (no hard links, no renameat2)", str(destination))
    at_cwd = -100
    if libc.renameat2(at_cwd, os.fsencode(source), at_cwd, os.fsencode(destination),
                      _RENAME_NOREPLACE) != 0:
        code = ctypes.get_errno()
        raise OSError(code, os.strerror(code), str(destination))


def staging_host() -> str:
    """This host's name as staging folders carry it: every character but A-Z, a-z, 0-9 and
    '-' made '-', at most HOST_CHARACTERS long ("host" if the system names none)."""
    name = re.sub(r"[^A-Za-z0-9-]", "-", socket.gethostname())[:HOST_CHARACTERS]
    return name or "host"


def remove_stale_staging(folder: Path) -> None:
    """Remove the staging folders in `folder` of this host's runs that are gone (the pid in the
    name is dead here). Another host's, and any whose host cannot be told, are left alone."""
    try:
        entries = list(folder.iterdir())
    except OSError:
        return
    # mkdtemp's random tail has no '-', so "node" never reads "node-12"'s folder as its own
    own = re.compile(rf"{re.escape(STAGING_PREFIX + staging_host())}-(\d+)-[^-]*")
    for entry in entries:
        found = own.fullmatch(entry.name)
        if found and entry.is_dir() and not entry.is_symlink() and \
                not _alive(int(found.group(1))):
            shutil.rmtree(entry, ignore_errors=True)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


def carried_textures(meshset: pymeshlab.MeshSet,
                     source: Path | None) -> tuple[list[str], list[Path]]:
    """(texture names, files to copy) that `save_mesh` carries from the mesh file `source`, or
    ValueError for one it would refuse: callers check before the work, save_mesh again."""
    mesh = meshset.current_mesh()
    if source is None or mesh.texture_number() == 0:
        return [], []
    return textures.carried_textures(mesh, Path(source))


def save_mesh(meshset: pymeshlab.MeshSet, output: Path, *, inputs: Iterable[Path] = (),
              force: bool = False, face_colour: bool = True,
              textures_from: Path | None = None, held_textures: bool = False) -> list[Path]:
    """Save the current mesh by the output's extension (`MESH_FORMATS` says which keep the
    occlusion map: `check_mesh_format`); face colour only when `face_colour`. The textures of
    the mesh file `textures_from` are copied beside the output byte for byte under their own
    names (`textures`); pymeshlab writes no image, except with `held_textures` the images the
    mesh holds in memory under plain names (a bake's texture), which it writes beside the
    output instead. Returns the files written."""
    held = list(meshset.current_mesh().textures()) if held_textures else []
    if any(not textures.is_plain(name) for name in held):
        raise ValueError(f"{output}: a texture the mesh holds is not a plain file name")
    names, images = ([], []) if held_textures else carried_textures(meshset, textures_from)

    def write(path: Path) -> None:
        options = dict(save_textures=held_textures)
        try:
            try:
                meshset.save_current_mesh(str(path), save_face_color=face_colour, **options)
            except pymeshlab.PyMeshLabException as error:
                if "save_face_color" not in str(error):  # a format without face colour
                    raise
                meshset.save_current_mesh(str(path), **options)
        except pymeshlab.PyMeshLabException as error:
            reason = str(error).strip().splitlines()[0] if str(error).strip() else "failed"
            raise ValueError(f"{output}: cannot write ({reason})") from None
        if names:
            try:
                textures.restore_names(list(path.parent.iterdir()), names)
            except ValueError as error:
                raise ValueError(f"{output}: {error}") from None
    if textures_from is not None:  # its .mtl and textures are inputs too
        inputs = [*inputs, *textures.input_files(Path(textures_from))]
    return write_atomically(output, write, inputs=inputs, force=force, companions=images,
                            own=held)
