"""MeshLab filter scripts: ours mixed with stock filters, checked before running, safely parsed."""
import numpy as np
import pymeshlab
import pytest

from vbao_mesh.meshlab import mlx
from vbao_mesh.meshlab.meshfile import default_mesh_path, load_meshset
from vbao_mesh.engine.occlusion import face_to_vertex, smooth_vertex_values
from vbao_mesh.shipped import shipped_file

OURS = f'<filter name="{mlx.FILTER_NAME}">{{}}</filter>'


def script(*filters: str) -> str:
    return "<!DOCTYPE FilterScript>\n<FilterScript>" + "".join(filters) + "</FilterScript>"


def param(name, kind, value):
    return f'<Param name="{name}" type="{kind}" value="{value}"/>'


def test_vbao_mlx_gives_the_same_mesh_as_the_filter_with_smoothing_and_colour():
    scripted = load_meshset(default_mesh_path())
    mlx.run_script(scripted, mlx.parse_script(shipped_file("filters", "vbao.mlx").read_text()))
    direct = load_meshset(default_mesh_path())
    direct.compute_scalar_by_viewpoint_ambient_occlusion(smoothing=2, colorize=True)
    a, b = scripted.current_mesh(), direct.current_mesh()
    np.testing.assert_array_equal(a.face_scalar_array(), b.face_scalar_array())
    np.testing.assert_array_equal(a.vertex_scalar_array(), b.vertex_scalar_array())
    np.testing.assert_array_equal(a.vertex_color_matrix(), b.vertex_color_matrix())


def test_stock_only_script_turns_our_face_quality_into_grey_vertex_colour(tmp_path):
    """pmi-to-vertex-colour.mlx runs in stock MeshLab: through pymeshlab's own loader."""
    computed = load_meshset(default_mesh_path())
    computed.compute_scalar_by_viewpoint_ambient_occlusion(viewpoints=42, resolution=(320, 240))
    computed.save_current_mesh(str(tmp_path / "ours.ply"))
    meshset = pymeshlab.MeshSet()
    meshset.load_new_mesh(str(tmp_path / "ours.ply"))
    meshset.load_filter_script(str(shipped_file("filters", "pmi-to-vertex-colour.mlx")))
    meshset.apply_filter_script()
    mesh = meshset.current_mesh()
    vertices, faces = mesh.vertex_matrix(), mesh.face_matrix()
    pmi = smooth_vertex_values(faces, face_to_vertex(vertices, faces, mesh.face_scalar_array()), 2)
    expected = (pmi.max() - pmi) / (pmi.max() - pmi.min())  # high PMI dark, over the vertices
    np.testing.assert_allclose(mesh.vertex_color_matrix()[:, 0], expected, atol=1.5 / 255)


def test_our_parameters_are_read_with_their_defaults():
    steps = mlx.parse_script(script(OURS.format(param("viewpoints", "RichInt", "42")
                                                + param("orthographic", "RichBool", "true"))))
    options = mlx._our_options(steps[0])
    assert options["viewpoints"] == 42 and options["orthographic"] is True
    assert options["resolution"] == (1280, 960) and options["device"] is None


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


def test_an_unknown_stock_filter_is_named_when_it_would_run():
    steps = mlx.parse_script(script('<filter name="Make It Beautiful"/>'))
    with pytest.raises(ValueError, match="step 1 \\('Make It Beautiful'\\): not a filter"):
        mlx.run_script(load_meshset(default_mesh_path()), steps)


def test_stock_names_map_through_pymeshlabs_rename_table():
    assert mlx.python_filter_name("Transfer Quality: Face to Vertex") == \
        "compute_scalar_transfer_face_to_vertex"
    assert mlx.python_filter_name("Box/Cube") == "create_cube"
    assert "areaweight" in mlx.stock_signature("compute_scalar_transfer_face_to_vertex")
