"""The CLI's option plumbing: every shared option reaches `compute` and the filter under its own
name with its documented default, and bad values are refused with a message saying why."""
import argparse
import contextlib
import json
import re
import time
from pathlib import Path

import pytest

import shapes
from vbao_mesh.cli.ao import convert_one
from vbao_mesh.cli.main import build_parser, main
from vbao_mesh.cli import options
from vbao_mesh.cli.options import (argument, at_least_one, compute_options, errors_named,
                                   filter_options, named, parse_clip, parse_resolution,
                                   parse_rgb, picture_size, smoothing_passes, subdivision_level)
from vbao_mesh.meshlab import DEFAULT_SMOOTHING
from vbao_mesh.meshlab.meshfile import default_mesh_path


def parsed(*words: str) -> argparse.Namespace:
    return build_parser().parse_args(["ao", "in.ply", "out.ply", *words])


def test_the_defaults_are_the_documented_ones():
    assert DEFAULT_SMOOTHING == 2
    assert filter_options(parsed()) == dict(  # viewpoints None: the filter's default, 642
        viewpoints=None, quality=None, resolution=(1280, 960), distance=3.0, orthographic=True,
        device=None, smoothing=2, importance=None, colour=None, clip=(2.0, 98.0),
        tone="equalised", subpixel=True, measure="pmi", face_quality="pmi",
        vertex_colour="grey", mark_unseen=False,
        unseen_colour=(255, 0, 255, 255))
    args = parsed()
    assert not (args.force or args.json or args.quiet)


def test_every_option_reaches_the_filter_under_its_own_name():
    args = parsed("--viewpoints", "42", "--resolution", "320X240", "--distance", "2.5",
                  "--projection", "perspective", "--device", "pocl", "--smooth", "3",
                  "--importance", "best:2",
                  "--colour", "sky.png", "--force", "--json", "--quiet", "--clip", "5,95",
                  "--face-quality", "ao", "--vertex-colour", "multiply", "--mark-unseen",
                  "--unseen-colour", "1,2,3", "--no-subpixel", "--tone", "linear",
                  "--measure", "visibility")
    assert filter_options(args) == dict(
        viewpoints=42, quality=None, resolution=(320, 240), distance=2.5, orthographic=False,
        device="pocl",
        smoothing=3, importance="best:2", colour="sky.png", clip=(5.0, 95.0), tone="linear",
        subpixel=False, measure="visibility",
        face_quality="ao", vertex_colour="multiply", mark_unseen=True,
        unseen_colour=(1, 2, 3, 255))
    assert compute_options(args) == dict(viewpoints=42, resolution=(320, 240), distance=2.5,
                                         orthographic=False, device="pocl")
    assert args.force and args.json and args.quiet


def test_a_quality_target_reaches_the_filter_with_the_views_left_open_or_capped():
    assert filter_options(parsed("--quality", "0.02"))["quality"] == 0.02
    assert filter_options(parsed("--quality", "0.02"))["viewpoints"] is None
    capped = filter_options(parsed("--quality", "1e-2", "--viewpoints", "642"))
    assert (capped["quality"], capped["viewpoints"]) == (0.01, 642)


@pytest.mark.parametrize("value", ["0", "1", "-0.5", "nan", "two", "inf"])
def test_a_quality_target_outside_0_to_1_is_one_line_and_exit_2(value, capsys):
    with pytest.raises(SystemExit) as stopped:
        main(["ao", "in.ply", "out.ply", "--quality", value])
    err = capsys.readouterr().err
    assert stopped.value.code == 2 and len(err.splitlines()) == 1
    assert f"--quality must be a number strictly between 0 and 1 (a mean |dAO|), got {value!r}" \
        in err, err


@pytest.mark.parametrize("words, message", [
    (["--importance", "all"], "importance needs a fixed number of views"),
    (["--viewpoints", "100"], "viewpoints must be a level 0-5 or one of the counts"),
])
def test_options_that_need_fixed_views_are_refused_with_quality_before_any_mesh_is_read(
        words, message, tmp_path, capsys):
    out = tmp_path / "out.ply"
    assert main(["ao", str(tmp_path / "missing.ply"), str(out), "--quality", "0.05",
                 *words]) == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and message in err and not out.exists(), err


@pytest.mark.parametrize("words, orthographic", [
    ([], True), (["--projection", "orthographic"], True), (["--projection", "perspective"], False),
    (["--ortho"], True)])  # --ortho: the old spelling, still accepted
