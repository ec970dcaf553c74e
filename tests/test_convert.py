"""`vbao ao` and `vbao script`: same numbers as the API, nothing lost, nothing overwritten, and
every bad input one line on stderr with exit 2 and no output file."""
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pymeshlab
import pytest

import shapes
from test_mlx import shipped_script_with
import vbao_mesh
from vbao_mesh import cli
from vbao_mesh.meshlab import output
from vbao_mesh.meshlab.meshfile import default_mesh_path, read_arrays

TEXTURED = Path(pymeshlab.__file__).parent / "tests" / "sample_meshes" / "bunny10k_textured.obj"
FAST = ["--viewpoints", "42", "--resolution", "320x240"]


def vbao(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "vbao_mesh", *map(str, args)],
                          capture_output=True, text=True)


def vbao_here(capsys, *args: str) -> tuple[int, str]:
    """`vbao ARGS` run in this process (cli.main, what `python -m vbao_mesh` runs): its exit
    code and what it wrote on stderr. For the checks that are not about the process itself
    (those are `vbao`'s: one line on stderr, no traceback, test_bad_input_...)."""
    capsys.readouterr()
    code = cli.main([str(arg) for arg in args])
    return code, capsys.readouterr().err


def face_quality(path: Path) -> np.ndarray:
    meshset = pymeshlab.MeshSet()
    meshset.load_new_mesh(str(path))
    return meshset.current_mesh().face_scalar_array()


def test_api_filter_script_and_converter_give_the_same_pmi(tmp_path, capsys):
    """The three ways in at the same views (the shipped script with FAST's views and size).
    Face quality is PMI, and an unseen face (one of the dragon's crevices at these views) reads
    the largest seen PMI (SPEC §6: the most occluded value)."""
    result = vbao_mesh.compute(*read_arrays(default_mesh_path()), viewpoints=42,
                               resolution=(320, 240))
    pmi = np.where(result.seen, result.pmi, np.nanmax(result.pmi))
    assert cli.main(["ao", str(default_mesh_path()), str(tmp_path / "ao.ply"), "--quiet",
                     *FAST]) == 0
    script = tmp_path / "vbao.mlx"
    script.write_text(shipped_script_with("vbao.mlx", viewpoints=42, width=320, height=240))
    assert cli.main(["script", str(script), str(default_mesh_path()),
                     str(tmp_path / "script.ply"), "--quiet"]) == 0
    np.testing.assert_allclose(face_quality(tmp_path / "ao.ply"), pmi, rtol=1e-6)
    np.testing.assert_array_equal(face_quality(tmp_path / "script.ply"),
                                  face_quality(tmp_path / "ao.ply"))


def test_ply_output_carries_face_quality_vertex_quality_and_colour(tmp_path):
    run = vbao("ao", default_mesh_path(), tmp_path / "out.ply", *FAST)
    assert run.returncode == 0, run.stderr
    assert run.stderr == ""  # not a terminal: no progress bar
    assert "I(V,O) =" in run.stdout and "best viewpoint" in run.stdout and "unseen" in run.stdout
    meshset = pymeshlab.MeshSet()
    meshset.load_new_mesh(str(tmp_path / "out.ply"))
    mesh = meshset.current_mesh()
    assert mesh.has_face_scalar() and mesh.has_vertex_scalar() and mesh.has_vertex_color()
    assert not mesh.has_face_color()  # the input had none
    result = vbao_mesh.compute(*read_arrays(default_mesh_path()), viewpoints=42,
                               resolution=(320, 240))
    ao = result.ao_vertex(smooth=2)  # the converter's default smoothing
    np.testing.assert_allclose(mesh.vertex_scalar_array(), ao, atol=1e-12)
    np.testing.assert_allclose(mesh.vertex_color_matrix()[:, :3] * 255,
                               np.repeat(np.floor(ao * 255)[:, None], 3, axis=1), atol=1e-9)


