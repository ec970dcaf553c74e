"""An input error is reported as itself before the OpenCL device is chosen: on a machine whose
device cannot build the kernels (or with a --device that matches none, as here, which fails
the same way on every machine) the user is told about their input, in the one line a working
device gives them, and vbao exits 2. Checks that need the kernels stay after the device."""
from pathlib import Path

import pymeshlab
import pytest

from vbao_mesh import cli
from vbao_mesh.meshlab.meshfile import default_mesh_path

NO_DEVICE = ["--device", "no such device"]
DRAGON = str(default_mesh_path())
TEXTURED = Path(pymeshlab.__file__).parent / "tests" / "sample_meshes" / "bunny10k_textured.obj"
FLAT = "v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n"   # every face of zero area
ZERO_AREA = "flat.obj: no face covers any pixel in any view: the mesh has zero area"
SMALL = ["--viewpoints", "12", "--resolution", "32x24"]


def refused(capsys, arguments: list[str]) -> str:
    """vbao's stderr for `arguments`, which must exit 2 with one line and nothing on stdout."""
    code = cli.main(arguments)
    printed = capsys.readouterr()
    assert code == 2 and printed.err.count("\n") == 1 and printed.out == "", printed
    return printed.err


@pytest.mark.parametrize("command", [["views"], ["clean", "out.ply"], ["render", "out.png"],
                                     ["sphere", "out.png"], ["compare", "out.png"],
                                     ["grid", "out.png"], ["ao", "out.ply"]])
def test_a_zero_area_mesh_is_named_before_the_device(tmp_path, monkeypatch, capsys, command):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "flat.obj").write_text(FLAT)
    name, *output = command
    small = ["--viewpoints", "12", "--resolution" + ("s" if name == "grid" else ""), "32x24"]
    assert refused(capsys, [name, "flat.obj", *output, *small, *NO_DEVICE]) == \
        f"vbao: error: {ZERO_AREA}\n"
    assert sorted(path.name for path in tmp_path.iterdir()) == ["flat.obj"]


def test_a_script_on_a_zero_area_mesh_names_its_step_before_the_device(tmp_path, monkeypatch,
                                                                        capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "flat.obj").write_text(FLAT)
    (tmp_path / "ours.mlx").write_text(
        '<!DOCTYPE FilterScript>\n<FilterScript>\n <filter name="Viewpoint-Based Ambient '
        'Occlusion">\n  <Param type="RichInt" name="viewpoints" value="12"/>\n'
        '  <Param type="RichString" name="device" value="no such device"/>\n </filter>\n'
        '</FilterScript>\n')
    error = refused(capsys, ["script", "ours.mlx", "flat.obj", "out.ply"])
    assert error.startswith("vbao: error: ours.mlx: step 1 (") and \
        error.endswith(": the mesh has zero area\n"), error
    assert sorted(path.name for path in tmp_path.iterdir()) == ["flat.obj", "ours.mlx"]


@pytest.mark.parametrize("command", ["render", "compare", "grid"])
def test_a_view_index_out_of_range_is_refused_before_the_device(tmp_path, capsys, command):
    sizes = ["--resolution" + ("s" if command == "grid" else ""), "32x24"]
    error = refused(capsys, [command, DRAGON, str(tmp_path / "out.png"), "--view", "1000",
                             "--viewpoints", "42", *sizes, *NO_DEVICE])
    named = f"{DRAGON}: " if command == "grid" else ""   # the grid resolves it with the mesh's
    assert error == f"vbao: error: {named}viewpoint index 1000 is out of range 0..41\n"
    assert list(tmp_path.iterdir()) == []


def test_a_view_index_past_a_coloured_mesh_s_viewpoints_is_the_same_error(tmp_path, capsys):
    """A mesh with vertex colours is drawn without computing AO: the index is checked against
    --viewpoints before the picture's device, as before."""
    mesh = tmp_path / "coloured.ply"
    meshset = pymeshlab.MeshSet()
    meshset.load_new_mesh(DRAGON)
    meshset.apply_filter("compute_color_by_function_per_vertex")
    meshset.save_current_mesh(str(mesh))
    error = refused(capsys, ["render", str(mesh), str(tmp_path / "out.png"), "--view", "12",
                             "--viewpoints", "12", *NO_DEVICE])
    assert error == "vbao: error: viewpoint index 12 is out of range 0..11\n"


def test_a_count_of_views_past_the_viewpoints_is_refused_before_the_device(capsys):
    error = refused(capsys, ["views", DRAGON, "--n", "13", *SMALL, *NO_DEVICE])
    assert error == "vbao: error: the number of views must be an integer in 1..12, got 13\n"


def test_an_obj_with_a_material_on_standard_output_is_refused_before_the_device(capsys):
    error = refused(capsys, ["ao", DRAGON, "-", "--format", "obj", "--mark-unseen", *SMALL,
                             *NO_DEVICE])
    assert error == ("vbao: error: -: a .obj mesh comes with 1 other file (.mtl, textures); "
                     "write it to a file instead\n")
    error = refused(capsys, ["ao", str(TEXTURED), "-", "--format", "obj", *SMALL, *NO_DEVICE])
    assert error == ("vbao: error: -: a .obj mesh comes with 2 other files (.mtl, textures); "
                     "write it to a file instead\n")


@pytest.mark.parametrize("command", [["ao", DRAGON, "-", "--format", "obj", *SMALL],
                                     ["grid", DRAGON, "{out}", "--view", "41", "--viewpoints",
                                      "42", "--resolutions", "32x24"],
                                     ["render", DRAGON, "{out}", "--view", "41", "--viewpoints",
                                      "42"]])
def test_what_needs_the_kernels_still_meets_the_device(tmp_path, capsys, command):
    """A good input on a device that matches none: DeviceError's line, exit 2, nothing on
    standard output (no mesh half written) and no file."""
    error = refused(capsys, [a.format(out=tmp_path / "out.png") for a in command] + NO_DEVICE)
    assert "no OpenCL device matches 'no such device'" in error, error
    assert list(tmp_path.iterdir()) == []
