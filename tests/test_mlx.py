"""MeshLab filter scripts: ours mixed with stock filters, checked before running, safely parsed."""
import re
import subprocess
import sys

import numpy as np
import pymeshlab
import pytest

from vbao_mesh.meshlab import mlx
from vbao_mesh.meshlab.legacy import today_filter_names, today_python_name
from vbao_mesh.meshlab.meshfile import default_mesh_path, load_meshset
from vbao_mesh.shipped import shipped_file

OURS = f'<filter name="{mlx.FILTER_NAME}">{{}}</filter>'


def script(*filters: str) -> str:
    return "<!DOCTYPE FilterScript>\n<FilterScript>" + "".join(filters) + "</FilterScript>"


def param(name, kind, value):
    return f'<Param name="{name}" type="{kind}" value="{value}"/>'


QUICK_VIEWS = dict(viewpoints=42, width=320, height=240)  # the tests' views of a shipped script


def shipped_script_with(name: str, **values) -> str:
    """The text of the shipped script `name` with our step's parameters `values` changed: the
    same script at the tests' views (tests/test_defaults.py checks that the shipped values are
    the filter's defaults)."""
    text = shipped_file("filters", name).read_text()
    for parameter, value in values.items():
        text, done = re.subn(rf'(name="{parameter}" value=)"[^"]*"', rf'\g<1>"{value}"', text)
        assert done == 1, parameter
    return text


def test_vbao_mlx_gives_the_same_mesh_as_the_filter_with_smoothing_and_colour():
    scripted = load_meshset(default_mesh_path())
    mlx.run_script(scripted, mlx.parse_script(shipped_script_with("vbao.mlx", **QUICK_VIEWS)))
    direct = load_meshset(default_mesh_path())
    direct.compute_scalar_by_viewpoint_ambient_occlusion(
        smoothing=2, colorize=True, viewpoints=QUICK_VIEWS["viewpoints"],
        resolution=(QUICK_VIEWS["width"], QUICK_VIEWS["height"]))
    a, b = scripted.current_mesh(), direct.current_mesh()
    np.testing.assert_array_equal(a.face_scalar_array(), b.face_scalar_array())
    np.testing.assert_array_equal(a.vertex_scalar_array(), b.vertex_scalar_array())
    np.testing.assert_array_equal(a.vertex_color_matrix(), b.vertex_color_matrix())


def test_stock_only_script_gives_the_vertex_colours_vbao_ao_writes(tmp_path, model_path):
    """pmi-to-vertex-colour.mlx runs in stock MeshLab (here through pymeshlab's own loader) on
    the face quality (PMI) of a saved result, and crops at MeshLab's own percentiles (Colorize
    by face Quality, perc = 2, i.e. clip (2, 98)): its grey matches the filter's linear tone
    within one level of 255 (MeshLab's histogram percentiles and its 1,020-step colour ramp).
    Stock MeshLab has no equalised tone: vbao ao's vertex colours carry it (docs/tone.md)."""
    computed = load_meshset(model_path("dragon.ply"))
    computed.compute_scalar_by_viewpoint_ambient_occlusion(viewpoints=162, resolution=(640, 480),
                                                           tone="linear")
    ours = computed.current_mesh().vertex_color_matrix().copy()
    computed.save_current_mesh(str(tmp_path / "ours.ply"))
    meshset = pymeshlab.MeshSet()
    meshset.load_new_mesh(str(tmp_path / "ours.ply"))
    meshset.load_filter_script(str(shipped_file("filters", "pmi-to-vertex-colour.mlx")))
    meshset.apply_filter_script()
    difference = np.abs(meshset.current_mesh().vertex_color_matrix() - ours)
    assert difference.max() <= 1.01 / 255 and difference.mean() < 0.2 / 255


