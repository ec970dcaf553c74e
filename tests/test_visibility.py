"""measure="visibility" (SPEC §5, issue 33 item 3): the paper's classic AO, formula (8),
estimated from the pixel counts: P(v, o) exact, the visible fraction min(1, a / P), two-sided
faces on their open side, cosine weights over every view. Against known answers and a slow
reference; invariant under windings, translation and scale."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse

import reference
import shapes
import vbao_mesh
from conftest import PLATFORMS
from vbao_mesh.engine import raster
from vbao_mesh.engine.cameras import Cameras
from vbao_mesh.engine.mesh import checked_mesh
from vbao_mesh.engine.occlusion import occlusion_from_pmi
from vbao_mesh.engine.visibility import VisibilitySums, projected_areas

SMALL = dict(viewpoints=42, resolution=(160, 120))


def cross(u: np.ndarray, v: np.ndarray) -> float:
    """The z of u x v for 2-vectors: twice the signed area of the triangle 0, u, v."""
    return u[0] * v[1] - u[1] * v[0]


def clipped_to_triangle(polygon: list[np.ndarray], triangle: np.ndarray) -> list[np.ndarray]:
    """The convex polygon (corners in order) cut by the triangle's three edges, one half-plane
    at a time, keeping the triangle's inside (either winding)."""
    orientation = np.sign(cross(triangle[1] - triangle[0], triangle[2] - triangle[0]))
    for i in range(3):
        start, end = triangle[i], triangle[(i + 1) % 3]

        def inside(p):
            return orientation * cross(end - start, p - start) >= 0

        cut = []
        for j, current in enumerate(polygon):
            previous = polygon[j - 1]
            if inside(current) != inside(previous):
                d = current - previous
                t = cross(end - start, start - previous) / cross(end - start, d)
                cut.append(previous + t * d)
            if inside(current):
                cut.append(current)
        polygon = cut
        if not polygon:
            return []
    return polygon


def reference_area(triangle: np.ndarray, width: int, height: int) -> float:
    """The area of triangle (3, 2) inside the image [0, W] x [0, H]: the image's rectangle cut
    by the triangle (the other way round from the kernel, which cuts the triangle by the
    image), then the shoelace formula."""
    if abs(cross(triangle[1] - triangle[0], triangle[2] - triangle[0])) == 0:
        return 0.0
    corners = [np.array(p, float) for p in ((0, 0), (width, 0), (width, height), (0, height))]
    polygon = clipped_to_triangle(corners, triangle)
    if len(polygon) < 3:
        return 0.0
    x, y = np.array(polygon).T
    return 0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


@pytest.mark.parametrize("device", PLATFORMS)
@pytest.mark.parametrize("orthographic", [False, True], ids=["perspective", "orthographic"])
def test_projected_areas_are_the_triangles_exact_areas_clipped_to_the_image(device,
                                                                            orthographic):
    """40 random triangles from 14 views that look past the mesh's centre, so that many
    triangles lie partly off the image and some wholly: every P(v, o) against the slow
    reference, one face and one view at a time, in mesh units (no unit frame). Two views look
    nearly straight down and up (|d . Y| > 0.99, the +Z up hint), the only ones whose right
    vector has a y component."""
    vertices, faces = checked_mesh(*shapes.triangle_soup(40))
    centre, radius = reference.bounding_sphere(vertices, faces)
    target = centre + radius * np.array([1.0, 0.5, 0.0])
    near_poles = np.array([[0.1, 0.994, 0.05], [-0.08, -0.995, 0.06]])
    directions = np.vstack([vbao_mesh.viewpoint_directions(12),
                            near_poles / np.linalg.norm(near_poles, axis=1)[:, None]])
    views = len(directions)
    cameras = Cameras(target + 3.0 * radius * directions, target, 2 * np.arcsin(1 / 3),
                      (64, 48), orthographic)
    assert (np.abs(cameras.frames()[0][:, 1]) > 0.05).sum() == 2
    where = scipy.sparse.csr_array(np.ones((views, len(faces))))
    areas = projected_areas(vertices, faces, cameras, where, device=device).toarray()
    expected, whole = np.zeros_like(areas), np.zeros_like(areas)
    for view in range(views):
        x, y, _ = reference.screen(vertices, cameras, view)
        for face, corners in enumerate(faces):
            triangle = np.stack([x[corners], y[corners]], axis=1)
            expected[view, face] = reference_area(triangle, 64, 48)
            whole[view, face] = 0.5 * abs(cross(triangle[1] - triangle[0],
                                                   triangle[2] - triangle[0]))
    np.testing.assert_allclose(areas, expected, rtol=1e-9, atol=1e-9)
    assert ((expected > 0) & (expected < whole - 1e-6)).sum() > 100   # partly off the image
    assert (expected == 0).sum() > 40 and np.isclose(expected, whole).sum() > 250


