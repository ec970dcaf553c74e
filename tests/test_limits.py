"""Absurd work is refused up front, and every refusal is one line on stderr with exit 2.

Big inputs are faked cheaply: a PNG whose header claims a huge size, an .npz whose members
inflate far past their compressed size."""
import errno
import os
import struct
import subprocess
import sys
import zlib
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import shapes
import vbao_mesh
from vbao_mesh.applications import resultfile
from vbao_mesh.applications.colour import colours_from_image
from vbao_mesh.cli import main
from vbao_mesh.engine.sphere import viewpoint_directions
from vbao_mesh.meshlab.meshfile import default_mesh_path

FAST = ["--viewpoints", "12", "--resolution", "64x48"]


def refused(capsys, args, words: str) -> str:
    """Run `vbao ARGS` in this process; assert exit 2 and one line holding `words`."""
    try:
        code = main([str(arg) for arg in args])
    except SystemExit as exit:  # argparse's own refusals
        code = exit.code
    error = capsys.readouterr().err
    assert code == 2, error
    assert error.count("\n") == 1 and words in error, error
    return error


def png_claiming(path: Path, width: int, height: int) -> Path:
    """A PNG file of a few bytes whose header says width x height RGB pixels."""
    def chunk(kind: bytes, data: bytes) -> bytes:
        return (struct.pack(">I", len(data)) + kind + data
                + struct.pack(">I", zlib.crc32(kind + data)))
    header = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header)
                     + chunk(b"IDAT", zlib.compress(b"\0" * 64)) + chunk(b"IEND", b""))
    return path


def test_a_huge_picture_size_is_refused_before_reading_the_mesh(tmp_path, capsys):
    refused(capsys, ("render", tmp_path / "no-such-mesh.ply", tmp_path / "out.png",
                     "--size", "16384x16384"), "pixels")
    assert list(tmp_path.iterdir()) == []


def test_a_colour_image_of_84_megapixels_is_refused_before_reading_the_mesh(tmp_path, capsys):
    image = png_claiming(tmp_path / "sky.png", 12_000, 7_000)
    junk = tmp_path / "junk.ply"
    junk.write_bytes(b"not a mesh at all")
    refused(capsys, ("ao", junk, tmp_path / "out.ply", "--colour", image), "84,000,000 pixels")
    with pytest.raises(ValueError, match="pixels"):
        colours_from_image(image, viewpoint_directions(12))


def test_a_decompression_bomb_is_one_line_and_exit_2(tmp_path, capsys):
    image = png_claiming(tmp_path / "bomb.png", 30_000, 30_000)  # past Pillow's own limit
    refused(capsys, ("ao", default_mesh_path(), tmp_path / "out.ply", *FAST, "--colour", image),
            "bomb.png")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bomb.png"]


def test_a_zip_bomb_result_file_is_refused_before_inflating(tmp_path, monkeypatch):
    path = tmp_path / "bomb.npz"
    np.savez_compressed(path, pmi=np.zeros(4_000_000))  # 32 MB of zeros in a few kB
    assert path.stat().st_size < 100_000
    monkeypatch.setattr(resultfile, "MAX_RESULT_BYTES", 1 << 20, raising=False)
    with pytest.raises(ValueError, match="inflates to 32,000,128 bytes"):
        resultfile.load_result(path)


def test_a_result_file_swapped_for_a_zip_bomb_after_its_size_check_is_not_read(tmp_path,
                                                                              monkeypatch):
    path, bomb = tmp_path / "result.npz", tmp_path / "bomb.npz"
    result = vbao_mesh.compute(*shapes.cube(), viewpoints=12, resolution=(32, 24))
    resultfile.save_result(result, path)
    np.savez_compressed(bomb, pmi=np.zeros(4_000_000))
    monkeypatch.setattr(resultfile, "MAX_RESULT_BYTES", 1 << 20, raising=False)
    checked = resultfile._inflated_size

    def swapped_after_the_check(source):
        size = checked(source)
        os.replace(bomb, path)
        return size

    monkeypatch.setattr(resultfile, "_inflated_size", swapped_after_the_check)
    np.testing.assert_array_equal(resultfile.load_result(path).pmi, result.pmi)