def test_our_clip_face_quality_vertex_colour_and_unseen_colour_are_read():
    steps = mlx.parse_script(script(OURS.format(
        param("clip_low", "RichFloat", "5") + param("clip_high", "RichFloat", "95")
        + param("face_quality", "RichEnum", "1") + param("vertex_colour", "RichEnum", "2")
        + '<Param name="unseen_colour" type="RichColor" r="1" g="2" b="3" a="255"/>')))
    options = mlx._our_options(steps[0])
    assert options["clip"] == (5.0, 95.0) and options["face_quality"] == "ao"
    assert options["vertex_colour"] == "multiply" and options["unseen_colour"] == (1, 2, 3, 255)
    assert "colorize" not in options and options["saliency"] is False
    old = mlx.parse_script(script(OURS.format(param("colorize", "RichBool", "false"))))
    assert mlx._our_options(old[0])["colorize"] is False


def test_an_out_of_range_enum_or_clip_is_refused_before_anything_runs():
    for text in (param("face_quality", "RichEnum", "2"),
                 param("clip_low", "RichFloat", "60") + param("clip_high", "RichFloat", "40")):
        with pytest.raises(ValueError, match="step 1 .*(face_quality|clip)"):
            mlx.parse_script(script(OURS.format(param("viewpoints", "RichInt", "12") + text)))


def test_our_parameters_are_read_with_their_defaults():
    steps = mlx.parse_script(script(OURS.format(param("viewpoints", "RichInt", "42")
                                                + param("orthographic", "RichBool", "false"))))
    options = mlx._our_options(steps[0])
    assert options["viewpoints"] == 42 and options["orthographic"] is False
    assert options["resolution"] == (1280, 960) and options["device"] is None
    assert options["subpixel"] is True
    defaults = mlx._our_options(mlx.parse_script(script(OURS.format("")))[0])
    assert defaults["orthographic"] is True  # the default views (conventions §2)
    pixel_centres = mlx.parse_script(script(OURS.format(param("subpixel", "RichBool", "false"))))
    assert mlx._our_options(pixel_centres[0])["subpixel"] is False


@pytest.mark.parametrize("text, message", [
    (script(OURS.format(param("viewpoint", "RichInt", "42"))), "unknown parameter 'viewpoint'"),
    (script(OURS.format(param("viewpoints", "RichFloat", "42"))), "must be RichInt"),
    (script(OURS.format(param("distance", "RichFloat", "far"))), "'distance' is RichFloat"),
    (script('<filter name="Transfer Quality: Face to Vertex">'
            + param("areaWeightt", "RichBool", "true") + "</filter>"), "unknown parameter"),
    (script('<filter name="Transfer Quality: Face to Vertex">'
            + param("areaWeight", "RichBool", "banana") + "</filter>"), "banana"),
    (script('<filter name="Transfer Quality: Face to Vertex">'
            + param("areaWeight", "RichInt", "1") + "</filter>"), "takes bool"),
    (script('<filter name="Smooth Vertex Quality">' + param("x", "RichWeird", "1") + "</filter>"),
     "unknown type"),
    ("<Project><filter name='x'/></Project>", "not a MeshLab filter script"),
    ("<FilterScript><filter name='x'>", "not a well-formed"),
    ("<FilterScript><mesh name='x'/></FilterScript>", "expected <filter"),
])
def test_bad_scripts_are_refused_naming_the_filter_and_parameter(text, message):
    with pytest.raises(ValueError, match=message):
        mlx.parse_script(text)


@pytest.mark.parametrize("text", [
    '<?xml version="1.0"?><!DOCTYPE FilterScript [<!ENTITY a "aaaaaaaaaa">'
    '<!ENTITY b "&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;">]><FilterScript><filter name="&b;"/></FilterScript>',
    '<?xml version="1.0"?><!DOCTYPE FilterScript [<!ENTITY x SYSTEM "file:///etc/passwd">]>'
    '<FilterScript><filter name="&x;"/></FilterScript>',
])
def test_entity_expansion_and_external_references_are_refused(text):
    with pytest.raises(ValueError, match="refusing"):
        mlx.parse_script(text)