@pytest.mark.parametrize("suffix", ["ply", "obj"])
def test_the_textured_bunny_keeps_uvs_texture_and_normals(tmp_path, suffix):
    source = pymeshlab.MeshSet()
    source.load_new_mesh(str(TEXTURED))
    before = source.current_mesh()
    assert cli.main(["ao", str(TEXTURED), str(tmp_path / f"bunny.{suffix}"), *FAST, "--quiet"]) == 0
    written = pymeshlab.MeshSet()
    written.load_new_mesh(str(tmp_path / f"bunny.{suffix}"))
    after = written.current_mesh()
    np.testing.assert_allclose(after.wedge_tex_coord_matrix(), before.wedge_tex_coord_matrix())
    np.testing.assert_allclose(after.vertex_normal_matrix(), before.vertex_normal_matrix(),
                               atol=1e-12)
    assert list(after.textures()) == ["TextureDouble_A.png"]
    assert (tmp_path / "TextureDouble_A.png").is_file()


def test_several_inputs_go_to_a_folder_with_a_json_summary(tmp_path, capsys):
    cube = Path(pymeshlab.__file__).parent / "tests" / "sample_meshes" / "cube.obj"
    assert cli.main(["ao", str(default_mesh_path()), str(cube), "-o", str(tmp_path), *FAST,
                     "--json"]) == 0
    import json
    reports = json.loads(capsys.readouterr().out)
    assert [Path(r["output"]).name for r in reports] == ["dragon.ply", "cube.ply"]
    assert all(Path(r["output"]).is_file() for r in reports)
    assert reports[0]["faces"] == 10000 and "mutual_information" in reports[0]


def test_the_input_is_never_overwritten_and_outputs_need_force(tmp_path, capsys):
    source = tmp_path / "in.ply"
    source.write_bytes(default_mesh_path().read_bytes())
    original = source.read_bytes()
    code, err = vbao_here(capsys, "ao", source, source, "--force", *FAST)
    assert code == 2 and "is an input" in err
    assert source.read_bytes() == original
    target = tmp_path / "out.ply"
    target.write_text("keep me")
    code, err = vbao_here(capsys, "ao", source, target, *FAST)
    assert code == 2 and "--force" in err and target.read_text() == "keep me"
    code, err = vbao_here(capsys, "ao", source, target, "--force", *FAST)
    assert code == 0, err
    assert target.read_bytes()[:3] == b"ply"


def test_an_interrupted_write_leaves_nothing_behind(tmp_path):
    def half_then_fail(path: Path) -> None:
        path.write_text("half a mesh")
        raise KeyboardInterrupt
    with pytest.raises(KeyboardInterrupt):
        output.write_atomically(tmp_path / "out.ply", half_then_fail)
    assert list(tmp_path.iterdir()) == []