def test_the_areas_come_at_the_counts_non_zeros_in_any_batches_and_the_sums_in_the_same_bits():
    """Batches of 1, 4 and 7 views give the one batch's areas and sums, bit for bit (each face
    takes the views in order); views edge-on or faces of no area add nothing."""
    vertices, faces = checked_mesh(*shapes.triangle_soup(30, seed=3))
    result = vbao_mesh.compute(vertices, faces, **SMALL, keep_counts=True, measure="visibility")
    counts, cameras = result.counts(), result.cameras()
    whole = VisibilitySums(vertices, faces, cameras)
    areas = whole.add(counts).tocsr()
    assert areas.nnz == counts.nnz
    np.testing.assert_array_equal(areas.indices, counts.indices)
    cut = VisibilitySums(vertices, faces, cameras)
    parts = [cut.add(counts[first:last]).tocsr()
             for first, last in ((0, 1), (1, 5), (5, 12), (12, 42))]
    assert scipy.sparse.vstack(parts).toarray().tobytes() == areas.toarray().tobytes()
    assert cut.ao().tobytes() == whole.ao().tobytes() == result.visibility.tobytes()
    with pytest.raises(ValueError, match="views"):
        cut.add(counts[:1])


def test_one_view_gives_each_face_its_visible_fraction_and_0_where_its_area_is_0():
    """With one view, AO_vis = f = min(1, a / P): counts of 1 pixel everywhere give 1 / P for
    faces of more than a pixel, 1 for smaller ones, and 0 for faces wholly off the image
    (P = 0), never 1 / 0."""
    vertices, faces = checked_mesh(*shapes.triangle_soup(40))
    centre, radius = reference.bounding_sphere(vertices, faces)
    target = centre + radius * np.array([1.0, 0.5, 0.0])
    cameras = Cameras(target[None, :] + [[0.0, 0.0, 3.0 * radius]], target, 2 * np.arcsin(1 / 3),
                      (64, 48), True)
    ones = scipy.sparse.csr_array(np.ones((1, len(faces))))
    areas = projected_areas(vertices, faces, cameras, ones).toarray()[0]
    sums = VisibilitySums(vertices, faces, cameras)
    sums.add(ones)
    off, small = areas == 0, (areas > 0) & (areas < 1)
    assert off.sum() >= 2 and small.sum() >= 1 and (areas > 1).sum() >= 20
    expected = np.where(off, 0.0, np.minimum(1.0, 1.0 / np.where(off, 1.0, areas)))
    np.testing.assert_allclose(sums.ao(), expected, rtol=1e-12)


@pytest.mark.parametrize("orthographic", [False, True], ids=["perspective", "orthographic"])
def test_an_open_plane_reads_one_everywhere(orthographic):
    """Nothing occludes a plane: every face is whole wherever it is seen. The counts are pixel
    centres (and areas under a pixel), the areas exact, so a face of a few hundred pixels
    gains or loses a few centres along its edges; min(1, a / P) keeps only the losses. At
    320 x 240 the faces span 4,000 pixels face-on and lose at most about 1 %."""
    vertices, faces = shapes.planar_grid(4)
    result = vbao_mesh.compute(vertices, faces, viewpoints=42, resolution=(320, 240),
                               orthographic=orthographic, measure="visibility")
    assert result.ao_face.min() > 0.98 and result.ao_face.mean() > 0.99
    np.testing.assert_array_equal(result.ao_face, result.visibility)