def test_an_unknown_stock_filter_is_refused_before_anything_runs_with_a_near_name():
    with pytest.raises(ValueError, match="step 1 \\('Make It Beautiful'\\): not a filter"):
        mlx.parse_script(script('<filter name="Make It Beautiful"/>'))
    with pytest.raises(ValueError, match="did you mean 'Remove Duplicate Faces'"):
        mlx.parse_script(script('<filter name="Remove Duplicate Face"/>'))


def test_stock_names_map_through_pymeshlabs_rename_table():
    assert mlx.python_filter_name("Transfer Quality: Face to Vertex") == \
        "compute_scalar_transfer_face_to_vertex"
    assert mlx.python_filter_name("Box/Cube") == "create_cube"
    assert "areaweight" in mlx.stock_signature("compute_scalar_transfer_face_to_vertex")


def test_a_meshlab_2020_xmlfilter_step_runs_with_its_parameters_typed_by_pymeshlab():
    text = script('<xmlfilter name="Per Face Quality Function">'
                  '<xmlparam name="q" value="fi*2"/><xmlparam name="normalize" value="false"/>'
                  '</xmlfilter>')
    meshset = load_meshset(default_mesh_path())
    mlx.run_script(meshset, mlx.parse_script(text))
    np.testing.assert_array_equal(meshset.current_mesh().face_scalar_array(),
                                  2.0 * np.arange(10000))


@pytest.mark.parametrize("step, message", [
    ('<xmlfilter name="Make It Beautiful"/>', "pymeshlab has no filter of that name"),
    ('<xmlfilter name="Per Face Quality Function"><xmlparam name="qq" value="1"/></xmlfilter>',
     "'qq' is not a parameter of today's filter"),
    ('<xmlfilter name="Per Face Quality Function"><xmlparam name="normalize" value="1"/>'
     '</xmlfilter>', "'normalize' is RichBool but its value is '1'"),
])
def test_an_xmlfilter_step_that_cannot_run_is_refused_with_the_reason(step, message):
    with pytest.raises(ValueError, match=f"step 1 .*{message}"):
        mlx.parse_script(script(step))


def stock(name: str, *params: str) -> str:
    return f'<filter name="{name}">' + "".join(params) + "</filter>"


@pytest.mark.parametrize("step, filter_name", [
    (stock("NXS Build", param("input_file", "RichFileOpen", "in.ply"),
           param("output_file", "RichString", "/tmp/victim.nxs")), "NXS Build"),
    (stock("NXS Compress", param("input_file", "RichString", "a.nxs"),
           param("output_file", "RichString", "b.nxz")), "NXS Compress"),
    (stock("Transfer: Vertex Attributes to Texture (1 or 2 meshes)",
           param("textName", "RichString", "../../x.png")), "Transfer: Vertex Attributes"),
    (stock("Set Texture", param("textName", "RichString", "t.png")), "Set Texture"),
    (stock("Export to Sketchfab"), "Export to Sketchfab"),
    (stock("Save snapshot"), "Save snapshot"),
    (stock("Transfer Quality: Face to Vertex", param("areaWeight", "RichSaveFile", "x.txt")),
     "Transfer Quality: Face to Vertex"),
    (stock("Parameterization + texturing from registered rasters",
           param("textureName", "RichString", "../t.png")), "Parameterization"),
])
def test_stock_filters_that_read_or_write_files_are_refused_naming_the_step(step, filter_name):
    with pytest.raises(ValueError, match=rf"step 2 \('{re.escape(filter_name)}.*files"):
        mlx.parse_script(script(OURS.format(""), step))


@pytest.mark.parametrize("name", ["clear", "load new mesh", "save_current_mesh",
                                  "load_filter_script", "Save Current Mesh"])
