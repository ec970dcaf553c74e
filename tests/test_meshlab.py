"""The pymeshlab filter (SPEC §6): what lands in the mesh, and that nothing else changes."""
from pathlib import Path

import numpy as np
import pymeshlab
import pytest
import scipy.stats

import shapes
import vbao_mesh
import vbao_mesh.applications.saliency
from vbao_mesh import meshlab
from vbao_mesh.meshlab.meshfile import default_mesh_path, load_meshset, mesh_arrays

FAST = dict(viewpoints=42, resolution=(320, 240))
TEXTURED = Path(pymeshlab.__file__).parent / "tests" / "sample_meshes" / "bunny10k_textured.obj"


@pytest.fixture(scope="module")
def dragon_run():
    meshset = load_meshset(default_mesh_path())
    vertices, faces = (a.copy() for a in mesh_arrays(meshset.current_mesh()))
    report = meshset.compute_scalar_by_viewpoint_ambient_occlusion(**FAST, smoothing=3)
    return meshset, report, vbao_mesh.compute(vertices, faces, **FAST)


def test_face_quality_attributes_vertex_quality_and_colour_follow_the_spec(dragon_run):
    meshset, report, result = dragon_run
    mesh = meshset.current_mesh()
    pmi = np.nan_to_num(result.pmi, nan=0.0)
    np.testing.assert_allclose(mesh.face_scalar_array(), pmi, rtol=1e-6)
    np.testing.assert_allclose(mesh.face_custom_scalar_attribute_array("pmi"), pmi, rtol=1e-12)
    np.testing.assert_allclose(mesh.face_custom_scalar_attribute_array("ao"), result.ao_face)
    np.testing.assert_array_equal(mesh.face_custom_scalar_attribute_array("unseen"), ~result.seen)
    ao = result.ao_vertex(smooth=3)
    np.testing.assert_allclose(mesh.vertex_scalar_array(), ao, atol=1e-6)
    grey = np.floor(mesh.vertex_scalar_array() * 255 + 1e-9) / 255
    colour = mesh.vertex_color_matrix()
    np.testing.assert_allclose(colour[:, :3], np.repeat(grey[:, None], 3, axis=1), atol=1.01 / 255)
    np.testing.assert_array_equal(colour[:, 3], 1.0)


def test_the_filter_reports_like_a_measuring_filter(dragon_run):
    _, report, result = dragon_run
    assert report["mutual_information"] == pytest.approx(result.mi)
    assert report["best_viewpoint"] == result.best_view
    assert report["unseen_faces"] == result.unseen_faces and report["faces"] == 10000
    assert report["viewpoints"] == 42 and report["seconds"] > 0


def test_the_filter_is_also_callable_as_apply():
    meshset = load_meshset(default_mesh_path())
    report = meshlab.apply(meshset, viewpoints=12, resolution=(64, 48), colorize=False)
    assert report["viewpoints"] == 12 and not meshset.current_mesh().has_vertex_color()


def test_uvs_texture_and_normals_survive_and_other_meshes_stay_untouched():
    meshset = pymeshlab.MeshSet()
    meshset.load_new_mesh(str(default_mesh_path()))
    bystander = meshset.current_mesh()
    before = bystander.vertex_matrix().copy(), bystander.face_matrix().copy()
    meshset.load_new_mesh(str(TEXTURED))
    mesh = meshset.current_mesh()
    uv, normals, geometry = (mesh.wedge_tex_coord_matrix().copy(),
                             mesh.vertex_normal_matrix().copy(), mesh.vertex_matrix().copy())
    meshset.compute_scalar_by_viewpoint_ambient_occlusion(**FAST)
    np.testing.assert_array_equal(mesh.wedge_tex_coord_matrix(), uv)
    np.testing.assert_array_equal(mesh.vertex_normal_matrix(), normals)
    np.testing.assert_array_equal(mesh.vertex_matrix(), geometry)
    assert list(mesh.textures()) == ["TextureDouble_A.png"]
    other = meshset.mesh(0)
    np.testing.assert_array_equal(other.vertex_matrix(), before[0])
    np.testing.assert_array_equal(other.face_matrix(), before[1])
    assert not other.has_vertex_scalar() and not other.has_vertex_color()


