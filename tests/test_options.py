"""The CLI's option plumbing: every shared option reaches `compute` and the filter under its own
name with its documented default, and bad values are refused with a message saying why."""
import argparse

import pytest

from vbao_mesh.cli.main import build_parser, main
from vbao_mesh.cli.options import (argument, at_least_one, compute_options, filter_options,
                                   parse_resolution)
from vbao_mesh.meshlab import DEFAULT_SMOOTHING
from vbao_mesh.meshlab.meshfile import default_mesh_path


def parsed(*words: str) -> argparse.Namespace:
    return build_parser().parse_args(["ao", "in.ply", "out.ply", *words])


def test_the_defaults_are_the_documented_ones():
    assert DEFAULT_SMOOTHING == 2
    assert filter_options(parsed()) == dict(
        viewpoints=162, resolution=(1280, 960), distance=3.0, orthographic=False, device=None,
        smoothing=2, importance=None, colour=None, clip=(2.0, 98.0), subpixel=True,
        face_quality="pmi", vertex_colour="grey", mark_unseen=False,
        unseen_colour=(255, 0, 255, 255))
    args = parsed()
    assert not (args.force or args.json or args.quiet)


def test_every_option_reaches_the_filter_under_its_own_name():
    args = parsed("--viewpoints", "42", "--resolution", "320X240", "--distance", "2.5",
                  "--ortho", "--device", "pocl", "--smooth", "3", "--importance", "best:2",
                  "--colour", "sky.png", "--force", "--json", "--quiet", "--clip", "5,95",
                  "--face-quality", "ao", "--vertex-colour", "multiply", "--mark-unseen",
                  "--unseen-colour", "1,2,3", "--no-subpixel")
    assert filter_options(args) == dict(
        viewpoints=42, resolution=(320, 240), distance=2.5, orthographic=True, device="pocl",
        smoothing=3, importance="best:2", colour="sky.png", clip=(5.0, 95.0), subpixel=False,
        face_quality="ao", vertex_colour="multiply", mark_unseen=True,
        unseen_colour=(1, 2, 3, 255))
    assert compute_options(args) == dict(viewpoints=42, resolution=(320, 240), distance=2.5,
                                         orthographic=True, device="pocl")
    assert args.force and args.json and args.quiet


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
                                   ["--distance", "far"], ["--smooth", "1.5"]])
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