def ascii_obj(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


BAD_INPUTS = {
    "missing file": lambda d: (d / "nope.ply", []),
    "corrupt file": lambda d: ((d / "junk.ply"), [], (d / "junk.ply").write_bytes(os.urandom(300))),
    "point cloud": lambda d: (ascii_obj(d, "points.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\n"), []),
    "NaN coordinates": lambda d: (ascii_obj(d, "nan.obj", "v nan 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"), []),
    "zero-area mesh": lambda d: (ascii_obj(d, "flat.obj", "v 0 0 0\nv 1 1 1\nv 2 2 2\nf 1 2 3\n"), []),
    "resolution 0x0": lambda d: (default_mesh_path(), ["--resolution", "0x0"]),
    "viewpoints 100": lambda d: (default_mesh_path(), ["--viewpoints", "100"]),
    "distance 1": lambda d: (default_mesh_path(), ["--distance", "1"]),
    "unknown format": lambda d: (default_mesh_path(), [], "out.xyzzy"),
}


@pytest.mark.parametrize("case", BAD_INPUTS)
def test_bad_input_is_one_line_exit_2_and_no_output(tmp_path, case):
    made = BAD_INPUTS[case](tmp_path)
    source, options = made[0], made[1]
    target = tmp_path / (made[2] if len(made) > 2 and isinstance(made[2], str) else "out.ply")
    before = sorted(tmp_path.iterdir())
    run = vbao("ao", source, target, *options)
    assert run.returncode == 2, run.stderr
    assert run.stderr.count("\n") == 1 and run.stderr.startswith("vbao"), run.stderr
    assert "Traceback" not in run.stderr
    assert sorted(tmp_path.iterdir()) == before  # no output, no staging folder


def test_nan_coordinates_are_named_even_where_the_reader_drops_them(tmp_path, capsys):
    """pymeshlab silently drops NaN vertices and their faces; the declared count gives it away."""
    path = tmp_path / "nan.ply"
    path.write_text("ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
                    "property float z\nelement face 2\nproperty list uchar int vertex_indices\n"
                    "end_header\n0 0 0\n1 0 0\n0 1 0\nnan 0 1\n3 0 1 2\n3 0 1 3\n")
    code, err = vbao_here(capsys, "ao", path, tmp_path / "out.ply", *FAST)
    assert code == 2 and "1 of its 4 vertices have NaN" in err
    assert not (tmp_path / "out.ply").exists()


def test_help_explains_every_option_with_units_and_defaults():
    text = vbao("ao", "--help").stdout
    for words in ("--viewpoints", "default 642", "pixels", "default 1280x960", "radii",
                  "--smooth", "--force", "--json", "--quiet", "-o DIR", "--device"):
        assert words in text, words
    top = vbao("--help")
    assert top.returncode == 0 and "script" in top.stdout


def test_importance_and_colour_options_change_the_map(tmp_path):
    from PIL import Image
    sky = tmp_path / "sky.png"
    pixels = np.zeros((8, 16, 3), np.uint8)
    pixels[:4] = (255, 64, 0)   # warm light above, cool below
    pixels[4:] = (0, 64, 255)
    Image.fromarray(pixels).save(sky)
    assert cli.main(["ao", str(default_mesh_path()), str(tmp_path / "c.ply"), *FAST,
                     "--colour", str(sky), "--importance", "saliency:3", "--quiet"]) == 0
    meshset = pymeshlab.MeshSet()
    meshset.load_new_mesh(str(tmp_path / "c.ply"))
    colour = meshset.current_mesh().vertex_color_matrix()[:, :3]
    assert np.abs(colour[:, 0] - colour[:, 2]).max() > 0.1  # not grey


def test_on_a_terminal_a_progress_bar_counts_views_and_time_left(tmp_path):
    pytest.importorskip("termios")
    import fcntl
    import struct
    import termios
    terminal, screen = os.openpty()
    fcntl.ioctl(screen, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))
    run = subprocess.Popen([sys.executable, "-m", "vbao_mesh", "ao", str(default_mesh_path()),
                            str(tmp_path / "out.ply"), *FAST], stdout=screen, stderr=screen)
    os.close(screen)
    printed = b""
    while chunk := _read(terminal):
        printed += chunk
    assert run.wait() == 0, printed.decode(errors="replace")
    frames = printed.decode(errors="replace").split("\r")
    assert any("/42 [" in frame and "<" in frame for frame in frames)  # done/total [elapsed<left
    for step in ("reading dragon.ply", "writing the map into the mesh", "writing out.ply"):
        assert any(step in frame for frame in frames), step  # every step that may take seconds


def _read(fd: int) -> bytes:
    try:
        return os.read(fd, 4096)
    except OSError:  # the other end closed
        return b""


