"""SPEC §2: bounding sphere, eyes, field of view, orientation and pixel-centre rays."""
import numpy as np
import pytest

import shapes
from vbao_mesh.engine.cameras import Cameras, bounding_sphere, fovy_for_distance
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
    right, up, forward = (f[0] for f in cameras.frames())
    scale = cameras.scales()[0]
    u, v = (i + 0.5 - width / 2) / scale, (height / 2 - (j + 0.5)) / scale
    if orthographic:
        centre = cameras.eyes[0] + u * right + v * up + 10 * forward
    else:
        centre = cameras.eyes[0] + 10 * (forward + u * right + v * up)
    tiny = 0.2 / scale * (1 if orthographic else 10)
    triangle = centre + tiny * np.array([[-1, -1, 0], [1, -1, 0], [0, 1, 0]])
    seen = item_buffers(triangle, np.array([[0, 1, 2]]), cameras)[0]
    assert list(zip(*np.nonzero(seen >= 0))) == [(j, i)]
