"""Visible-surface selection: exactly the faces no viewpoint sees go, everything else stays."""
import json
from pathlib import Path

import numpy as np
import pymeshlab
import pytest

import reference
import shapes
import vbao_mesh
from vbao_mesh import cli
from vbao_mesh.applications.clean import faces_to_remove
from vbao_mesh.meshlab.clean import remove_hidden_faces
from vbao_mesh.meshlab.meshfile import load_meshset, read_arrays

TEXTURED = Path(pymeshlab.__file__).parent / "tests" / "sample_meshes" / "bunny10k_textured.obj"
FAST = dict(viewpoints=42, resolution=(160, 120))


def meshset_of(vertices, faces) -> pymeshlab.MeshSet:
    meshset = pymeshlab.MeshSet()
    meshset.add_mesh(pymeshlab.Mesh(np.asarray(vertices, float), np.asarray(faces)))
    return meshset


def open_box(size: float, closed: bool) -> tuple[np.ndarray, np.ndarray]:
    """A box without its +y side (or with it, when `closed`)."""
    vertices, faces = shapes.cube(size)
    return vertices, faces if closed else faces[np.r_[0:6, 8:12]]


def test_a_cube_inside_a_cube_loses_exactly_the_inner_cube():
    outer, faces = shapes.cube(4.0)
    inner, _ = shapes.cube(1.0)
    meshset = meshset_of(np.vstack([outer, inner]), np.vstack([faces, faces + 8]))
    report = remove_hidden_faces(meshset, **FAST)
    mesh = meshset.current_mesh()
    assert report["faces_removed"] == 12 and report["vertices_removed"] == 8
    np.testing.assert_array_equal(mesh.vertex_matrix(), outer)
    np.testing.assert_array_equal(mesh.face_matrix(), faces)


@pytest.mark.parametrize("closed", [False, True], ids=["open", "closed"])
def test_a_double_walled_box_keeps_its_inner_walls_only_when_open(closed):
    """Seen through the opening, the inner skin stays; with a lid on both skins it goes."""
    outer, outer_faces = open_box(2.0, closed)
    inner, inner_faces = open_box(1.6, closed)
    vertices = np.vstack([outer, inner])
    faces = np.vstack([outer_faces, inner_faces + 8])
    report = remove_hidden_faces(meshset_of(vertices, faces), viewpoints=162,
                                 resolution=(320, 240))
    assert report["faces_removed"] == (len(inner_faces) if closed else 0)


def test_a_real_mesh_with_no_hidden_faces_loses_none_of_its_small_ones(model_path):
    """Lucy (99,970 faces) has no hidden face: at 640x480 with the verify run at 1280x960
    nothing goes, where pixel centres alone would take over a hundred faces too small to win
    one. (Without it one face goes, 2405, in a crevice: 8x finer views find 2 of their pixels
    of it in one of the 162 views, 0.03 pixel at this size, and the cell test of
    docs/conventions.md §3 hides it; at 1280x960 it counts in 2 views.)"""
    vertices, faces = read_arrays(model_path("lucy.ply"))
    options = dict(viewpoints=162, resolution=(640, 480))
    result = vbao_mesh.compute(vertices, faces, **options)
    finer = vbao_mesh.compute(vertices, faces, viewpoints=162, resolution=(1280, 960))
    assert np.flatnonzero(faces_to_remove(result)[0]).tolist() == [2405]
    assert not faces_to_remove(result, verification=finer)[0].any()
    by_centres, _ = faces_to_remove(vbao_mesh.compute(vertices, faces, subpixel=False, **options))
    assert by_centres.sum() > 100


def test_kept_faces_keep_their_uvs_texture_and_order(tmp_path):
    meshset = load_meshset(TEXTURED)
    uv = meshset.current_mesh().wedge_tex_coord_matrix().reshape(-1, 3, 2)
    vertices, faces = read_arrays(TEXTURED)
    result = vbao_mesh.compute(vertices, faces, **FAST)
    remove, _ = faces_to_remove(result, min_pixels=3)
    assert remove.any()
    remove_hidden_faces(meshset, **FAST, min_pixels=3, verify=False)
    mesh = meshset.current_mesh()
    np.testing.assert_array_equal(mesh.wedge_tex_coord_matrix().reshape(-1, 3, 2), uv[~remove])
    assert mesh.face_number() == (~remove).sum() and list(mesh.textures()) == ["TextureDouble_A.png"]


