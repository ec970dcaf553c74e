"""The pymeshlab bake: after `import vbao_mesh`, every MeshSet has
`compute_texmap_by_viewpoint_ambient_occlusion`, which bakes the current mesh's AO into a
texture (vbao_mesh.bake) and adds the baked mesh as a new layer, the current one afterwards:
the same vertices, faces and vertex colours, the bake's UVs as wedge texture coordinates and
the texture held in memory under `textname`, so that `save_current_mesh` writes it (an OBJ's
map_Kd, a PLY's TextureFile, and the image beside the mesh, as MeshLab writes images: 8 bits).
A new layer, because pymeshlab cannot give an existing mesh's wedges a texture index; the mesh
baked stays as it was."""
from __future__ import annotations

import functools
from typing import Any

import pymeshlab

from ..applications.bake import bake
from .aotexture import png_bytes
from .baked import add_textured_mesh
from .meshfile import mesh_arrays, wedge_uvs
from .textures import is_plain

BAKE_METHOD = "compute_texmap_by_viewpoint_ambient_occlusion"
DEFAULT_TEXTURE = "ao.png"


def checked_texture_name(name: str) -> str:
    """`name` if it is a plain file name (no folder) ending in .png, else ValueError: the name
    pymeshlab writes beside the mesh, and never anywhere else."""
    if not isinstance(name, str) or not is_plain(name) or not name.lower().endswith(".png"):
        raise ValueError(f"textname must be a plain file name ending in .png (no folder), "
                         f"got {name!r}")
    return name


def bake_meshset(meshset: pymeshlab.MeshSet, *, textname: str = DEFAULT_TEXTURE,
                 uv: str | None = None, **options: Any) -> dict:
    """Bake the current mesh of `meshset` and add the baked mesh as the current one (see the
    module). textname: the texture's plain .png name; uv: 'keep' (the mesh's own UVs), 'new'
    (xatlas) or None (keep where the mesh has UVs); the other options are vbao_mesh.bake's
    (size, padding, strict, viewpoints, resolution, distance, orthographic, importance, clip,
    tone, measure, subpixel, device, progress). Returns faces, texels, unseen_texels, overlap_share,
    seconds (the views), textname and mesh_id (the new layer's). ValueError before anything
    changes for a bad option or mesh."""
    checked_texture_name(textname)
    if meshset.mesh_number() == 0:
        raise ValueError("the MeshSet has no mesh")
    mesh = meshset.current_mesh()
    vertices, faces = mesh_arrays(mesh)
    uvs = wedge_uvs(mesh)
    chosen = uv or ("keep" if uvs is not None else "new")
    baked = bake(vertices, faces, uvs=uvs if chosen == "keep" else None, uv=chosen, **options)
    colours = mesh.vertex_color_matrix() if mesh.has_vertex_color() else None
    label = mesh.label()
    added = add_textured_mesh(meshset, vertices, faces, baked.uvs, png_bytes(baked.texture),
                              textname, colours=colours)
    added.set_label(f"{label} baked AO" if label else "baked AO")
    return dict(faces=int(len(faces)), texels=int(baked.texture.size),
                unseen_texels=int(baked.unseen_texels),
                overlap_share=float(baked.overlap_share), seconds=baked.result.seconds,
                textname=textname, mesh_id=int(added.id()))


def register_bake() -> None:
    """Make the bake a method of every `pymeshlab.MeshSet`, named BAKE_METHOD like pymeshlab's
    own `compute_texmap_from_color` (`import vbao_mesh` does it). Returns None."""
    @functools.wraps(bake_meshset)
    def method(self: pymeshlab.MeshSet, **options: Any) -> dict:
        return bake_meshset(self, **options)
    method.__name__ = BAKE_METHOD
    setattr(pymeshlab.MeshSet, BAKE_METHOD, method)

