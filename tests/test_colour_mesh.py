"""Colour AO as it lands in the mesh (SPEC §6, issue 33 item 8): under a light image whose red,
green and blue differ, each channel of colour AO reaches its own vertex attribute (`ao_red`,
`ao_green`, `ao_blue`) and its own vertex colour channel, through every way in: the pymeshlab
filter, a `.mlx` script, `vbao ao --colour` and a PLY round trip. tests/test_colour.py checks
the formula; this checks the plumbing, where a swap of two channels would pass it."""
import numpy as np
import pymeshlab
import pytest
from PIL import Image

import vbao_mesh
from vbao_mesh import cli
from vbao_mesh.applications.colour import (colour_ambient_occlusion, colours_from_image,
                                           vertex_colours)
from vbao_mesh.meshlab import mlx
from vbao_mesh.meshlab.meshfile import default_mesh_path, load_meshset, read_arrays

FAST = dict(viewpoints=42, resolution=(320, 240))
SMOOTHING = 2
CHANNELS = ("ao_red", "ao_green", "ao_blue")


@pytest.fixture(scope="module")
def lights(tmp_path_factory):
    """An equirectangular image (16 x 8) whose channels light the sphere from three sides: red
    from above (+Y, the top rows), green from the half towards +X (columns 8-15), blue from
    below, a little of each elsewhere."""
    pixels = np.full((8, 16, 3), 40, np.uint8)
    pixels[:4, :, 0] = 255
    pixels[:, 8:, 1] = 255
    pixels[4:, :, 2] = 255
    path = tmp_path_factory.mktemp("lights") / "lights.png"
    Image.fromarray(pixels).save(path)
    return path


@pytest.fixture(scope="module")
def expected(lights):
    """Per vertex (N, 3): colour AO of the API's result moved to the vertices, red, green and
    blue; checked to differ between every two channels, so that a swap cannot pass."""
    result = vbao_mesh.compute(*read_arrays(default_mesh_path()), **FAST)
    face_colour = colour_ambient_occlusion(result, colours_from_image(lights, result.viewpoints))
    rgb = vertex_colours(result, face_colour, smooth=SMOOTHING)
    for a, b in ((0, 1), (1, 2), (0, 2)):
        assert np.abs(rgb[:, a] - rgb[:, b]).mean() > 0.02
    return rgb


def check_vertex_colour(mesh: pymeshlab.Mesh, rgb: np.ndarray) -> None:
    """Vertex colour channel c = floor(255 colour AO_c), alpha opaque (SPEC §6, "grey")."""
    colour = mesh.vertex_color_matrix()
    for channel in range(3):
        np.testing.assert_allclose(colour[:, channel] * 255, np.floor(rgb[:, channel] * 255),
                                   atol=1e-9, err_msg=f"vertex colour channel {'rgb'[channel]}")
    np.testing.assert_array_equal(colour[:, 3], 1.0)


def check_attributes(mesh: pymeshlab.Mesh, rgb: np.ndarray) -> None:
    for channel, name in enumerate(CHANNELS):
        np.testing.assert_allclose(mesh.vertex_custom_scalar_attribute_array(name),
                                   rgb[:, channel], atol=1e-12, err_msg=name)


def test_the_filter_writes_each_channel_to_its_attribute_and_colour(lights, expected, tmp_path):
    meshset = load_meshset(default_mesh_path())
    meshset.compute_scalar_by_viewpoint_ambient_occlusion(**FAST, smoothing=SMOOTHING,
                                                          colour=str(lights))
    check_attributes(meshset.current_mesh(), expected)
    check_vertex_colour(meshset.current_mesh(), expected)
    meshset.save_current_mesh(str(tmp_path / "colour.ply"))
    reloaded = load_meshset(tmp_path / "colour.ply")  # the PLY round trip keeps the colours
    check_vertex_colour(reloaded.current_mesh(), expected)


def test_multiply_scales_each_channel_of_a_coloured_mesh_by_its_own_ao(lights, expected):
    """`vertex_colour="multiply"` on a mesh whose vertices are (200, 150, 100): channel c
    becomes c x AO_c (MeshLab's colour function makes the byte)."""
    vertices, faces = read_arrays(default_mesh_path())
    base = np.tile([200 / 255, 150 / 255, 100 / 255, 1.0], (len(vertices), 1))
    meshset = pymeshlab.MeshSet()
    meshset.add_mesh(pymeshlab.Mesh(vertices, faces, v_color_matrix=base))
    meshset.compute_scalar_by_viewpoint_ambient_occlusion(**FAST, smoothing=SMOOTHING,
                                                          colour=str(lights),
                                                          vertex_colour="multiply")
    colour = meshset.current_mesh().vertex_color_matrix()
    for channel, value in enumerate((200, 150, 100)):
        np.testing.assert_allclose(colour[:, channel] * 255, value * expected[:, channel],
                                   atol=1.0, err_msg=f"channel {'rgb'[channel]}")


def test_a_script_writes_each_channel_to_its_attribute_and_colour(lights, expected):
    params = "".join(f'<Param name="{name}" type="{kind}" value="{value}"/>' for name, kind, value
                     in (("viewpoints", "RichInt", 42), ("width", "RichInt", 320),
                         ("height", "RichInt", 240), ("smoothing", "RichInt", SMOOTHING),
                         ("colour", "RichString", lights)))
    steps = mlx.parse_script(f'<FilterScript><filter name="{mlx.FILTER_NAME}">{params}'
                             '</filter></FilterScript>')
    meshset = load_meshset(default_mesh_path())
    mlx.run_script(meshset, steps)
    check_attributes(meshset.current_mesh(), expected)
    check_vertex_colour(meshset.current_mesh(), expected)


def test_vbao_ao_colour_writes_each_channel_to_its_vertex_colour(lights, expected, tmp_path):
    assert cli.main(["ao", str(default_mesh_path()), str(tmp_path / "out.ply"), "--viewpoints",
                     "42", "--resolution", "320x240", "--smooth", str(SMOOTHING), "--colour",
                     str(lights), "--quiet"]) == 0
    written = load_meshset(tmp_path / "out.ply")
    check_vertex_colour(written.current_mesh(), expected)
