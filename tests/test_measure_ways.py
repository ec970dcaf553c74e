"""measure="visibility" on every way in (issue 33 item 3): the pymeshlab filter and what lands
in the mesh (SPEC §6: the face attribute `visibility` beside `pmi` and `ao`), the `.mlx`
parameter, `--measure` on `vbao ao`, `batch`, `render`, `compare` and `grid`, refused where no
map is made; PMI stays the default everywhere."""
import numpy as np
import pymeshlab
import pytest
from PIL import Image

import shapes
import vbao_mesh
from vbao_mesh import cli, meshlab
from vbao_mesh.applications.views import direction_from_angles, picture_camera
from vbao_mesh.cli.main import build_parser
from vbao_mesh.cli.options import filter_options, map_options
from vbao_mesh.meshlab import mlx
from vbao_mesh.meshlab.meshfile import default_mesh_path, load_meshset, read_arrays
from vbao_mesh.pictures.figures import mesh_picture
from vbao_mesh.pictures.render import grey, rasterise

FAST = dict(viewpoints=42, resolution=(160, 120))
FAST_ARGS = ["--viewpoints", "42", "--resolution", "160x120"]


@pytest.fixture(scope="module")
def dragon():
    vertices, faces = read_arrays(default_mesh_path())
    return vertices, faces, vbao_mesh.compute(vertices, faces, **FAST, measure="visibility")


def test_the_filter_writes_the_visibility_beside_pmi_and_ao(dragon):
    vertices, faces, result = dragon
    meshset = load_meshset(default_mesh_path())
    meshset.compute_scalar_by_viewpoint_ambient_occlusion(**FAST, measure="visibility",
                                                          face_quality="ao", smoothing=2)
    mesh = meshset.current_mesh()
    for name, values in (("visibility", result.visibility), ("ao", result.visibility),
                         ("pmi", np.where(result.seen, result.pmi, np.nanmax(result.pmi)))):
        np.testing.assert_allclose(mesh.face_custom_scalar_attribute_array(name), values,
                                   rtol=1e-12, err_msg=name)
    np.testing.assert_allclose(mesh.face_scalar_array(), result.visibility, atol=1e-6)
    np.testing.assert_allclose(mesh.vertex_scalar_array(), result.ao_vertex(2), atol=1e-6)
    assert not np.allclose(result.ao_vertex(2), vbao_mesh.compute(vertices, faces,
                                                                  **FAST).ao_vertex(2), atol=0.05)


def test_the_filter_keeps_pmi_by_default_and_writes_no_visibility_it_did_not_compute():
    meshset = load_meshset(default_mesh_path())
    meshset.compute_scalar_by_viewpoint_ambient_occlusion(**FAST)
    mesh = meshset.current_mesh()
    result = vbao_mesh.compute(*read_arrays(default_mesh_path()), **FAST)
    np.testing.assert_allclose(mesh.face_custom_scalar_attribute_array("ao"), result.ao_face)
    with pytest.raises(Exception, match="visibility"):
        mesh.face_custom_scalar_attribute_array("visibility")


@pytest.mark.parametrize("options, message", [
    (dict(measure="vis"), "measure must be one of 'pmi', 'visibility'"),
    (dict(measure="visibility", colour=np.full((42, 3), 0.5)), "colour AO is the paper's"),
])
def test_a_bad_measure_or_colour_with_visibility_is_refused_before_anything_changes(options,
                                                                                     message):
    meshset = load_meshset(default_mesh_path())
    with pytest.raises(ValueError, match=message):
        meshset.compute_scalar_by_viewpoint_ambient_occlusion(**FAST, **options)
    assert not meshset.current_mesh().has_vertex_scalar()


def test_the_mlx_parameter_is_an_enum_of_the_two_measures(dragon):
    _, _, result = dragon

    def step(value: str) -> list:
        return mlx.parse_script(
            f'<FilterScript><filter name="{mlx.FILTER_NAME}">'
            '<Param name="viewpoints" type="RichInt" value="42"/>'
            '<Param name="width" type="RichInt" value="160"/>'
            '<Param name="height" type="RichInt" value="120"/>'
            f'<Param name="measure" type="RichEnum" value="{value}" enum_val0="pmi" '
            'enum_val1="visibility" enum_cardinality="2"/></filter></FilterScript>')

    assert mlx._our_options(step("1")[0])["measure"] == "visibility"
    assert mlx._our_options(mlx.parse_script(
        f'<FilterScript><filter name="{mlx.FILTER_NAME}"/></FilterScript>')[0])["measure"] == "pmi"
    meshset = load_meshset(default_mesh_path())
    mlx.run_script(meshset, step("1"))
    np.testing.assert_allclose(meshset.current_mesh().face_custom_scalar_attribute_array(
        "visibility"), result.visibility, rtol=1e-12)
    with pytest.raises(ValueError, match="step 1 .*measure"):
        step("2")


