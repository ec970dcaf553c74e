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
from vbao_mesh.meshlab.meshfile import (default_mesh_path, load_meshset, mesh_arrays,
                                        read_arrays)

FAST = dict(viewpoints=42, resolution=(320, 240))
SAMPLES = Path(pymeshlab.__file__).parent / "tests" / "sample_meshes"
TEXTURED = SAMPLES / "bunny10k_textured.obj"
AIRPLANE = SAMPLES / "colored_airplane.ply"


@pytest.fixture(scope="module")
def dragon_run():
    meshset = load_meshset(default_mesh_path())
    vertices, faces = (a.copy() for a in mesh_arrays(meshset.current_mesh()))
    report = meshset.compute_scalar_by_viewpoint_ambient_occlusion(**FAST, smoothing=3)
    return meshset, report, vbao_mesh.compute(vertices, faces, **FAST)


def test_face_quality_attributes_vertex_quality_and_colour_follow_the_spec(dragon_run):
    meshset, report, result = dragon_run
    mesh = meshset.current_mesh()
    pmi = np.where(result.seen, result.pmi, np.nanmax(result.pmi))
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


def test_unseen_faces_sit_at_the_largest_seen_pmi_never_open():
    """The inner box of two nested ones, which no view sees, gets the most occluded face quality
    (the largest seen PMI), AO 0 and the `unseen` mark."""
    meshset = pymeshlab.MeshSet()
    meshset.add_mesh(pymeshlab.Mesh(*shapes.nested_cubes()))
    meshset.compute_scalar_by_viewpoint_ambient_occlusion(**FAST)
    mesh = meshset.current_mesh()
    quality, hidden = mesh.face_scalar_array(), np.arange(12, 24)
    np.testing.assert_array_equal(mesh.face_custom_scalar_attribute_array("unseen"),
                                  np.isin(np.arange(24), hidden))
    np.testing.assert_array_equal(quality[hidden], quality[:12].max())
    np.testing.assert_array_equal(mesh.face_custom_scalar_attribute_array("ao")[hidden], 0.0)


def test_the_filter_reports_like_a_measuring_filter(dragon_run):
    _, report, result = dragon_run
    assert report["mutual_information"] == pytest.approx(result.mi)
    assert report["best_viewpoint"] == result.best_view
    assert report["unseen_faces"] == result.unseen_faces and report["faces"] == 10000
    assert report["viewpoints"] == 42 and report["seconds"] > 0


def test_the_filter_lists_its_parameters_and_help_shows_them(capsys):
    meshlab.print_parameter_list()
    listing = capsys.readouterr().out
    assert listing.startswith(f"{meshlab.FILTER_METHOD} filter - list of parameter names:")
    for line in ("\tclip : (float, float) = (2.0, 98.0)", "\tface_quality : str = 'pmi'",
                 "\tvertex_colour : str = 'grey'", "\tunseen_colour : Color"):
        assert line in listing
    method = pymeshlab.MeshSet.compute_scalar_by_viewpoint_ambient_occlusion
    assert "clip : (float, float)" in method.__doc__


@pytest.mark.parametrize("options, message", [
    (dict(orthographic="yes"), "orthographic must be True or False"),
    (dict(resolution=1280), "resolution must be \\(width, height\\)"),
    (dict(resolution=(320.5, 240)), "resolution width must be a whole number"),
    (dict(viewpoints="42"), "viewpoints must be a whole number"),
    (dict(smoothing=True), "smoothing must be 0 to 100 passes"),
    (dict(distance="far"), "distance must be a number"),
    (dict(clip=(50, 10)), "clip"),
    (dict(face_quality="PMI"), "face_quality must be one of 'pmi', 'ao'"),
    (dict(vertex_colour="gray"), "vertex_colour must be one of"),
    (dict(unseen_colour=(300, 0, 0)), "unseen_colour must be a pymeshlab.Color"),
    (dict(colorize=True, vertex_colour="keep"), "contradicts"),
    (dict(colourize=True), "unknown option 'colourize'"),
])
def test_wrong_types_and_values_raise_value_error_before_anything_changes(options, message):
    meshset = load_meshset(default_mesh_path())
    with pytest.raises(ValueError, match=message):
        meshset.compute_scalar_by_viewpoint_ambient_occlusion(**{**FAST, **options})
    assert not meshset.current_mesh().has_vertex_scalar()


