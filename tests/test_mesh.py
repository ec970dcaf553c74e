"""The order in which the kernels walk faces: a permutation that keeps neighbours together."""
from __future__ import annotations

import numpy as np
import pytest

import shapes
from vbao_mesh.engine.mesh import spatial_order, subdivided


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