def test_steps_that_are_not_mesh_filters_are_refused_with_the_reason(name):
    with pytest.raises(ValueError, match=rf"step 1 \('{name}'\): not a mesh filter"):
        mlx.parse_script(script(stock(name)))


def test_a_script_filter_that_writes_files_changes_nothing_on_disk(tmp_path):
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    text = script(stock("NXS Build", param("input_file", "RichString", str(default_mesh_path())),
                        param("output_file", "RichString", str(victim))))
    (tmp_path / "evil.mlx").write_text(text)
    run = subprocess.run([sys.executable, "-m", "vbao_mesh", "script", str(tmp_path / "evil.mlx"),
                          str(default_mesh_path()), str(tmp_path / "out.ply")],
                         capture_output=True, text=True)
    assert run.returncode == 2 and run.stderr.count("\n") == 1, run.stderr
    assert victim.read_text() == "precious"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["evil.mlx", "victim.txt"]


def test_huge_parameter_values_and_scripts_are_refused_before_parsing():
    with pytest.raises(ValueError, match="too long"):
        mlx.parse_script(script(stock("Per Face Quality Function",
                                      param("q", "RichString", "x" * 100_000))))
    with pytest.raises(ValueError, match="too large"):
        mlx.parse_script(script(*[stock("Smooth Vertex Quality")] * 100_000))


@pytest.mark.parametrize("passes", ["100000000000000000000000", "1000000", "-1"])
def test_absurd_smoothing_in_a_script_is_refused_before_anything_runs(passes):
    with pytest.raises(ValueError, match="smoothing"):
        mlx.parse_script(script(OURS.format(param("smoothing", "RichInt", passes))))


def file_touching_filters() -> list[tuple[str, list[str]]]:
    """Every stock filter of today's MeshLab that pymeshlab gives a file-name parameter (named
    *file*, textName or textureName, as MeshLab names every one), or that uploads the mesh: its
    display name and those parameters. Read from pymeshlab's own signatures, not from mlx.py's
    check."""
    found = []
    for name in today_filter_names():
        method = today_python_name(name)
        if method is None or method == mlx.FILTER_NAME:
            continue
        try:
            signature = mlx.stock_signature(method)
        except pymeshlab.PyMeshLabException:   # the one filter pymeshlab 2025.7 lacks
            continue
        files = [p for p, kind in signature.items()
                 if kind == "str" and re.search("file|textname|texturename", p, re.I)]
        if files or method == "export_mesh_to_sketchfab":
            found.append((name, files))
    return found


FILE_TOUCHING = file_touching_filters()


def test_the_file_touching_filters_are_found():
    names = {name for name, _ in FILE_TOUCHING}
    assert {"NXS Build", "Set Texture", "Export to Sketchfab"} <= names
    assert len(names) >= 8


@pytest.mark.parametrize("form", ["filter", "xmlfilter"])
@pytest.mark.parametrize("name, files", FILE_TOUCHING, ids=[n for n, _ in FILE_TOUCHING])
def test_every_file_touching_stock_step_is_refused_in_both_forms(name, files, form):
    """A MeshLab 2020 <xmlfilter> step is refused like its <filter> form, with its file
    parameters left out (each filter then writes or reads a file of its default name)."""
    step = f'<{form} name="{name}"></{form}>'
    with pytest.raises(ValueError, match=r"step 2 .*(reads or writes files|may not read or write)"):
        mlx.parse_script(script(OURS.format(""), step))


@pytest.mark.parametrize("step, name", [
    (stock("Laplacian Smooth", param("stepSmoothNum", "RichInt", "3"),
           param("stepSmoothNum", "RichInt", "30")), "stepSmoothNum"),
    (OURS.format(param("viewpoints", "RichInt", "12") + param("viewpoints", "RichInt", "42")),
     "viewpoints"),
    ('<xmlfilter name="Per Face Quality Function"><xmlparam name="q" value="1"/>'
     '<xmlparam name="q" value="2"/></xmlfilter>', "q"),
])
def test_a_parameter_given_twice_in_a_step_is_an_error_naming_it(step, name):
    """The last value would win silently; which one the author meant no one can tell."""
    with pytest.raises(ValueError, match=rf"step 1 \(.*\): parameter '{name}' is given twice"):
        mlx.parse_script(script(step))