def test_pymeshlab_value_types_are_taken_as_the_stock_filters_take_them():
    """PureValue is a distance in mesh units, PercentageValue a percentage of the bounding-box
    diagonal; pymeshlab.Color a colour."""
    vertices, faces = read_arrays(default_mesh_path())
    centre, radius = vbao_mesh.bounding_sphere(vertices, faces)
    diagonal = np.linalg.norm(vertices.max(axis=0) - vertices.min(axis=0))
    reference = load_meshset(default_mesh_path())
    reference.compute_scalar_by_viewpoint_ambient_occlusion(viewpoints=12, resolution=(64, 48),
                                                            distance=1.5)
    for distance in (pymeshlab.PureValue(1.5 * radius),
                     pymeshlab.PercentageValue(150.0 * radius / diagonal)):
        meshset = load_meshset(default_mesh_path())
        meshset.compute_scalar_by_viewpoint_ambient_occlusion(
            viewpoints=12, resolution=(64, 48), distance=distance, mark_unseen=True,
            unseen_colour=pymeshlab.Color(0, 255, 0, 255))
        np.testing.assert_allclose(meshset.current_mesh().face_scalar_array(),
                                   reference.current_mesh().face_scalar_array(), rtol=1e-6)


def test_the_filter_is_also_callable_as_apply():
    meshset = load_meshset(default_mesh_path())
    report = meshlab.apply(meshset, viewpoints=12, resolution=(64, 48), vertex_colour="keep")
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
    """Both measure how open a vertex is: MeshLab's ray-counted AO and ours rank the dragon's
    vertices alike, a rank correlation of at least 0.65 (unrelated maps give about 0; both
    smooth over neighbours differently, so not 1)."""
    meshset = load_meshset(model_path("dragon.ply"))
    meshset.compute_scalar_ambient_occlusion(rays=64)
    classic = meshset.current_mesh().vertex_scalar_array().copy()
    meshset.compute_scalar_by_viewpoint_ambient_occlusion(viewpoints=162, resolution=(640, 480))
    ours = meshset.current_mesh().vertex_scalar_array()
    assert scipy.stats.spearmanr(classic, ours).statistic >= 0.65


def test_bad_smoothing_is_refused_before_anything_changes():
    meshset = load_meshset(default_mesh_path())
    with pytest.raises(ValueError, match="smoothing"):
        meshset.compute_scalar_by_viewpoint_ambient_occlusion(viewpoints=12, smoothing=-1,
                                                              resolution=(64, 48))


def test_importance_colour_and_saliency_reach_the_mesh(tmp_path):
    plain = load_meshset(default_mesh_path())
    plain.compute_scalar_by_viewpoint_ambient_occlusion(**FAST, saliency=True)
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
    with pytest.raises(Exception, match="saliency"):  # computed only when asked for
        everywhere.current_mesh().face_custom_scalar_attribute_array("saliency")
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


def hidden_cube_meshset() -> pymeshlab.MeshSet:
    """A box with a cube inside it: the inner cube's 12 faces are seen by no view."""
    outer, faces = shapes.cube(4.0)
    inner, _ = shapes.cube(1.0)
    meshset = pymeshlab.MeshSet()
    meshset.add_mesh(pymeshlab.Mesh(np.vstack([outer, inner]), np.vstack([faces, faces + 8])))
    return meshset


@pytest.mark.parametrize("face_quality", ["pmi", "ao"])
def test_unseen_faces_read_most_occluded_and_their_colour_mark_survives_a_ply(tmp_path,
                                                                              face_quality):
    meshset = hidden_cube_meshset()
    meshset.compute_scalar_by_viewpoint_ambient_occlusion(
        **FAST, face_quality=face_quality, mark_unseen=True,
        unseen_colour=pymeshlab.Color(255, 0, 255, 255))
    meshset.save_current_mesh(str(tmp_path / "marked.ply"))
    reloaded = load_meshset(tmp_path / "marked.ply")
    reread = reloaded.current_mesh()
    quality, colour = reread.face_scalar_array(), reread.face_color_matrix()
    seen, unseen = slice(0, 12), slice(12, 24)
    if face_quality == "pmi":  # high = occluded: unseen faces at the top
        assert quality[unseen].min() == quality[seen].max() > quality[seen].min()
    else:  # high = open: unseen faces at 0
        np.testing.assert_array_equal(quality[unseen], 0.0)
        assert quality[seen].max() == 1.0
    np.testing.assert_array_equal(colour[unseen], np.tile([1.0, 0.0, 1.0, 1.0], (12, 1)))
    np.testing.assert_array_equal(colour[seen], 1.0)  # the mesh had no face colour: white