def test_a_bad_input_in_a_batch_is_reported_and_the_others_are_written(tmp_path, capsys):
    """`vbao ao spot.obj flat.obj homer.obj -o batch --json`: spot and homer are written, flat
    (a point cloud) is one error line naming it; one JSON record each; exit 2; -o creates DIR."""
    cube = Path(pymeshlab.__file__).parent / "tests" / "sample_meshes" / "cube.obj"
    spot, homer = tmp_path / "spot.obj", tmp_path / "homer.obj"
    spot.write_bytes(cube.read_bytes())
    homer.write_bytes(cube.read_bytes())
    flat = ascii_obj(tmp_path, "flat.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\n")
    folder = tmp_path / "batch" / "inner"
    code = cli.main(["ao", str(spot), str(flat), str(homer), "-o", str(folder), "--json",
                     "--viewpoints", "12", "--resolution", "64x48"])
    captured = capsys.readouterr()
    import json
    records = json.loads(captured.out)
    assert code == 2 and sorted(p.name for p in folder.iterdir()) == ["homer.ply", "spot.ply"], \
        captured.err
    assert [r["status"] for r in records] == ["ok", "failed", "ok"]
    assert captured.err.count("\n") == 1 and str(flat) in captured.err
    assert records[1]["error"].startswith(str(flat)) and records[1]["files"] == []
    for record in (records[0], records[2]):
        assert record["error"] is None and record["faces"] == 12 and record["unseen_faces"] == 0
        assert record["mutual_information"] > 0 and record["seconds"] > 0
        assert record["files"] == [record["output"]] and Path(record["output"]).is_file()


def test_a_textured_obj_record_lists_its_mtl_and_texture(tmp_path, capsys):
    assert cli.main(["ao", str(TEXTURED), str(tmp_path / "bunny.obj"), *FAST, "--json"]) == 0
    import json
    files = sorted(Path(p).name for p in json.loads(capsys.readouterr().out)["files"])
    assert files == ["TextureDouble_A.png", "bunny.obj", "bunny.obj.mtl"]


def test_face_quality_vertex_colour_clip_and_unseen_colour_reach_the_file(tmp_path):
    """A closed box around a smaller one no view sees: the options land in the PLY as the API
    computes them, and exactly the inner box's faces carry the unseen colour."""
    vertices, faces = shapes.nested_cubes()
    source = tmp_path / "box.ply"
    meshset = pymeshlab.MeshSet()
    meshset.add_mesh(pymeshlab.Mesh(vertices, faces))
    meshset.save_current_mesh(str(source), save_vertex_color=False)
    assert cli.main(["ao", str(source), str(tmp_path / "a.ply"), *FAST, "--quiet",
                     "--face-quality", "ao", "--vertex-colour", "keep", "--clip", "0,100",
                     "--mark-unseen", "--unseen-colour", "#00ff00"]) == 0
    meshset = pymeshlab.MeshSet()
    meshset.load_new_mesh(str(tmp_path / "a.ply"))
    mesh = meshset.current_mesh()
    result = vbao_mesh.compute(*read_arrays(source), viewpoints=42, resolution=(320, 240),
                               clip=(0, 100))
    np.testing.assert_allclose(mesh.face_scalar_array(), result.ao_face, atol=1e-6)
    green = np.all(mesh.face_color_matrix() == [0, 1, 0, 1], axis=1)
    np.testing.assert_array_equal(green, ~result.seen)
    assert result.unseen_faces > 0 and not mesh.has_vertex_color()  # the input had none


