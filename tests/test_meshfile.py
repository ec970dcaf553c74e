"""Reading meshes (`vbao_mesh.meshlab.meshfile`): each failure one line naming the file, and
the arrays, colours and bundled mesh as documented."""
import os
import re
import tempfile
from pathlib import Path

import numpy as np
import PIL.Image
import pymeshlab
import pytest

from vbao_mesh.meshlab import meshfile
from vbao_mesh.files import existing_file, opened_file, read_at_most
from vbao_mesh.meshlab.meshfile import (default_mesh_path, load_meshset, mesh_arrays, read_arrays,
                                        vertex_colours)

TRIANGLE = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"


def refusal(path: Path) -> str:
    with pytest.raises(ValueError) as refused:
        load_meshset(path)
    return str(refused.value)


def test_the_bundled_mesh_is_the_decimated_dragon():
    vertices, faces = read_arrays(default_mesh_path())
    assert default_mesh_path().name == "dragon.ply" and faces.shape == (10_000, 3)
    assert vertices.shape[1] == 3 and vertices.dtype == np.float64


def test_each_unreadable_path_is_one_line_saying_why(tmp_path):
    assert refusal(Path("-")) == ("-: a mesh cannot be read from standard input (pymeshlab "
                                  "reads a mesh by its file name's extension); give a file")
    assert refusal(tmp_path / "none.ply") == f"{tmp_path / 'none.ply'}: no such file"
    assert refusal(tmp_path) == f"{tmp_path}: is a folder, not a file"
    assert refusal(Path("/dev/null")) == "/dev/null: not a regular file (a device, pipe or socket)"
    points = tmp_path / "points.obj"
    points.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\n")
    assert refusal(points) == (f"{points}: has 3 vertices and no faces (a point cloud has "
                               "nothing to occlude)")


def test_a_pipe_is_refused_on_the_open_file_without_waiting_for_a_writer(tmp_path):
    pipe = tmp_path / "pipe.ply"
    os.mkfifo(pipe)
    with pytest.raises(ValueError) as refused:
        opened_file(pipe)
    assert str(refused.value) == f"{pipe}: not a regular file (a device, pipe or socket)"
    for path, message in ((tmp_path / "none", "no such file"),
                          (tmp_path, "is a folder, not a file")):
        with pytest.raises(ValueError, match=f"^{re.escape(f'{path}: {message}')}$"):
            read_at_most(path, 10, "a test file")


def test_read_at_most_reads_up_to_the_limit_and_names_a_larger_size(tmp_path):
    path = tmp_path / "ten.txt"
    path.write_bytes(b"0123456789")
    assert read_at_most(path, 10, "a test file") == b"0123456789"
    with pytest.raises(ValueError) as refused:
        read_at_most(path, 9, "a test file")
    assert str(refused.value) == f"{path}: 10 bytes, too large for a test file (at most 9)"


def test_read_at_most_stops_a_byte_past_the_limit_in_a_file_that_grew_after_its_size(
        tmp_path, monkeypatch):
    path = tmp_path / "grown.txt"
    path.write_bytes(b"x" * 100)
    fstat = os.fstat
    monkeypatch.setattr(os, "fstat", lambda fd: os.stat_result((fstat(fd).st_mode, *fstat(fd)[1:6],
                                                                5, *fstat(fd)[7:])))
    with pytest.raises(ValueError) as refused:
        read_at_most(path, 9, "a test file")
    assert str(refused.value) == f"{path}: 10 bytes, too large for a test file (at most 9)"


def test_a_path_through_a_file_cannot_be_read_and_says_why(tmp_path):
    path = tmp_path / "file.txt"
    path.write_text("")
    inside = path / "mesh.ply"
    for read in (existing_file, opened_file):
        with pytest.raises(ValueError) as refused:
            read(inside)
        assert str(refused.value) == f"{inside}: cannot be read (Not a directory)"


TWO_TRIANGLES = TRIANGLE + "v 1 1 0\nf 2 4 3\n"


