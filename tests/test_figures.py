"""The picture commands: render, sphere, compare and grid, their files, and their errors."""
from pathlib import Path

import numpy as np
import pymeshlab
import pytest
from PIL import Image

import shapes
import vbao_mesh
from vbao_mesh import compute
from vbao_mesh.applications.views import direction_from_angles, picture_camera
from vbao_mesh.engine.raster import item_buffers
from vbao_mesh.pictures.render import AMBIENT, rasterise
from vbao_mesh.pictures.classic_ao import clipped_like_ours, meshlab_ambient_occlusion
from vbao_mesh.cli import main
from vbao_mesh.pictures.layout import CAPTION_HEIGHT, GAP
from vbao_mesh.meshlab.meshfile import default_mesh_path, read_arrays
from vbao_mesh.applications.resultfile import load_result, save_result

DRAGON = str(default_mesh_path())
QUICK = ["--viewpoints", "42", "--resolution", "160x120"]
RENDER_ARGS = ["--size", "96x72", "--view", "90,0", "--shade", "ao+lambert", "--smooth", "2",
               *QUICK]


def picture(path: Path) -> np.ndarray:
    with Image.open(path) as image:
        assert image.format == "PNG" and image.mode == "RGB"
        return np.asarray(image).astype(np.int64)


def test_a_render_is_the_interpolated_ao_times_lambert_exactly_where_the_item_buffer_says(
        tmp_path):
    """`vbao render --shade ao+lambert` of the dragon, pixel for pixel: background grey where
    the item buffer of the picture's camera sees nothing, elsewhere the vertex AO (2 smoothing
    passes) interpolated at the pixel times the two-sided Lambert term, rounded to 8 bits. The
    pieces are checked by their own properties (tests/test_render.py); this checks the command
    puts them together as it says."""
    out = tmp_path / "dragon.png"
    assert main(["render", DRAGON, str(out), *RENDER_ARGS]) == 0
    vertices, faces = read_arrays(DRAGON)
    ao = vbao_mesh.compute(vertices, faces, viewpoints=42, resolution=(160, 120)).ao_vertex(2)
    camera = picture_camera(vertices, faces, direction_from_angles(90, 0), (96, 72))
    fragments = rasterise(vertices, faces, camera)[0]
    np.testing.assert_array_equal(fragments.face, item_buffers(vertices, faces, camera)[0])
    expected = np.full((72, 96, 3), 128)
    shade = fragments.smooth(ao[:, None])[:, 0] * (AMBIENT + (1 - AMBIENT) * fragments.facing())
    expected[fragments.covered] = np.round(np.clip(shade, 0, 1) * 255)[:, None]
    np.testing.assert_array_equal(picture(out), expected)
    assert fragments.covered.mean() > 0.2


def test_the_same_input_gives_the_same_bytes(tmp_path):
    first, second = tmp_path / "a.png", tmp_path / "b.png"
    for out in (first, second):
        assert main(["render", DRAGON, str(out), "--size", "64x48", "--npr", "coloroid-warm",
                     *QUICK]) == 0
    assert first.read_bytes() == second.read_bytes()


def test_vertex_colours_in_the_file_are_what_render_shows(tmp_path):
    vertices, faces = shapes.icosphere(2)
    red = np.tile([1.0, 0.0, 0.0, 1.0], (len(vertices), 1))
    meshset = pymeshlab.MeshSet()
    meshset.add_mesh(pymeshlab.Mesh(vertices, faces, v_color_matrix=red))
    mesh_path, out = tmp_path / "red.ply", tmp_path / "red.png"
    meshset.save_current_mesh(str(mesh_path))
    assert main(["render", str(mesh_path), str(out), "--view", "0,0", "--size", "48x48"]) == 0
    pixels = picture(out)
    assert (pixels == [255, 0, 0]).all(axis=2).mean() > 0.4
    assert ((pixels == [255, 0, 0]) | (pixels == [128, 128, 128])).all(axis=2).all()


