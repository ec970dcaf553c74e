"""Reading meshes with pymeshlab, turning every failure into one clear ValueError."""
from __future__ import annotations

from importlib import resources
from pathlib import Path

import numpy as np
import pymeshlab

from .meshcheck import check_mesh_file, check_vertices_read


def default_mesh_path() -> Path:
    """The bundled default mesh: the Stanford dragon decimated to 10,000 faces."""
    return Path(str(resources.files("vbao_mesh").joinpath("data/dragon.ply")))


def existing_file(path: str | Path) -> Path:
    """`path` as a Path if it names a regular file (through links), else ValueError saying
    what it names instead."""
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"{path}: is a folder, not a file")
    if not path.exists():
        raise ValueError(f"{path}: no such file")
    if not path.is_file():
        raise ValueError(f"{path}: not a regular file (a device, pipe or socket)")
    return path


def load_meshset(path: str | Path) -> pymeshlab.MeshSet:
    """A MeshSet holding the triangle mesh at `path` (any format pymeshlab reads)."""
    path = Path(path)
    if str(path) == "-":
        raise ValueError("-: a mesh cannot be read from standard input (pymeshlab reads a mesh "
                         "by its file name's extension); give a file")
    declared = check_mesh_file(existing_file(path))
    meshset = pymeshlab.MeshSet()
    try:
        meshset.load_new_mesh(str(path))
    except pymeshlab.PyMeshLabException as error:
        reason = str(error).strip().splitlines()[0] if str(error).strip() else "unreadable"
        raise ValueError(f"{path}: cannot read mesh ({reason})") from None
    mesh = meshset.current_mesh()
    check_vertices_read(path, declared, mesh.vertex_number())
    if mesh.face_number() == 0:
        raise ValueError(f"{path}: has {mesh.vertex_number()} vertices and no faces "
                         "(a point cloud has nothing to occlude)")
    return meshset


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
