"""One default number of views on every way in, and the paper's settings one option away on each
(issue 34 item 2, docs/api.md "Where the defaults come from").

The default is `engine.levels.DEFAULT_VIEWPOINTS`, 642 views: the fewest that reach mean
|dAO| <= 0.02 and p99 <= 0.08 against the converged map on every real scan measured at SPEC §2's
1280x960, and rank with ray-traced AO at 0.9 or more. `compute`, the pymeshlab filter, an .mlx
step and every `vbao` command that computes from a mesh take it from that one constant, except
`vbao render`'s on-the-fly map, a preview of its own. `vbao_mesh.PAPER` is the paper's method as
`compute`'s keywords; `--paper` gives it on the command line, where options given beside it win.
"""
from __future__ import annotations

import argparse
import inspect

import numpy as np
import pymeshlab
import pytest

import shapes
import vbao_mesh
from vbao_mesh import PAPER
from vbao_mesh.cli import pictures
from vbao_mesh.cli.main import build_parser, main
from vbao_mesh.cli.options import map_options
from vbao_mesh.engine import bench
from vbao_mesh.engine.levels import DEFAULT_VIEWPOINTS, view_count
from vbao_mesh.meshlab import filter_options, mlx
from vbao_mesh.meshlab.clean import remove_hidden_faces
from vbao_mesh.shipped import shipped_file

SIZE = (32, 24)   # pixels per view: the views' count is what these tests look at
# Every subcommand that takes --viewpoints, with the words it needs to parse, and the views it
# computes by default: DEFAULT_VIEWPOINTS, but render's preview and the grids, whose counts are
# the paper's figures.
WORDS = {"ao": ["in.ply", "out.ply"], "batch": ["in.ply", "-o", "out"], "demo": [],
         "bake": ["in.ply", "o.glb"],
         "compare": ["in.ply", "o.png"], "views": ["in.ply"], "sphere": ["in.ply", "o.png"],
         "clean": ["in.ply", "out.ply"], "render": ["in.ply", "o.png"],
         "grid": ["in.ply", "o.png"], "bench": ["in.ply"]}
OTHER_DEFAULTS = {"render": pictures.PREVIEW_VIEWPOINTS, "grid": [12, 42, 162], "bench": None}
MAP_COMMANDS = ("ao", "batch", "demo", "bake", "compare", "render")  # --paper, and the map
THE_PAPER = dict(viewpoints=162, resolution=(1280, 960), distance=3.0, orthographic=False,
                 subpixel=False, tone="linear", clip=(0.0, 100.0), measure="pmi")


def subcommands() -> dict[str, argparse.ArgumentParser]:
    return build_parser()._subparsers._group_actions[0].choices


def parsed(command: str, *words: str) -> argparse.Namespace:
    return build_parser().parse_args([command, *WORDS[command], *words])


def test_the_default_is_642_views():
    """The fewest views that reach the error target on every real scan measured
    (docs/benchmarks.md: 162 views miss on beast, 0.030 / 0.085, and its 1 M and 4 M
    subdivisions) and the rank-correlation goal (162 views: nefertiti 0.886, bunny 0.890)."""
    assert DEFAULT_VIEWPOINTS == 642


def test_compute_without_viewpoints_renders_the_default_views():
    result = vbao_mesh.compute(*shapes.cube(), resolution=SIZE)
    assert result.viewpoints.shape == (642, 3) and result.level == 3
    assert result.counts().shape[0] == DEFAULT_VIEWPOINTS


def test_the_filter_without_viewpoints_renders_the_default_views_and_lists_them():
    meshset = pymeshlab.MeshSet()
    meshset.add_mesh(pymeshlab.Mesh(*shapes.cube()))
    report = meshset.compute_scalar_by_viewpoint_ambient_occlusion(resolution=SIZE)
    assert report["viewpoints"] == DEFAULT_VIEWPOINTS
    assert f"None: {DEFAULT_VIEWPOINTS}," in filter_options.parameter_listing("f")


def script_options(params: str) -> dict:
    step = mlx.parse_script(f'<!DOCTYPE FilterScript>\n<FilterScript><filter name="'
                            f'{mlx.FILTER_NAME}">{params}</filter></FilterScript>')[0]
    return mlx._our_options(step)


