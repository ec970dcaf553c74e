"""Mesh arrays: the checks on them, and the order in which the kernels walk faces."""
from __future__ import annotations

import numpy as np
import pytest

import shapes
from vbao_mesh.engine import mesh
from vbao_mesh.engine.mesh import MAX_FACES, spatial_order, subdivided


def _step_lengths(vertices, faces, order):
    centroids = vertices[faces[order]].mean(axis=1)
    return np.linalg.norm(np.diff(centroids, axis=0), axis=1)


def test_spatial_order_is_a_permutation_that_keeps_neighbours_together():
    vertices, faces = shapes.planar_grid(24, jitter=0.0)
    shuffled = faces[np.random.default_rng(3).permutation(len(faces))]
    order = spatial_order(vertices, shuffled)
    np.testing.assert_array_equal(np.sort(order), np.arange(len(faces)))
    walked = _step_lengths(vertices, shuffled, order).mean()
    random = _step_lengths(vertices, shuffled, np.arange(len(faces))).mean()
    assert walked < random / 4, (walked, random)


def test_spatial_order_of_faces_at_one_point_is_the_identity():
    vertices = np.zeros((3, 3))
    faces = np.array([[0, 1, 2], [2, 1, 0], [1, 2, 0]])
    np.testing.assert_array_equal(spatial_order(vertices, faces), [0, 1, 2])


def test_spatial_order_sorts_by_the_morton_code_of_the_first_corners_cell():
    """Over a 32-cell grid spanning the used vertices (31 units here, a cell per unit), the
    code interleaves the bits of the cell's x, y, z (x lowest); an unused vertex far away
    changes nothing, equal cells keep mesh order."""
    corners = np.array([[31, 31, 31], [0, 0, 1], [0, 1, 0], [1, 0, 0], [0, 0, 0], [2, 0, 0],
                        [1, 1, 1], [0.5, 0.2, 0.9], [31, 0, 0], [30, 0, 0]], dtype=np.float64)
    # codes: 32767, 4, 2, 1, 0, 8 (x = 2: bit 1 of x at bit 3), 7, 0 (cell 0, 0, 0),
    # 4681 and 4680 (x = 31 and 30: cells of their own, the top one not clipped)
    vertices = np.vstack([corners, [[1e6, -1e6, 1e6]]])
    faces = np.array([[i, 0, 4] for i in range(len(corners))])
    np.testing.assert_array_equal(spatial_order(vertices, faces),
                                  [4, 7, 3, 2, 1, 6, 5, 9, 8, 0])
    assert (mesh.used_vertices(faces, len(vertices)) == np.r_[[True] * 10, False]).all()


def test_checked_mesh_gives_float64_vertices_and_uint32_faces():
    vertices, faces = mesh.checked_mesh(np.eye(3, dtype=np.float32), [[0, 1, 2]])
    assert vertices.dtype == np.float64 and faces.dtype == np.uint32
    assert vertices.flags.c_contiguous and faces.flags.c_contiguous
    vertices, _ = mesh.checked_mesh(np.eye(3, dtype=np.int64), np.array([[0, 1, 2]]))
    np.testing.assert_array_equal(vertices, np.eye(3))


@pytest.mark.parametrize("vertices, faces, message", [
    (np.eye(4)[:, :2], [[0, 1, 2]], "vertices must have shape (N, 3), got (4, 2)"),
    (np.eye(3).astype(complex), [[0, 1, 2]], "vertices must be real numbers, got dtype complex128"),
    (np.eye(3), [[0, 1]], "faces must be triangles with shape (F, 3), got (1, 2)"),
    (np.eye(3), np.zeros((0, 3), int), "the mesh has no faces (a point cloud has nothing to "
                                       "occlude)"),
    (np.eye(3), [[0, 1, 2.0]], "face indices must be integers, got dtype float64"),
    (np.eye(3), [[0, 1, 3]], "face indices must lie in 0..2, found 0..3"),
    (np.eye(3), [[-1, 1, 2]], "face indices must lie in 0..2, found -1..2"),
    (np.array([[0, 0, np.nan], [1, 0, 0], [0, 1, 0], [np.inf, 0, 0]]), [[0, 1, 2]],
     "1 vertices used by faces have NaN or infinite coordinates"),
])
def test_bad_meshes_are_refused_saying_exactly_what_is_wrong(vertices, faces, message):
    with pytest.raises(ValueError) as error:
        mesh.checked_mesh(vertices, np.asarray(faces))
    assert str(error.value) == message


def test_a_nan_vertex_that_no_face_uses_is_no_problem():
    vertices = np.vstack([np.eye(3), [[np.nan, 0, 0]]])
    checked, _ = mesh.checked_mesh(vertices, np.array([[0, 1, 2]]))
    assert np.isnan(checked[3, 0])


