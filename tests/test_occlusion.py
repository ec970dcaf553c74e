"""SPEC §5: face values move to vertices exactly as MeshLab's own filters move them."""
import numpy as np
import pymeshlab
import pytest

import shapes
from vbao_mesh.meshlab.meshfile import default_mesh_path, read_arrays
from vbao_mesh.engine.occlusion import face_to_vertex, occlusion_from_pmi, smooth_vertex_values


@pytest.fixture(scope="module")
def dragon():
    return read_arrays(default_mesh_path())


def meshlab_vertex_quality(vertices, faces, face_values, passes):
    meshset = pymeshlab.MeshSet()
    meshset.add_mesh(pymeshlab.Mesh(vertices, faces, f_scalar_array=face_values))
    meshset.compute_scalar_transfer_face_to_vertex(areaweight=True)
    for _ in range(passes):
        meshset.apply_scalar_smoothing_per_vertex()
    return meshset.current_mesh().vertex_scalar_array()


@pytest.mark.parametrize("passes", [0, 1, 3])
def test_transfer_and_smoothing_match_meshlab(dragon, passes):
    vertices, faces = dragon
    values = np.random.default_rng(0).random(len(faces))
    ours = smooth_vertex_values(faces, face_to_vertex(vertices, faces, values), passes)
    np.testing.assert_allclose(ours, meshlab_vertex_quality(vertices, faces, values, passes),
                               rtol=1e-5, atol=1e-6)


def test_smoothing_matches_meshlab_on_an_open_mesh_with_borders():
    vertices, faces = shapes.planar_grid(5)
    values = np.random.default_rng(1).random(len(faces))
    ours = smooth_vertex_values(faces, face_to_vertex(vertices, faces, values), 2)
    np.testing.assert_allclose(ours, meshlab_vertex_quality(vertices, faces, values, 2),
                               rtol=1e-5, atol=1e-6)


def test_smoothing_keeps_constants_and_shrinks_the_range(dragon):
    vertices, faces = dragon
    np.testing.assert_allclose(smooth_vertex_values(faces, np.full(len(vertices), 0.25), 4), 0.25)
    noisy = np.random.default_rng(2).random(len(vertices))
    smoothed = smooth_vertex_values(faces, noisy, 4)
    assert smoothed.std() < 0.5 * noisy.std()
    with pytest.raises(ValueError):
        smooth_vertex_values(faces, noisy, -1)


def test_occlusion_spans_zero_to_one_and_is_white_when_all_pmi_agree():
    ao = occlusion_from_pmi(np.array([2.0, 1.0, np.nan, 3.0]))
    np.testing.assert_array_equal(ao, [0.5, 1.0, 0.0, 0.0])
    np.testing.assert_array_equal(occlusion_from_pmi(np.array([0.7, 0.7, np.nan])), [1, 1, 0])