def test_a_script_step_takes_the_default_views_and_an_old_one_that_spells_162_keeps_them():
    assert mlx.PARAMETERS["viewpoints"][1] == str(DEFAULT_VIEWPOINTS)
    assert script_options("")["viewpoints"] == DEFAULT_VIEWPOINTS
    old = '<Param type="RichInt" name="viewpoints" value="162"/>'
    assert script_options(old)["viewpoints"] == 162
    meshset = pymeshlab.MeshSet()
    meshset.add_mesh(pymeshlab.Mesh(*shapes.cube()))
    sized = old + "".join(f'<Param type="RichInt" name="{name}" value="{value}"/>'
                          for name, value in zip(("width", "height"), SIZE))
    steps = mlx.parse_script(f'<!DOCTYPE FilterScript>\n<FilterScript><filter name="'
                             f'{mlx.FILTER_NAME}">{sized}</filter></FilterScript>')
    assert [report["viewpoints"] for report in mlx.run_script(meshset, steps)] == [162]


def test_the_shipped_script_spells_the_default_views_and_every_other_default_but_colour():
    """vbao.mlx is our filter at its defaults, but that it leaves the vertex colours to the
    stock steps after it (docs/mlx.md); the tests run it at fewer views (test_mlx)."""
    step = mlx.parse_script(shipped_file("filters", "vbao.mlx").read_text())[0]
    assert step.params["viewpoints"][1] == str(DEFAULT_VIEWPOINTS)
    assert {name: value for name, (_, value) in step.params.items()} == {
        name: mlx.PARAMETERS[name][1] for name in step.params} | {"vertex_colour": "1"}


def test_removing_hidden_faces_looks_from_the_default_views():
    """More views remove fewer faces that some direction sees (docs/applications.md): the
    cleaner takes the map's default, not a smaller count of its own."""
    assert inspect.signature(remove_hidden_faces).parameters["viewpoints"].default == \
        DEFAULT_VIEWPOINTS


def test_every_command_with_viewpoints_is_accounted_for():
    """A new subcommand with --viewpoints must say here which default it takes."""
    assert {name for name, parser in subcommands().items()
            if "--viewpoints" in parser._option_string_actions} == set(WORDS)


@pytest.mark.parametrize("command", sorted(WORDS))
def test_every_command_computes_the_default_views_unless_it_says_otherwise(command):
    args = parsed(command)
    if command in OTHER_DEFAULTS:
        assert args.viewpoints == OTHER_DEFAULTS[command]
    else:
        assert view_count(args.viewpoints, getattr(args, "quality", None)) == DEFAULT_VIEWPOINTS
    assert f"default {DEFAULT_VIEWPOINTS}" in " ".join(
        subcommands()[command]._option_string_actions["--viewpoints"].help.split()) or \
        command in OTHER_DEFAULTS


def test_render_s_preview_is_a_level_below_the_default_at_a_quarter_of_the_pixels():
    args = parsed("render")
    assert (args.viewpoints, args.resolution) == (162, (640, 480))
    assert f"preview of {pictures.PREVIEW_VIEWPOINTS} views at 640x480" in \
        " ".join(subcommands()["render"].description.split())


def test_paper_is_the_papers_method_and_cannot_be_changed():
    assert dict(PAPER) == THE_PAPER
    with pytest.raises(TypeError):
        PAPER["viewpoints"] = 642


def test_compute_with_paper_is_the_papers_literal_map():
    """162 perspective views at k = 3, pixel-centre counts (uint32), and AO the linear min-max
    of PMI over the seen faces (SPEC §5's literal map)."""
    result = vbao_mesh.compute(*shapes.tiled_cube(), **{**PAPER, "resolution": SIZE})
    assert result.viewpoints.shape == (162, 3)
    assert (result.orthographic, result.distance, result.tone, result.clip, result.measure) == (
        False, 3.0, "linear", (0.0, 100.0), "pmi")
    assert result.counts().dtype == np.uint32
    pmi = result.pmi[result.seen]
    np.testing.assert_allclose(result.ao_face[result.seen],
                               (pmi.max() - pmi) / (pmi.max() - pmi.min()), atol=1e-12)


