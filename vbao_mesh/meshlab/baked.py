"""Writing a baked mesh by the output's extension: a .glb, an .obj with its material file and
AO texture beside it, or the .png texture alone. Everything goes through `output`'s staging
folder: nothing is written outside what OUTPUT names, a companion file replaces an existing
one only with `force`, and never an input."""
from __future__ import annotations

import os
import tempfile
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pymeshlab

from .aotexture import png_bytes
from .gltf import DEFAULT_INTO, BaseColour, check_into, glb_bytes
from .output import check_target, refuse_standard_output, resolved, write_atomically

BAKE_FORMATS = {
    ".glb": "glTF 2.0 binary: the AO texture in the material's occlusionTexture, the vertex AO "
            "in COLOR_0 (--into), the input's base colour kept",
    ".obj": "OBJ with OUTPUT.mtl and OUTPUT-ao.png beside it: the AO texture as the diffuse "
            "map, which MeshLab shows",
    ".png": "the AO texture alone, on the input's own UVs",
}


@dataclass(frozen=True)
class BakedMesh:
    """What a bake output holds: vertices (N, 3), faces (F, 3), wedge UVs (F, 3, 2) in the OBJ
    convention (v up), the AO texture (H, W) in [0, 1] with row 0 the image's top, vertex AO
    (N,) in [0, 1] or None, vertex normals (N, 3) or None, the input's base colour or None."""

    vertices: np.ndarray
    faces: np.ndarray
    uvs: np.ndarray
    texture: np.ndarray
    vertex_ao: np.ndarray | None = None
    normals: np.ndarray | None = None
    base_colour: BaseColour | None = None


def check_bake_format(output: Path) -> str:
    """The output's extension, lower case, if a bake writes it, else ValueError."""
    refuse_standard_output(output)
    suffix = Path(output).suffix.lower()
    if suffix not in BAKE_FORMATS:
        kept = "; ".join(f"{name} ({what})" for name, what in BAKE_FORMATS.items())
        raise ValueError(f"{output}: a bake writes {kept}; not "
                         f"{suffix or 'a file without an extension'}")
    return suffix


def texture_name(output: Path) -> str:
    """The AO texture's file name beside an .obj output: OUTPUT's stem with '-ao.png'."""
    return f"{Path(output).stem}-ao.png"


def output_files(output: Path) -> list[Path]:
    """Every file writing `output` writes: itself, then an OBJ's material file (pymeshlab's
    name, OUTPUT.mtl after the full name) and texture."""
    output = Path(output)
    if check_bake_format(output) != ".obj":
        return [output]
    return [output, output.with_name(output.name + ".mtl"), output.with_name(texture_name(output))]


def check_bake_output(output: Path, inputs: Iterable[Path], force: bool) -> Path:
    """The output path (check_target) once it and its companions may be written, else
    ValueError: a companion that is an input (whatever `force` says), a folder or a link, or
    that exists, without `force`."""
    inputs = [Path(source) for source in inputs]
    target = check_target(output, inputs, force)
    sources = {resolved(source) for source in inputs}
    for companion in output_files(target)[1:]:
        if resolved(companion) in sources or any(_same_file(companion, s) for s in inputs):
            raise ValueError(f"{output}: its companion {companion.name} would replace an input; "
                             "choose another OUTPUT name")
        if companion.is_symlink() or companion.is_dir():
            raise ValueError(f"{output}: its companion {companion} is a link or a folder; "
                             "refusing to replace it")
        if companion.exists() and not force:
            raise ValueError(f"{output}: its companion {companion} exists; use --force to "
                             "replace it")
    return target


def _same_file(path: Path, source: Path) -> bool:
    try:
        return os.path.samefile(path, source)
    except OSError:
        return False


def add_textured_mesh(meshset: pymeshlab.MeshSet, vertices: np.ndarray, faces: np.ndarray,
                      uvs: np.ndarray, png: bytes, name: str, *,
                      colours: np.ndarray | None = None) -> pymeshlab.Mesh:
    """Add to `meshset` the mesh of vertices (N, 3) and faces (F, 3) with wedge UVs (F, 3, 2),
    vertex colours (N, 4) RGBA in [0, 1] where given, and the texture `png` named `name`, held
    in memory, so that saving it writes the texture's name (an OBJ's map_Kd, a PLY's
    TextureFile) and, unless told not to, the image. It passes through a PLY in a private
    folder: pymeshlab gives the wedges of a mesh built from arrays no texture index, and only
    a mesh it reads has them."""
    with tempfile.TemporaryDirectory(prefix="vbao-texture-") as private:
        folder = Path(private)
        (folder / name).write_bytes(png)
        built = pymeshlab.MeshSet()
        extra = {} if colours is None else dict(v_color_matrix=np.asarray(colours, np.float64))
        built.add_mesh(pymeshlab.Mesh(np.asarray(vertices, np.float64),
                                      np.asarray(faces, np.int32),
                                      w_tex_coords_matrix=np.asarray(uvs, np.float64)
                                      .reshape(-1, 2), **extra))
        built.set_texture_per_mesh(textname=str(folder / name))
        built.save_current_mesh(str(folder / "mesh.ply"), save_textures=False)
        meshset.load_new_mesh(str(folder / "mesh.ply"))
    return meshset.current_mesh()


def write_baked(output: Path, mesh: BakedMesh, *, bits: int = 8, into: str | None = None,
                inputs: Iterable[Path] = (), force: bool = False,
                generator: str = "vbao-mesh") -> list[Path]:
    """Write `mesh` by the output's extension (BAKE_FORMATS), the texture as a linear PNG of
    `bits` (8 or 16); `into` (gltf.INTO, default both) for a .glb only. Returns the files
    written."""
    suffix = check_bake_format(output)
    if into is not None and suffix != ".glb":
        raise ValueError(f"{output}: --into chooses where AO goes in a .glb; a {suffix} has "
                         "one place for it")
    into = check_into(into or DEFAULT_INTO)
    inputs = list(inputs)
    check_bake_output(output, inputs, force)
    png = png_bytes(mesh.texture, bits)

    def write(staged: Path) -> None:
        if suffix == ".png":
            staged.write_bytes(png)
        elif suffix == ".glb":
            staged.write_bytes(glb_bytes(mesh.vertices, mesh.faces, mesh.uvs, png,
                                         vertex_ao=mesh.vertex_ao, normals=mesh.normals,
                                         base_colour=mesh.base_colour, into=into,
                                         generator=generator))
        else:
            meshset = pymeshlab.MeshSet()
            add_textured_mesh(meshset, mesh.vertices, mesh.faces, mesh.uvs, png,
                              texture_name(output))
            meshset.save_current_mesh(str(staged), save_textures=False,
                                      save_vertex_color=False)
            (staged.parent / texture_name(output)).write_bytes(png)

    return write_atomically(output, write, inputs=inputs, force=force,
                            own=[texture_name(output)])
