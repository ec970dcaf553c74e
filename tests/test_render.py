"""Headless pictures from the item buffer: interpolation, coverage, shading, NPR and the views."""
import numpy as np
import pytest
from PIL import Image

import shapes
from vbao_mesh import compute
from vbao_mesh.pictures import npr
from vbao_mesh.engine.cameras import Cameras
from vbao_mesh.meshlab.meshfile import default_mesh_path, read_arrays
from vbao_mesh.pictures.figures import LUMINANCE, mesh_picture
from vbao_mesh.engine.raster import item_buffers
from vbao_mesh.pictures.render import AMBIENT, BACKGROUND, grey, rasterise, to_bytes
from vbao_mesh.applications.views import (direction_from_angles, parse_view, picture_camera, view_direction,
                             worst_views)

SIZE = (96, 72)


@pytest.fixture(scope="module")
def dragon():
    vertices, faces = read_arrays(default_mesh_path())
    result = compute(vertices, faces, viewpoints=42, resolution=(160, 120))
    camera = picture_camera(vertices, faces, direction_from_angles(90, 0), SIZE)
    return vertices, faces, result, camera, rasterise(vertices, faces, camera)[0]


def luminance(image: Image.Image) -> float:
    return float((np.asarray(image) / 255.0 @ LUMINANCE).mean())


@pytest.mark.parametrize("orthographic", [False, True])
def test_interpolated_positions_lie_on_each_pixel_ray(orthographic):
    """Barycentrics are perspective-correct: the interpolated point projects to the pixel centre."""
    vertices, faces = shapes.planar_grid(6)
    direction = np.array([[0.3, 0.4, 0.866]]) / np.linalg.norm([0.3, 0.4, 0.866])
    cameras = Cameras.around(np.zeros(3), 0.75, direction, 1.5, SIZE, orthographic)
    view = rasterise(vertices, faces, cameras)[0]
    (right,), (up,), (forward,) = cameras.frames()
    offset = view.smooth(vertices) - cameras.eyes[0]
    x, y, z = offset @ right, offset @ up, offset @ forward
    scale = cameras.scales()[0] / (1.0 if orthographic else z)
    rows, columns = np.nonzero(view.covered)
    assert len(rows) > 1000
    np.testing.assert_allclose(SIZE[0] / 2 + scale * x, columns + 0.5, atol=0.01)
    np.testing.assert_allclose(SIZE[1] / 2 - scale * y, rows + 0.5, atol=0.01)
    np.testing.assert_allclose(view.depth, z if orthographic else np.linalg.norm(offset, axis=1))


def test_the_object_covers_exactly_the_pixels_the_item_buffer_says(dragon):
    vertices, faces, _, camera, view = dragon
    white = np.ones((len(vertices), 3))
    pixels = np.asarray(mesh_picture(view, faces, white))
    assert pixels.shape == (SIZE[1], SIZE[0], 3) and pixels.dtype == np.uint8
    covered = item_buffers(vertices, faces, camera)[0] >= 0
    assert 0.2 < covered.mean() < 0.8
    np.testing.assert_array_equal((pixels == 255).all(axis=2), covered)
    np.testing.assert_array_equal((pixels == to_bytes(np.asarray(BACKGROUND))).all(axis=2),
                                  ~covered)


@pytest.mark.parametrize("shade", ["ao", "ao+lambert", "faces"])
def test_darker_ao_renders_darker(dragon, shade):
    vertices, faces, result, _, view = dragon
    ao, ao_face = result.ao_vertex(), result.ao_face
    means = [luminance(mesh_picture(view, faces, grey(s * ao), shade,
                                    face_colours=grey(s * ao_face))) for s in (1.0, 0.7, 0.4)]
    assert means[0] > means[1] > means[2]


def test_lambert_is_two_sided_with_an_ambient_floor():
    vertices, faces = shapes.planar_grid(4)
    front, back, grazing = rasterise(vertices, faces, Cameras.around(
        np.zeros(3), 0.75, np.array([[0, 0, 1.0], [0, 0, -1.0], [0, 0.995, 0.0999]]), 3.0, SIZE))
    np.testing.assert_allclose(np.sort(front.lambert()), np.sort(back.lambert()))
    assert front.lambert().min() > 0.95
    assert AMBIENT <= grazing.lambert().min() and grazing.lambert().max() < AMBIENT + 0.1


def test_palettes_parse_from_names_and_hex_lists():
    assert npr.parse_palette("coloroid-warm").shape == (5, 3)
    np.testing.assert_allclose(npr.parse_palette("#000000, #ff8000"),
                               [[0, 0, 0], [1, 128 / 255, 0]])
    for bad in ("#ff0000", "nope", "#12345,#000000", ""):
        with pytest.raises(ValueError, match="palette must be"):
            npr.parse_palette(bad)


def test_npr_takes_earlier_colours_for_lower_ao_and_draws_the_outline(dragon):
    vertices, faces, result, _, view = dragon
    palette = npr.parse_palette("coloroid-cool")
    levels = np.linspace(0, 1, 101)
    edges = npr.palette_edges(levels, len(palette))
    index = [int(np.flatnonzero((palette == colour).all(axis=1))[0])
             for colour in npr.quantised(levels, palette, edges)]
    assert index == sorted(index) and set(index) == set(range(len(palette)))

    pixels = np.asarray(mesh_picture(view, faces, grey(result.ao_vertex()), palette=palette))
    shaded = palette[:, None, :] * np.array(npr.CEL_SHADES)[None, :, None]
    allowed = {tuple(c) for c in to_bytes(shaded).reshape(-1, 3)}
    allowed |= {tuple(to_bytes(np.asarray(c))) for c in (npr.LINE_COLOUR, BACKGROUND)}
    assert {tuple(p) for p in pixels.reshape(-1, 3)} <= allowed
    line = (pixels == to_bytes(np.asarray(npr.LINE_COLOUR))).all(axis=2)
    covered = view.covered
    outline = covered & ~(np.roll(covered, 1, 0) & np.roll(covered, -1, 0) &
                          np.roll(covered, 1, 1) & np.roll(covered, -1, 1))
    assert line[outline].all() and line[covered].mean() < 0.5


def test_views_follow_the_stated_angle_convention(dragon):
    np.testing.assert_allclose(direction_from_angles(0, 0), [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(direction_from_angles(90, 0), [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(direction_from_angles(30, 90), [0, 1, 0], atol=1e-12)
    assert parse_view("best") == "best" and parse_view(" Worst") == "worst"
    assert parse_view("7") == 7 and parse_view("-30,15.5") == (-30.0, 15.5)
    for bad in ("up", "1,2,3", "0,91", "nan,0"):
        with pytest.raises(ValueError, match="view must be"):
            parse_view(bad)
    result = dragon[2]
    best = view_direction("best", result.viewpoints, result)
    np.testing.assert_array_equal(best, result.viewpoints[result.best_view])
    worst = view_direction("worst", result.viewpoints, result)
    np.testing.assert_array_equal(worst, result.viewpoints[worst_views(result)[0]])
    np.testing.assert_array_equal(view_direction(5, result.viewpoints), result.viewpoints[5])
    with pytest.raises(ValueError, match="out of range"):
        view_direction(42, result.viewpoints)
    with pytest.raises(ValueError, match="needs PMI"):
        view_direction("best", result.viewpoints)