def test_the_filter_takes_paper_as_it_is():
    mesh = shapes.tiled_cube()
    meshset = pymeshlab.MeshSet()
    meshset.add_mesh(pymeshlab.Mesh(*mesh))
    settings = {**PAPER, "resolution": SIZE}
    report = meshset.compute_scalar_by_viewpoint_ambient_occlusion(**settings,
                                                                   face_quality="ao")
    assert report["viewpoints"] == 162
    np.testing.assert_array_equal(meshset.current_mesh().face_scalar_array(),
                                  vbao_mesh.compute(*mesh, **settings).ao_face)


def test_the_shipped_paper_script_is_paper_and_the_defaults_otherwise():
    steps = mlx.parse_script(shipped_file("filters", "vbao-paper.mlx").read_text())
    assert len(steps) == 1 and steps[0].ours
    options = mlx._our_options(steps[0])
    assert {name: options[name] for name in PAPER} == THE_PAPER
    defaults = filter_options.checked_options({})
    assert {name: value for name, value in filter_options.checked_options(options).items()
            if name not in PAPER} == {name: value for name, value in defaults.items()
                                      if name not in PAPER}


@pytest.mark.parametrize("command", MAP_COMMANDS)
def test_paper_on_the_command_line_is_paper(command):
    assert {name: map_options(parsed(command, "--paper"))[name] for name in PAPER} == THE_PAPER
    assert {name: map_options(parsed(command))[name] for name in PAPER} != THE_PAPER


@pytest.mark.parametrize("command", MAP_COMMANDS)
@pytest.mark.parametrize("words, name, value", [
    (["--viewpoints", "42"], "viewpoints", 42),
    (["--resolution", "64x48"], "resolution", (64, 48)),
    (["--distance", "4"], "distance", 4.0),
    (["--ortho"], "orthographic", True),
    (["--projection", "orthographic"], "orthographic", True),
    (["--subpixel"], "subpixel", True),
    (["--tone", "equalised"], "tone", "equalised"),
    (["--clip", "2,98"], "clip", (2.0, 98.0)),
    (["--measure", "visibility"], "measure", "visibility"),
], ids=lambda value: value if isinstance(value, str) else None)
def test_options_given_beside_paper_win_before_or_after_it(command, words, name, value):
    for order in ([*words, "--paper"], ["--paper", *words]):
        options = map_options(parsed(command, *order))
        assert options[name] == value, order
        assert {other: options[other] for other in PAPER if other != name} == \
            {other: THE_PAPER[other] for other in PAPER if other != name}, order


def test_paper_on_the_grid_is_the_papers_table_1_grid_with_its_method():
    args = parsed("grid", "--paper")
    assert (args.resolutions, args.viewpoints) == ([(640, 480), (1280, 960), (2560, 1920)],
                                                   [12, 42, 162, 642])
    assert (args.projection, args.distance, args.subpixel, args.tone, args.clip,
            args.measure) == ("perspective", 3.0, False, "linear", (0.0, 100.0), "pmi")
    assert parsed("grid", "--viewpoints", "12", "--paper").viewpoints == [12]


def test_paper_is_said_in_the_help_with_what_wins():
    for command in (*MAP_COMMANDS, "grid"):
        text = " ".join(subcommands()[command]._option_string_actions["--paper"].help.split())
        assert "perspective eyes at --distance 3, pixel-centre counts (--no-subpixel)" in text
        assert text.endswith("the options given beside it win, before or after it")


def test_bench_times_the_papers_table_1_grid_whatever_the_default_views(monkeypatch, tmp_path):
    mesh = tmp_path / "cube.ply"
    meshset = pymeshlab.MeshSet()
    meshset.add_mesh(pymeshlab.Mesh(*shapes.cube()))
    meshset.save_current_mesh(str(mesh))
    asked = []
    monkeypatch.setattr(bench, "run_table", lambda *mesh, **options: asked.append(options))
    assert main(["bench", str(mesh)]) == 0
    assert (asked[0]["resolutions"], asked[0]["viewpoints"]) == (
        [(640, 480), (1280, 960), (2560, 1920)], [12, 42, 162, 642])