def test_a_mesh_whose_vertices_are_all_white_is_drawn_with_its_ao_as_one_without_colours(
        tmp_path):
    """pymeshlab and MeshLab save white vertex colours for a mesh nobody coloured: they carry
    no picture, so render draws the AO, as for the same mesh saved without colours."""
    meshset = pymeshlab.MeshSet()
    meshset.add_mesh(pymeshlab.Mesh(*read_arrays(DRAGON)))   # white, as pymeshlab makes it
    white, plain = tmp_path / "white.ply", tmp_path / "plain.ply"
    meshset.save_current_mesh(str(white), save_vertex_color=True)
    meshset.save_current_mesh(str(plain), save_vertex_color=False)
    reloaded = pymeshlab.MeshSet()
    reloaded.load_new_mesh(str(white))
    assert reloaded.current_mesh().has_vertex_color()
    assert (reloaded.current_mesh().vertex_color_matrix() == 1).all()
    pictures = []
    for mesh in (white, plain):
        out = tmp_path / f"{mesh.stem}.png"
        assert main(["render", str(mesh), str(out), *RENDER_ARGS]) == 0
        pictures.append(picture(out))
    np.testing.assert_array_equal(pictures[0], pictures[1])
    assert len(np.unique(pictures[0][..., 0])) > 50, "AO's greys, not one white"


def test_a_result_file_round_trips_and_draws_the_sphere(tmp_path):
    result = compute(*shapes.triangle_soup(30), viewpoints=42, resolution=(96, 72))
    saved_path, out = tmp_path / "soup.npz", tmp_path / "sphere.png"
    save_result(result, saved_path)
    saved = load_result(saved_path)
    for name in ("viewpoints", "p_v", "pmi_v", "vmi", "pmi", "ao_face"):
        np.testing.assert_array_equal(getattr(saved, name), getattr(result, name))
    assert saved.resolution == (96, 72) and saved.distance == 3.0 and saved.orthographic
    assert main(["sphere", str(saved_path), str(out), "--size", "64x64"]) == 0
    pixels = picture(out)
    assert pixels.shape[0] == 64 + CAPTION_HEIGHT and pixels.shape[1] > 2 * 64 + 2 * GAP
    warm = (pixels[..., 0] > pixels[..., 2] + 60).any()
    cold = (pixels[..., 2] > pixels[..., 0] + 60).any()
    assert warm and cold


def test_compare_puts_two_panels_of_the_requested_size_side_by_side(tmp_path):
    out = tmp_path / "compare.png"
    assert main(["compare", DRAGON, str(out), "--size", "80x60", "--rays", "16", *QUICK]) == 0
    pixels = picture(out)
    assert pixels.shape == (60 + CAPTION_HEIGHT, 2 * 80 + GAP, 3)
    left, right = pixels[CAPTION_HEIGHT:, :80], pixels[CAPTION_HEIGHT:, 80 + GAP:]
    object_left, object_right = (left != 128).any(axis=2), (right != 128).any(axis=2)
    assert (object_left == object_right).mean() > 0.99  # one camera (a grey 128 may hide a pixel)
    assert object_left.mean() > 0.1 and not np.array_equal(left, right)


def test_meshlab_ao_is_higher_where_the_surface_is_open():
    """A floor (normals +z) under a hovering cube: darkest beneath the cube, open at its rim."""
    floor, floor_faces = shapes.planar_grid(8, jitter=0.0)
    box, box_faces = shapes.cube(1.0)
    vertices = np.vstack([floor * 4.0, box + [0.0, 0.0, 0.55]])
    faces = np.vstack([floor_faces, box_faces + len(floor)])
    quality = meshlab_ambient_occlusion(vertices, faces, rays=64)[:len(floor)]
    reach = np.abs(floor[:, :2] * 4.0).max(axis=1)
    assert quality[reach <= 0.5].max() < quality[reach == 2.0].min()


def test_the_grid_has_a_tile_per_resolution_and_viewpoint_count(tmp_path):
    out = tmp_path / "grid.png"
    assert main(["grid", DRAGON, str(out), "--size", "64x48", "--resolutions", "80x60",
                 "160x120", "--viewpoints", "12", "42"]) == 0
    tile_w, tile_h = 64, 48 + CAPTION_HEIGHT
    assert picture(out).shape == (2 * tile_h + GAP, 2 * tile_w + GAP, 3)


