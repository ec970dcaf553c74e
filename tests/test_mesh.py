"""The order in which the kernels walk faces: a permutation that keeps neighbours together."""
from __future__ import annotations

import numpy as np

import shapes
from vbao_mesh.engine.mesh import spatial_order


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