def test_vbao_ao_measure_visibility_writes_its_vertex_map(dragon, tmp_path, capsys):
    _, _, result = dragon
    out = tmp_path / "out.ply"
    assert cli.main(["ao", str(default_mesh_path()), str(out), *FAST_ARGS, "--measure",
                     "visibility", "--quiet"]) == 0
    written = load_meshset(out)
    np.testing.assert_allclose(written.current_mesh().vertex_scalar_array(), result.ao_vertex(2),
                               atol=1e-12)
    colour = tmp_path / "light.png"
    Image.fromarray(np.full((4, 8, 3), 200, np.uint8)).save(colour)
    assert cli.main(["ao", str(default_mesh_path()), str(tmp_path / "c.ply"), "--measure",
                     "visibility", "--colour", str(colour)]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and "colour AO is the paper's" in error
    assert not (tmp_path / "c.ply").exists()


@pytest.mark.parametrize("command", [["ao", "in.ply", "out.ply"], ["batch", "in", "-o", "out"],
                                     ["render", "in.ply", "out.png"],
                                     ["compare", "in.ply", "out.png"], ["demo"]])
def test_every_command_that_makes_the_map_takes_measure_and_passes_it_on(command):
    """What compute (render, compare) or the filter (ao, batch, demo) is given; grid passes
    args.measure to grid_picture (drawn below)."""
    parser = build_parser()
    default = parser.parse_args(command)
    assert map_options(default)["measure"] == "pmi"
    chosen = parser.parse_args([*command, "--measure", "visibility"])
    options = filter_options(chosen) if command[0] in ("ao", "batch", "demo") else \
        map_options(chosen)
    assert options["measure"] == "visibility"
    meshlab.check_options(42, 2, None, None, options["measure"])


@pytest.mark.parametrize("command", [["views", "in.ply"], ["clean", "in.ply", "out.ply"],
                                     ["sphere", "in.ply", "out.png"]])
def test_commands_that_never_use_the_map_refuse_measure(capsys, command):
    with pytest.raises(SystemExit) as exit:
        cli.main([*command, "--measure", "visibility"])
    error = capsys.readouterr().err
    assert exit.value.code == 2 and error.count("\n") == 1
    assert f"--measure does not apply to {command[0]}" in error


def test_render_and_compare_draw_the_visibility_map(dragon, tmp_path):
    """render shades the visibility's vertex map; compare's panel is it too, its caption says
    so, and the classic panel is not clipped (our map is not)."""
    vertices, faces, result = dragon
    pictures = {}
    for measure in ("pmi", "visibility"):
        for name in ("render", "compare"):
            out = tmp_path / f"{name}-{measure}.png"
            assert cli.main([name, str(default_mesh_path()), str(out), *FAST_ARGS, "--view",
                             "90,0", "--size", "96x72", "--measure", measure, "--quiet"]) == 0
            with Image.open(out) as image:
                pictures[name, measure] = np.asarray(image).astype(int)
    assert np.abs(pictures["render", "pmi"] - pictures["render", "visibility"]).mean() > 1
    view = rasterise(vertices, faces, picture_camera(vertices, faces,
                                                     direction_from_angles(90, 0), (96, 72)))[0]
    expected = np.asarray(mesh_picture(view, faces, grey(result.ao_vertex(2)))).astype(int)
    np.testing.assert_array_equal(pictures["render", "visibility"], expected)
    left = pictures["compare", "visibility"].shape[1] // 2
    assert np.abs(pictures["compare", "pmi"][:, :left]
                  - pictures["compare", "visibility"][:, :left]).mean() > 1


def test_a_grid_of_the_visibility_measure_is_drawn_from_it(tmp_path):
    grids = {}
    for measure in ("pmi", "visibility"):
        out = tmp_path / f"{measure}.png"
        assert cli.main(["grid", str(default_mesh_path()), str(out), "--resolutions", "64x48",
                         "--viewpoints", "12", "--size", "48x36", "--view", "90,0",
                         "--measure", measure, "--quiet"]) == 0
        with Image.open(out) as image:
            grids[measure] = np.asarray(image).astype(int)
    assert np.abs(grids["pmi"] - grids["visibility"]).mean() > 1


def test_a_convex_shape_reads_open_in_the_filters_visibility_attribute():
    """A convex shape: every face sees a half-space; the visibility is near 1 everywhere. At
    320 x 240: under the default orthographic views a tile is about 17 pixels wide at 160 x 120,
    and its pixel-rounded visible fraction, capped at 1, reads down to 0.949 there (0.969 at
    320 x 240, 0.991 at 640 x 480)."""
    meshset = pymeshlab.MeshSet()
    meshset.add_mesh(pymeshlab.Mesh(*shapes.tiled_cube(4)))
    meshset.compute_scalar_by_viewpoint_ambient_occlusion(**{**FAST, "resolution": (320, 240)},
                                                          measure="visibility")
    assert meshset.current_mesh().face_custom_scalar_attribute_array("visibility").min() > 0.95
