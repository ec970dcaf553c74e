"""SPEC §2: bounding sphere, eyes, field of view, orientation and pixel-centre rays."""
import dataclasses

import numpy as np
import pytest

import reference
import shapes
from vbao_mesh.engine.cameras import Cameras, UnitFrame, bounding_sphere, fovy_for_distance
from vbao_mesh.engine.raster import item_buffers
from vbao_mesh.engine.sphere import viewpoint_directions


def test_bounding_sphere_uses_only_vertices_that_faces_use():
    vertices, faces = shapes.cube(2.0)
    stray = np.vstack([vertices + [10, 0, 0], [[1e6, 1e6, 1e6]]])
    centre, radius = bounding_sphere(stray, faces)
    np.testing.assert_allclose(centre, [10, 0, 0])
    assert radius == pytest.approx(3 ** 0.5)


def test_eyes_sit_k_radii_out_and_the_sphere_touches_the_image_rows():
    centre, radius, k = np.array([1.0, 2.0, 3.0]), 2.0, 3.0
    cameras = Cameras.around(centre, radius, viewpoint_directions(12), k, (64, 48))
    np.testing.assert_allclose(np.linalg.norm(cameras.eyes - centre, axis=1), k * radius)
    assert cameras.fovy == pytest.approx(2 * np.arcsin(1 / k))
    assert fovy_for_distance(1.5) == pytest.approx(2 * np.arcsin(2 / 3))


def test_frames_are_right_handed_orthonormal_with_image_up_towards_plus_y():
    cameras = Cameras.around(np.zeros(3), 1.0, viewpoint_directions(162), 3.0, (64, 48))
    right, up, forward = cameras.frames()
    for a in (right, up, forward):
        np.testing.assert_allclose(np.linalg.norm(a, axis=1), 1.0)
    np.testing.assert_allclose((right * up).sum(1), 0, atol=1e-12)
    np.testing.assert_allclose(np.cross(right, up), -forward, atol=1e-12)
    np.testing.assert_allclose(forward, -viewpoint_directions(162), atol=1e-12)
    away_from_pole = np.abs(forward[:, 1]) <= 0.99
    assert (up[away_from_pole, 1] > 0).all()


def test_near_the_pole_the_up_hint_is_plus_z():
    cameras = Cameras(np.array([[0.0, 5.0, 0.0]]), np.zeros(3), 0.5, (8, 8))
    right, up, forward = cameras.frames()
    np.testing.assert_allclose(forward[0], [0, -1, 0])
    np.testing.assert_allclose(right[0], np.cross([0, -1, 0], [0, 0, 1]))


@pytest.mark.parametrize("orthographic", [False, True])
def test_pixel_i_j_samples_the_ray_through_its_centre(orthographic):
    """A tiny triangle around the ray through the centre of pixel (i, j) lights only (i, j)."""
    width, height, i, j = 40, 30, 29, 7
    cameras = Cameras(np.array([[0.0, 0.0, 10.0]]), np.zeros(3), 0.6, (width, height), orthographic)
    right, up, forward = reference.look_at(cameras.eyes[0], cameras.target)
    scale = reference.pixels_per_unit(reference.as_views(cameras), 0)
    u, v = (i + 0.5 - width / 2) / scale, (height / 2 - (j + 0.5)) / scale
    if orthographic:
        centre = cameras.eyes[0] + u * right + v * up + 10 * forward
    else:
        centre = cameras.eyes[0] + 10 * (forward + u * right + v * up)
    tiny = 0.2 / scale * (1 if orthographic else 10)
    triangle = centre + tiny * np.array([[-1, -1, 0], [1, -1, 0], [0, 1, 0]])
    seen = item_buffers(triangle, np.array([[0, 1, 2]]), cameras)[0]
    assert list(zip(*np.nonzero(seen >= 0))) == [(j, i)]


# Known answers from the rules of SPEC §2, derived by hand: a camera k R from the centre with
# fovy = 2 asin(1/k) maps a point at offset (a, b) R along (image up, right) in the plane through
# c to sy = H/2 - a (H/2) sqrt(k^2 - 1)/k, sx = W/2 + b (H/2) sqrt(k^2 - 1)/k, since
# tan(asin(1/k)) = 1/sqrt(k^2 - 1); orthographic, with half-height R: sy = H/2 - a H/2.
DISTANCES = [1.05, 1.5, 3.0, 10.0, 100.0]
CENTRE, RADIUS = np.array([0.5, -1.25, 2.0]), 2.0


def sphere_mesh():
    """A level-5 icosphere (20,480 faces) of radius RADIUS at CENTRE: its bounding sphere."""
    vertices, faces = shapes.icosphere(5)
    return vertices * RADIUS + CENTRE, faces