@pytest.mark.parametrize("step, first, second", [
    (stock("Transform: Rotate", param("ToAll", "RichBool", "false"),
           param("allLayers", "RichBool", "true")), "ToAll", "allLayers"),
    (stock("Laplacian Smooth", param("stepSmoothNum", "RichInt", "3"),
           param("StepSmoothNum", "RichInt", "30")), "stepSmoothNum", "StepSmoothNum"),
])
def test_an_old_and_a_new_name_or_two_cases_of_one_parameter_are_it_given_twice(step, first,
                                                                                second):
    """MeshLab's old name and today's (ToAll, allLayers since 2016.12), or two spellings that
    pymeshlab reads as one keyword, set the same parameter."""
    with pytest.raises(ValueError) as error:
        mlx.parse_script(script(step))
    assert str(error.value).endswith(f"): parameters {first!r} and {second!r} are the same "
                                     "parameter given twice")


def test_a_step_that_leaves_no_mesh_is_refused_before_any_step_runs(tmp_path, monkeypatch,
                                                                     capsys):
    """pymeshlab itself said only "MeshSet has no current Mesh" (vbao: internal error, exit 1),
    or failed at the next step."""
    from vbao_mesh.cli.main import main
    monkeypatch.chdir(tmp_path)
    for steps in ([stock("Delete Current Mesh")],
                  [stock("Laplacian Smooth"), stock("Delete Current Mesh"),
                   stock("Laplacian Smooth")]):
        (tmp_path / "gone.mlx").write_text(script(*steps))
        assert main(["script", "gone.mlx", str(default_mesh_path()), "out.ply", "--quiet"]) == 2
        position = len(steps) // 2 + 1
        assert capsys.readouterr().err == (
            f"vbao: error: gone.mlx: step {position} ('Delete Current Mesh'): leaves no mesh "
            "(it deletes mesh 0, the last one); a script must keep a mesh to write\n")
        assert list(tmp_path.iterdir()) == [tmp_path / "gone.mlx"]
    meshset = load_meshset(default_mesh_path())
    with pytest.raises(ValueError, match=r"step 2 .*leaves no mesh"):
        mlx.run_script(meshset, mlx.parse_script(script(stock("Laplacian Smooth"),
                                                        stock("Delete Current Mesh"))))
    assert meshset.mesh_number() == 1 and meshset.current_mesh().face_number() == 10000


def test_a_step_that_leaves_no_mesh_where_no_one_could_foresee_it_is_one_line_naming_it():
    """After a split into connected components no one knows how many meshes there are: the
    dragon has one component, so the split leaves two meshes, and the second deletion leaves
    none. It stops there, naming the step."""
    steps = mlx.parse_script(script(stock("Split in Connected Components"),
                                    stock("Delete Current Mesh"), stock("Delete Current Mesh"),
                                    stock("Laplacian Smooth")))
    with pytest.raises(ValueError) as error:
        mlx.run_script(load_meshset(default_mesh_path()), steps)
    assert str(error.value) == ("step 3 ('Delete Current Mesh'): left no mesh; a script must "
                                "keep a mesh to write")


def points_without_normals(path):
    """An ASCII PLY of 200 points on the unit sphere, with no normals."""
    k = np.arange(200) + 0.5
    z, phi = 1 - k / 100, np.pi * (1 + 5 ** 0.5) * k
    r = np.sqrt(1 - z * z)
    points = np.column_stack([r * np.cos(phi), r * np.sin(phi), z])
    path.write_text("ply\nformat ascii 1.0\nelement vertex 200\nproperty float x\n"
                    "property float y\nproperty float z\nend_header\n"
                    + "".join(f"{x:.6f} {y:.6f} {z:.6f}\n" for x, y, z in points))
    return path


