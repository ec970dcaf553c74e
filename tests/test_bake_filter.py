"""The pymeshlab bake (`MeshSet.compute_texmap_by_viewpoint_ambient_occlusion`): the baked mesh
is a new layer holding the texture, so that `save_current_mesh` writes the texture with the
mesh; the mesh baked stays as it was; a bad option changes nothing."""
from __future__ import annotations

import numpy as np
import pymeshlab
import pytest

import vbao_mesh
from test_bake_cli import ground_obj, textured_obj
from vbao_mesh.meshlab.aotexture import png_levels

QUICK = dict(size=32, viewpoints=12, resolution=(64, 48))


@pytest.fixture
def meshset(tmp_path) -> pymeshlab.MeshSet:
    meshset = pymeshlab.MeshSet()
    meshset.load_new_mesh(str(textured_obj(tmp_path, "colour.png")))
    return meshset


def test_save_current_mesh_writes_the_baked_texture_beside_the_mesh(tmp_path, meshset):
    before = meshset.current_mesh()
    uvs = before.wedge_tex_coord_matrix().reshape(-1, 3, 2).copy()
    report = meshset.compute_texmap_by_viewpoint_ambient_occlusion(**QUICK)
    assert meshset.mesh_number() == 2 and report["mesh_id"] == meshset.current_mesh().id()
    baked = meshset.current_mesh()
    assert list(baked.textures()) == ["ao.png"]
    assert np.array_equal(baked.wedge_tex_coord_matrix().reshape(-1, 3, 2), uvs)  # kept
    out = tmp_path / "saved"
    out.mkdir()
    meshset.save_current_mesh(str(out / "cube.obj"))
    assert "map_Kd ao.png" in (out / "cube.obj.mtl").read_text()
    vertices = meshset.mesh(0).vertex_matrix()
    expected = vbao_mesh.bake(vertices, meshset.mesh(0).face_matrix(), uvs=uvs, **QUICK)
    assert np.array_equal(png_levels((out / "ao.png").read_bytes(), "t"),
                          np.round(255 * expected.texture) / 255)
    assert report["texels"] == 32 * 32 and report["overlap_share"] == 0.0


def test_the_filter_bakes_with_orthographic_views_unless_told_otherwise(tmp_path):
    """The bake filter's views are compute's default, orthographic; orthographic=False bakes
    the paper's perspective texture."""
    meshset = pymeshlab.MeshSet()
    meshset.load_new_mesh(str(ground_obj(tmp_path)))
    mesh = meshset.current_mesh()
    vertices, faces = mesh.vertex_matrix().copy(), mesh.face_matrix().copy()
    uvs = mesh.wedge_tex_coord_matrix().reshape(-1, 3, 2).copy()
    expected = {flag: np.round(255 * vbao_mesh.bake(vertices, faces, uvs=uvs, orthographic=flag,
                                                    **QUICK).texture) / 255
                for flag in (True, False)}
    assert not np.array_equal(expected[True], expected[False])
    for asked, orthographic in (({}, True), (dict(orthographic=False), False)):
        meshset.set_current_mesh(0)
        meshset.compute_texmap_by_viewpoint_ambient_occlusion(**QUICK, **asked)
        out = tmp_path / f"{orthographic}"
        out.mkdir()
        meshset.save_current_mesh(str(out / "cube.obj"))
        assert np.array_equal(png_levels((out / "ao.png").read_bytes(), "t"),
                              expected[orthographic])


def test_the_filter_takes_the_measure(tmp_path, meshset):
    """measure="visibility" bakes the texels' formula (8), as vbao_mesh.bake does."""
    uvs = meshset.current_mesh().wedge_tex_coord_matrix().reshape(-1, 3, 2).copy()
    meshset.compute_texmap_by_viewpoint_ambient_occlusion(measure="visibility", **QUICK)
    meshset.save_current_mesh(str(tmp_path / "baked.obj"))
    first = meshset.mesh(0)
    expected = vbao_mesh.bake(first.vertex_matrix(), first.face_matrix(), uvs=uvs, **QUICK,
                              measure="visibility")
    assert np.array_equal(png_levels((tmp_path / "ao.png").read_bytes(), "t"),
                          np.round(255 * expected.texture) / 255)


def test_the_mesh_baked_stays_as_it_was(meshset):
    first = meshset.current_mesh()
    vertices, faces = first.vertex_matrix().copy(), first.face_matrix().copy()
    names = list(first.textures())
    meshset.compute_texmap_by_viewpoint_ambient_occlusion(**QUICK)
    again = meshset.mesh(0)
    assert np.array_equal(again.vertex_matrix(), vertices)
    assert np.array_equal(again.face_matrix(), faces) and list(again.textures()) == names


def test_a_mesh_without_uvs_is_unwrapped_and_saved_as_a_ply_with_its_texture(tmp_path):
    meshset = pymeshlab.MeshSet()
    meshset.load_new_mesh(str(vbao_mesh.meshlab.meshfile.default_mesh_path()))
    meshset.meshing_decimation_quadric_edge_collapse(targetfacenum=1000)
    meshset.compute_texmap_by_viewpoint_ambient_occlusion(
        textname="dragon-ao.png", **{**QUICK, "size": 256, "padding": 2})
    meshset.save_current_mesh(str(tmp_path / "dragon.ply"))
    header = (tmp_path / "dragon.ply").read_bytes()[:400]
    assert b"comment TextureFile dragon-ao.png" in header
    assert (tmp_path / "dragon-ao.png").is_file()


@pytest.mark.parametrize("options, said", [
    (dict(textname="../ao.png"), "plain file name"), (dict(textname="ao.jpg"), ".png"),
    (dict(size=0), "size"), (dict(uv="old"), "uv"), (dict(measure="vis"), "measure")])
def test_a_bad_option_changes_nothing(meshset, options, said):
    with pytest.raises(ValueError, match=said):
        meshset.compute_texmap_by_viewpoint_ambient_occlusion(**{**QUICK, **options})
    assert meshset.mesh_number() == 1