@pytest.mark.parametrize("orthographic", [False, True], ids=["perspective", "orthographic"])
@pytest.mark.parametrize("k", DISTANCES)
def test_the_bounding_sphere_touches_the_top_and_bottom_rows_at_every_distance(k, orthographic):
    """The sphere's image is the disk of radius H/2 around the image centre (perspective: the
    cone of half-angle asin(1/k) meets the image plane in that circle; orthographic: half-height
    R): rows 0 and H - 1 are covered, and the disk's widest row spans H columns, to a pixel."""
    width, height = 300, 200
    vertices, faces = sphere_mesh()
    centre, radius = bounding_sphere(vertices, faces)
    directions = np.array([[0.0, 0.0, 1.0], [0.6, 0.0, 0.8], [0.0, 1.0, 0.0], [0.36, 0.48, 0.8]])
    cameras = Cameras.around(centre, radius, directions, k, (width, height), orthographic)
    for seen in item_buffers(vertices, faces, cameras) >= 0:
        rows, columns = np.flatnonzero(seen.any(axis=1)), np.flatnonzero(seen.any(axis=0))
        assert rows[0] == 0 and rows[-1] == height - 1
        assert abs(columns[0] - (width - height) / 2) <= 1
        assert abs(columns[-1] + 1 - (width + height) / 2) <= 1


def marker(point: np.ndarray, right: np.ndarray, up: np.ndarray, size: float) -> np.ndarray:
    """A triangle (3, 3) of extent `size` around `point` in the plane spanned by right and up."""
    return point + size * np.array([-right - up, right - up, up])


def offset_to(column: int, row: int, k: float, resolution, orthographic: bool):
    """The offset (a, b) R (hand-derived, see above) of the point that lands on the centre of
    pixel (column, row)."""
    width, height = resolution
    reach = height / 2 * (1.0 if orthographic else np.sqrt(k * k - 1) / k)
    return (height / 2 - (row + 0.5)) / reach, (column + 0.5 - width / 2) / reach


# (viewpoint direction u, the image's right and up by the rules, worked out by hand)
C, S = 0.985, np.sqrt(1 - 0.985**2)   # |d . Y| = 0.985 <= 0.99: the up hint is +Y
CP, SP = 0.995, np.sqrt(1 - 0.995**2)  # |d . Y| = 0.995 > 0.99: the up hint is +Z
FRAMES = {
    "equator +z": ([0, 0, 1], [1, 0, 0], [0, 1, 0]),
    "equator +x": ([1, 0, 0], [0, 0, -1], [0, 1, 0]),
    "near the pole, hint +Y": ([S, C, 0], [0, 0, -1], [-C, S, 0]),
    "past 0.99, hint +Z": ([SP, CP, 0], [-CP, SP, 0], [0, 0, 1]),
    "straight down": ([0, 1, 0], [-1, 0, 0], [0, 0, 1]),
    "straight up": ([0, -1, 0], [1, 0, 0], [0, 0, 1]),
}


@pytest.mark.parametrize("orthographic", [False, True], ids=["perspective", "orthographic"])
@pytest.mark.parametrize("frame", FRAMES)
def test_points_land_where_the_rules_put_them(frame, orthographic):
    """Markers on the optical axis land on the image centre, and markers off it where the
    look-at frame (with its up-hint rule near the poles) and the projection put them."""
    u, right, up = (np.array(v, dtype=np.float64) for v in FRAMES[frame])
    resolution, k = (41, 31), 3.0  # odd: the image centre is the centre of pixel (20, 15)
    cameras = Cameras.around(CENTRE, RADIUS, u[None] / np.linalg.norm(u), k, resolution,
                             orthographic)
    size = 0.1 * RADIUS / (resolution[1] / 2)  # about a tenth of a pixel
    on_axis = [CENTRE + t * RADIUS * u for t in (-0.5, 0.0, 0.7)]
    for point in on_axis:
        distance = np.linalg.norm(cameras.eyes[0] - point) / (k * RADIUS)
        seen = item_buffers(marker(point, right, up, size * distance), np.array([[0, 1, 2]]),
                            cameras)[0]
        assert list(zip(*np.nonzero(seen >= 0))) == [(15, 20)], point
    for column, row in [(20, 8), (13, 15), (27, 21), (1, 29)]:
        a, b = offset_to(column, row, k, resolution, orthographic)
        point = CENTRE + RADIUS * (a * up + b * right)
        seen = item_buffers(marker(point, right, up, size), np.array([[0, 1, 2]]), cameras)[0]
        assert list(zip(*np.nonzero(seen >= 0))) == [(row, column)], (column, row)


@pytest.mark.parametrize("frame", FRAMES)
def test_the_reference_derives_the_same_frames_from_the_rules(frame):
    u, right, up = (np.array(v, dtype=np.float64) for v in FRAMES[frame])
    got = reference.look_at(CENTRE + 3 * RADIUS * u, CENTRE)
    for vector, expected in zip(got, (right, up, -u)):
        np.testing.assert_allclose(vector, expected, atol=1e-12)