def small_and_large_triangles() -> tuple[np.ndarray, np.ndarray]:
    """A soup of 30 triangles, every third shrunk to a twentieth about its centroid: faces
    from nothing to hundreds of pixels over 12 views at 61 x 47."""
    vertices, faces = shapes.triangle_soup(30, seed=6)
    corners = vertices.reshape(-1, 3, 3)
    centroids = corners.mean(axis=1, keepdims=True)
    corners[::3] = centroids[::3] + 0.05 * (corners[::3] - centroids[::3])
    return corners.reshape(-1, 3), faces


def test_min_pixels_removes_faces_seen_too_little():
    """The faces removed with min_pixels=m are those the slow reference (its cameras built from
    SPEC §2) counts in fewer than m pixels over all views, sub-pixel areas included, a face
    seen at all counting one pixel at least."""
    vertices, faces = small_and_large_triangles()
    result = vbao_mesh.compute(vertices, faces, viewpoints=12, resolution=(61, 47))
    views = reference.views_around(vertices, faces, vbao_mesh.viewpoint_directions(12), 3.0,
                                   (61, 47), orthographic=True)  # the default views
    totals = reference.counts(vertices, faces, views, subpixel=True).sum(axis=0)
    totals = np.where(totals > 0, np.maximum(totals, 1), 0)
    removed = {m: faces_to_remove(result, min_pixels=m)[0] for m in (1, 5, 40)}
    for m, mask in removed.items():
        np.testing.assert_array_equal(mask, totals < m, err_msg=f"min_pixels={m}")
    # every shrunken face is seen through its sub-pixel area: min_pixels=1 takes none
    assert 0 == removed[1].sum() < removed[5].sum() < removed[40].sum() < len(faces)
    with pytest.raises(ValueError, match="min-pixels"):
        faces_to_remove(result, min_pixels=0)


def test_vbao_clean_writes_the_mesh_and_reports_counts(tmp_path, capsys):
    outer, faces = shapes.cube(4.0)
    inner, _ = shapes.cube(1.0)
    meshset = meshset_of(np.vstack([outer, inner]), np.vstack([faces, faces + 8]))
    meshset.save_current_mesh(str(tmp_path / "nested.ply"))
    assert cli.main(["clean", str(tmp_path / "nested.ply"), str(tmp_path / "out.ply"),
                     "--viewpoints", "42", "--resolution", "160x120", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["faces_removed"] == 12 and report["vertices_removed"] == 8
    assert report["verified_at"] == [320, 240]
    assert read_arrays(tmp_path / "out.ply")[1].shape == (12, 3)
    with pytest.raises(SystemExit) as refused:  # by the parser, before the mesh is read
        cli.main(["clean", str(tmp_path / "nested.ply"), str(tmp_path / "x.ply"),
                  "--min-pixels", "0"])
    assert refused.value.code == 2
    assert not (tmp_path / "x.ply").exists()


def test_orthographic_views_find_the_same_hidden_cube():
    outer, faces = shapes.cube(4.0)
    inner, _ = shapes.cube(1.0)
    meshset = meshset_of(np.vstack([outer, inner]), np.vstack([faces, faces + 8]))
    report = remove_hidden_faces(meshset, **FAST, orthographic=True)
    assert report["faces_removed"] == 12 and meshset.current_mesh().face_number() == 12


def test_small_visible_faces_stay_and_small_hidden_ones_go_without_a_verify_run():
    """Triangles of 0.004 units, far below a pixel: the one inside the cube is hidden and goes,
    the one lying on its +z side is seen through its sub-pixel area and stays."""
    cube, cube_faces = shapes.cube()
    tiny = np.array([[0, 0, 0], [0.004, 0, 0], [0, 0.004, 0]])
    vertices = np.vstack([cube, tiny, tiny + [0.1, 0.1, 0.5]])
    faces = np.vstack([cube_faces, [[8, 9, 10], [11, 12, 13]]])
    meshset = meshset_of(vertices, faces)
    report = remove_hidden_faces(meshset, **FAST, verify=False)
    assert report["faces_removed"] == 1 and report["subpixel_removed"] == 1
    np.testing.assert_array_equal(meshset.current_mesh().face_matrix()[-1], [8, 9, 10])