@pytest.mark.parametrize("arguments, message", [
    (["render", "no-such-mesh.ply", "{out}"], "no such file"),
    (["render", DRAGON, "{out}.jpg"], "must be a .png"),
    (["render", DRAGON, "{missing}/x.png"], "does not exist"),
    (["sphere", "{corrupt}", "{out}"], "not a vbao result file"),
    (["compare", "{corrupt_mesh}", "{out}"], "cannot read mesh"),
    (["render", DRAGON, "{out}", "--view", "1000", *QUICK], "out of range"),
])
def test_bad_input_is_one_line_exit_2_and_no_output(tmp_path, capsys, arguments, message):
    (tmp_path / "corrupt.npz").write_bytes(b"not a zip")
    (tmp_path / "corrupt.ply").write_bytes(b"ply\nformat binary_little_endian 1.0\nnonsense\n")
    names = dict(out=tmp_path / "out.png", missing=tmp_path / "missing",
                 corrupt=tmp_path / "corrupt.npz", corrupt_mesh=tmp_path / "corrupt.ply")
    assert main([a.format(**names) for a in arguments]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err and "Traceback" not in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["corrupt.npz", "corrupt.ply"]


def test_bad_options_are_refused_by_the_parser(capsys):
    for arguments in (["--view", "up"], ["--npr", "#12"],
                      ["--shade", "faces", "--npr", "coloroid-cool"]):
        with pytest.raises(SystemExit) as stop:
            main(["render", DRAGON, "out.png", *arguments])
        assert stop.value.code == 2
    assert "view must be" in capsys.readouterr().err


def test_an_existing_output_is_kept_unless_forced(tmp_path, capsys):
    out = tmp_path / "kept.png"
    out.write_bytes(b"precious")
    arguments = ["render", DRAGON, str(out), "--size", "32x24", *QUICK]
    assert main(arguments) == 2 and "--force" in capsys.readouterr().err
    assert out.read_bytes() == b"precious"
    assert main([*arguments, "--force"]) == 0 and picture(out).shape == (24, 32, 3)



def test_classic_ao_goes_through_the_same_percentile_clip_as_our_map():
    """clip=(0, 100) is MeshLab's AO stretched min-max over the used vertices; a clip at
    (10, 90) saturates about a tenth of them at each end, like our map's faces."""
    vertices, faces = shapes.planar_grid(8, jitter=0.0)
    classic = np.linspace(0.2, 0.9, len(vertices))
    plain = clipped_like_ours(classic, faces, (0, 100))
    np.testing.assert_allclose(plain, (classic - 0.2) / 0.7)
    clipped = clipped_like_ours(classic, faces, (10, 90))
    assert 0.08 < (clipped == 0).mean() < 0.12 and 0.08 < (clipped == 1).mean() < 0.12


def test_classic_ao_of_a_mesh_far_from_the_origin_equals_the_centred_meshs():
    """MeshLab's Embree AO traces float32 rays from each face: 1e3 units from the origin they
    hit their own faces and the open surface comes out black. It runs on the mesh moved to its
    bounding sphere's centre, so the classic panel of `vbao compare` does not depend on where
    the mesh sits."""
    vertices, faces = read_arrays(DRAGON)
    centred = vertices - vbao_mesh.bounding_sphere(vertices, faces)[0]
    far = centred + [1e3, 0.0, 0.0]
    here = meshlab_ambient_occlusion(centred, faces)
    assert (here == 0).mean() < 0.01  # the centred mesh's open faces are open
    np.testing.assert_allclose(meshlab_ambient_occlusion(far, faces), here, atol=1e-6)


def test_classic_ao_of_a_large_mesh_equals_the_same_mesh_at_unit_size():
    """The tolerance by which Embree's rays leave their face does not grow with the mesh either:
    the shared dragon scaled to a bounding radius of 1024 units (lucy's is 920) paints open faces
    black. It runs on the mesh scaled to a unit bounding radius too (which changes no
    occlusion), so the classic panel does not depend on the mesh's units."""
    vertices, faces = read_arrays(DRAGON)
    centre, radius = vbao_mesh.bounding_sphere(vertices, faces)
    unit = (vertices - centre) / radius
    here = meshlab_ambient_occlusion(unit, faces)
    assert (here == 0).mean() < 0.01  # the unit mesh's open faces are open
    np.testing.assert_allclose(meshlab_ambient_occlusion(unit * 1024.0, faces), here, atol=1e-6)


def test_the_classic_panel_of_vbao_compare_does_not_move_with_the_mesh(tmp_path):
    vertices, faces = read_arrays(DRAGON)
    centred = vertices - vbao_mesh.bounding_sphere(vertices, faces)[0]
    panels = []
    for name, offset in (("centred", 0.0), ("far", 1e3)):
        meshset = pymeshlab.MeshSet()
        meshset.add_mesh(pymeshlab.Mesh(centred + [offset, 0.0, 0.0], faces))
        meshset.save_current_mesh(str(tmp_path / f"{name}.ply"))
        assert main(["compare", str(tmp_path / f"{name}.ply"), str(tmp_path / f"{name}.png"),
                     "--size", "96x72", "--view", "90,0", "--quiet", *QUICK]) == 0
        image = picture(tmp_path / f"{name}.png")
        panels.append(image[:, image.shape[1] // 2:])
    assert np.abs(panels[0] - panels[1]).max() <= 1
