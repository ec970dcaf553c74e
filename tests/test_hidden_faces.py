"""SPEC §5's vertex values: a face no view sees (a duplicate, a wall inside) never darkens what
is seen (issue 33 item 7). A vertex averages the seen faces around it (area-weighted), the
smoothing passes run on the mesh of the seen faces alone, and a vertex no seen face uses gets 0;
through every path that moves faces to vertices: the engine, the pymeshlab filter, colour AO and
`vbao ao`."""
import numpy as np
import pymeshlab
import pytest

import shapes
import vbao_mesh
from vbao_mesh import cli
from vbao_mesh.applications.colour import colour_ambient_occlusion, vertex_colours
from vbao_mesh.engine.occlusion import face_to_vertex, smooth_vertex_values
from vbao_mesh.meshlab.meshfile import default_mesh_path, load_meshset, read_arrays

FAST = dict(viewpoints=42, resolution=(320, 240))


def test_a_vertex_averages_only_its_seen_faces_and_one_with_none_gets_zero():
    """Face 0 (area 2, value 0.8) and face 1 (area 1, value 0.2) are seen, face 2 is not: the
    vertices it shares take nothing from it, and vertex 4, which only it uses, gets 0."""
    vertices = np.array([[0, 0, 0], [2, 0, 0], [0, 2, 0], [-1, 0, 0], [0, -5, 0]], float)
    faces = np.array([[0, 1, 2], [0, 2, 3], [0, 3, 4]])
    values = np.array([0.8, 0.2, 0.0])
    seen = np.array([True, True, False])
    np.testing.assert_allclose(face_to_vertex(vertices, faces, values, seen),
                               [(2 * 0.8 + 0.2) / 3, 0.8, (2 * 0.8 + 0.2) / 3, 0.2, 0.0])


def test_smoothing_runs_on_the_seen_faces_mesh_and_unseen_only_vertices_neither_take_nor_give():
    """Faces (0, 1, 2) and (1, 3, 2) are seen; (2, 3, 4) is not. On the seen faces' mesh every
    vertex lies on its border (edge 1-2 alone is inner), so a pass gives each the mean of its
    two border neighbours: 0 <- 1, 2; 1 <- 0, 3; 2 <- 0, 3; 3 <- 1, 2. Vertex 4, which only the
    unseen face uses, keeps its value and gives it to no one. With the unseen face counted,
    edge 2-3 would be inner and vertex 3 would take vertex 4's value."""
    faces = np.array([[0, 1, 2], [1, 3, 2], [2, 3, 4]])
    seen = np.array([True, True, False])
    a, b, c, d, e = values = np.array([1.0, 2.0, 4.0, 8.0, 16.0])
    once = smooth_vertex_values(faces, values, 1, seen)
    np.testing.assert_allclose(once, [(b + c) / 2, (a + d) / 2, (a + d) / 2, (b + c) / 2, e])
    twice = smooth_vertex_values(faces, values, 2, seen)
    np.testing.assert_allclose(twice[:4], [(once[1] + once[2]) / 2, (once[0] + once[3]) / 2,
                                           (once[0] + once[3]) / 2, (once[1] + once[2]) / 2])
    assert twice[4] == e
    assert smooth_vertex_values(faces, values, 1)[3] != once[3]  # every face: 4 is taken in


@pytest.fixture(scope="module")
def dragon():
    return read_arrays(default_mesh_path())


def test_the_dragon_with_every_face_duplicated_gives_the_clean_vertex_map(dragon):
    """The duplicates lose every depth tie to the originals (lower index wins), so they are
    unseen; today's averaging took them in as black. Pixel-centre counts: a duplicate of a face
    that wins no centre passes SPEC §3's sub-pixel depth test like its original and is counted
    (it lies on the surface), which is a counting matter, not a vertex one."""
    vertices, faces = dragon
    clean = vbao_mesh.compute(vertices, faces, **FAST, subpixel=False)
    doubled = vbao_mesh.compute(vertices, np.vstack([faces, faces]), **FAST, subpixel=False)
    assert not doubled.seen[len(faces):].any()
    np.testing.assert_array_equal(doubled.ao_face[:len(faces)], clean.ao_face)
    for smooth in (0, 2):
        np.testing.assert_array_equal(doubled.ao_vertex(smooth), clean.ao_vertex(smooth))
    assert clean.ao_vertex(2).mean() > 0.5