def test_a_mesh_goes_to_standard_output_and_standard_input_is_refused(tmp_path, capsys):
    run = subprocess.run([sys.executable, "-m", "vbao_mesh", "ao", str(default_mesh_path()), "-",
                          *FAST, "--format", "off"], capture_output=True)
    assert run.returncode == 0 and run.stdout.startswith(b"NCOFF") and b"I(V,O)" in run.stderr, \
        run.stderr.decode(errors="replace")
    assert cli.main(["ao", "-", str(tmp_path / "out.ply")]) == 2
    assert "standard input" in capsys.readouterr().err
    assert cli.main(["clean", str(default_mesh_path()), "-"]) == 2
    assert "standard output" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_a_script_that_marks_unseen_faces_writes_face_colour(tmp_path):
    """The inner box of two nested ones, which no view sees, comes out magenta, and only it."""
    meshset = pymeshlab.MeshSet()
    meshset.add_mesh(pymeshlab.Mesh(*shapes.nested_cubes()))
    meshset.save_current_mesh(str(tmp_path / "boxes.ply"))
    text = ('<FilterScript><filter name="Viewpoint-Based Ambient Occlusion">'
            '<Param type="RichInt" name="viewpoints" value="42"/>'
            '<Param type="RichInt" name="width" value="320"/>'
            '<Param type="RichInt" name="height" value="240"/>'
            '<Param type="RichBool" name="mark_unseen" value="true"/></filter></FilterScript>')
    (tmp_path / "mark.mlx").write_text(text)
    assert cli.main(["script", str(tmp_path / "mark.mlx"), str(tmp_path / "boxes.ply"),
                     str(tmp_path / "out.ply"), "--quiet"]) == 0
    meshset = pymeshlab.MeshSet()
    meshset.load_new_mesh(str(tmp_path / "out.ply"))
    magenta = np.all(meshset.current_mesh().face_color_matrix() == [1, 0, 1, 1], axis=1)
    np.testing.assert_array_equal(np.flatnonzero(magenta), np.arange(12, 24))


@pytest.mark.parametrize("companion", ["bunny.obj.mtl", "TextureDouble_A.png"])
def test_a_companion_file_beside_the_target_is_never_replaced_without_force(tmp_path, capsys,
                                                                            companion):
    """An OBJ brings its material file and texture along; one that already exists beside the
    target with other content is refused (exit 2, one line), and nothing is written."""
    other = tmp_path / companion
    other.write_bytes(b"someone else's file")
    args = ["ao", str(TEXTURED), str(tmp_path / "bunny.obj"), *FAST, "--quiet"]
    assert cli.main(args) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and companion in error and "exists" in error, error
    assert other.read_bytes() == b"someone else's file"
    assert sorted(p.name for p in tmp_path.iterdir()) == [companion]


def test_a_companion_file_with_the_same_bytes_is_left_alone(tmp_path):
    first, second = tmp_path / "first", tmp_path / "second"
    for folder in (first, second):
        folder.mkdir()
        assert cli.main(["ao", str(TEXTURED), str(folder / "bunny.obj"), *FAST, "--quiet"]) == 0
    texture = second / "TextureDouble_A.png"
    (second / "bunny.obj").unlink()
    before = texture.stat().st_mtime_ns, texture.stat().st_ino
    assert cli.main(["ao", str(TEXTURED), str(second / "bunny.obj"), *FAST, "--quiet"]) == 0
    assert (texture.stat().st_mtime_ns, texture.stat().st_ino) == before
    assert texture.read_bytes() == (first / "TextureDouble_A.png").read_bytes()


@pytest.mark.parametrize("spec", ["saliency:3", "best:2"])
def test_the_importance_option_gives_the_apis_reweighted_map(tmp_path, spec):
    """Face quality (PMI) written by `--importance SPEC` is the API's PMI recomputed with the
    preset's p(V) (Result.reweighted), and differs from the plain map."""
    from vbao_mesh.applications.importance import importance_preset
    plain = vbao_mesh.compute(*read_arrays(default_mesh_path()), viewpoints=42,
                              resolution=(320, 240))
    weighted = plain.reweighted(importance_preset(plain, spec))
    assert cli.main(["ao", str(default_mesh_path()), str(tmp_path / "w.ply"), *FAST,
                     "--importance", spec, "--quiet"]) == 0
    seen = weighted.seen
    assert seen.sum() > 0.9 * len(seen)
    quality = face_quality(tmp_path / "w.ply")
    np.testing.assert_allclose(quality[seen], weighted.pmi[seen], rtol=1e-6)
    assert np.abs(weighted.pmi[seen] - plain.pmi[seen]).mean() > 0.1  # bits: a different map