def test_a_mesh_swapped_after_its_check_is_not_what_pymeshlab_reads(tmp_path, monkeypatch):
    path, swapped = tmp_path / "mesh.obj", tmp_path / "other.obj"
    path.write_text(TRIANGLE)
    swapped.write_text(TWO_TRIANGLES)   # checked by nobody: past the check it may be anything
    checked = meshfile.check_mesh_file

    def swapping_after_the_check(*args):
        declared = checked(*args)
        os.replace(swapped, path)
        return declared

    monkeypatch.setattr(meshfile, "check_mesh_file", swapping_after_the_check)
    meshset = load_meshset(path)   # a mesh lives only as long as its MeshSet
    assert meshset.current_mesh().face_number() == 1


@pytest.mark.parametrize("name, files", [
    ("mesh.obj", {"mesh.obj": "mtllib look.mtl\n" + TRIANGLE.replace("f 1 2 3", "vt 0 0\nvt 1 0\n"
                                                                 "vt 0 1\nusemtl a\nf 1/1 2/2 3/3"),
                  "look.mtl": "newmtl a\nmap_Kd skin.png\n"}),
    ("mesh.ply", {"mesh.ply": "ply\nformat ascii 1.0\ncomment TextureFile maps/skin.png\n"
                              "element vertex 3\nproperty float x\nproperty float y\n"
                              "property float z\nproperty float texture_u\n"
                              "property float texture_v\nelement face 1\nproperty list uchar "
                              "int vertex_indices\nend_header\n0 0 0 0 0\n1 0 0 1 0\n"
                              "0 1 0 0 1\n3 0 1 2\n"})])
def test_a_mesh_read_through_its_checked_file_finds_its_materials_and_textures_beside_it(
        tmp_path, monkeypatch, name, files):
    (tmp_path / "maps").mkdir()
    for file, text in files.items():
        (tmp_path / file).write_text(text)
    for image in (tmp_path / "skin.png", tmp_path / "maps" / "skin.png"):
        PIL.Image.fromarray(np.full((4, 4, 3), 200, np.uint8)).save(image)
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "scratch"))
    (tmp_path / "scratch").mkdir()
    meshset = load_meshset(tmp_path / name)   # a mesh lives only as long as its MeshSet
    mesh = meshset.current_mesh()
    direct = pymeshlab.MeshSet()
    direct.load_new_mesh(str(tmp_path / name))
    assert list(mesh.textures()) == list(direct.current_mesh().textures()) != ["dummy.png"]
    assert mesh.texture_number() == 1 and not list((tmp_path / "scratch").iterdir())


class RecordingMeshSet:
    """pymeshlab.MeshSet that records the private folder it is given, then fails."""
    seen: dict = {}

    def load_new_mesh(self, name: str) -> None:
        folder = Path(name).parent
        RecordingMeshSet.seen = dict(name=name, folder=folder.name, links={
            entry.name: os.readlink(entry) for entry in folder.iterdir()})
        raise pymeshlab.PyMeshLabException(f"Unable to open file: {name}")


def test_pymeshlab_gets_the_open_file_and_links_to_the_plain_names_the_mesh_gives(
        tmp_path, monkeypatch):
    path = tmp_path / "mesh.obj"
    libraries = ["look.mtl", "./look.mtl", "../up.mtl", "/abs/a.mtl", ".", "mesh.obj",
                 "bad\0name.mtl", "x" * 300 + ".mtl", "maps/more.mtl"]
    path.write_text("".join(f"mtllib {name}\n" for name in libraries) + TRIANGLE)
    (tmp_path / "look.mtl").write_text("newmtl a\nmap_Kd skin.png\n")
    monkeypatch.setattr(meshfile.pymeshlab, "MeshSet", RecordingMeshSet)
    with pytest.raises(ValueError) as refused:
        load_meshset(path)
    assert str(refused.value) == f"{path}: cannot read mesh (Unable to open file: {path})"
    seen = RecordingMeshSet.seen
    assert Path(seen["name"]).name == "mesh.obj" and seen["folder"].startswith("vbao-read-")
    descriptor = seen["links"].pop("mesh.obj")
    assert re.fullmatch(r"/proc/self/fd/\d+", descriptor)
    assert seen["links"] == {name: str(tmp_path / name) for name in ("look.mtl", "maps",
                                                                      "skin.png")}
    assert not Path(seen["name"]).parent.exists()


