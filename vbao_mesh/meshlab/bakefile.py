"""Baking a mesh file into a texture file: read it (its UVs, its base colour), bake, and write
the output by its extension (baked.write_baked), every refusal one clear ValueError before the
work where it can be told then."""
from __future__ import annotations

from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import numpy as np
import pymeshlab

from ..applications.bake import bake
from ..applications.bake.unwrap import StepProgress
from . import textures
from .baked import BakedMesh, check_bake_format, check_bake_output, write_baked
from .assettextures import GLTF_SUFFIXES, input_base_colour
from .gltf import BaseColour
from .meshfile import load_meshset, mesh_arrays, wedge_uvs

WRITER = "vbao-mesh"


def planned_uvs(source: Path, target: Path, uvs: np.ndarray | None, uv: str | None) -> str:
    """'keep' or 'new': the UVs a bake of `source` (whose UVs are `uvs`, or None) into `target`
    uses, given --uv (`uv`, None for: keep where there are some); ValueError where it cannot."""
    chosen = uv or ("keep" if uvs is not None else "new")
    if chosen == "keep" and uvs is None:
        raise ValueError(f"{source}: has no UVs to keep; --uv new unwraps it with xatlas")
    if check_bake_format(target) == ".png" and chosen == "new":
        raise ValueError(f"{target}: a .png holds the texture alone, on the input's own UVs, "
                         f"and {source} has {'none' if uvs is None else 'them replaced by --uv new'}; "
                         "write a .glb or .obj, which carry new UVs")
    return chosen


def kept_base_colour(source: Path, target: Path, base: BaseColour | None,
                     uv: str) -> BaseColour | None:
    """The base colour a .glb output keeps (None for other outputs); ValueError for a colour
    texture whose UVs a new unwrap would drop."""
    if check_bake_format(target) != ".glb" or base is None:
        return None
    if base.image is not None and uv == "new":
        raise ValueError(f"{source}: its base colour texture lies on its own UVs, which --uv new "
                         "replaces; keep them (--uv keep)")
    return base


def bake_file(source: Path, target: Path, options: dict[str, Any], *,
              inputs: Iterable[Path] = (), force: bool = False,
              progress: StepProgress | None = None,
              step: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Bake the mesh file `source` into `target` with `options` (those of vbao_mesh.bake, and
    smoothing, bits, into) and return what the run found: files (written), faces, texels,
    unseen_texels, overlap_share, uv ('keep' or 'new'). progress(step, done, total) follows
    the unwrap and the views (vbao_mesh.bake); step(text) is told each step begun."""
    announce = step or (lambda text: None)
    options = dict(options)
    smoothing, bits, into = (options.pop(key) for key in ("smoothing", "bits", "into"))
    announce(f"reading {source.name}")
    gltf_base = input_base_colour(source, None) if source.suffix.lower() in GLTF_SUFFIXES \
        else None   # read before pymeshlab follows any name the file gives
    meshset = load_meshset(source)
    mesh = meshset.current_mesh()
    base = gltf_base if source.suffix.lower() in GLTF_SUFFIXES else \
        input_base_colour(source, mesh)
    inputs = [*inputs, source, *textures.input_files(source)]   # the file read is a mesh
    check_bake_output(target, inputs, force)
    vertices, faces = mesh_arrays(mesh)
    uvs = wedge_uvs(mesh)
    uv = planned_uvs(source, target, uvs, options.pop("uv"))
    base = kept_base_colour(source, target, base, uv)
    announce("rasterising the views")
    baked = bake(vertices, faces, uvs=uvs if uv == "keep" else None, uv=uv, **options,
                 progress=progress)
    announce(f"writing {target.name}")
    written = write_baked(target, BakedMesh(
        vertices, faces, baked.uvs, baked.texture, vertex_ao=baked.result.ao_vertex(smoothing),
        normals=_normals(mesh), base_colour=base), bits=bits, into=into,
        inputs=inputs, force=force, generator=WRITER)
    return dict(files=[str(target.with_name(path.name)) for path in written],
                faces=int(len(faces)), texels=int(baked.texture.size),
                unseen_texels=int(baked.unseen_texels),
                overlap_share=float(baked.overlap_share), uv=uv)


def _normals(mesh: pymeshlab.Mesh) -> np.ndarray | None:
    """The mesh's vertex normals made unit (MeshLab keeps them unnormalised), None if any is
    zero or not finite."""
    normals = mesh.vertex_normal_matrix()
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    if len(normals) != mesh.vertex_number() or not (np.isfinite(length) & (length > 0)).all():
        return None
    return normals / length
