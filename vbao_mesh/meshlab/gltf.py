"""Baked meshes as glTF 2.0 binaries (.glb), written with pygltflib.

One mesh, one primitive of triangles, one material. The AO texture is the material's
`occlusionTexture` (glTF reads its red channel, linearly) on `TEXCOORD_0`, `texCoord` 0; the
vertex AO is `COLOR_0`, which every viewer multiplies into the base colour. glTF's occlusion
darkens only the indirect (ambient, image-based) light, so a viewer lit by direct lights alone
shows the texture not at all: `into` chooses occlusion, base colour (COLOR_0) or both. three.js up
to r150 reads an aoMap through its second UV set whatever texCoord says; its GLTFLoader copies
TEXCOORD_0 there when the file has no TEXCOORD_1 (r111's source, "Duplicating UVs to support
aoMap"), and from r151 a map reads its texCoord's set, so none is written (one unlike
TEXCOORD_0 would misplace the AO in the older ones). glTF's UVs have v down from the image's
top-left corner: v is flipped on writing.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pygltflib

from .wedges import split_by_uv

INTO = ("occlusion", "base-colour", "both")
DEFAULT_INTO = "both"
LINEAR, LINEAR_MIPMAP_LINEAR, CLAMP_TO_EDGE = 9729, 9987, 33071
ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER = 34962, 34963
MIME_TYPES = {b"\x89PNG\r\n\x1a\n": "image/png", b"\xff\xd8\xff": "image/jpeg"}


@dataclass(frozen=True)
class BaseColour:
    """The input's base colour, kept in a glTF output: factor (R, G, B, A) linear in [0, 1],
    the metallic and roughness factors, and the colour texture's file bytes (PNG or JPEG, on
    the same UVs as the AO) or None."""

    factor: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    metallic: float = 0.0
    roughness: float = 1.0
    image: bytes | None = None


def image_mime_type(data: bytes, what: str) -> str:
    """'image/png' or 'image/jpeg' from the bytes' signature, else ValueError naming `what`:
    glTF takes no other image."""
    for signature, mime in MIME_TYPES.items():
        if data.startswith(signature):
            return mime
    raise ValueError(f"{what}: neither PNG nor JPEG, the only images glTF holds")


def check_into(into: str) -> str:
    """`into` if it is one of INTO, else ValueError."""
    if into not in INTO:
        raise ValueError(f"--into must be one of {', '.join(INTO)}, got {into!r}")
    return into


class _Blob:
    """The binary chunk being built: views aligned to 4 bytes, with their accessors."""

    def __init__(self, gltf: pygltflib.GLTF2) -> None:
        self.gltf = gltf
        self.parts: list[bytes] = []
        self.length = 0

    def view(self, data: bytes, target: int | None = None) -> int:
        self.gltf.bufferViews.append(pygltflib.BufferView(buffer=0, byteOffset=self.length,
                                                          byteLength=len(data), target=target))
        padding = -len(data) % 4
        self.parts.append(data + b"\0" * padding)
        self.length += len(data) + padding
        return len(self.gltf.bufferViews) - 1

    def accessor(self, values: np.ndarray, kind: str, target: int, *,
                 bounds: bool = False) -> int:
        component = (pygltflib.UNSIGNED_INT if values.dtype == np.uint32
                     else pygltflib.FLOAT)
        self.gltf.accessors.append(pygltflib.Accessor(
            bufferView=self.view(np.ascontiguousarray(values).tobytes(), target),
            componentType=component, count=len(values), type=kind,
            min=values.min(axis=0).tolist() if bounds else None,
            max=values.max(axis=0).tolist() if bounds else None))
        return len(self.gltf.accessors) - 1

    def image(self, data: bytes, what: str) -> int:
        self.gltf.images.append(pygltflib.Image(bufferView=self.view(data),
                                                mimeType=image_mime_type(data, what)))
        self.gltf.textures.append(pygltflib.Texture(sampler=0,
                                                    source=len(self.gltf.images) - 1))
        return len(self.gltf.textures) - 1


def glb_bytes(vertices: np.ndarray, faces: np.ndarray, uvs: np.ndarray, texture_png: bytes, *,
              vertex_ao: np.ndarray | None = None, normals: np.ndarray | None = None,
              base_colour: BaseColour | None = None, into: str = DEFAULT_INTO,
              generator: str = "vbao-mesh") -> bytes:
    """A .glb of vertices (N, 3) and faces (F, 3) with wedge UVs (F, 3, 2) in the OBJ
    convention (v up), the AO texture `texture_png` (PNG bytes, aotexture.png_bytes) as
    occlusionTexture and vertex_ao (N,) in [0, 1] as COLOR_0, as `into` asks; normals (N, 3)
    as NORMAL where given. Vertices are split where their corners' UVs differ."""
    check_into(into)
    base_colour = base_colour or BaseColour()
    if into != "occlusion" and vertex_ao is None:
        raise ValueError(f"--into {into} puts the vertex AO in COLOR_0; none was given")
    source, split_faces, vertex_uvs = split_by_uv(faces, uvs)
    gltf = pygltflib.GLTF2(asset=pygltflib.Asset(version="2.0", generator=generator))
    blob = _Blob(gltf)
    attributes = pygltflib.Attributes(
        POSITION=blob.accessor(np.asarray(vertices, np.float32)[source], "VEC3", ARRAY_BUFFER,
                               bounds=True),
        TEXCOORD_0=blob.accessor(np.column_stack([vertex_uvs[:, 0], 1.0 - vertex_uvs[:, 1]])
                                 .astype(np.float32), "VEC2", ARRAY_BUFFER))
    if normals is not None:
        attributes.NORMAL = blob.accessor(np.asarray(normals, np.float32)[source], "VEC3",
                                          ARRAY_BUFFER)
    if into != "occlusion":
        grey = np.clip(np.asarray(vertex_ao, np.float32)[source], 0.0, 1.0)
        attributes.COLOR_0 = blob.accessor(np.repeat(grey[:, None], 3, axis=1), "VEC3",
                                           ARRAY_BUFFER)
    indices = blob.accessor(split_faces.reshape(-1).astype(np.uint32), "SCALAR",
                            ELEMENT_ARRAY_BUFFER)
    gltf.samplers.append(pygltflib.Sampler(magFilter=LINEAR, minFilter=LINEAR_MIPMAP_LINEAR,
                                           wrapS=CLAMP_TO_EDGE, wrapT=CLAMP_TO_EDGE))
    colour_texture = None if base_colour.image is None else pygltflib.TextureInfo(
        index=blob.image(base_colour.image, "the base colour texture"), texCoord=0)
    occlusion = None if into == "base-colour" else pygltflib.OcclusionTextureInfo(
        index=blob.image(texture_png, "the AO texture"), texCoord=0, strength=1.0)
    gltf.materials.append(pygltflib.Material(
        name="vbao-ao", occlusionTexture=occlusion, doubleSided=True,
        pbrMetallicRoughness=pygltflib.PbrMetallicRoughness(
            baseColorFactor=[float(c) for c in base_colour.factor],
            metallicFactor=float(base_colour.metallic),
            roughnessFactor=float(base_colour.roughness), baseColorTexture=colour_texture)))
    gltf.meshes.append(pygltflib.Mesh(primitives=[pygltflib.Primitive(
        attributes=attributes, indices=indices, material=0, mode=pygltflib.TRIANGLES)]))
    gltf.nodes.append(pygltflib.Node(mesh=0))
    gltf.scenes.append(pygltflib.Scene(nodes=[0]))
    gltf.scene = 0
    data = b"".join(blob.parts)
    gltf.buffers.append(pygltflib.Buffer(byteLength=len(data)))
    gltf.set_binary_blob(data)
    return b"".join(gltf.save_to_bytes())
