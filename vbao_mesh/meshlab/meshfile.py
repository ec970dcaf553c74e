"""Reading meshes with pymeshlab, turning every failure into one clear ValueError."""
from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from importlib import resources
from pathlib import Path, PurePath

import numpy as np
import pymeshlab

from ..files import opened_file
from .meshcheck import CHECKED_SUFFIXES, check_mesh_file, check_vertices_read
from .textures import is_plain, referenced_names


def default_mesh_path() -> Path:
    """The bundled default mesh: the Stanford dragon decimated to 10,000 faces."""
    return Path(str(resources.files("vbao_mesh").joinpath("data/dragon.ply")))


def load_meshset(path: str | Path, points: bool = False) -> pymeshlab.MeshSet:
    """A MeshSet holding the triangle mesh at `path` (any format pymeshlab reads), or with
    `points` also a mesh without faces (a point cloud). pymeshlab reads the very file whose
    bytes were checked, whatever replaces the path meanwhile."""
    path = Path(path)
    if str(path) == "-":
        raise ValueError("-: a mesh cannot be read from standard input (pymeshlab reads a mesh "
                         "by its file name's extension); give a file")
    meshset = pymeshlab.MeshSet()
    with opened_file(path) as file:
        if path.suffix.lower() not in CHECKED_SUFFIXES:   # nothing checked, nothing to race
            if not is_utf8(str(path)):
                raise ValueError(f"{path}: the name is not UTF-8, which pymeshlab cannot "
                                 "read; rename it")
            declared = None
            _load(meshset, path, str(path))
        else:
            data = file.read()
            declared = check_mesh_file(path, data)
            with _checked_file_name(path, file.fileno(), referenced_names(path, data)) as name:
                _load(meshset, path, name)
    mesh = meshset.current_mesh()
    check_vertices_read(path, declared, mesh.vertex_number())
    if mesh.face_number() == 0 and not points:
        raise ValueError(f"{path}: has {mesh.vertex_number()} vertices and no faces "
                         "(a point cloud has nothing to occlude)")
    return meshset


def _load(meshset: pymeshlab.MeshSet, path: Path, name: str) -> None:
    """pymeshlab reads the mesh file `path` under `name`; ValueError with its first line. A
    read that fails moves the working folder to the file's; it is moved back."""
    working = os.open(".", os.O_RDONLY)
    try:
        meshset.load_new_mesh(name)
    except pymeshlab.PyMeshLabException as error:
        lines = str(error).replace(name, str(path)).strip().splitlines()
        reason = lines[0] if lines else "unreadable"
        raise ValueError(f"{path}: cannot read mesh ({reason})") from None
    finally:
        os.fchdir(working)
        os.close(working)


@contextlib.contextmanager
def _checked_file_name(path: Path, descriptor: int, references: list[str]) -> Iterator[str]:
    """A name for pymeshlab to open the file `descriptor` holds (the one checked, not what
    `path` names by then): in a private folder, `path`'s own name linked to the descriptor,
    and the first folder or file of each name in `references` linked to `path`'s folder, so
    that materials and textures are found as beside `path`. Without /proc, `path` itself."""
    if not Path(f"/proc/self/fd/{descriptor}").exists():
        yield str(path)
        return
    # a name that is no UTF-8 (pymeshlab takes none) is read under a plain one
    name = path.name if is_utf8(path.name) else f"mesh{path.suffix.lower()}"
    with tempfile.TemporaryDirectory(prefix="vbao-read-") as private:
        os.symlink(f"/proc/self/fd/{descriptor}", os.path.join(private, name))
        for parts in (PurePath(name).parts for name in references):
            if parts and is_plain(parts[0]):   # not "..", nor "/" of an absolute name
                # a name linked already (the mesh's own) or that no folder can hold is skipped
                with contextlib.suppress(OSError, ValueError):
                    os.symlink(path.parent.absolute() / parts[0], os.path.join(private, parts[0]))
        yield os.path.join(private, name)


def is_utf8(name: str) -> bool:
    """Whether `name` (as os.fsdecode gives it) holds only UTF-8: no undecodable byte."""
    try:
        name.encode("utf-8")
    except UnicodeEncodeError:
        return False
    return True


def mesh_arrays(mesh: pymeshlab.Mesh) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (N, 3) float64 and triangle faces (F, 3) of a pymeshlab mesh.

    A mesh that still holds deleted elements is compacted first (nothing visible changes).
    """
    if not mesh.is_compact():
        mesh.compact()
    return mesh.vertex_matrix(), mesh.face_matrix()


def read_arrays(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (N, 3) and faces (F, 3) of the mesh file at `path`."""
    meshset = load_meshset(path)  # the mesh lives only as long as its MeshSet
    return mesh_arrays(meshset.current_mesh())


def vertex_colours(mesh: pymeshlab.Mesh) -> np.ndarray | None:
    """The mesh's vertex colours (N, 3) as RGB in [0, 1], or None when its file had none."""
    return mesh.vertex_color_matrix()[:, :3].copy() if mesh.has_vertex_color() else None


def wedge_uvs(mesh: pymeshlab.Mesh) -> np.ndarray | None:
    """The mesh's UVs as wedge UVs (F, 3, 2) float64 in the OBJ convention (v up), from its
    wedge texture coordinates, else its vertex ones; None when it has neither."""
    faces = mesh.face_matrix()
    if mesh.has_wedge_tex_coord():
        return mesh.wedge_tex_coord_matrix().reshape(len(faces), 3, 2).astype(np.float64)
    if mesh.has_vertex_tex_coord():
        return mesh.vertex_tex_coord_matrix()[faces].astype(np.float64)
    return None