def corner_form_factor(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """The form factor from a point to a rectangle of sides x d and y d in a parallel plane at
    distance d, with one corner straight above the point (the classical closed form)."""
    sx, sy = np.sqrt(1 + x * x), np.sqrt(1 + y * y)
    return (x / sx * np.arctan(y / sx) + y / sy * np.arctan(x / sy)) / (2 * np.pi)


def test_the_plate_at_the_bottom_of_a_closed_box_sees_the_openings_form_factor():
    """A closed box of edge 2 with a square opening of half-side h = 0.6 in its top, and a
    square plate of side 0.4 facing up 1.95 below it: formula (8) at a point of the plate is
    the opening's form factor (the cosine-weighted solid angle over pi), the sum of four corner
    rectangles; averaged over the plate (Gauss-Legendre, 16 x 16 points) it is 0.10592, at
    the plate's centre 0.10710. The plate's visible fraction in each orthographic view is
    the share of its points that see the sky in that direction, so the estimate is the
    plate's average. What is left is the quadrature over the views: across the opening's rim
    the plate's penumbra (0.4 / 1.95 rad wide) is sampled by the viewpoints; measured, the
    error is +9 % at 162 views, -2.2 % at 642, -0.4 % at 2562 (320 x 240; 640 x 480 moves it
    by 0.3 %). The tolerance, 1.5 % at 2562 views, leaves room for that and for a plate of
    28 x 28 pixels face-on."""
    h, d, half = 0.6, 1.95, 0.2
    vertices, faces = shapes.box_with_opening(opening=h, plate=2 * half, height=1 - d)
    result = vbao_mesh.compute(vertices, faces, viewpoints=2562, resolution=(320, 240),
                               orthographic=True, measure="visibility")
    nodes, weights = np.polynomial.legendre.leggauss(16)
    x, z = np.meshgrid(half * nodes, half * nodes)
    point = sum(corner_form_factor(a / d, b / d) for a in (h - x, h + x) for b in (h - z, h + z))
    expected = (point * np.outer(weights, weights)).sum() / 4
    assert expected == pytest.approx(0.10592, abs=1e-5)
    np.testing.assert_allclose(result.visibility[-2:], expected, rtol=0.015)


def test_the_inner_ring_of_a_torus_is_darker_than_its_outer_ring():
    """Minor/major 0.45: the inner ring faces the hole and sees the far side of the ring, the
    outer ring is convex and sees the sky (PMI orders these two the other way under
    perspective views, issue 33)."""
    vertices, faces = shapes.torus(minor=0.45)
    centroids = vertices[faces].mean(axis=1)
    distance = np.hypot(centroids[:, 0], centroids[:, 1])
    inner, outer = distance < 0.7, distance > 1.3
    for orthographic in (False, True):
        ao = vbao_mesh.compute(vertices, faces, **SMALL, orthographic=orthographic,
                               measure="visibility").ao_face
        assert ao[inner].mean() < ao[outer].mean() - 0.2
        assert ao[inner].max() < ao[outer].min()


@pytest.fixture(scope="module")
def torus_map():
    vertices, faces = shapes.torus(minor=0.45)
    return vertices, faces, vbao_mesh.compute(vertices, faces, **SMALL, measure="visibility")


def test_the_map_is_the_same_with_half_the_faces_windings_flipped(torus_map):
    """Faces are two-sided: a flipped face's normal points inwards, the open side is then
    the side away from it, and n turned to that side is the same vector."""
    vertices, faces, result = torus_map
    flipped = faces.copy()
    flipped[::2] = flipped[::2, ::-1]
    other = vbao_mesh.compute(vertices, flipped, **SMALL, measure="visibility")
    np.testing.assert_allclose(other.ao_face, result.ao_face, rtol=0, atol=1e-12)


@pytest.mark.parametrize("scale, offset", [(1.0, 1e6), (1e-6, 0.0)],
                         ids=["translated 1e6", "scaled 1e-6"])
def test_the_map_is_the_same_for_the_mesh_moved_or_scaled(torus_map, scale, offset):
    """P and the weights are computed in the bounding sphere's frame, as the counts are; the
    coordinates 1e6 away keep 1e-10 of the radius, which moves the map by some 1e-9."""
    vertices, faces, result = torus_map
    moved = vbao_mesh.compute(vertices * scale + offset, faces, **SMALL, measure="visibility")
    np.testing.assert_allclose(moved.ao_face, result.ao_face, rtol=0, atol=1e-6)


def test_pmi_stays_the_default_and_reweighted_switches_the_measure(torus_map):
    """Under "pmi" the visibility is not computed (it costs a tenth to a third of a run);
    reweighted computes it from the kept counts, the same bits as a run that measured it."""
    vertices, faces, visible = torus_map
    default = vbao_mesh.compute(vertices, faces, **SMALL)
    assert default.measure == "pmi" and visible.measure == "visibility"
    assert default.visibility is None
    np.testing.assert_array_equal(default.ao_face,
                                  occlusion_from_pmi(default.pmi, default.clip, default.tone))
    np.testing.assert_array_equal(default.pmi, visible.pmi)
    np.testing.assert_array_equal(visible.ao_face, visible.visibility)
    switched = default.reweighted(None, measure="visibility")
    assert switched.measure == "visibility"
    assert switched.ao_face.tobytes() == switched.visibility.tobytes() == \
        visible.visibility.tobytes()
    back = switched.reweighted(np.linspace(1, 2, 42), measure="pmi")
    assert back.visibility.tobytes() == visible.visibility.tobytes()  # no p(V) in it
    assert back.measure == "pmi" and not np.array_equal(back.ao_face, default.ao_face)


def test_streamed_counts_give_the_kept_visibility_bit_for_bit(torus_map, monkeypatch):
    """Batches of 5 views (raster.MAX_BATCH), streamed: each face's sums take the views in
    order, so the cut does not show."""
    vertices, faces, visible = torus_map
    monkeypatch.setattr(raster, "MAX_BATCH", 5)
    streamed = vbao_mesh.compute(vertices, faces, **SMALL, measure="visibility",
                                 keep_counts=False)
    assert streamed.pixel_counts is None
    assert streamed.visibility.tobytes() == visible.visibility.tobytes()


def test_a_hidden_face_reads_zero_and_a_bad_measure_is_refused():
    result = vbao_mesh.compute(*shapes.nested_cubes(), **SMALL, measure="visibility")
    np.testing.assert_array_equal(result.ao_face[12:], 0.0)
    assert (result.ao_face[:12] > 0.95).all()   # a cube's outside is open
    for measure in ("PMI", "vis", 1, None):
        with pytest.raises(ValueError, match="measure must be one of 'pmi', 'visibility'"):
            vbao_mesh.compute(*shapes.cube(), **SMALL, measure=measure)
