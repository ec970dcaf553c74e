"""The textures of an input asset: the base colour a .glb bake keeps (a glTF material's factors
and base colour texture, or the one texture an OBJ or PLY names), and the texture a picture
draws (a glTF's occlusion, else its base colour; an OBJ's or PLY's one texture). Inputs are
hostile until read: only files beside the mesh under plain names (textures.is_plain), each
read bounded."""
from __future__ import annotations

import base64
import binascii
import urllib.parse
from pathlib import Path

import pygltflib
import pymeshlab

import numpy as np

from ..files import read_at_most
from . import textures
from .aotexture import image_colours
from .gltf import BaseColour
from .meshfile import wedge_uvs

MAX_FILE_BYTES = 1 << 30   # a glTF file, a buffer or an image read for its base colour
GLTF_SUFFIXES = (".glb", ".gltf")


def input_base_colour(source: Path, mesh: pymeshlab.Mesh | None) -> BaseColour | None:
    """The base colour of the mesh file `source` (read into `mesh`; a glTF file's is read from
    the file alone, so that it can be read first), or None when it has only the default (white,
    no texture); ValueError for a texture named outside its folder, or for more than one
    material or texture (a bake keeps one)."""
    source = Path(source)
    if source.suffix.lower() in GLTF_SUFFIXES:
        return _gltf_base_colour(source)
    names, files = textures.carried_textures(mesh, source)
    if len(names) > 1:
        raise ValueError(f"{source}: {len(names)} textures ({', '.join(names)}); a bake keeps "
                         "one base colour texture")
    if not files:
        return None
    return BaseColour(factor=(1.0, 1.0, 1.0, 1.0), image=read_at_most(files[0], MAX_FILE_BYTES,
                                                                     "a texture"))


def drawn_texture(source: Path, mesh: pymeshlab.Mesh) -> tuple[np.ndarray, np.ndarray] | None:
    """(wedge UVs (F, 3, 2), RGB texture (H, W, 3) in [0, 1], row 0 the top) that a picture of
    the mesh file `source` (read into `mesh`) draws: a glTF's occlusion texture (its red
    channel, grey), else, for a mesh without vertex colours (which `vbao ao` writes, and which
    win over a colour texture), its base colour texture or an OBJ's or PLY's one texture. None
    for a mesh without UVs or such a texture, or with several textures (pymeshlab does not say
    which face takes which)."""
    uvs = wedge_uvs(mesh)
    if uvs is None:
        return None
    source = Path(source)
    if source.suffix.lower() in GLTF_SUFFIXES:
        gltf = _read_gltf(source)
        material = _used_material(gltf, source)
        occlusion = None if material is None else material.occlusionTexture
        if occlusion is not None:
            red = image_colours(_texture_image(gltf, occlusion.index, source), str(source))
            return uvs, np.repeat(red[..., :1], 3, axis=2)
        base = None if mesh.has_vertex_color() else _gltf_base_colour(source)
        data = None if base is None else base.image
    elif mesh.has_vertex_color():
        return None
    else:
        names, files = textures.carried_textures(mesh, source)
        data = read_at_most(files[0], MAX_FILE_BYTES, "a texture") if len(files) == 1 == \
            len(names) else None
    return None if data is None else (uvs, image_colours(data, str(source)))


def _read_gltf(source: Path) -> pygltflib.GLTF2:
    data = read_at_most(source, MAX_FILE_BYTES, "a glTF file")
    try:
        return (pygltflib.GLTF2.load_from_bytes(data) if source.suffix.lower() == ".glb"
                else pygltflib.GLTF2.from_json(data.decode("utf-8")))
    except Exception as error:  # noqa: BLE001 - pygltflib raises whatever its parser meets
        raise ValueError(f"{source}: cannot read its glTF ({type(error).__name__})") from None


def _used_material(gltf: pygltflib.GLTF2, source: Path) -> pygltflib.Material | None:
    """The one material the primitives use, None for none; ValueError for several."""
    used = {primitive.material for mesh in gltf.meshes or [] for primitive in mesh.primitives}
    if len(used) > 1:
        raise ValueError(f"{source}: {len(used)} materials; a bake keeps one")
    index = used.pop() if used else None
    if index is None:
        return None
    try:
        return gltf.materials[index]
    except (IndexError, TypeError):
        raise ValueError(f"{source}: names material {index}, which it lacks") from None


def _gltf_base_colour(source: Path) -> BaseColour | None:
    gltf = _read_gltf(source)
    material = _used_material(gltf, source)
    if material is None:
        return None
    pbr = material.pbrMetallicRoughness or pygltflib.PbrMetallicRoughness()
    texture = pbr.baseColorTexture
    if texture is not None and (texture.texCoord or 0) != 0:
        raise ValueError(f"{source}: its base colour texture is on TEXCOORD_{texture.texCoord}; "
                         "a bake keeps only TEXCOORD_0")
    return BaseColour(
        factor=tuple(float(c) for c in (pbr.baseColorFactor or (1.0, 1.0, 1.0, 1.0))),
        metallic=1.0 if pbr.metallicFactor is None else float(pbr.metallicFactor),
        roughness=1.0 if pbr.roughnessFactor is None else float(pbr.roughnessFactor),
        image=None if texture is None else _texture_image(gltf, texture.index, source))


def _texture_image(gltf: pygltflib.GLTF2, index: int, source: Path) -> bytes:
    try:
        image = gltf.images[gltf.textures[index].source]
        if image.bufferView is None:
            return _uri_bytes(image.uri, source)
        view = gltf.bufferViews[image.bufferView]
        buffer = gltf.buffers[view.buffer]
    except (IndexError, TypeError):
        raise ValueError(f"{source}: its base colour texture names an image it lacks") from None
    data = gltf.binary_blob() if buffer.uri is None else _uri_bytes(buffer.uri, source)
    start = view.byteOffset or 0
    if data is None or start + view.byteLength > len(data):
        raise ValueError(f"{source}: its base colour image lies outside its buffer")
    return data[start:start + view.byteLength]


def _uri_bytes(uri: str | None, source: Path) -> bytes:
    """The bytes a glTF URI names: a base64 data URI, or a file beside `source` under a plain
    name (never a folder, an absolute path or another scheme)."""
    if not uri:
        raise ValueError(f"{source}: an image or buffer without data")
    if uri.startswith("data:"):
        try:
            return base64.b64decode(uri.split(",", 1)[1], validate=True)
        except (IndexError, binascii.Error):
            raise ValueError(f"{source}: a data URI that is not base64") from None
    name = urllib.parse.unquote(uri)
    if ":" in name or not textures.is_plain(name):
        raise ValueError(f"{source}: texture {name!r} is not a plain file name beside the mesh; "
                         "move the texture beside it and name it without a folder")
    return read_at_most(source.parent / name, MAX_FILE_BYTES, "a glTF buffer or image")