def test_a_failed_stock_step_carries_meshlabs_own_reason(tmp_path):
    """pymeshlab's exception says "Failed to apply filter: <name>" and then, after "Details:",
    MeshLab's reason in HTML: its first sentence, the tags stripped, is the line. In a process
    of its own: a Screened Poisson that fails so leaves pymeshlab's memory corrupt (a later
    load_new_mesh in the same process dies of SIGSEGV), so nothing may run after it."""
    points_without_normals(tmp_path / "points.ply")
    (tmp_path / "poisson.mlx").write_text(script(stock(
        "Surface Reconstruction: Screened Poisson", param("depth", "RichInt", "5"))))
    run = subprocess.run([sys.executable, "-m", "vbao_mesh", "script", "poisson.mlx",
                          "points.ply", "out.ply"], capture_output=True, text=True, cwd=tmp_path)
    assert (run.returncode, run.stderr) == (2, (
        "vbao: error: poisson.mlx: step 1 ('Surface Reconstruction: Screened Poisson') failed: "
        "Filter requires correct per vertex normals.\n"))
    assert sorted(path.name for path in tmp_path.iterdir()) == ["points.ply", "poisson.mlx"]


@pytest.mark.parametrize("details, reason", [
    ("Failed to apply filter: x\nDetails: A <b>bold</b> claim.<br>More here.", "A bold claim."),
    ("Failed to apply filter: x\nDetails: no stop at all &amp; an entity", "no stop at all & an "
     "entity"),
    ("Failed to apply filter: x", "Failed to apply filter: x"),
    ("x requires at least one mesh loaded in the MeshSet.", "x requires at least one mesh "
     "loaded in the MeshSet."),
])
def test_meshlabs_reason_is_its_first_sentence_without_html(details, reason):
    assert mlx.meshlab_reason(details) == reason


def old_names_of_file_touching_filters() -> list[tuple[str, str]]:
    """Every old name in the MeshLab history table whose filter of today (or any of the filters
    its old parameter chooses among) is one of FILE_TOUCHING, with today's name: read from the
    table and pymeshlab's signatures, not from mlx.py's check."""
    from vbao_mesh.meshlab.legacy import _table
    touching = {name for name, _ in FILE_TOUCHING}
    found = []
    for old, entry in _table()["filters"].items():
        for today in [entry["name"], *entry.get("choices", {}).values()]:
            if today in touching:
                found.append((old, today))
    return found


OLD_FILE_TOUCHING = old_names_of_file_touching_filters()


def test_the_old_names_of_file_touching_filters_are_found():
    assert ("Vertex Color to Texture", "Transfer: Vertex Color to Texture") in OLD_FILE_TOUCHING
    assert ("Transfer Vertex Attributes to Texture (between 2 meshes)",
            "Transfer: Vertex Attributes to Texture (1 or 2 meshes)") in OLD_FILE_TOUCHING
    assert len(OLD_FILE_TOUCHING) >= 5


@pytest.mark.parametrize("form", ["filter", "xmlfilter"])
@pytest.mark.parametrize("old, today", OLD_FILE_TOUCHING, ids=[o for o, _ in OLD_FILE_TOUCHING])
def test_every_old_name_of_a_file_touching_filter_is_refused_in_both_forms(old, today, form):
    """An old name is mapped to today's filter, and the file rule holds for it as for today's
    name: a check that skipped steps under an old name would fail here."""
    with pytest.raises(ValueError, match=rf"step 2 \('{re.escape(old)}'.*"
                                         r"(reads or writes files|may not read or write)"):
        mlx.parse_script(script(OURS.format(""), f'<{form} name="{old}"></{form}>'))
