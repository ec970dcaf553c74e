"""The .mlx bake step ('Viewpoint-Based Ambient Occlusion Texture'): `vbao script` runs it
between stock filters and writes the texture beside the output; its parameters are checked
before any step runs."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pymeshlab
import pytest

import vbao_mesh
from test_bake import ground_and_box
from test_bake_cli import ground_obj, refused_command, textured_obj
from test_bake_files import charted_cube
from vbao_mesh.cli import main
from vbao_mesh.meshlab import mlx
from vbao_mesh.meshlab.aotexture import png_levels

BAKE_STEP = """<filter name="Viewpoint-Based Ambient Occlusion Texture">
  <Param name="textname" type="RichString" value="{textname}"/>
  <Param name="size" type="RichInt" value="{size}"/>
  <Param name="viewpoints" type="RichInt" value="12"/>
  <Param name="width" type="RichInt" value="64"/>
  <Param name="height" type="RichInt" value="48"/>
 </filter>"""


MEASURE = '  <Param name="measure" type="RichEnum" value="{}"/>\n </filter>'


def script(folder: Path, textname: str = "baked.png", size: int = 32,
           measure: int | None = None) -> Path:
    """A script: a stock filter (vertex normals), then the bake (with a measure parameter
    where given)."""
    text = ('<!DOCTYPE FilterScript>\n<FilterScript>\n'
            ' <filter name="Re-Compute Vertex Normals">\n'
            '  <Param name="weightmode" type="RichEnum" value="0"/>\n </filter>\n ')
    step = BAKE_STEP.format(textname=textname, size=size)
    if measure is not None:
        step = step.replace(" </filter>", MEASURE.format(measure))
    text += step + "\n</FilterScript>\n"
    (folder / "bake.mlx").write_text(text)
    return folder / "bake.mlx"


def test_a_script_bakes_between_stock_filters_and_writes_the_texture_beside_the_output(
        tmp_path):
    source = textured_obj(tmp_path, "colour.png")
    out = tmp_path / "out"
    out.mkdir()
    assert main(["script", str(script(tmp_path)), str(source), str(out / "cube.obj"),
                 "--quiet"]) == 0
    assert {p.name for p in out.iterdir()} == {"cube.obj", "cube.obj.mtl", "baked.png"}
    assert "map_Kd baked.png" in (out / "cube.obj.mtl").read_text()
    meshset = pymeshlab.MeshSet()
    meshset.load_new_mesh(str(out / "cube.obj"))
    assert list(meshset.current_mesh().textures()) == ["baked.png"]
    vertices, faces, uvs = charted_cube()
    expected = vbao_mesh.bake(vertices, faces, uvs=uvs, size=32, viewpoints=12,
                              resolution=(64, 48)).texture
    assert np.array_equal(png_levels((out / "baked.png").read_bytes(), "t"),
                          np.round(255 * expected) / 255)


@pytest.mark.parametrize("given, orthographic", [
    (None, True), ("true", True), ("false", False)])
def test_the_bake_step_views_are_orthographic_unless_the_script_says_false(tmp_path, given,
                                                                          orthographic):
    """A bake step without `orthographic` bakes with the default orthographic views; a script
    that sets it keeps its meaning: true orthographic, false the paper's perspective."""
    path = script(tmp_path)
    if given is not None:
        path.write_text(path.read_text().replace(
            '<Param name="viewpoints"', f'<Param name="orthographic" type="RichBool" '
            f'value="{given}"/>\n  <Param name="viewpoints"'))
    source = ground_obj(tmp_path)
    assert main(["script", str(path), str(source), str(tmp_path / "out.obj"), "--quiet"]) == 0
    vertices, faces, uvs = ground_and_box()
    expected = {flag: np.round(255 * vbao_mesh.bake(vertices, faces, uvs=uvs, size=32,
                                                    viewpoints=12, resolution=(64, 48),
                                                    orthographic=flag).texture) / 255
                for flag in (True, False)}
    assert not np.array_equal(expected[True], expected[False])
    assert np.array_equal(png_levels((tmp_path / "baked.png").read_bytes(), "t"),
                          expected[orthographic])


def test_the_bake_step_takes_the_measure(tmp_path):
    """measure = 1 (visibility) bakes the texels' formula (8), as vbao_mesh.bake does; an
    index past the measures is refused before any step runs."""
    source = textured_obj(tmp_path, "colour.png")
    out = tmp_path / "out"
    out.mkdir()
    assert main(["script", str(script(tmp_path, measure=1)), str(source), str(out / "cube.obj"),
                 "--quiet"]) == 0
    vertices, faces, uvs = charted_cube()
    expected = vbao_mesh.bake(vertices, faces, uvs=uvs, size=32, viewpoints=12,
                              resolution=(64, 48), measure="visibility").texture
    assert np.array_equal(png_levels((out / "baked.png").read_bytes(), "t"),
                          np.round(255 * expected) / 255)
    with pytest.raises(ValueError, match="measure"):
        mlx.parse_script(script(tmp_path, measure=2).read_text())


def test_the_bake_step_is_parsed_with_its_own_parameters():
    steps = mlx.parse_script("<FilterScript>" + BAKE_STEP.format(textname="a.png", size=64)
                             + "</FilterScript>")
    assert [step.bakes for step in steps] == [True] and not steps[0].ours


@pytest.mark.parametrize("textname, size, said", [("../a.png", 32, "plain file name"),
                                                 ("a.jpg", 32, ".png"), ("a.png", 0, "size")])
def test_a_bad_bake_parameter_is_refused_before_any_step_runs(textname, size, said):
    with pytest.raises(ValueError, match=said):
        mlx.parse_script("<FilterScript>" + BAKE_STEP.format(textname=textname, size=size)
                         + "</FilterScript>")


def test_a_script_that_bakes_writes_a_ply_or_an_obj_only(capsys, tmp_path):
    source = textured_obj(tmp_path, "colour.png")
    line = refused_command(capsys, tmp_path, "script", script(tmp_path), source,
                           tmp_path / "cube.off")
    assert ".ply or .obj" in line
