"""The map does not depend on the units of the coordinates, the camera distance's precision, or
vertices no face uses (issue 11, items 8 and 9)."""
from __future__ import annotations

import numpy as np
import pytest

import shapes
import vbao_mesh

SMALL = dict(viewpoints=42, resolution=(160, 120))


@pytest.fixture(scope="module")
def soup():
    vertices, faces = shapes.triangle_soup(40)
    return vertices, faces, vbao_mesh.compute(vertices, faces, **SMALL).counts().toarray()


@pytest.mark.parametrize("scale, offset", [
    (1e38, 0.0), (1e-30, 0.0), (1e12, [3e12, -1e12, 5e11]), (2.0**100, 0.0), (1.0, [1e6, 0, 0]),
    (7.3e-5, [-2e-4, 1e-4, 0.0])], ids=["1e38", "1e-30", "1e12+offset", "2^100", "offset 1e6",
                                        "7.3e-5+offset"])
def test_counts_do_not_depend_on_the_units_or_the_origin(soup, scale, offset):
    """Coordinates are moved into the bounding sphere's frame before any float work, so a
    scaled and moved mesh gives the original's counts, all but a few pixels of rounding."""
    vertices, faces, expected = soup
    counts = vbao_mesh.compute(vertices * scale + offset, faces, **SMALL).counts().toarray()
    moved = np.abs(counts.astype(np.float64) - expected).sum()
    assert moved <= 1e-4 * expected.sum(), f"{moved} of {expected.sum()} pixels moved"


def test_a_power_of_two_scale_changes_no_count(soup):
    vertices, faces, expected = soup
    counts = vbao_mesh.compute(vertices * 2.0**-90, faces, **SMALL).counts().toarray()
    np.testing.assert_array_equal(counts, expected)


def test_far_perspective_cameras_give_the_orthographic_counts(soup):
    """At 1e8 radii a pinhole camera's rays are parallel to 1e-8: depth keeps its precision
    (faces differ in depth by 1e-8 of the distance), so the map is the orthographic one."""
    vertices, faces, _ = soup
    far = vbao_mesh.compute(vertices, faces, distance=1e8, **SMALL).counts().toarray()
    ortho = vbao_mesh.compute(vertices, faces, orthographic=True, **SMALL).counts().toarray()
    moved = np.abs(far.astype(np.float64) - ortho).sum()
    assert moved <= 1e-3 * ortho.sum(), f"{moved} of {ortho.sum()} pixels differ"
    np.testing.assert_array_equal(far.any(axis=0), ortho.any(axis=0))


def test_far_orthographic_cameras_give_the_near_orthographic_counts(soup):
    vertices, faces, _ = soup
    near = vbao_mesh.compute(vertices, faces, orthographic=True, **SMALL).counts().toarray()
    far = vbao_mesh.compute(vertices, faces, orthographic=True, distance=1e8,
                            **SMALL).counts().toarray()
    assert np.abs(far.astype(np.float64) - near).sum() <= 1e-4 * near.sum()


@pytest.mark.parametrize("stray", [[50.0, 0.0, 0.0], [0.0, 1e30, 0.0], [np.nan, 0.0, 0.0]])
def test_vertices_no_face_uses_change_nothing(soup, stray):
    """A stray vertex far outside the mesh (behind every camera, or off every image) is
    ignored rather than reported as a camera problem."""
    vertices, faces, expected = soup
    with_stray = np.vstack([[stray], vertices])
    result = vbao_mesh.compute(with_stray, faces + 1, **SMALL)
    np.testing.assert_array_equal(result.counts().toarray(), expected)
    assert result.ao_vertex().shape == (len(with_stray),)