def test_the_projection_is_orthographic_unless_perspective_is_asked_for(words, orthographic):
    assert compute_options(parsed(*words))["orthographic"] is orthographic
    grid = build_parser().parse_args(["grid", "in.ply", "out.png", *words])
    assert options.orthographic_views(grid) is orthographic


def test_two_projections_at_once_are_one_line_and_exit_2(capsys):
    with pytest.raises(SystemExit) as leaving:
        parsed("--ortho", "--projection", "perspective")
    error = capsys.readouterr().err
    assert leaving.value.code == 2 and error.count("\n") == 1 and "--projection" in error


@pytest.mark.parametrize("text, size", [("64x48", (64, 48)), ("1X1", (1, 1)),
                                        ("1280x960", (1280, 960))])
def test_resolutions_are_width_x_height_in_pixels(text, size):
    assert parse_resolution(text) == size


@pytest.mark.parametrize("text, message", [
    ("64", "expected WIDTHxHEIGHT in pixels, got '64'"),
    ("64x48x2", "expected WIDTHxHEIGHT in pixels, got '64x48x2'"),
    ("ax3", "expected WIDTHxHEIGHT in pixels, got 'ax3'"),
    ("0x10", "resolution must be at least 1x1 pixels, got '0x10'"),
    ("10x0", "resolution must be at least 1x1 pixels, got '10x0'"),
])
def test_bad_resolutions_say_why(text, message):
    with pytest.raises(argparse.ArgumentTypeError) as error:
        parse_resolution(text)
    assert str(error.value) == message


def test_whole_numbers_of_at_least_one():
    assert at_least_one("1") == 1 and at_least_one("17") == 17
    for text in ("0", "-1", "x", "1.5", ""):
        with pytest.raises(argparse.ArgumentTypeError) as error:
            at_least_one(text)
        assert str(error.value) == f"expected a whole number >= 1, got {text!r}"


def test_an_argument_type_keeps_the_parsers_name_and_message():
    def level(text: str) -> int:
        if text != "3":
            raise ValueError(f"no level {text}")
        return 3
    wrapped = argument(level)
    assert wrapped("3") == 3 and wrapped.__name__ == "level"
    with pytest.raises(argparse.ArgumentTypeError) as error:
        wrapped("4")
    assert str(error.value) == "no level 4"


@pytest.mark.parametrize("words", [["--resolution", "0x0"], ["--viewpoints", "many"],
                                   ["--distance", "far"], ["--smooth", "1.5"],
                                   ["--projection", "fisheye"]])
def test_bad_values_are_one_line_and_exit_2(words, capsys):
    with pytest.raises(SystemExit) as leaving:
        parsed(*words)
    assert leaving.value.code == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and words[0] in error