@pytest.mark.parametrize("library", ["x" * 300 + ".mtl", "a\0b.mtl"])
def test_a_material_library_no_folder_can_hold_is_missing_not_an_error(tmp_path, library):
    path = tmp_path / "mesh.obj"
    path.write_text(f"mtllib {library}\n" + TRIANGLE)
    meshset = load_meshset(path)   # a mesh lives only as long as its MeshSet
    assert meshset.current_mesh().face_number() == 1


def test_a_format_we_do_not_check_is_read_by_its_name(tmp_path):
    source = load_meshset(default_mesh_path())
    path = tmp_path / "dragon.wrl"
    source.save_current_mesh(str(path))
    meshset = load_meshset(path)   # a mesh lives only as long as its MeshSet
    assert meshset.current_mesh().face_number() == 10_000


def test_a_mesh_pymeshlab_fails_to_read_leaves_the_working_folder_where_it_was(tmp_path,
                                                                               monkeypatch):
    (tmp_path / "meshes").mkdir()
    corrupt = tmp_path / "meshes" / "corrupt.ply"
    corrupt.write_bytes(b"ply\nformat binary_little_endian 1.0\nnonsense\n")
    monkeypatch.chdir(tmp_path)   # pymeshlab moves it to the mesh's folder and leaves it there
    with pytest.raises(ValueError, match="cannot read mesh"):
        load_meshset(corrupt)
    assert Path.cwd() == tmp_path


class FailingMeshSet:
    """pymeshlab.MeshSet whose reader fails with `message`."""
    message = ""

    def load_new_mesh(self, path: str) -> None:
        raise pymeshlab.PyMeshLabException(self.message)


@pytest.mark.parametrize("message, reason", [
    ("Unable to open file: x\nError details: No vertex field found", "Unable to open file: x"),
    (" \n", "unreadable")])
def test_a_pymeshlab_read_failure_is_its_first_line_or_unreadable(tmp_path, monkeypatch,
                                                                   message, reason):
    path = tmp_path / "mesh.obj"
    path.write_text(TRIANGLE)
    monkeypatch.setattr(FailingMeshSet, "message", message)
    monkeypatch.setattr(meshfile.pymeshlab, "MeshSet", FailingMeshSet)
    assert refusal(path) == f"{path}: cannot read mesh ({reason})"


class HoldingDeleted:
    """A mesh that holds deleted elements until compacted (pymeshlab's API compacts after
    each filter, so a stand-in plays the mesh a MeshLab plugin may hand over)."""

    def __init__(self):
        self.compacted = False

    def is_compact(self) -> bool:
        return self.compacted

    def compact(self) -> None:
        assert not self.compacted, "compacting a compact mesh"
        self.compacted = True

    def vertex_matrix(self) -> np.ndarray:
        assert self.compacted, "matrices read before compacting"
        return np.zeros((3, 3))

    def face_matrix(self) -> np.ndarray:
        assert self.compacted, "matrices read before compacting"
        return np.array([[0, 1, 2]])


def test_a_mesh_holding_deleted_elements_is_compacted_before_its_arrays_are_read():
    mesh = HoldingDeleted()
    vertices, faces = mesh_arrays(mesh)
    assert mesh.compacted and vertices.shape == (3, 3) and faces.shape == (1, 3)
    mesh_arrays(mesh)  # compact already: left alone


def test_vertex_colours_are_rgb_in_zero_to_one_or_none(tmp_path):
    plain, coloured = tmp_path / "plain.obj", tmp_path / "coloured.obj"
    plain.write_text(TRIANGLE)
    coloured.write_text("v 0 0 0 1 0 0\nv 1 0 0 0 1 0\nv 0 1 0 0 0 1\nf 1 2 3\n")
    bare = load_meshset(plain)   # a mesh lives only as long as its MeshSet
    assert vertex_colours(bare.current_mesh()) is None
    meshset = load_meshset(coloured)
    np.testing.assert_allclose(vertex_colours(meshset.current_mesh()), np.eye(3), atol=1 / 255)