@pytest.fixture(scope="module")
def walled():
    """The tiled cube with a wall inside, and the clean cube, computed alike."""
    vertices, faces = shapes.cube_with_inner_wall(4)
    cube_faces = len(shapes.tiled_cube(4)[1])
    clean_vertices = len(shapes.tiled_cube(4)[0])
    return (vertices, faces, cube_faces, clean_vertices,
            vbao_mesh.compute(vertices, faces, **FAST),
            vbao_mesh.compute(vertices[:clean_vertices], faces[:cube_faces], **FAST))


def test_a_cube_with_an_inner_wall_gives_the_clean_cubes_vertex_map(walled):
    """The wall shares the cube's ring of vertices at x = 0 and adds edges between them; seen
    by no view, it changes no value of the cube's vertices, and its own vertices get 0."""
    vertices, faces, cube_faces, clean_vertices, result, clean = walled
    assert not result.seen[cube_faces:].any() and result.seen[:cube_faces].all()
    np.testing.assert_array_equal(result.ao_face[:cube_faces], clean.ao_face)
    for smooth in (0, 3):
        ao = result.ao_vertex(smooth)
        np.testing.assert_array_equal(ao[:clean_vertices], clean.ao_vertex(smooth))
        np.testing.assert_array_equal(ao[clean_vertices:], 0.0)


def test_the_filter_writes_the_clean_vertex_quality_and_colour(walled):
    vertices, faces, cube_faces, clean_vertices, result, clean = walled
    meshes = []
    for v, f in ((vertices, faces), (vertices[:clean_vertices], faces[:cube_faces])):
        meshes.append(pymeshlab.MeshSet())
        meshes[-1].add_mesh(pymeshlab.Mesh(v, f))
        meshes[-1].compute_scalar_by_viewpoint_ambient_occlusion(**FAST, smoothing=2)
    walled_mesh, clean_mesh = (m.current_mesh() for m in meshes)
    np.testing.assert_allclose(clean_mesh.vertex_scalar_array(), clean.ao_vertex(2), atol=1e-6)
    np.testing.assert_array_equal(walled_mesh.vertex_scalar_array()[:clean_vertices],
                                  clean_mesh.vertex_scalar_array())
    np.testing.assert_array_equal(walled_mesh.vertex_color_matrix()[:clean_vertices],
                                  clean_mesh.vertex_color_matrix())
    np.testing.assert_array_equal(walled_mesh.vertex_scalar_array()[clean_vertices:], 0.0)


def test_vbao_ao_writes_the_clean_vertex_map_of_the_doubled_dragon(dragon, tmp_path):
    vertices, faces = dragon
    doubled = tmp_path / "doubled.ply"
    meshset = pymeshlab.MeshSet()
    meshset.add_mesh(pymeshlab.Mesh(vertices, np.vstack([faces, faces])))
    meshset.save_current_mesh(str(doubled))
    fast = ["--viewpoints", "42", "--resolution", "320x240", "--no-subpixel", "--quiet"]
    assert cli.main(["ao", str(default_mesh_path()), str(tmp_path / "clean.ply"), *fast]) == 0
    assert cli.main(["ao", str(doubled), str(tmp_path / "out.ply"), *fast]) == 0
    meshsets = [load_meshset(tmp_path / name) for name in ("clean.ply", "out.ply")]
    clean, out = (m.current_mesh() for m in meshsets)  # a mesh lives as long as its MeshSet
    np.testing.assert_array_equal(out.vertex_scalar_array(), clean.vertex_scalar_array())
    np.testing.assert_array_equal(out.vertex_color_matrix(), clean.vertex_color_matrix())


def test_colour_ao_moves_to_the_vertices_under_the_same_rule(walled):
    vertices, faces, cube_faces, clean_vertices, result, clean = walled
    lights = np.random.default_rng(4).random((42, 3))
    ours = vertex_colours(result, colour_ambient_occlusion(result, lights), smooth=2)
    theirs = vertex_colours(clean, colour_ambient_occlusion(clean, lights), smooth=2)
    np.testing.assert_array_equal(ours[:clean_vertices], theirs)
    np.testing.assert_array_equal(ours[clean_vertices:], 0.0)