def ao_error(capsys, *words: str) -> str:
    """`vbao ao WORDS` must fail before computing anything: exit 2, one line; that line."""
    assert main(["ao", *words]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and error.startswith("vbao: error: "), error
    return error[len("vbao: error: "):].rstrip("\n")


def test_ao_takes_input_output_or_inputs_and_a_folder(tmp_path, capsys):
    a, b = tmp_path / "a.ply", tmp_path / "sub" / "a.obj"
    b.parent.mkdir()
    for path in (a, b):
        path.write_bytes(default_mesh_path().read_bytes())
    assert ao_error(capsys, str(a)) == "give INPUT OUTPUT, or several inputs with -o DIR"
    assert ao_error(capsys, str(a), str(b), str(tmp_path / "c.ply")) == \
        "give INPUT OUTPUT, or several inputs with -o DIR"
    assert ao_error(capsys, str(a), str(b), "-o", str(tmp_path / "out")) == \
        f"two inputs would write the same output name in {tmp_path / 'out'}"
    assert ao_error(capsys, str(tmp_path / "none.ply"), str(tmp_path / "x.ply")) == \
        f"{tmp_path / 'none.ply'}: no such file"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.ply", "sub"]


def test_ao_with_a_folder_writes_each_input_by_its_stem_and_the_format(tmp_path, capsys):
    a = tmp_path / "a.ply"
    a.write_bytes(default_mesh_path().read_bytes())
    (tmp_path / "out").mkdir()
    assert main(["ao", str(a), "-o", str(tmp_path / "out"), "--format", ".obj",
                 "--viewpoints", "12", "--resolution", "32x24", "--quiet"]) == 0
    assert capsys.readouterr().out == ""
    assert (tmp_path / "out" / "a.obj").is_file()


def test_exit_codes_are_the_documented_ones(monkeypatch, capsys):
    """docs/cli.md, "Exit codes": 0 success, 2 usage or input errors, 1 internal errors."""
    assert (options.EXIT_OK, options.EXIT_INTERNAL, options.EXIT_INPUT) == (0, 1, 2)

    def bug(args):
        raise ZeroDivisionError("a bug")
    args = parsed()
    monkeypatch.setattr(args, "run", bug)
    monkeypatch.setattr(build_parser().__class__, "parse_args", lambda self, argv=None: args)
    assert main(["ao", "a.ply", "b.ply"]) == 1
    assert capsys.readouterr().err == "vbao: internal error: ZeroDivisionError: a bug\n"


def test_errors_are_named_by_their_input_once():
    assert named("a.ply", "no faces") == "a.ply: no faces"
    assert named("a.ply", "a.ply: no faces") == "a.ply: no faces"
    with pytest.raises(ValueError) as refused:
        with errors_named("a.ply"):
            raise ValueError("no faces")
    assert str(refused.value) == "a.ply: no faces"


@pytest.mark.parametrize("text, size", [("4096x4096", (4096, 4096)), ("16384x1024",
                                                                      (16384, 1024)),
                                        ("1x1", (1, 1))])
def test_pictures_have_at_most_4096_x_4096_pixels_in_all(text, size):
    assert picture_size(text) == size


def test_a_larger_picture_is_refused_saying_its_size():
    with pytest.raises(argparse.ArgumentTypeError) as error:
        picture_size("4097x4096")
    assert str(error.value) == ("4097x4096 is 16,781,312 pixels, more than a picture may have "
                                "(16,777,216, 4096x4096)")
    with pytest.raises(argparse.ArgumentTypeError, match="^resolution must be at least 1x1"):
        picture_size("0x5")


@pytest.mark.parametrize("text, rgba", [("255,0,128", (255, 0, 128, 255)),
                                        ("0,0,0", (0, 0, 0, 255)),
                                        ("#ff0080", (255, 0, 128, 255)),
                                        ("#0A1b2C", (10, 27, 44, 255)),
                                        ("#000000", (0, 0, 0, 255))])
def test_colours_are_r_g_b_or_hex_with_full_alpha(text, rgba):
    assert parse_rgb(text) == rgba


@pytest.mark.parametrize("text", ["256,0,0", "0,-1,0", "#ff008", "#ff00800", "ff0080", "1,2",
                                  "#gg0000", "1,2,3,4"])
def test_bad_colours_say_what_is_expected(text):
    with pytest.raises(argparse.ArgumentTypeError) as error:
        parse_rgb(text)
    assert str(error.value) == f"expected R,G,B in 0..255 or #rrggbb, got {text!r}"


def test_clips_are_percentiles_and_bad_ones_say_the_rule():
    assert parse_clip("0,100") == (0.0, 100.0) and parse_clip("2.5,97") == (2.5, 97.0)
    for text in ("50,50", "-1,90", "1", "a,b"):
        with pytest.raises(argparse.ArgumentTypeError) as error:
            parse_clip(text)
        assert str(error.value) == (f"expected LOW,HIGH percentiles with 0 <= LOW < HIGH <= 100, "
                                    f"got {text!r}")


def test_subdivision_levels_are_0_to_5_and_smoothing_passes_whole_numbers():
    assert [subdivision_level(str(level)) for level in range(6)] == list(range(6))
    for text in ("6", "-1", "x", "1.5", ""):
        with pytest.raises(argparse.ArgumentTypeError) as error:
            subdivision_level(text)
        assert str(error.value) == f"expected a subdivision level 0-5, got {text!r}"
    assert smoothing_passes("0") == 0 and smoothing_passes("3") == 3
    with pytest.raises(ValueError) as error:
        smoothing_passes("1.5")
    assert str(error.value) == (f"--smooth must be a whole number 0 to "
                                f"{options.MAX_SMOOTHING}, got '1.5'")


@pytest.mark.parametrize("command, opening, why", [
    ("clean", "Write INPUT without the faces", "it removes faces by their pixel counts"),
    ("views", "Compute the viewpoint channel", "it ranks views by PMI(v), VMI and saliency")])
def test_commands_without_a_map_refuse_clip_and_tone_and_say_so_in_their_help(command, opening,
                                                                              why, capsys):
    subcommand = build_parser()._subparsers._group_actions[0].choices[command]
    assert subcommand.description.startswith(opening)
    assert subcommand.description.endswith(f". No --clip, no --tone, no --measure: {why}, "
                                           "never the map.")
    for option, value in (("--clip", "1,99"), ("--tone", "linear"), ("--measure", "pmi")):
        with pytest.raises(SystemExit) as leaving:
            main([command, "in.ply", "out.ply", option, value])
        assert leaving.value.code == 2
        assert capsys.readouterr().err == (f"vbao {command}: error: {option} does not apply to "
                                           f"{command}: {why}, never the occlusion map\n")


# The shared options' help, word for word: what `vbao ao --help` and the other subcommands
# print. docs/cli.md describes the same options in prose; a change to any of
# these lines is a change of the documented interface and should be made here on purpose.
SHARED_HELP = {
    "--viewpoints": ("N", "viewpoint sphere: a level 0-5 or a count (12, 42, 162, 642, 2562, "
                          "10242); default 642, or with --quality the most views it may go up "
                          "to, 2562"),
    "--quality": ("Q", "target mean |dAO|: go up the viewpoint sphere's levels from 12 views, "
                       "rendering only each level's new views, and stop at the first whose "
                       "error, estimated from how far its vertex map moved between levels, is at "
                       "most Q on average and 4Q at the 99th percentile (or at --viewpoints); "
                       "default: the views are fixed"),
    "--resolution": ("WxH", "image size per view in pixels; default 1280x960"),
    "--distance": ("K", "camera distance in bounding-sphere radii, > 1, of perspective views "
                        "(orthographic ones count the same from any distance); default 3"),
    "--projection": (None, "orthographic (parallel rays: the directions ambient occlusion "
                           "integrates over, so a face counts the same near or far; "
                           "docs/conventions.md §2) or perspective (the paper's pinhole "
                           "eyes at --distance); default orthographic"),
    "--ortho": (None, "the same as --projection orthographic (an old spelling)"),
    "--device": ("NAME", "OpenCL device whose name (as `vbao devices` prints it) contains NAME; "
                         "default the newest PoCL that passes the self-test"),
    "--smooth": ("N", "vertex quality smoothing passes after the face-to-vertex transfer, 0 to "
                      "100; default 2"),
    "--clip": ("LOW,HIGH", "percentiles of PMI over the seen faces where the map saturates "
                           "(black above HIGH, white below LOW); 0,100 is the paper's min-max; "
                           "default 2,98"),
    "--tone": (None, "how the clipped PMI becomes AO: linear (with --clip 0,100 the paper's "
                     "literal map) or equalised (faces ranked, the middle of the distribution "
                     "spread over the grey range, but AO never moves more than 0.4 per 0.2 bits "
                     "of PMI, and a face less than 0.2 bits above the open ones is at most 0.2 "
                     "dark; docs/tone.md); default equalised"),
    "--measure": (None, "what AO is: pmi (the paper's PMI map, through --clip and --tone) or "
                        "visibility (the paper's classic AO, formula 8, estimated from the same "
                        "pixel counts: each face's visible fraction, cosine-weighted over the "
                        "views, on its open side; already in [0, 1], no clip, no tone); "
                        "default pmi"),
    "--no-subpixel": (None, "count only pixel centres: a visible face smaller than a pixel then "
                            "counts as unseen (the paper's literal counts); default: a face "
                            "under 4 pixels counts its visible projected area"),
    "--face-quality": (None, "face quality: pmi (bits, high = occluded) or ao (0-1, high = "
                             "open, as MeshLab's own AO filter writes it); default pmi"),
    "--vertex-colour": (None, "grey: AO as grey (or colour AO with --colour); keep: the "
                              "input's colours untouched; multiply: the input's colours times "
                              "AO; default grey"),
    "--mark-unseen": (None, "give the faces no view sees the face colour --unseen-colour "
                            "(written to PLY, OBJ and OFF; other faces keep theirs or white)"),
    "--unseen-colour": ("R,G,B", "face colour of unseen faces with --mark-unseen, R,G,B or "
                                 "#rrggbb; default 255,0,255"),
    "--importance": ("SPEC", "viewpoint importance p(V): all, best:N (the N most representative "
                             "views), saliency:N (the N most salient) or a FILE of one weight "
                             "per viewpoint; the other views keep 1% in all; default: projected "
                             "areas"),
    "--colour": ("IMAGE", "colour AO: light colours from an equirectangular IMAGE warped onto "
                          "the viewpoint sphere; default grey AO"),
    "--quiet": (None, "no progress bar and no summary (errors still go to stderr)"),
    "--force": (None, "replace existing output files (an input is never replaced)"),
    "--json": (None, "print a machine-readable summary on stdout"),
    "--scheduler": ("ADDRESS", "Dask scheduler (tcp://host:8786, or the JSON file of dask "
                               "scheduler --scheduler-file) whose workers rasterise spans of the "
                               "views (the same result)"),
}
MESH_IN_AND_OUT_HELP = {"input": ("INPUT", "mesh to read"), "output": ("OUTPUT", "mesh to write"),
                        "--quiet": (None, "no progress bar and no summary")}


def shown_help(command: str) -> dict[str, tuple[str | None, str]]:
    """Each option of a subcommand (its last option string, or a positional's name) with its
    metavar and its help as printed (argparse's %% unescaped)."""
    subcommand = build_parser()._subparsers._group_actions[0].choices[command]
    return {(action.option_strings or [action.dest])[-1]:
            (action.metavar, action.help.replace("%%", "%")) for action in subcommand._actions
            if action.help}


def test_the_shared_options_help_says_units_and_defaults_word_for_word():
    assert {option: shown for option, shown in shown_help("ao").items()
            if option in SHARED_HELP} == SHARED_HELP
    clean = shown_help("clean")
    assert {option: clean[option] for option in MESH_IN_AND_OUT_HELP} == MESH_IN_AND_OUT_HELP
    args = build_parser().parse_args(["clean", "a.ply", "b.obj", "--quiet"])
    assert (args.input, args.output, args.quiet) == ("a.ply", "b.obj", True)


AO_HELP = {
    "paths": ("PATH", "INPUT OUTPUT (OUTPUT - writes the mesh to standard output in --format), "
                      "or several INPUTs with -o DIR"),
    "--output-dir": ("DIR", "write each INPUT to DIR/<input name>.<format>"),
    "--format": ("EXT", "output extension with -o DIR or OUTPUT -; default ply"),
}


def test_vbao_ao_says_what_each_output_format_keeps():
    """`vbao ao --help`: its own options, and the formats that keep the map with what each
    keeps (the table `check_mesh_format` refuses other formats with)."""
    commands = build_parser()._subparsers._group_actions[0]
    assert {action.dest: action.help for action in commands._choices_actions}["ao"] == \
        "compute the occlusion map of meshes and write them"
    assert commands.choices["ao"].description == (
        "Read meshes (any format pymeshlab reads), compute viewpoint-based AO and write them by "
        "the output's extension, one of those that keep the map: .ply (face quality (PMI), "
        "vertex quality (AO), vertex colour, normals, UVs, textures); .obj (vertex colour, "
        "normals, UVs, materials and textures; no quality); .off (vertex colour, normals; no "
        "quality). Textures are copied beside the output byte for byte.")
    assert {option: shown for option, shown in shown_help("ao").items()
            if option in AO_HELP} == AO_HELP


TINY = ["--viewpoints", "12", "--resolution", "32x24"]


def cube_obj(folder: Path) -> Path:
    vertices, faces = shapes.cube()
    path = folder / "cube.obj"
    path.write_text("".join(f"v {x} {y} {z}\n" for x, y, z in vertices)
                    + "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in faces))
    return path


def test_ao_refuses_a_folder_that_is_a_file_and_an_output_format_it_cannot_keep(tmp_path,
                                                                                 capsys):
    source = cube_obj(tmp_path)
    (tmp_path / "taken").write_text("a file")
    assert ao_error(capsys, str(source), "-o", str(tmp_path / "taken")) == \
        f"{tmp_path / 'taken'}: exists and is not a folder"
    assert ao_error(capsys, str(source), "-o", str(tmp_path / "out"), "--format", "Xply") == \
        (f"{tmp_path / 'out' / 'cube.Xply'}: .Xply cannot hold the occlusion map; write one of "
         ".ply (face quality (PMI), vertex quality (AO), vertex colour, normals, UVs, textures); "
         ".obj (vertex colour, normals, UVs, materials and textures; no quality); .off (vertex "
         "colour, normals; no quality)")


def test_a_failed_conversion_record_holds_every_key_and_says_why(tmp_path):
    """convert_one never raises: a record with each documented key, None where nothing ran;
    an existing output is refused unless `force` is given."""
    source = cube_obj(tmp_path)
    target = tmp_path / "out.ply"
    target.write_text("keep me")
    record = convert_one(source, target, filter_options(parsed(*TINY)), inputs=[source])
    seconds = record.pop("seconds")
    assert record == dict(input=str(source), output=str(target), files=[], status="failed",
                          error=f"{source}: {target}: exists; use --force to replace it",
                          faces=None, mutual_information=None, unseen_faces=None)
    assert 0 <= seconds < 60 and target.read_text() == "keep me"


def test_a_conversion_announces_each_step_and_times_itself(tmp_path):
    source = cube_obj(tmp_path)
    steps = []
    start = time.perf_counter()
    record = convert_one(source, tmp_path / "out.ply", filter_options(parsed(*TINY)),
                         inputs=[source], step=steps.append)
    wall = time.perf_counter() - start
    assert record["status"] == "ok" and record["faces"] == 12, str(record)
    assert steps == ["reading cube.obj", "rasterising the views", "writing out.ply"]
    assert 0 < record["seconds"] <= wall


def test_ao_refuses_json_on_standard_output(tmp_path, capsys):
    assert ao_error(capsys, str(cube_obj(tmp_path)), "-", "--json") == \
        "-: standard output carries the mesh; --json cannot share it"


@pytest.mark.parametrize("scheduler", [None, "tcp://scheduler:8786"])
def test_only_a_scheduler_given_sends_the_views_to_a_cluster(tmp_path, monkeypatch, capsys,
                                                              scheduler):
    """Without --scheduler no cluster is started (not even a local one); with it the filter
    gets that scheduler's client."""
    from vbao_mesh import meshlab
    from vbao_mesh.cluster import client
    clients, calls = [], []

    @contextlib.contextmanager
    def fake_client(address):
        clients.append(address)
        yield "the client"

    def apply(meshset, **options):
        calls.append(options.get("client"))
        raise ValueError("stop here")
    monkeypatch.setattr(client, "cluster_client", fake_client)
    monkeypatch.setattr(meshlab, "apply", apply)
    words = ["ao", str(cube_obj(tmp_path)), str(tmp_path / "out.ply"), *TINY, "--quiet"]
    assert main(words + (["--scheduler", scheduler] if scheduler else [])) == 2
    assert "stop here" in capsys.readouterr().err
    assert clients == ([scheduler] if scheduler else [])
    assert calls == ["the client" if scheduler else None]


def test_ao_summarises_each_input_in_two_lines_or_as_two_space_json(tmp_path, capsys):
    source = cube_obj(tmp_path)
    target = tmp_path / "out.ply"
    assert main(["ao", str(source), str(target), *TINY]) == 0
    out = capsys.readouterr().out
    assert re.fullmatch(rf"{re.escape(str(source))} -> {re.escape(str(target))}\n"
                        r"faces 12, views 12, 32x24 px, \d+\.\d\d s\n"
                        r"I\(V,O\) = \d+\.\d{4} bits; best viewpoint \d+ \(direction "
                        r"[-+]\d\.\d{3}, [-+]\d\.\d{3}, [-+]\d\.\d{3}\); unseen faces 0\n",
                        out), out
    assert main(["ao", str(source), str(tmp_path / "again.ply"), *TINY, "--json"]) == 0
    out = capsys.readouterr().out
    record = json.loads(out)
    assert record["status"] == "ok" and out == json.dumps(record, indent=2) + "\n"


@pytest.mark.parametrize("words", [["ao", "{dir}", "{out}.ply"], ["clean", "{dir}", "{out}.ply"],
                                   ["script", "{dir}", "{mesh}", "{out}.ply"],
                                   ["script", "{mlx}", "{dir}", "{out}.ply"],
                                   ["render", "{dir}", "{out}.png"],
                                   ["sphere", "{dir}.npz", "{out}.png"]])
def test_a_folder_given_for_an_input_file_is_refused_as_a_folder(tmp_path, capsys, words):
    folder = tmp_path / "given"
    Path(f"{folder}.npz").mkdir()
    folder.mkdir()
    script = tmp_path / "empty.mlx"
    script.write_text("<!DOCTYPE FilterScript>\n<FilterScript>\n</FilterScript>\n")
    fields = dict(dir=folder, out=tmp_path / "out", mesh=default_mesh_path(), mlx=script)
    assert main([word.format(**fields) for word in words]) == 2
    error = capsys.readouterr().err
    named = f"{folder}.npz" if words[0] == "sphere" else folder
    assert error == f"vbao: error: {named}: is a folder, not a file\n"
    assert not list(tmp_path.glob("out*"))
