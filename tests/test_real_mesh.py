"""The engine on a real scanned mesh, the Stanford dragon (22,866 faces) from ../shared/models."""
import numpy as np
import pytest

import reference
import vbao_mesh
from vbao_mesh.engine.cameras import Cameras
from vbao_mesh.meshlab.meshfile import read_arrays


@pytest.fixture(scope="module")
def dragon(model_path):
    return read_arrays(model_path("dragon.ply"))


def test_kernel_counts_equal_the_reference_on_a_real_mesh(dragon):
    """With sub-pixel faces (the default); their pixel-centre counts are the same entries."""
    vertices, faces = dragon
    centre, radius = vbao_mesh.bounding_sphere(vertices, faces)
    directions = vbao_mesh.viewpoint_directions(12)[[0, 7]]
    cameras = Cameras.around(centre, radius, directions, 3.0, (160, 120))
    got = vbao_mesh.coverage(vertices, faces, cameras.eyes, cameras.target, cameras.fovy,
                             cameras.resolution).toarray()
    np.testing.assert_array_equal(got, reference.counts(vertices, faces, cameras, subpixel=True))


def test_the_dragon_map_is_sound(dragon):
    vertices, faces = dragon
    r = vbao_mesh.compute(vertices, faces, viewpoints=162, resolution=(320, 240))
    assert r.blind_views.size == 0 and (r.a_v > 0).all() and r.p_v.sum() == pytest.approx(1)
    assert r.mi == pytest.approx(np.nansum(r.p_o * r.pmi), rel=1e-9)  # I(V,O) = I(O,V)
    assert r.unseen_faces < 0.05 * len(faces)
    assert np.isfinite(r.pmi[r.seen]).all() and (r.pmi[r.seen] >= -1e-9).all()
    assert r.ao_face.min() >= 0 and r.ao_face.max() == 1
    assert r.reweighted(None, tone="linear").ao_face.min() == 0  # linear spans [0, 1]
    # SPEC §5: a vertex's value is the area-weighted mean of its faces' values
    corners = vertices[faces]
    area = np.linalg.norm(np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]),
                          axis=1) / 2
    weighted, total = np.zeros(len(vertices)), np.zeros(len(vertices))
    for corner in range(3):
        np.add.at(weighted, faces[:, corner], area * r.ao_face)
        np.add.at(total, faces[:, corner], area)
    used = total > 0
    np.testing.assert_allclose(r.ao_vertex(smooth=0)[used], weighted[used] / total[used],
                               rtol=1e-9, atol=1e-12)
    assert np.unique(np.round(r.ao_face[r.seen], 6)).size > 0.5 * r.seen.sum()  # continuous


def test_the_default_clip_uses_the_grey_range_on_the_dragon(dragon):
    """SPEC §5: under the linear tone, vertex AO (2 smoothing passes, 162 views, 640x480) spans
    at least 0.4 between its 5th and 95th percentiles; the paper's min-max leaves it at about
    0.2."""
    vertices, faces = dragon
    r = vbao_mesh.compute(vertices, faces, viewpoints=162, resolution=(640, 480), tone="linear")
    low, high = np.percentile(r.ao_vertex(smooth=2), [5, 95])
    literal = np.percentile(r.reweighted(None, clip=(0, 100)).ao_vertex(smooth=2), [5, 95])
    assert high - low >= 0.4 > literal[1] - literal[0]
