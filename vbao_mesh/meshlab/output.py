"""Writing results safely: never over an input, never over an existing file without `force`,
and never a partial file: everything is written into a hidden staging folder beside the target
and renamed into place only when complete."""
from __future__ import annotations

import filecmp
import os
import tempfile
from collections.abc import Callable, Iterable
from pathlib import Path

import pymeshlab

STAGING_PREFIX = ".vbao-"  # hidden staging folders beside the targets


def check_target(output: Path, inputs: Iterable[Path], force: bool) -> Path:
    """The resolved output path, or ValueError when it may not be written."""
    target = Path(output).resolve()
    if any(target == Path(source).resolve() for source in inputs):
        raise ValueError(f"{output}: is an input; refusing to write over it")
    if not target.parent.is_dir():
        raise ValueError(f"{output}: folder {target.parent} does not exist")
    if target.exists() and not force:
        raise ValueError(f"{output}: exists; use --force to replace it")
    return target


def write_atomically(output: Path, write: Callable[[Path], None], *,
                     inputs: Iterable[Path] = (), force: bool = False) -> list[Path]:
    """Call write(staged_path) and move what it wrote beside `output`; returns the files placed.

    `write` may add companion files (an OBJ's .mtl and textures); a companion that already
    exists with the same bytes is left alone, a different one needs `force`, an input never moves.
    """
    inputs = [Path(source).resolve() for source in inputs]
    target = check_target(output, inputs, force)
    with tempfile.TemporaryDirectory(dir=target.parent, prefix=STAGING_PREFIX) as staging:
        staged = Path(staging) / target.name
        write(staged)
        moves = []
        for written in sorted(Path(staging).iterdir()):
            destination = target.parent / written.name
            if written != staged and destination.exists():
                if filecmp.cmp(written, destination, shallow=False):
                    continue
                if destination in inputs or not force:
                    raise ValueError(f"{destination}: exists with other content; "
                                     + ("it is an input" if destination in inputs
                                        else "use --force to replace it"))
            moves.append((written, destination))
        moves.sort(key=lambda move: move[0] == staged)  # the mesh itself lands last
        for written, destination in moves:
            os.replace(written, destination)
        return [destination for _, destination in moves]


def save_mesh(meshset: pymeshlab.MeshSet, output: Path, *, inputs: Iterable[Path] = (),
              force: bool = False, face_colour: bool = True) -> list[Path]:
    """Save the current mesh by the output's extension (PLY keeps face and vertex quality and
    vertex colour); face colour only when `face_colour`. Returns the files written."""
    def write(path: Path) -> None:
        try:
            try:
                meshset.save_current_mesh(str(path), save_face_color=face_colour)
            except pymeshlab.PyMeshLabException as error:
                if "save_face_color" not in str(error):  # a format without face colour
                    raise
                meshset.save_current_mesh(str(path))
        except pymeshlab.PyMeshLabException as error:
            raise ValueError(f"{output}: cannot write ({str(error).strip()})") from None
    return write_atomically(output, write, inputs=inputs, force=force)