def test_a_dangling_symlink_output_is_refused_and_nothing_is_created(tmp_path, capsys):
    link = tmp_path / "out.ply"
    link.symlink_to(tmp_path / "target.ply")
    code, err = vbao_here(capsys, "ao", default_mesh_path(), link, *FAST)
    assert code == 2 and "symbolic link" in err, err
    assert link.is_symlink() and not (tmp_path / "target.ply").exists()


def tetrahedron_with_texture(folder: Path, reference: str) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "m.mtl").write_text(f"newmtl m\nmap_Kd {reference}\n")
    mesh = folder / "tet.obj"
    mesh.write_text("mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nvt 0 0\nvt 1 0\nvt 0 1\n"
                    "usemtl m\nf 1/1 3/3 2/2\nf 1/1 2/2 4/3\nf 1/1 4/3 3/2\nf 2/2 3/3 4/1\n")
    return mesh


def test_a_jpeg_texture_is_kept_byte_for_byte_under_its_own_name(tmp_path, capsys):
    from PIL import Image
    mesh = tetrahedron_with_texture(tmp_path / "in", "photo.jpg")
    Image.fromarray(np.full((8, 8, 3), 77, np.uint8)).save(tmp_path / "in" / "photo.jpg")
    (tmp_path / "out").mkdir()
    code, err = vbao_here(capsys, "ao", mesh, tmp_path / "out" / "tet.obj", *FAST)
    assert code == 0, err
    assert (tmp_path / "out" / "photo.jpg").read_bytes() == \
        (tmp_path / "in" / "photo.jpg").read_bytes()
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == \
        ["photo.jpg", "tet.obj", "tet.obj.mtl"]
    assert "map_Kd photo.jpg" in (tmp_path / "out" / "tet.obj.mtl").read_text()


def test_a_texture_reference_two_folders_up_never_writes_there(tmp_path, capsys):
    mesh = tetrahedron_with_texture(tmp_path / "a" / "b", "../../t.png")
    (tmp_path / "t.png").write_bytes(b"not to be touched")
    code, err = vbao_here(capsys, "ao", mesh, tmp_path / "a" / "b" / "out.ply", "--force", *FAST)
    assert code == 2 and "not a plain file name" in err, err
    assert (tmp_path / "t.png").read_bytes() == b"not to be touched"
    assert not (tmp_path / "a" / "b" / "out.ply").exists()


def test_an_obj_with_a_material_is_refused_on_standard_output_counting_its_companions(capsys):
    assert cli.main(["ao", str(default_mesh_path()), "-", "--format", "obj", "--mark-unseen",
                     "--viewpoints", "12", "--resolution", "32x24"]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and "comes with 1 other file (.mtl" in error, error
    assert cli.main(["ao", str(TEXTURED), "-", "--format", "obj", "--viewpoints", "12",
                     "--resolution", "32x24"]) == 2
    assert capsys.readouterr().err == ("vbao: error: -: a .obj mesh comes with 2 other files "
                                       "(.mtl, textures); write it to a file instead\n")


def test_no_subpixel_gives_the_pixel_centre_counts_of_the_api(tmp_path):
    """At 80x60 many dragon faces are smaller than a pixel: `--no-subpixel` writes the PMI of
    compute(subpixel=False), the default that of compute(), and the two differ."""
    vertices, faces = read_arrays(default_mesh_path())
    options = dict(viewpoints=42, resolution=(80, 60))
    for flags, subpixel in (([], True), (["--no-subpixel"], False)):
        out = tmp_path / f"{subpixel}.ply"
        assert cli.main(["ao", str(default_mesh_path()), str(out), "--viewpoints", "42",
                         "--resolution", "80x60", "--quiet", *flags]) == 0
        result = vbao_mesh.compute(vertices, faces, subpixel=subpixel, **options)
        pmi = np.where(result.seen, result.pmi, np.nanmax(result.pmi))
        np.testing.assert_allclose(face_quality(out), pmi, rtol=1e-6)
    assert (face_quality(tmp_path / "True.ply") != face_quality(tmp_path / "False.ply")).any()
