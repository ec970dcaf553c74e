"""Colour ambient occlusion (paper, formula 12) and the equirectangular warp of an image onto the
viewpoint sphere."""
from pathlib import Path

import numpy as np
import PIL.Image
import pytest

import shapes
import vbao_mesh
from vbao_mesh.applications import colour
from vbao_mesh.applications.colour import (colour_ambient_occlusion, colours_from_image, information_matrix,
                              vertex_colours)
from vbao_mesh.meshlab.meshfile import default_mesh_path, read_arrays

SMALL = dict(viewpoints=42, resolution=(160, 120))
RED, BLUE = [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]


@pytest.fixture(scope="module")
def dragon():
    """The bundled dragon at 42 views of 160 x 120, pixel centres alone: faces smaller than a
    pixel in every view stay unseen."""
    return vbao_mesh.compute(*read_arrays(default_mesh_path()), subpixel=False, **SMALL)


@pytest.fixture(scope="module")
def cube():
    return vbao_mesh.compute(*shapes.cube(), orthographic=True, **SMALL)


def test_the_information_matrix_holds_the_elements_of_i_o_v_and_sums_to_pmi(cube, dragon):
    """I(o, v) = p(v|o) log2(p(v|o) / p(v)), checked densely, and sum_v I(o, v) = I(o, V)."""
    counts = cube.counts().toarray()
    posterior = cube.p_v[:, None] * counts / cube.a_v[:, None] / cube.p_o
    with np.errstate(divide="ignore", invalid="ignore"):
        dense = np.where(counts > 0, posterior * np.log2(posterior / cube.p_v[:, None]), 0.0)
    np.testing.assert_allclose(information_matrix(cube).toarray(), dense, rtol=1e-12, atol=1e-15)
    pmi = information_matrix(dragon).sum(axis=0)
    np.testing.assert_allclose(pmi[dragon.seen], dragon.pmi[dragon.seen], rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("grey", [0.0, 0.25, 0.7])
def test_a_uniform_colour_gives_the_grey_map_in_every_channel(dragon, grey):
    colour = colour_ambient_occlusion(dragon, np.full((42, 3), grey))
    never_counted = dragon.counts().sum(axis=0) == 0
    assert dragon.unseen_faces == never_counted.sum() > 0     # the test has unseen faces
    np.testing.assert_array_equal(~dragon.seen, never_counted)
    assert (colour[~dragon.seen] == 0).all()
    for channel in colour.T:
        np.testing.assert_allclose(channel, dragon.ao_face, atol=1e-10)
    np.testing.assert_allclose(vertex_colours(dragon, colour, smooth=2),
                               np.repeat(dragon.ao_vertex(smooth=2)[:, None], 3, axis=1),
                               atol=1e-10)
    # unsmoothed unless asked, as the grey map's ao_vertex()
    np.testing.assert_allclose(vertex_colours(dragon, colour),
                               np.repeat(dragon.ao_vertex()[:, None], 3, axis=1), atol=1e-10)


def test_white_light_from_every_view_leaves_every_seen_face_open(dragon):
    """Lights of colour 1 darken nothing: every channel of a seen face is 1, unseen faces 0
    (no division by the lights' zero darkness)."""
    colour = colour_ambient_occlusion(dragon, np.ones((42, 3)))
    assert (colour[dragon.seen] == 1).all() and (colour[~dragon.seen] == 0).all()


def test_the_three_channels_share_one_min_and_max(dragon):
    """Lights (0.5, 0, 0) everywhere: I_R = PMI / 2 and I_G = I_B = PMI, normalised together over
    [min PMI / 2, max PMI] with clip (0, 100), so red is brighter than the grey map and green
    and blue darker."""
    dragon = dragon.reweighted(None, clip=(0, 100), tone="linear")
    colour = colour_ambient_occlusion(dragon, np.tile([0.5, 0.0, 0.0], (42, 1)))
    pmi = dragon.pmi[dragon.seen]
    low, high = pmi.min() / 2, pmi.max()
    np.testing.assert_allclose(colour[dragon.seen, 0], 1 - (pmi / 2 - low) / (high - low),
                               atol=1e-10)
    for channel in (1, 2):
        np.testing.assert_allclose(colour[dragon.seen, channel], 1 - (pmi - low) / (high - low),
                                   atol=1e-10)


def test_a_light_whose_r_g_and_b_all_differ_gives_each_channel_its_own_formula(dragon):
    """Light (0.2, 0.5, 0.9) everywhere: I_a = (1 - c_a) PMI per channel a, so R = 0.8 PMI,
    G = 0.5 PMI, B = 0.1 PMI, normalised together over [0.1 min PMI, 0.8 max PMI] with clip
    (0, 100) and the linear tone (the lights' mean darkness, which divides every channel,
    cancels). Checked channel by channel: swapped or repeated channels fail."""
    dragon = dragon.reweighted(None, clip=(0, 100), tone="linear")
    light = np.array([0.2, 0.5, 0.9])
    colour = colour_ambient_occlusion(dragon, np.tile(light, (42, 1)))
    pmi = dragon.pmi[dragon.seen]
    low, high = 0.1 * pmi.min(), 0.8 * pmi.max()
    for channel, share in enumerate(1 - light):
        np.testing.assert_allclose(colour[dragon.seen, channel],
                                   1 - (share * pmi - low) / (high - low), atol=1e-10,
                                   err_msg=f"channel {'RGB'[channel]}")
    assert (colour[dragon.seen, 2] >= colour[dragon.seen, 1]).all()   # more light, lighter
    assert (colour[dragon.seen, 1] >= colour[dragon.seen, 0]).all()


def test_two_colours_on_opposite_hemispheres_tint_the_faces_that_face_them(cube):
    """Red light from x > 0, blue from x < 0, white on the x = 0 circle: the +x side is red, the
    -x side blue, and the sides between, seen from both halves alike, are neutral. Under the
    linear map: the equalised tone spreads the 36 channel values of 12 faces by rank, which
    leaves red and blue on the sides between up to 0.03 apart."""
    cube = cube.reweighted(None, tone="linear")
    x = cube.viewpoints[:, 0]
    colours = np.where(x[:, None] > 0, RED, np.where(x[:, None] < 0, BLUE, 1.0))
    colour = colour_ambient_occlusion(cube, colours)
    red, green, blue = colour.T
    plus_x, minus_x, between = [2, 3], [0, 1], np.r_[4:12]
    assert (red[plus_x] > blue[plus_x] + 0.5).all() and (red[plus_x] > green[plus_x] + 0.5).all()
    assert (blue[minus_x] > red[minus_x] + 0.5).all()
    assert (blue[minus_x] > green[minus_x] + 0.5).all()
    np.testing.assert_allclose(red[between], blue[between], atol=0.02)
    assert colour.min() == 0.0 and colour.max() == 1.0  # one min and max over all channels


def test_the_equirectangular_warp_follows_the_documented_pixel_mapping():
    """Column floor(W (atan2(x, z) + pi) / 2 pi) mod W, row floor(H acos(y) / pi): +Y on the top
    row, +Z in the centre column, -X at W/4, +X at 3W/4, -Z on the seam at column 0."""
    width, height = 8, 4
    codes = np.arange(width * height).reshape(height, width)
    image = PIL.Image.fromarray(np.stack([codes, codes, codes], -1).astype(np.uint8))
    directions = np.array([[0, 1, 0], [0, -1, 0], [0, 0, 1], [-1, 0, 0], [1, 0, 0], [0, 0, -1],
                           [0.5, 0.5, 0.5 * np.sqrt(2)]])
    want = [(0, 4), (3, 4), (2, 4), (2, 2), (2, 6), (2, 0), (1, 4)]  # (row, column)
    got = np.rint(colours_from_image(image, directions)[:, 0] * 255).astype(int)
    assert got.tolist() == [codes[row, column] for row, column in want]


def test_an_image_file_gives_one_colour_per_viewpoint(cube, tmp_path):
    """A picture red on its left half (x < 0) and blue on its right half (x > 0)."""
    pixels = np.zeros((32, 64, 3), dtype=np.uint8)
    pixels[:, :32, 0] = 255
    pixels[:, 32:, 2] = 255
    path = tmp_path / "sky.png"
    PIL.Image.fromarray(pixels).save(path)
    colours = colours_from_image(path, cube.viewpoints)
    x = cube.viewpoints[:, 0]
    np.testing.assert_array_equal(colours[x < 0], np.tile(RED, ((x < 0).sum(), 1)))
    np.testing.assert_array_equal(colours[x > 0], np.tile(BLUE, ((x > 0).sum(), 1)))
    grey = tmp_path / "grey.png"
    PIL.Image.fromarray(np.full((4, 8), 51, dtype=np.uint8)).save(grey)
    np.testing.assert_allclose(colours_from_image(grey, cube.viewpoints), 0.2)


@pytest.mark.parametrize("colours, message", [
    (np.ones((41, 3)), "colours must be one RGB triple per viewpoint, shape (42, 3), got (41, 3)"),
    (np.ones(3), "colours must be one RGB triple per viewpoint, shape (42, 3), got (3,)"),
    (np.full((42, 3), 1.5), "colours must be finite values in [0, 1]"),
    (np.full((42, 3), -0.5), "colours must be finite values in [0, 1]"),
    (np.full((42, 3), np.nan), "colours must be finite values in [0, 1]"),
])
def test_bad_colours_raise_a_clear_value_error(cube, colours, message):
    with pytest.raises(ValueError) as error:
        colour_ambient_occlusion(cube, colours)
    assert str(error.value) == message


def test_a_light_image_of_more_than_the_limit_is_refused_at_its_header(cube, tmp_path,
                                                                      monkeypatch):
    monkeypatch.setattr(colour, "MAX_IMAGE_PIXELS", 32)
    assert colour.MAX_IMAGE_PIXELS == 32
    at_limit, over = tmp_path / "8x4.png", tmp_path / "11x3.png"
    PIL.Image.fromarray(np.zeros((4, 8, 3), np.uint8)).save(at_limit)
    PIL.Image.fromarray(np.zeros((3, 11, 3), np.uint8)).save(over)
    assert colours_from_image(at_limit, cube.viewpoints).shape == (42, 3)
    with pytest.raises(ValueError) as error:
        colours_from_image(over, cube.viewpoints)
    assert str(error.value) == (f"{over}: 11x3 = 33 pixels, more than a light image needs "
                                "(at most 32)")
    with pytest.raises(ValueError) as error:
        colours_from_image(PIL.Image.new("RGB", (40, 1)), cube.viewpoints)
    assert "40x1 = 40 pixels" in str(error.value)


def test_the_default_limit_is_16_megapixels():
    assert colour.MAX_IMAGE_PIXELS == 2**24


def test_an_unreadable_image_raises_a_clear_value_error(cube, tmp_path):
    text = tmp_path / "notes.png"
    text.write_text("not a picture")
    for path, reason in ((text, "cannot read image (UnidentifiedImageError)"),
                         (tmp_path / "missing.png", "no such file"),
                         (tmp_path, "is a folder, not a file"),
                         (Path("/dev/zero"), "not a regular file (a device, pipe or socket)")):
        with pytest.raises(ValueError) as error:
            colours_from_image(path, cube.viewpoints)
        assert str(error.value) == f"{path}: {reason}"


def test_a_decompression_bomb_and_a_truncated_image_are_refused_in_one_line(cube, tmp_path,
                                                                           monkeypatch):
    image = tmp_path / "light.png"
    PIL.Image.fromarray(np.zeros((40, 80, 3), np.uint8)).save(image)
    truncated = tmp_path / "cut.png"
    truncated.write_bytes(image.read_bytes()[:-40])
    with pytest.raises(ValueError) as error:
        colours_from_image(truncated, cube.viewpoints)
    assert str(error.value) == f"{truncated}: cannot read image (OSError)"
    monkeypatch.setattr(PIL.Image, "MAX_IMAGE_PIXELS", 1000)  # PIL's own bomb limit
    with pytest.raises(ValueError) as error:
        colours_from_image(image, cube.viewpoints)
    assert str(error.value) == f"{image}: image too large (a decompression bomb?)"


def test_directions_a_rounding_past_the_poles_take_the_top_and_bottom_rows():
    pixels = np.zeros((4, 8, 3), np.uint8)
    pixels[0], pixels[-1] = 255, 51
    light = PIL.Image.fromarray(pixels)
    poles = np.array([[0.0, np.nextafter(1.0, 2.0), 0.0], [0.0, np.nextafter(-1.0, -2.0), 0.0]])
    np.testing.assert_allclose(colours_from_image(light, poles), [[1.0] * 3, [0.2] * 3])