def test_an_importance_file_is_checked_before_the_compute_and_never_quoted(tmp_path, capsys):
    secret = tmp_path / "secret.txt"
    secret.write_text("password: hunter2\n")
    junk = tmp_path / "junk.ply"
    junk.write_bytes(b"not a mesh at all")
    error = refused(capsys, ("ao", junk, tmp_path / "out.ply", "--importance", secret),
                    "secret.txt: not a weight file")
    assert "hunter2" not in error


def test_an_importance_file_of_the_wrong_length_is_refused_before_the_compute(tmp_path, capsys):
    weights = tmp_path / "w.txt"
    weights.write_text("1\n2\n3\n")
    junk = tmp_path / "junk.ply"
    junk.write_bytes(b"not a mesh at all")
    refused(capsys, ("ao", junk, tmp_path / "out.ply", "--importance", weights), "3 weights")


def test_a_full_disk_while_writing_a_png_is_one_line_and_leaves_nothing(tmp_path, monkeypatch,
                                                                        capsys):
    def full(self, target, *args, **kwargs):
        Path(target).write_bytes(b"\x89PNG half")
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    monkeypatch.setattr(Image.Image, "save", full)
    code = main(["sphere", str(default_mesh_path()), str(tmp_path / "s.png"), *FAST])
    assert code == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and "No space left on device" in error, error
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("suffix", [".u3d", ".e57", ".stl", ".xyz"])
def test_outputs_that_cannot_hold_the_map_are_refused_before_the_compute(tmp_path, capsys,
                                                                        suffix):
    junk = tmp_path / "junk.ply"
    junk.write_bytes(b"not a mesh at all")
    refused(capsys, ("ao", junk, tmp_path / f"out{suffix}"), "cannot hold")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["junk.ply"]


@pytest.mark.parametrize("suffix", [".u3d", ".e57"])
def test_formats_pymeshlab_cannot_write_are_refused_by_clean(tmp_path, capsys, suffix):
    refused(capsys, ("clean", default_mesh_path(), tmp_path / f"out{suffix}", *FAST), suffix)
    assert list(tmp_path.iterdir()) == []


def test_an_output_that_is_a_folder_is_one_line_and_exit_2(tmp_path, capsys):
    (tmp_path / "out.ply").mkdir()
    refused(capsys, ("ao", default_mesh_path(), tmp_path / "out.ply", "--force", *FAST),
            "is a folder")


def test_a_huge_script_is_refused_unread(tmp_path, capsys):
    script = tmp_path / "big.mlx"
    script.write_text('<FilterScript><filter name="Per Face Quality Function">'
                      f'<Param name="q" type="RichString" value="{"x" * 3_000_000}"/>'
                      "</filter></FilterScript>")
    refused(capsys, ("script", script, default_mesh_path(), tmp_path / "out.ply"), "too large")


def test_a_script_that_grows_after_its_size_is_read_is_refused_past_the_limit(tmp_path, capsys,
                                                                            monkeypatch):
    script = tmp_path / "grown.mlx"
    script.write_text("<FilterScript>" + " " * 2_000_000 + "</FilterScript>")
    real_stat, real_fstat = os.stat, os.fstat

    def small(stat_result):  # the size seen before the file grew
        return os.stat_result((stat_result.st_mode, *stat_result[1:6], 100, *stat_result[7:]))

    monkeypatch.setattr(os, "stat", lambda *a, **k: small(real_stat(*a, **k)))
    monkeypatch.setattr(os, "fstat", lambda *a, **k: small(real_fstat(*a, **k)))
    error = refused(capsys, ("script", script, default_mesh_path(), tmp_path / "out.ply"),
                    "grown.mlx")
    assert "1,048,577 bytes, too large for a MeshLab filter script" in error


def test_library_warnings_never_reach_stderr():
    code = ("import sys, warnings\n"
            "import numpy as np\n"
            "from vbao_mesh.cli import demo, main\n"
            "def run(args):\n"
            "    warnings.warn('a library has something to say', RuntimeWarning)\n"
            "    np.log(np.zeros(1))\n"
            "    return 0\n"
            "demo.run = run\n"
            "sys.exit(main(['demo']))\n")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert run.returncode == 0 and run.stderr == "", run.stderr


def test_a_broken_result_file_is_refused_without_quoting_it(tmp_path):
    import zipfile
    path = tmp_path / "broken.npz"
    header = b"password hunter2".ljust(118) + b"\n"
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("pmi.npy", b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header))
                         + header)
    with pytest.raises(ValueError, match="not a vbao result file") as refused:
        resultfile.load_result(path)
    assert "hunter2" not in str(refused.value)