def test_face_quality_ao_is_high_where_open_like_meshlabs_own_filter(dragon_run):
    meshset = load_meshset(default_mesh_path())
    meshset.compute_scalar_by_viewpoint_ambient_occlusion(**FAST, face_quality="ao")
    _, _, result = dragon_run
    np.testing.assert_allclose(meshset.current_mesh().face_scalar_array(), result.ao_face,
                               atol=1e-6)
    assert scipy.stats.spearmanr(result.ao_face[result.seen],
                                 result.pmi[result.seen]).statistic < -0.99


def test_vertex_colours_are_kept_multiplied_or_made_grey():
    """pymeshlab's coloured airplane: keep leaves its colours, multiply scales each by AO,
    grey replaces them (the old colorize=True)."""
    runs, meshsets = {}, []
    for choice in ("keep", "multiply", "grey"):
        meshsets.append(load_meshset(AIRPLANE))  # a mesh lives only as long as its MeshSet
        original = meshsets[-1].current_mesh().vertex_color_matrix().copy()
        meshsets[-1].compute_scalar_by_viewpoint_ambient_occlusion(
            viewpoints=12, resolution=(64, 48), vertex_colour=choice)
        runs[choice] = meshsets[-1].current_mesh()
    assert len(np.unique(original, axis=0)) > 1000
    np.testing.assert_array_equal(runs["keep"].vertex_color_matrix(), original)
    ao = runs["multiply"].vertex_scalar_array()
    np.testing.assert_allclose(runs["multiply"].vertex_color_matrix()[:, :3],
                               original[:, :3] * ao[:, None], atol=1.01 / 255)
    np.testing.assert_array_equal(runs["multiply"].vertex_color_matrix()[:, 3], original[:, 3])
    grey = runs["grey"].vertex_color_matrix()
    np.testing.assert_array_equal(grey[:, 0], grey[:, 1])
    old = load_meshset(AIRPLANE)
    old.compute_scalar_by_viewpoint_ambient_occlusion(viewpoints=12, resolution=(64, 48),
                                                      colorize=True)
    np.testing.assert_array_equal(old.current_mesh().vertex_color_matrix(), grey)


def test_a_run_after_faces_were_deleted_and_a_third_run_keep_working():
    """The attributes of the first run shrink with the mesh; the next runs overwrite them."""
    meshset = load_meshset(default_mesh_path())
    meshset.compute_scalar_by_viewpoint_ambient_occlusion(viewpoints=12, resolution=(64, 48))
    meshset.compute_selection_by_condition_per_face(condselect="fi < 100")
    meshset.meshing_remove_selected_faces()
    for _ in range(2):
        report = meshset.compute_scalar_by_viewpoint_ambient_occlusion(viewpoints=12,
                                                                       resolution=(64, 48))
        mesh = meshset.current_mesh()
        assert report["faces"] == 9900 == len(mesh.face_custom_scalar_attribute_array("pmi"))
        vertices, faces = mesh_arrays(mesh)
        result = vbao_mesh.compute(vertices, faces, viewpoints=12, resolution=(64, 48))
        np.testing.assert_allclose(mesh.face_custom_scalar_attribute_array("ao"), result.ao_face)


def test_subpixel_false_gives_the_pixel_centre_pmi_and_a_wrong_type_is_refused():
    meshset = load_meshset(default_mesh_path())
    vertices, faces = (a.copy() for a in mesh_arrays(meshset.current_mesh()))
    options = dict(viewpoints=12, resolution=(80, 60))
    meshset.compute_scalar_by_viewpoint_ambient_occlusion(**options, subpixel=False)
    result = vbao_mesh.compute(vertices, faces, **options, subpixel=False)
    pmi = np.where(result.seen, result.pmi, np.nanmax(result.pmi))
    np.testing.assert_allclose(meshset.current_mesh().face_scalar_array(), pmi, rtol=1e-6)
    with pytest.raises(ValueError, match="subpixel must be True or False"):
        meshset.compute_scalar_by_viewpoint_ambient_occlusion(**options, subpixel="no")