def test_running_twice_updates_the_attributes():
    meshset = load_meshset(default_mesh_path())
    meshset.compute_scalar_by_viewpoint_ambient_occlusion(viewpoints=12, resolution=(64, 48))
    first = meshset.current_mesh().face_custom_scalar_attribute_array("pmi").copy()
    meshset.compute_scalar_by_viewpoint_ambient_occlusion(viewpoints=162, resolution=(320, 240))
    second = meshset.current_mesh().face_custom_scalar_attribute_array("pmi")
    assert not np.allclose(first, second)
    np.testing.assert_allclose(meshset.current_mesh().face_scalar_array(), second, rtol=1e-6)


def test_meshlab_classic_ambient_occlusion_agrees_with_ours(model_path):
    """Both measure visibility: MeshLab's ray-counted AO and ours rank vertices alike."""
    meshset = load_meshset(model_path("dragon.ply"))
    meshset.compute_scalar_ambient_occlusion(rays=64)
    classic = meshset.current_mesh().vertex_scalar_array().copy()
    meshset.compute_scalar_by_viewpoint_ambient_occlusion(viewpoints=162, resolution=(640, 480))
    ours = meshset.current_mesh().vertex_scalar_array()
    # measured 0.7546 (deterministic: MeshLab's 64 ray directions are fixed); a change in either
    # map that moves the rank correlation by more than 0.02 deserves a look (dropping the
    # vertex smoothing moves it to 0.783)
    assert scipy.stats.spearmanr(classic, ours).statistic == pytest.approx(0.755, abs=0.02)


def test_bad_smoothing_is_refused_before_anything_changes():
    meshset = load_meshset(default_mesh_path())
    with pytest.raises(ValueError, match="smoothing"):
        meshset.compute_scalar_by_viewpoint_ambient_occlusion(viewpoints=12, smoothing=-1,
                                                              resolution=(64, 48))


def test_importance_colour_and_saliency_reach_the_mesh(tmp_path):
    plain = load_meshset(default_mesh_path())
    plain.compute_scalar_by_viewpoint_ambient_occlusion(**FAST)
    everywhere = load_meshset(default_mesh_path())
    white = np.full((42, 3), 0.6)
    everywhere.compute_scalar_by_viewpoint_ambient_occlusion(**FAST, importance="all", colour=white)
    a, b = plain.current_mesh(), everywhere.current_mesh()
    np.testing.assert_allclose(b.face_scalar_array(), a.face_scalar_array(), rtol=1e-9)
    np.testing.assert_allclose(b.vertex_color_matrix(), a.vertex_color_matrix(), atol=1.01 / 255)
    vertices, faces = mesh_arrays(a)
    result = vbao_mesh.compute(vertices, faces, **FAST)
    np.testing.assert_allclose(a.face_custom_scalar_attribute_array("saliency"),
                               vbao_mesh.applications.saliency.polygonal_saliency(result))
    lit = load_meshset(default_mesh_path())
    lit.compute_scalar_by_viewpoint_ambient_occlusion(**FAST, importance="best:2")
    assert not np.allclose(lit.current_mesh().face_scalar_array(), a.face_scalar_array())


def test_select_unseen_selects_exactly_the_faces_no_view_sees():
    outer, faces = shapes.cube(4.0)
    inner, _ = shapes.cube(1.0)
    meshset = pymeshlab.MeshSet()
    meshset.add_mesh(pymeshlab.Mesh(np.vstack([outer, inner]), np.vstack([faces, faces + 8])))
    report = meshset.compute_scalar_by_viewpoint_ambient_occlusion(**FAST, select_unseen=True)
    selected = meshset.current_mesh().face_selection_array()
    assert report["unseen_faces"] == 12
    np.testing.assert_array_equal(selected, np.arange(24) >= 12)