@pytest.mark.parametrize("orthographic", [False, True], ids=["perspective", "orthographic"])
@pytest.mark.parametrize("k", DISTANCES)
def test_the_reference_puts_the_spheres_tangent_points_on_the_image_edges(k, orthographic):
    """In the plane of d and image up, the sphere's outline seen from the eye touches it at
    c + R (up sqrt(k^2 - 1) - d) / k in perspective (c + R up orthographic): at y = 0 exactly."""
    vertices, faces = sphere_mesh()
    views = reference.views_around(vertices, faces, viewpoint_directions(12), k, (300, 200),
                                   orthographic)
    for view, eye in enumerate(views.eyes):
        right, up, forward = reference.look_at(eye, views.target)
        lift = (1.0 if orthographic else np.sqrt(k * k - 1) / k)
        ahead = 0.0 if orthographic else -1.0 / k  # towards the eye
        tangents = CENTRE + RADIUS * np.array([lift * up + ahead * forward,
                                               -lift * up + ahead * forward])
        sx, sy, _ = reference.screen(tangents, views, view)
        np.testing.assert_allclose(sx, 150.0, atol=1e-9)
        np.testing.assert_allclose(sy, [0.0, 200.0], atol=1e-9)


def test_cameras_are_perspective_unless_asked_and_immutable():
    explicit = Cameras(np.array([[0.0, 0.0, 5.0]]), np.zeros(3), 0.5, (8, 8))
    around = Cameras.around(np.zeros(3), 1.0, viewpoint_directions(12), 3.0, (8, 8))
    assert explicit.orthographic is False and around.orthographic is False
    assert Cameras.around(np.zeros(3), 1.0, viewpoint_directions(12), 3.0, (8, 8),
                          True).orthographic is True
    with pytest.raises(dataclasses.FrozenInstanceError):
        explicit.fovy = 1.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        UnitFrame.of(*shapes.cube()).exponent = 3


@pytest.mark.parametrize("radius", [1e-30, 0.3, 1.0, 3.0, 1e38])
def test_the_unit_frame_is_the_documented_move_and_exact_power_of_two_scale(radius):
    """SPEC/conventions §3: x -> (x - c) 2^-e with 0.5 <= R 2^-e < 1."""
    vertices, faces = shapes.icosphere(1)
    centre = np.array([radius, -2 * radius, 0.5 * radius])
    moved_mesh = vertices * radius + centre
    frame = UnitFrame.of(moved_mesh, faces)
    c, r = bounding_sphere(moved_mesh, faces)
    assert 0.5 <= r * 2.0 ** -frame.exponent < 1
    np.testing.assert_array_equal(frame.centre, c)
    np.testing.assert_array_equal(frame.points(moved_mesh),
                                  np.ldexp(moved_mesh - c, -frame.exponent))
    cameras = Cameras.around(c, r, viewpoint_directions(12), 3.0, (8, 6))
    in_frame = frame.cameras(cameras)
    np.testing.assert_array_equal(in_frame.eyes, np.ldexp(cameras.eyes - c, -frame.exponent))
    np.testing.assert_array_equal(in_frame.target, np.ldexp(c - c, -frame.exponent))
    assert (in_frame.fovy, in_frame.resolution) == (cameras.fovy, cameras.resolution)


def test_at_exactly_the_pole_cosine_the_up_hint_is_still_plus_y():
    """|d . Y| > 0.99 switches the hint to +Z; at 0.99 itself (exact in float here) it is +Y."""
    eye = np.array([0.1, 0.99 * 0.1 / np.sqrt(1 - 0.99**2), 0.0])
    cameras = Cameras(eye[None], np.zeros(3), 0.5, (8, 8))
    right, up, forward = (v[0] for v in cameras.frames())
    assert abs(forward[1]) == 0.99
    np.testing.assert_allclose(right, [0, 0, -1], atol=1e-15)
    np.testing.assert_allclose(reference.look_at(eye, np.zeros(3))[0], [0, 0, -1], atol=1e-15)
    assert up[1] > 0


@pytest.mark.parametrize("where", [0, 1023, 1024, 9215, 9216, 9999])
def test_a_frame_spans_area_where_any_one_face_has_area_and_not_where_none_has(where):
    """10,000 flat faces (sides along one line, or a repeated corner) span no area in any frame,
    whether centred on their line or not; one face of area among them spans it, wherever it
    lies: first, last, or either side of the places where the faces are taken in runs."""
    line = np.outer(np.arange(8.0), [1.0, 2.0, -0.5]) + [3.0, -1.0, 4.0]
    vertices = np.vstack([line, [[3.0, 5.0, 4.0]]])
    rng = np.random.default_rng(where)
    flat = rng.integers(0, 8, size=(10_000, 3))
    flat[::7, 2] = flat[::7, 0]
    frames = [UnitFrame.of(vertices, flat), UnitFrame.around(np.array([5.0, -3.0, 2.0]), 10.0)]
    one = flat.copy()
    one[where] = [0, 1, 8]
    for frame in frames:
        assert not frame.spans_area(vertices, flat)
        assert frame.spans_area(vertices, one)
    assert not frames[0].spans_area(vertices, flat[:0])