def test_face_ids_and_the_background_value_fit_32_bits():
    """Ids 0..MAX_FACES - 1 stay below the item buffer's background value 2^32 - 1."""
    from vbao_mesh.engine.raster import NO_FACE
    assert NO_FACE == 2**32 - 1 and MAX_FACES - 1 < NO_FACE and MAX_FACES >= 2**32 - 2


def test_more_faces_than_the_limit_are_refused(monkeypatch):
    monkeypatch.setattr(mesh, "MAX_FACES", 2)
    mesh.checked_mesh(np.eye(3), np.array([[0, 1, 2], [0, 2, 1]]))
    with pytest.raises(ValueError) as error:
        mesh.checked_mesh(np.eye(3), np.array([[0, 1, 2], [0, 2, 1], [1, 2, 0]]))
    assert str(error.value) == "the mesh has 3 faces; at most 2 are supported"


def test_midpoint_subdivision_quadruples_faces_and_keeps_the_surface():
    vertices, faces = shapes.cube()
    finer, finer_faces = subdivided(vertices, faces, 2)
    assert len(finer_faces) == 16 * len(faces)
    np.testing.assert_array_equal(finer[:len(vertices)], vertices)
    assert len(finer) == 8 + 18 + 72  # every edge split once: V - E + F = 2 stays
    corners = finer[finer_faces]
    area = np.linalg.norm(np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]),
                          axis=1).sum() / 2
    assert area == pytest.approx(6.0)


def test_each_new_vertex_is_the_midpoint_of_its_edge():
    triangle = np.array([[0.0, 0.0, 0.0], [4.0, 0.0, 0.0], [0.0, 2.0, 0.0]])
    finer, finer_faces = subdivided(triangle, np.array([[0, 1, 2]]), 1)
    # edges in sorted order: 0-1, 0-2, 1-2
    np.testing.assert_array_equal(finer[3:], [[2, 0, 0], [0, 1, 0], [2, 1, 0]])
    np.testing.assert_array_equal(finer_faces, [[0, 3, 4], [1, 5, 3], [2, 4, 5], [3, 5, 4]])


def test_largest_distance_is_the_row_sums_value_bit_for_bit_and_from_the_origin_by_default():
    # the unit frame's radius and the bounding sphere's must not move by a bit when the sum of
    # squares is taken a column at a time (the cameras' depth range is built from them)
    points = np.random.default_rng(7).normal(size=(1000, 3)) * [1.0, 1e-3, 1e3]
    assert mesh.largest_distance(points) == float(np.sqrt((points**2).sum(axis=1).max()))
    centre = np.array([0.5, -2.0, 3.0])
    assert mesh.largest_distance(points, centre) == float(
        np.sqrt(((points - centre) ** 2).sum(axis=1).max()))
    assert mesh.largest_distance(np.array([[3.0, 4.0, 0.0], [0.0, 0.0, -2.0]])) == 5.0


def test_box_is_the_lowest_and_highest_coordinate_on_each_axis():
    points = np.array([[1.0, -5.0, 2.0], [-3.0, 4.0, 2.5], [0.0, 0.0, -7.0]])
    low, high = mesh.box(points)
    np.testing.assert_array_equal(low, [-3.0, -5.0, -7.0])
    np.testing.assert_array_equal(high, [1.0, 4.0, 2.5])


@pytest.mark.parametrize("top", [40, 2**32 - 1])
def test_undirected_edges_are_numpys_unique_rows_of_the_sorted_sides(top):
    """Edges, each side's edge and the uses equal np.unique(axis=0, return_inverse=True,
    return_counts=True) of the sides sorted lower index first, with repeated edges, degenerate
    faces and indices up to 2^32 - 1 (the 64-bit key must not overflow)."""
    rng = np.random.default_rng(7)
    faces = rng.integers(top - 40, top + 1, size=(300, 3), dtype=np.int64)
    faces[:20, 2] = faces[:20, 1]  # a repeated vertex: a collapsed side
    sides = np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    expected = np.unique(sides, axis=0, return_inverse=True, return_counts=True)
    got = mesh.undirected_edges(faces)
    for g, e in zip(got, expected):
        assert g.dtype == np.int64 and np.array_equal(g, e.reshape(g.shape))
    assert np.array_equal(got[0][got[1]], sides)


def test_border_edges_are_the_edges_exactly_one_face_side_uses():
    """A lone triangle's border is its three edges; two triangles sharing an edge lose that one
    from the border; a closed tetrahedron has none; an edge that three sides use is no border."""
    assert mesh.border_edges(np.array([[2, 0, 1]])).tolist() == [[0, 1], [0, 2], [1, 2]]
    assert mesh.border_edges(np.array([[0, 1, 2], [2, 1, 3]])).tolist() == [
        [0, 1], [0, 2], [1, 3], [2, 3]]
    assert mesh.border_edges(np.array([[0, 1, 2], [0, 3, 1], [1, 3, 2], [0, 2, 3]])).shape == (0, 2)
    fan = mesh.border_edges(np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]]))
    assert [0, 1] not in fan.tolist() and fan.dtype == np.int64 and len(fan) == 6
