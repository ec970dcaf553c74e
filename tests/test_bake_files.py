"""Bake outputs as files (docs/bake.md): the PNG stores AO linearly at 8 or 16 bits, the .glb
holds the texture as its occlusion and the vertex AO as COLOR_0 and loads in trimesh and
pymeshlab, the .obj opens in pymeshlab with its texture, and nothing is written outside what
OUTPUT names. Every texture here is an array the test makes: these are round trips of the
writers, not of the bake."""
from __future__ import annotations

import io
import json
import struct

import numpy as np
import pymeshlab
import pytest
import trimesh
from PIL import Image

import shapes
from vbao_mesh.meshlab import aotexture, baked, gltf
from vbao_mesh.meshlab.wedges import split_by_uv

CORNERS = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])


def charted_cube() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """shapes.cube with each side its own chart, a cell of a 3 x 2 atlas: every vertex meets
    three sides with three different UVs."""
    vertices, faces = shapes.cube()
    cells = np.array([[s % 3, s // 3] for s in range(6)], dtype=np.float64)
    quad = (cells[:, None, :] + 0.1 + 0.8 * CORNERS[None]) / np.array([3.0, 2.0])  # (6, 4, 2)
    uvs = np.stack([quad[:, [0, 1, 2]], quad[:, [0, 2, 3]]], axis=1).reshape(12, 3, 2)
    return vertices, faces, uvs


def made_texture(height: int = 24, width: int = 36) -> np.ndarray:
    """A texture of distinct values: a ramp along rows and columns, in [0, 1]."""
    rows, columns = np.mgrid[0:height, 0:width]
    return (rows * width + columns) / (height * width - 1)


def png_chunks(data: bytes) -> list[tuple[bytes, bytes]]:
    """(type, payload) of every chunk of the PNG `data`, read by hand (no image library)."""
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    chunks, position = [], 8
    while position < len(data):
        length, kind = struct.unpack(">I4s", data[position:position + 8])
        chunks.append((kind, data[position + 8:position + 8 + length]))
        position += 12 + length
    return chunks


def baked_cube(**overrides) -> baked.BakedMesh:
    vertices, faces, uvs = charted_cube()
    fields = dict(vertices=vertices, faces=faces, uvs=uvs, texture=made_texture(),
                  vertex_ao=np.linspace(0.0, 1.0, len(vertices)))
    return baked.BakedMesh(**(fields | overrides))


def glb_json(data: bytes) -> dict:
    """The JSON chunk of a .glb, read by hand from its 12-byte header and first chunk."""
    magic, version, length = struct.unpack("<4sII", data[:12])
    assert (magic, version, length) == (b"glTF", 2, len(data))
    chunk_length, kind = struct.unpack("<I4s", data[12:20])
    assert kind == b"JSON"
    return json.loads(data[20:20 + chunk_length])


def glb_image(data: bytes, document: dict, texture: int) -> bytes:
    """The bytes of the image a texture index names, from the .glb's binary chunk."""
    json_length = struct.unpack("<I", data[12:16])[0]
    binary = data[20 + json_length + 8:]
    view = document["bufferViews"][document["images"][document["textures"][texture]["source"]]
                                   ["bufferView"]]
    return binary[view.get("byteOffset", 0):view.get("byteOffset", 0) + view["byteLength"]]


# --- the PNG ------------------------------------------------------------------------------------

def test_an_8_bit_png_stores_round_255_ao_linearly_with_no_colour_space_chunk():
    texture = made_texture()
    data = aotexture.png_bytes(texture, 8)
    chunks = png_chunks(data)
    width, height, depth, colour_type = struct.unpack(">IIBB", chunks[0][1][:10])
    assert (width, height, depth, colour_type) == (36, 24, 8, 0)   # grey, 8 bits
    assert not {kind for kind, _ in chunks} & set(aotexture.COLOUR_CHUNKS)
    stored = np.asarray(Image.open(io.BytesIO(data)))
    assert np.array_equal(stored, np.round(255 * texture))   # no transfer curve: byte = 255 AO
    assert np.array_equal(aotexture.png_levels(data, "t"), np.round(255 * texture) / 255)


def test_a_16_bit_png_keeps_every_one_of_its_65536_levels():
    texture = np.arange(65536, dtype=np.float64).reshape(256, 256) / 65535
    data = aotexture.png_bytes(texture, 16)
    width, height, depth, colour_type = struct.unpack(">IIBB", png_chunks(data)[0][1][:10])
    assert (width, height, depth, colour_type) == (256, 256, 16, 0)
    stored = np.asarray(Image.open(io.BytesIO(data))).astype(np.int64)
    assert np.array_equal(stored.ravel(), np.arange(65536))
    assert np.array_equal(aotexture.png_levels(data, "t"), texture)


@pytest.mark.parametrize("bits", [0, 4, 12, 32])
def test_a_png_of_other_than_8_or_16_bits_is_refused(bits):
    with pytest.raises(ValueError, match="8 or 16"):
        aotexture.png_bytes(made_texture(), bits)


def test_reading_a_texture_refuses_what_is_no_image_and_an_image_too_large_to_decode():
    with pytest.raises(ValueError, match="not a readable image"):
        aotexture.png_levels(b"\x89PNG\r\n\x1a\n garbage", "t.png")
    # a 2^15 x 2^15 header: 2^30 texels, refused from the header alone
    header = bytearray(aotexture.png_bytes(np.zeros((1, 1))))
    header[16:24] = struct.pack(">II", 1 << 15, 1 << 15)
    with pytest.raises(ValueError, match="more than|not a readable"):
        aotexture.png_levels(bytes(header), "huge.png")


# --- splitting vertices at seams ------------------------------------------------------------------

def test_splitting_keeps_every_corner_and_shares_a_vertex_exactly_where_uvs_agree():
    vertices, faces, uvs = charted_cube()
    source, split_faces, vertex_uvs = split_by_uv(faces, uvs)
    assert len(source) == 24   # each of the 8 corners of the cube in 3 charts
    assert np.array_equal(source[split_faces], faces)              # same positions
    assert np.array_equal(vertex_uvs[split_faces], uvs)             # same UVs, corner by corner
    pairs = {(int(v), tuple(uv)) for v, uv in zip(source, vertex_uvs)}
    assert len(pairs) == len(source)                               # no two alike


def test_a_mesh_without_seams_keeps_its_vertices_in_their_order():
    vertices, faces = shapes.planar_grid(4)
    uvs = vertices[faces][..., :2] + 0.5
    source, split_faces, _ = split_by_uv(faces, uvs)
    assert np.array_equal(source, np.arange(len(vertices)))
    assert np.array_equal(split_faces, faces)


def test_minus_zero_and_zero_are_one_uv():
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    uvs = np.array([[[-0.0, 0.0], [1, 0], [1, 1]], [[0.0, -0.0], [1, 1], [0, 1]]])
    assert len(split_by_uv(faces, uvs)[0]) == 4


# --- the .glb -----------------------------------------------------------------------------------

def test_the_glb_holds_the_texture_as_occlusion_on_texcoord_0_and_the_vertex_ao_as_colour_0(
        tmp_path):
    mesh = baked_cube()
    written = baked.write_baked(tmp_path / "cube.glb", mesh)
    assert written == [tmp_path / "cube.glb"] and sorted(tmp_path.iterdir()) == written
    data = written[0].read_bytes()
    document = glb_json(data)
    assert document["asset"]["version"] == "2.0"
    material = document["materials"][0]
    assert material["occlusionTexture"]["texCoord"] == 0
    primitive = document["meshes"][0]["primitives"][0]
    assert {"POSITION", "TEXCOORD_0", "COLOR_0"} <= set(primitive["attributes"])
    assert "TEXCOORD_1" not in primitive["attributes"]
    image = glb_image(data, document, material["occlusionTexture"]["index"])
    assert np.array_equal(aotexture.png_levels(image, "t"), np.round(255 * mesh.texture) / 255)
    sampler = document["samplers"][0]
    assert sampler["wrapS"] == sampler["wrapT"] == gltf.CLAMP_TO_EDGE
    assert material["pbrMetallicRoughness"]["metallicFactor"] == 0.0  # a diffuse surface


def test_trimesh_reads_the_glb_back_positions_uvs_occlusion_and_colours(tmp_path):
    mesh = baked_cube()
    path = baked.write_baked(tmp_path / "cube.glb", mesh)[0]
    loaded = next(iter(trimesh.load(path, process=False).geometry.values()))
    source, split_faces, vertex_uvs = split_by_uv(mesh.faces, mesh.uvs)
    assert np.allclose(loaded.vertices, mesh.vertices[source], atol=1e-7)
    assert np.array_equal(loaded.faces, split_faces)
    assert np.allclose(loaded.visual.uv, vertex_uvs, atol=1e-7)    # v flipped back by trimesh
    occlusion = np.asarray(loaded.visual.material.occlusionTexture)
    assert np.array_equal(occlusion, np.round(255 * mesh.texture))
    colours = loaded.visual.vertex_attributes["color"]
    assert np.allclose(np.asarray(colours)[:, 0] / (255 if colours.dtype == np.uint8 else 1),
                       mesh.vertex_ao[source], atol=1 / 255)


def test_pymeshlab_reads_the_glb_with_the_same_wedge_uvs(tmp_path):
    mesh = baked_cube()
    path = baked.write_baked(tmp_path / "cube.glb", mesh)[0]
    meshset = pymeshlab.MeshSet()
    meshset.load_new_mesh(str(path))
    loaded = meshset.current_mesh()
    assert loaded.face_number() == 12
    wedges = loaded.wedge_tex_coord_matrix().reshape(12, 3, 2)
    assert np.allclose(wedges, mesh.uvs, atol=1e-7)


@pytest.mark.parametrize("into, occlusion, colour", [
    ("occlusion", True, False), ("base-colour", False, True), ("both", True, True)])
def test_into_chooses_the_occlusion_texture_the_vertex_colours_or_both(tmp_path, into,
                                                                       occlusion, colour):
    path = baked.write_baked(tmp_path / "cube.glb", baked_cube(), into=into)[0]
    document = glb_json(path.read_bytes())
    assert ("occlusionTexture" in document["materials"][0]) == occlusion
    assert ("COLOR_0" in document["meshes"][0]["primitives"][0]["attributes"]) == colour
    assert len(document.get("images", [])) == occlusion


def test_the_input_base_colour_texture_and_factors_are_kept_byte_for_byte(tmp_path):
    colour = io.BytesIO()
    Image.new("RGB", (8, 8), (200, 30, 60)).save(colour, format="JPEG")
    kept = gltf.BaseColour(factor=(0.5, 0.25, 1.0, 1.0), metallic=0.3, roughness=0.6,
                           image=colour.getvalue())
    data = baked.write_baked(tmp_path / "cube.glb", baked_cube(base_colour=kept))[0].read_bytes()
    document = glb_json(data)
    pbr = document["materials"][0]["pbrMetallicRoughness"]
    assert pbr["baseColorFactor"] == [0.5, 0.25, 1.0, 1.0]
    assert (pbr["metallicFactor"], pbr["roughnessFactor"]) == (0.3, 0.6)
    assert pbr["baseColorTexture"]["texCoord"] == 0
    assert glb_image(data, document, pbr["baseColorTexture"]["index"]) == colour.getvalue()
    texture = document["textures"][pbr["baseColorTexture"]["index"]]
    assert document["images"][texture["source"]]["mimeType"] == "image/jpeg"


def test_a_base_colour_image_that_is_neither_png_nor_jpeg_is_refused(tmp_path):
    bad = gltf.BaseColour(image=b"GIF89a....")
    with pytest.raises(ValueError, match="neither PNG nor JPEG"):
        baked.write_baked(tmp_path / "cube.glb", baked_cube(base_colour=bad))
    assert list(tmp_path.iterdir()) == []


# --- the .obj and the .png ------------------------------------------------------------------------

def test_the_obj_opens_in_pymeshlab_with_its_ao_texture_loaded_on_the_same_uvs(tmp_path):
    mesh = baked_cube()
    written = baked.write_baked(tmp_path / "cube.obj", mesh, bits=16)
    names = {"cube.obj", "cube.obj.mtl", "cube-ao.png"}
    assert {path.name for path in written} == names == {p.name for p in tmp_path.iterdir()}
    assert "map_Kd cube-ao.png" in (tmp_path / "cube.obj.mtl").read_text()
    meshset = pymeshlab.MeshSet()
    meshset.load_new_mesh(str(tmp_path / "cube.obj"))
    loaded = meshset.current_mesh()
    assert list(loaded.textures()) == ["cube-ao.png"]   # MeshLab found and loaded it
    assert loaded.vertex_number() == 8                   # OBJ keeps seams in its wedges
    assert np.allclose(loaded.wedge_tex_coord_matrix().reshape(12, 3, 2), mesh.uvs, atol=1e-12)
    # MeshLab holds the image it shows: the texture, row 0 the top
    loaded.texture("cube-ao.png").save(str(tmp_path / "shown.png"))
    shown = aotexture.png_levels((tmp_path / "shown.png").read_bytes(), "shown")
    assert np.allclose(shown, mesh.texture, atol=0.5 / 255)
    texture = aotexture.png_levels((tmp_path / "cube-ao.png").read_bytes(), "t")
    assert np.array_equal(texture, np.round(65535 * mesh.texture) / 65535)


def test_a_png_output_is_the_texture_alone(tmp_path):
    mesh = baked_cube()
    written = baked.write_baked(tmp_path / "ao.png", mesh)
    assert written == [tmp_path / "ao.png"] == list(tmp_path.iterdir())
    assert np.array_equal(aotexture.png_levels(written[0].read_bytes(), "t"),
                          np.round(255 * mesh.texture) / 255)


@pytest.mark.parametrize("name", ["cube.ply", "cube", "cube.stl"])
def test_a_bake_writes_no_other_format(tmp_path, name):
    with pytest.raises(ValueError, match="a bake writes"):
        baked.write_baked(tmp_path / name, baked_cube())
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("name", ["cube.obj", "cube.png"])
def test_into_is_refused_for_outputs_other_than_glb(tmp_path, name):
    with pytest.raises(ValueError, match="--into"):
        baked.write_baked(tmp_path / name, baked_cube(), into="occlusion")
    assert list(tmp_path.iterdir()) == []


# --- file rules ---------------------------------------------------------------------------------

def test_an_existing_companion_texture_is_never_replaced_without_force(tmp_path):
    (tmp_path / "cube-ao.png").write_bytes(b"someone else's")
    with pytest.raises(ValueError, match="cube-ao.png exists; use --force"):
        baked.write_baked(tmp_path / "cube.obj", baked_cube())
    assert (tmp_path / "cube-ao.png").read_bytes() == b"someone else's"
    assert {p.name for p in tmp_path.iterdir()} == {"cube-ao.png"}
    baked.write_baked(tmp_path / "cube.obj", baked_cube(), force=True)
    assert (tmp_path / "cube-ao.png").read_bytes().startswith(b"\x89PNG")


def test_an_existing_material_file_is_never_replaced_without_force(tmp_path):
    (tmp_path / "cube.obj.mtl").write_text("newmtl theirs\n")
    with pytest.raises(ValueError, match="cube.obj.mtl exists"):
        baked.write_baked(tmp_path / "cube.obj", baked_cube())
    assert (tmp_path / "cube.obj.mtl").read_text() == "newmtl theirs\n"


def test_a_companion_that_would_replace_an_input_is_refused_even_with_force(tmp_path):
    source = tmp_path / "cube-ao.png"
    source.write_bytes(b"the input")
    for force in (False, True):
        with pytest.raises(ValueError, match="would replace an input"):
            baked.write_baked(tmp_path / "cube.obj", baked_cube(), inputs=[source], force=force)
    assert source.read_bytes() == b"the input"
    assert [p.name for p in tmp_path.iterdir()] == ["cube-ao.png"]


def test_a_companion_that_is_a_link_is_refused_and_its_target_untouched(tmp_path):
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    (tmp_path / "cube-ao.png").symlink_to(victim)
    for force in (False, True):
        with pytest.raises(ValueError, match="link"):
            baked.write_baked(tmp_path / "cube.obj", baked_cube(), force=force)
    assert victim.read_text() == "precious" and (tmp_path / "cube-ao.png").is_symlink()


def test_a_failed_write_leaves_nothing_behind(tmp_path):
    bad = baked_cube(texture=np.full((4, 4), np.nan))
    with pytest.raises(ValueError, match="finite"):
        baked.write_baked(tmp_path / "cube.obj", bad)
    assert list(tmp_path.iterdir()) == []
