"""Polygonal and viewpoint saliency (the paper's ref. 9): the JS-divergence formula and its
known answers on simple shapes."""
import numpy as np
import pytest

import shapes
import vbao_mesh
from vbao_mesh.applications.saliency import edge_adjacent_pairs, polygonal_saliency, viewpoint_saliency

SMALL = dict(viewpoints=42, resolution=(160, 120))


def entropy(p: np.ndarray) -> float:
    p = p[p > 0]
    return float(-(p * np.log2(p)).sum())


def dense_saliency(result) -> np.ndarray:
    """S(o) from the definition, one face pair at a time, on dense p(V|o)."""
    counts = result.counts().toarray().astype(float)
    joint = result.p_v[:, None] * counts / result.a_v[:, None]
    p_o = result.p_o
    posterior = np.divide(joint, p_o, out=np.zeros_like(joint), where=p_o > 0)
    sums, numbers = np.zeros(len(p_o)), np.zeros(len(p_o))
    for o, o2 in edge_adjacent_pairs(result.faces):
        if p_o[o] == 0 or p_o[o2] == 0:
            continue
        w1, w2 = p_o[o] / (p_o[o] + p_o[o2]), p_o[o2] / (p_o[o] + p_o[o2])
        js = (entropy(w1 * posterior[:, o] + w2 * posterior[:, o2])
              - w1 * entropy(posterior[:, o]) - w2 * entropy(posterior[:, o2]))
        sums[[o, o2]] += js
        numbers[[o, o2]] += 1
    saliency = np.divide(sums, numbers, out=np.zeros(len(p_o)), where=numbers > 0)
    saliency[numbers == 0] = saliency[numbers > 0].min()
    return saliency


@pytest.fixture(scope="module")
def tiled_cube_result():
    return vbao_mesh.compute(*shapes.tiled_cube(4), **SMALL)


def test_saliency_is_far_higher_along_a_cubes_creases_than_on_its_flat_sides(tiled_cube_result):
    """Across a crease the two faces see different halves of the sphere; on a flat side the same."""
    r = tiled_cube_result
    crease = shapes.tiled_cube_crease_faces(r.vertices, r.faces)
    assert crease.sum() == 84  # 14 of each side's 32 triangles touch a crease
    saliency = polygonal_saliency(r)
    assert saliency[crease].min() > 10 * saliency[~crease].max()


def test_saliency_equals_the_weighted_jensen_shannon_definition():
    """A tiled cube with a sealed cube inside it: the inner faces are unseen, cannot be compared
    and take the minimum over the faces that can."""
    outer, outer_faces = shapes.tiled_cube(2)
    inner, inner_faces = shapes.cube(0.3)
    r = vbao_mesh.compute(np.vstack([outer, inner]),
                          np.vstack([outer_faces, inner_faces + len(outer)]), **SMALL)
    assert r.unseen_faces == 12
    saliency = polygonal_saliency(r)
    np.testing.assert_allclose(saliency, dense_saliency(r), rtol=1e-9, atol=1e-13)
    assert (saliency[-12:] == saliency[:-12].min()).all()


def test_viewpoint_saliency_is_the_posterior_weighted_sum_of_face_saliency(tiled_cube_result):
    r = tiled_cube_result
    saliency = polygonal_saliency(r)
    posterior = r.p_v[:, None] * r.counts().toarray() / r.a_v[:, None] / r.p_o
    np.testing.assert_allclose(viewpoint_saliency(r), posterior @ saliency, rtol=1e-12)
    np.testing.assert_array_equal(viewpoint_saliency(r, saliency), viewpoint_saliency(r))


def test_edge_adjacent_pairs_join_faces_over_shared_undirected_edges():
    """A non-manifold edge shared by three faces joins all three; a collapsed face joins none."""
    faces = np.array([[0, 1, 2], [1, 0, 3], [4, 0, 1], [5, 5, 5], [6, 7, 8]])
    assert edge_adjacent_pairs(faces).tolist() == [[0, 1], [0, 2], [1, 2]]
    _, cube_faces = shapes.tiled_cube(3)
    pairs = edge_adjacent_pairs(cube_faces)
    assert len(pairs) == 3 * len(cube_faces) // 2  # closed manifold: three neighbours a face
    assert (np.bincount(pairs.ravel()) == 3).all() and (pairs[:, 0] < pairs[:, 1]).all()


def test_faces_without_shared_edges_all_take_zero_saliency():
    """A triangle soup has no edge-adjacent faces: nothing is comparable, S(o) = 0 everywhere."""
    r = vbao_mesh.compute(*shapes.triangle_soup(20), **SMALL)
    np.testing.assert_array_equal(polygonal_saliency(r), 0.0)
