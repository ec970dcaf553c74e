"""Writing results: nothing written where the user did not ask, nothing partial, no race lost.

Each test makes its own small files; none needs a real mesh."""
import errno
import os
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pymeshlab
import pytest
from PIL import Image

from vbao_mesh.meshlab import output
from vbao_mesh.meshlab.meshfile import load_meshset

TRIANGLES = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nvt 0 0\nvt 1 0\nvt 0 1\nusemtl m\n" \
            "f 1/1 2/2 3/3\nf 1/1 2/2 4/3\nf 1/1 3/3 4/2\nf 2/2 3/3 4/1\n"


def write_text(path: Path, text: str) -> None:
    path.write_text(text)


def test_a_dangling_symlink_output_is_refused_and_its_target_never_created(tmp_path):
    link = tmp_path / "out.ply"
    link.symlink_to(tmp_path / "elsewhere.ply")
    with pytest.raises(ValueError, match="symbolic link"):
        output.write_atomically(link, lambda staged: write_text(staged, "mesh"))
    assert link.is_symlink() and not (tmp_path / "elsewhere.ply").exists()


def test_with_force_a_symlink_output_is_replaced_itself_never_its_target(tmp_path):
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    link = tmp_path / "out.ply"
    link.symlink_to(victim)
    output.write_atomically(link, lambda staged: write_text(staged, "mesh"), force=True)
    assert not link.is_symlink() and link.read_text() == "mesh"
    assert victim.read_text() == "precious"


def test_an_output_that_is_a_folder_is_refused(tmp_path):
    (tmp_path / "out.ply").mkdir()
    with pytest.raises(ValueError, match="is a folder"):
        output.write_atomically(tmp_path / "out.ply", lambda s: write_text(s, "x"), force=True)


def test_two_writers_of_one_output_without_force_never_both_succeed(tmp_path):
    """Both writers pass every check before either places its file: one must lose."""
    for trial in range(10):
        target = tmp_path / f"out{trial}.ply"
        both_checked = threading.Barrier(2)
        outcomes = []

        def writer(text: str) -> None:
            def write(staged: Path) -> None:
                staged.write_text(text)
                both_checked.wait(timeout=10)
            try:
                output.write_atomically(target, write)
                outcomes.append(text)
            except ValueError as error:
                outcomes.append(str(error))

        threads = [threading.Thread(target=writer, args=(text,)) for text in ("a", "b")]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()
        winners = [o for o in outcomes if o in ("a", "b")]
        assert len(winners) == 1, outcomes
        assert target.read_text() == winners[0]
        assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


@pytest.mark.parametrize("signal_name", ["SIGTERM", "SIGHUP"])
def test_a_termination_signal_during_the_save_leaves_no_staging_folder(tmp_path, signal_name):
    code = (
        "import os, signal, sys\n"
        "from pathlib import Path\n"
        "from vbao_mesh.meshlab import output\n"
        "def write(staged):\n"
        "    staged.write_text('half a mesh')\n"
        f"    os.kill(os.getpid(), signal.{signal_name})\n"
        "    staged.write_text('the rest')\n"
        "try:\n"
        "    output.write_atomically(Path(sys.argv[1]), write)\n"
        "except KeyboardInterrupt:\n"
        "    sys.exit(3)\n")
    run = subprocess.run([sys.executable, "-c", code, str(tmp_path / "out.ply")],
                         capture_output=True, text=True)
    assert run.returncode == 3, run.stderr
    assert list(tmp_path.iterdir()) == []


def dead_pid() -> int:
    """The pid of a process that has ended."""
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    return dead.pid


def test_stale_staging_folders_of_dead_runs_on_this_host_are_cleaned_by_the_next_run(tmp_path):
    host = output.staging_host()
    stale = tmp_path / f".vbao-{host}-{dead_pid()}-abcd1234"
    stale.mkdir()
    (stale / "out.ply").write_text("half a mesh")
    alive = tmp_path / f".vbao-{host}-{os.getpid()}-efgh5678"  # a run still going: left alone
    alive.mkdir()
    output.write_atomically(tmp_path / "other.ply", lambda s: write_text(s, "mesh"))
    assert not stale.exists() and alive.is_dir()


def test_staging_folders_of_another_host_survive_a_sweep_whatever_their_pid(tmp_path,
                                                                           monkeypatch):
    """On a shared file system a pid says nothing about another host's runs: only this host's
    staging folders are swept. "node" must not take "node-<pid>"'s folder for its own."""
    monkeypatch.setattr(output.socket, "gethostname", lambda: "node")
    dead = dead_pid()
    others = [tmp_path / f".vbao-elsewhere-{dead}-abcd1234",
              tmp_path / f".vbao-node-{dead}-{os.getpid()}-abcd1234",  # host node-<dead>
              tmp_path / f".vbao-{dead}-abcd1234"]  # no host in the name: whose is unknown
    for folder in others:
        folder.mkdir()
    mine = tmp_path / f".vbao-node-{dead}-efgh5678"
    mine.mkdir()
    output.write_atomically(tmp_path / "out.ply", lambda s: write_text(s, "mesh"))
    assert not mine.exists(), "this host's folder of a dead run goes"
    assert all(folder.is_dir() for folder in others), "another host's folders stay"


def test_the_staging_name_holds_the_host_sanitised_and_the_pid(tmp_path, monkeypatch):
    monkeypatch.setattr(output.socket, "gethostname", lambda: "büro 7.lab/../_x")
    staged = []
    output.write_atomically(tmp_path / "out.ply", lambda s: (staged.append(s),
                                                             write_text(s, "mesh")))
    name = staged[0].parent.name
    assert name.startswith(f".vbao-b-ro-7-lab-----x-{os.getpid()}-"), name
    assert output.staging_host() == "b-ro-7-lab-----x"


def test_disk_full_is_one_clear_error_and_leaves_nothing(tmp_path):
    def full(staged: Path) -> None:
        staged.write_text("half")
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    with pytest.raises(ValueError) as refused:
        output.write_atomically(tmp_path / "out.png", full)
    assert str(refused.value) == f"{tmp_path / 'out.png'}: cannot write (No space left on device)"
    assert list(tmp_path.iterdir()) == []


def test_an_unwritable_output_folder_is_one_clear_error(tmp_path, monkeypatch):
    def read_only(*args, **kwargs):
        raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(tmp_path))
    monkeypatch.setattr(output.tempfile, "mkdtemp", read_only)
    with pytest.raises(ValueError) as refused:
        output.write_atomically(tmp_path / "out.ply", lambda s: write_text(s, "x"))
    assert str(refused.value) == (f"{tmp_path / 'out.ply'}: cannot write in {tmp_path} "
                                  "(Read-only file system)")


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_a_read_only_output_folder_is_refused(tmp_path):
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o555)
    try:
        with pytest.raises(ValueError, match="cannot write"):
            output.write_atomically(folder / "out.ply", lambda s: write_text(s, "x"))
    finally:
        folder.chmod(0o755)


@pytest.mark.parametrize("suffix", [".stl", ".xyz", ".e57", ".u3d", ".dxf", ".nxs", ""])
def test_mesh_formats_that_cannot_hold_the_result_are_refused_naming_those_that_can(suffix):
    with pytest.raises(ValueError, match=r"\.ply .*\.obj .*\.off"):
        output.check_mesh_format(Path(f"out{suffix}"))


@pytest.mark.parametrize("suffix", [".ply", ".obj", ".off", ".PLY"])
def test_formats_that_keep_the_result_pass(suffix):
    output.check_mesh_format(Path(f"out{suffix}"))


def test_a_refused_format_is_told_what_each_format_keeps():
    """The message carries docs/cli.md's table of what each format keeps ("vbao ao, the
    converter")."""
    with pytest.raises(ValueError) as refused:
        output.check_mesh_format(Path("out.stl"))
    assert str(refused.value) == (
        "out.stl: .stl cannot hold the occlusion map; write one of .ply (face quality (PMI), "
        "vertex quality (AO), vertex colour, normals, UVs, textures); .obj (vertex colour, "
        "normals, UVs, materials and textures; no quality); .off (vertex colour, normals; no "
        "quality)")


@pytest.mark.parametrize("suffix", [".ply", ".obj", ".off", ".stl", ".wrl", ".x3d", ".dae",
                                    ".dxf", ".3ds", ".ctm", ".STL"])
def test_formats_pymeshlab_writes_whole_pass(suffix):
    output.check_writable_format(Path(f"out{suffix}"))


@pytest.mark.parametrize("name, said", [("out.u3d", ".u3d"), ("out.xyz", ".xyz"),
                                        ("out", "a file without an extension")])
def test_formats_pymeshlab_cannot_write_whole_are_refused_naming_those_it_can(name, said):
    with pytest.raises(ValueError) as refused:
        output.check_writable_format(Path(name))
    assert str(refused.value) == (f"{name}: cannot write {said}; write one of .ply .obj .off "
                                  ".stl .wrl .x3d .dae .dxf .3ds .ctm")


def test_an_input_is_never_written_over_even_with_force_under_any_name(tmp_path):
    source = tmp_path / "in.ply"
    source.write_text("input")
    (tmp_path / "sub").mkdir()
    (tmp_path / "link.ply").hardlink_to(source)  # the same file under another name
    for target in (source, tmp_path / "sub" / ".." / "in.ply", tmp_path / "link.ply"):
        with pytest.raises(ValueError) as refused:
            output.write_atomically(target, lambda s: write_text(s, "x"), inputs=[source],
                                    force=True)
        assert str(refused.value) == f"{target}: is an input; refusing to write over it"
    assert source.read_text() == "input"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.ply", "link.ply", "sub"]


def test_an_existing_output_is_replaced_only_with_force(tmp_path):
    target = tmp_path / "out.ply"
    target.write_text("keep me")
    with pytest.raises(ValueError) as refused:
        output.write_atomically(target, lambda s: write_text(s, "new"))
    assert str(refused.value) == f"{target}: exists; use --force to replace it"
    assert target.read_text() == "keep me"
    assert output.write_atomically(target, lambda s: write_text(s, "new"), force=True) == [target]
    assert target.read_text() == "new"


def textured_obj(folder: Path, reference: str, image: Path) -> Path:
    """A tetrahedron whose material's diffuse map is `reference` (as written); `image` exists."""
    folder.mkdir(parents=True, exist_ok=True)
    image.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(np.arange(48, dtype=np.uint8).reshape(4, 4, 3)).save(image)
    (folder / "m.mtl").write_text(f"newmtl m\nmap_Kd {reference}\n")
    mesh = folder / "mesh.obj"
    mesh.write_text("mtllib m.mtl\n" + TRIANGLES)
    return mesh


def saved(source: Path, target: Path, **options) -> list[Path]:
    meshset = load_meshset(source)
    return output.save_mesh(meshset, target, inputs=[source], textures_from=source, **options)


def everything(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*"))
            if p.is_file()}


def test_a_texture_reference_that_leaves_the_folder_never_writes_outside_it(tmp_path):
    mesh = textured_obj(tmp_path / "a" / "b", "../../img/t.png", tmp_path / "img" / "t.png")
    (tmp_path / "out").mkdir()
    before = everything(tmp_path)
    with pytest.raises(ValueError, match=r"'\.\./\.\./img/t\.png'.*not a plain file name"):
        saved(mesh, tmp_path / "out" / "x.obj", force=True)
    assert everything(tmp_path) == before


@pytest.mark.parametrize("library", ["x" * 300 + ".mtl", "a\0b.mtl"])
def test_a_material_library_no_folder_can_hold_is_missing_and_the_mesh_is_saved(tmp_path,
                                                                              library):
    mesh = tmp_path / "mesh.obj"
    mesh.write_text(f"mtllib {library}\n" + TRIANGLES)
    assert saved(mesh, tmp_path / "out.ply") == [tmp_path / "out.ply"]


def test_an_absolute_texture_reference_is_refused(tmp_path):
    image = tmp_path / "img" / "t.png"
    mesh = textured_obj(tmp_path / "a", str(image), image)
    before = everything(tmp_path)
    with pytest.raises(ValueError, match="not a plain file name"):
        saved(mesh, tmp_path / "x.ply", force=True)
    assert everything(tmp_path) == before


@pytest.mark.parametrize("suffix", [".obj", ".ply"])
@pytest.mark.parametrize("image_name", ["t.png", "t.jpg"])
def test_textures_are_copied_byte_for_byte_and_keep_their_names(tmp_path, suffix, image_name):
    """pymeshlab's wheel cannot read JPEG and would write a generated dummy.png instead."""
    mesh = textured_obj(tmp_path / "in", image_name, tmp_path / "in" / image_name)
    (tmp_path / "out").mkdir()
    placed = saved(mesh, tmp_path / "out" / f"x{suffix}")
    original = (tmp_path / "in" / image_name).read_bytes()
    assert (tmp_path / "out" / image_name).read_bytes() == original
    assert tmp_path / "out" / image_name in placed
    assert not (tmp_path / "out" / "dummy.png").exists()
    written = pymeshlab.MeshSet()
    written.load_new_mesh(str(tmp_path / "out" / f"x{suffix}"))
    assert list(written.current_mesh().textures()) in ([image_name], ["dummy.png"])
    text = b"".join(p.read_bytes() for p in (tmp_path / "out").iterdir() if p.suffix != ".jpg")
    assert image_name.encode() in text and b"dummy.png" not in text


def test_a_texture_beside_the_output_with_other_content_is_never_replaced(tmp_path):
    mesh = textured_obj(tmp_path / "in", "t.png", tmp_path / "in" / "t.png")
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "t.png").write_bytes(b"someone else's texture")
    with pytest.raises(ValueError, match="t.png: exists with other content"):
        saved(mesh, tmp_path / "out" / "x.obj", force=True)
    assert (tmp_path / "out" / "t.png").read_bytes() == b"someone else's texture"
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["t.png"]


def two_jpeg_materials(folder: Path) -> Path:
    folder.mkdir()
    for name, grey in (("a.jpg", 9), ("b.jpg", 200)):
        Image.fromarray(np.full((4, 4, 3), grey, np.uint8)).save(folder / name)
    (folder / "m.mtl").write_text("newmtl A\nmap_Kd a.jpg\nnewmtl B\nmap_Kd b.jpg\n")
    mesh = folder / "x.obj"
    mesh.write_text("mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nvt 0 0\nvt 1 0\nvt 0 1\n"
                    "usemtl A\nf 1/1 2/2 3/3\nf 1/1 3/3 4/2\n"
                    "usemtl B\nf 1/1 2/2 4/3\nf 2/2 3/3 4/1\n")
    return mesh


def test_two_unreadable_textures_keep_their_order_in_a_ply_and_refuse_an_obj(tmp_path):
    """pymeshlab names both JPEGs dummy.png; its OBJ writer would merge them into one material."""
    mesh = two_jpeg_materials(tmp_path / "in")
    (tmp_path / "out").mkdir()
    saved(mesh, tmp_path / "out" / "x.ply")
    header = (tmp_path / "out" / "x.ply").read_bytes().split(b"end_header")[0]
    assert b"TextureFile a.jpg\ncomment TextureFile b.jpg\n" in header
    with pytest.raises(ValueError) as refused:
        saved(mesh, tmp_path / "out" / "x.obj")
    assert str(refused.value) == (f"{tmp_path / 'out' / 'x.obj'}: pymeshlab could not read 2 "
                                  "textures (a.jpg, b.jpg) and writes them as one material in "
                                  "an OBJ; write a PLY, or convert the textures to PNG")
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["a.jpg", "b.jpg", "x.ply"]


def test_without_hard_links_the_placing_step_still_never_replaces(tmp_path, monkeypatch):
    """File systems without hard links (FAT, some network shares) use renameat2 NOREPLACE."""
    def no_links(*args, **kwargs):
        raise OSError(errno.EPERM, os.strerror(errno.EPERM))
    monkeypatch.setattr(output.os, "link", no_links)
    output.write_atomically(tmp_path / "a.ply", lambda s: write_text(s, "first"))
    assert (tmp_path / "a.ply").read_text() == "first"
    staged = tmp_path / "staged"
    staged.write_text("second")
    for links in (True, False):
        if links:
            monkeypatch.undo()
        with pytest.raises(ValueError) as refused:
            output._place(staged, tmp_path / "a.ply", replace=False)
        assert str(refused.value) == (f"{tmp_path / 'a.ply'}: exists (written by another run "
                                      "meanwhile); use --force to replace it")
        monkeypatch.setattr(output.os, "link", no_links)
    assert (tmp_path / "a.ply").read_text() == "first"


def test_without_hard_links_or_renameat2_a_file_is_never_placed_by_replacing(tmp_path,
                                                                             monkeypatch):
    def no_links(*args, **kwargs):
        raise OSError(errno.EPERM, os.strerror(errno.EPERM))
    monkeypatch.setattr(output.os, "link", no_links)
    monkeypatch.setattr(output.ctypes, "CDLL", lambda *args, **kwargs: object())
    with pytest.raises(ValueError) as refused:
        output.write_atomically(tmp_path / "a.ply", lambda s: write_text(s, "x"))
    assert str(refused.value) == (f"{tmp_path / 'a.ply'}: cannot write (this file system cannot "
                                  "place a file atomically without replacing (no hard links, "
                                  "no renameat2))")
    assert list(tmp_path.iterdir()) == []


def test_the_inputs_material_file_is_never_replaced_even_when_named_like_the_outputs(tmp_path):
    """x.obj reads y.obj.mtl: writing y.obj beside it with --force must not replace that."""
    (tmp_path / "y.obj.mtl").write_text("newmtl m\nKd 1 0 0\n")
    source = tmp_path / "x.obj"
    source.write_text("mtllib y.obj.mtl\n" + TRIANGLES)
    before = (tmp_path / "y.obj.mtl").read_text()
    with pytest.raises(ValueError, match="y.obj.mtl: exists with other content"):
        saved(source, tmp_path / "y.obj", force=True)
    assert (tmp_path / "y.obj.mtl").read_text() == before and not (tmp_path / "y.obj").exists()


@pytest.mark.parametrize("check", [output.check_target, output.check_mesh_format,
                                   output.check_writable_format])
def test_standard_output_is_refused_where_a_file_is_needed(check):
    arguments = (Path("-"), [], False) if check is output.check_target else (Path("-"),)
    with pytest.raises(ValueError) as refused:
        check(*arguments)
    assert str(refused.value) == ("-: standard output is taken only by `vbao ao` (one input) "
                                  "and the picture commands; give a file")


def test_an_output_without_an_extension_is_told_so():
    with pytest.raises(ValueError, match="^out: no extension cannot hold the occlusion map; "):
        output.check_mesh_format(Path("out"))


def test_each_refused_target_is_one_line_saying_why(tmp_path):
    (tmp_path / "folder.ply").mkdir()
    (tmp_path / "link.ply").symlink_to(tmp_path / "elsewhere.ply")
    for target, why in [(Path(""), "not a file name"), (tmp_path / "sub" / "..", "not a file name"),
                        (tmp_path / "none" / "out.ply",
                         f"folder {tmp_path / 'none'} does not exist"),
                        (tmp_path / "folder.ply", "is a folder"),
                        (tmp_path / "link.ply", "is a symbolic link; refusing to follow it "
                                                "(--force replaces the link itself)")]:
        with pytest.raises(ValueError) as refused:
            output.check_target(target, [], force=False)
        assert str(refused.value) == f"{target}: {why}"


def test_the_staging_folder_is_a_hidden_one_of_this_run_beside_the_target(tmp_path):
    """`.vbao-<host>-<pid>-*` beside the target, which the next run on this host removes once
    this pid is gone."""
    seen = []
    output.write_atomically(tmp_path / "out.ply", lambda staged: (seen.append(staged),
                                                                   write_text(staged, "x")))
    assert seen[0].parent.parent == tmp_path and seen[0].name == "out.ply"
    assert seen[0].parent.name.startswith(f".vbao-{output.staging_host()}-{os.getpid()}-")


def test_a_writer_that_writes_nothing_is_one_clear_error_and_leaves_nothing(tmp_path):
    with pytest.raises(ValueError) as refused:
        output.write_atomically(tmp_path / "out.ply", lambda staged: None)
    assert str(refused.value) == f"{tmp_path / 'out.ply'}: the writer wrote no .ply file"
    assert list(tmp_path.iterdir()) == []


def test_cleaning_up_never_hides_why_a_write_failed(tmp_path):
    """A writer that takes its staging folder away: the reason is said, not a clean-up error."""
    def gone(staged: Path) -> None:
        staged.parent.rmdir()
    with pytest.raises(ValueError, match="the writer wrote no .ply file$"):
        output.write_atomically(tmp_path / "out.ply", gone)
    assert list(tmp_path.iterdir()) == []


def test_with_force_the_outputs_own_companion_is_replaced_and_others_never(tmp_path):
    """x.obj.mtl belongs to x.obj and is replaced with it; y.mtl may be another file's."""
    def obj_with(companion: str):
        def write(staged: Path) -> None:
            staged.write_text("new mesh")
            (staged.parent / companion).write_text("new material")
        return write
    for name in ("out.obj", "out.obj.mtl", "other.mtl"):
        (tmp_path / name).write_text("old")
    placed = output.write_atomically(tmp_path / "out.obj", obj_with("out.obj.mtl"), force=True)
    assert placed == [tmp_path / "out.obj.mtl", tmp_path / "out.obj"]
    assert (tmp_path / "out.obj.mtl").read_text() == "new material"
    with pytest.raises(ValueError, match="other.mtl: exists with other content"):
        output.write_atomically(tmp_path / "out.obj", obj_with("other.mtl"), force=True)
    assert (tmp_path / "other.mtl").read_text() == "old"


def test_a_companion_with_other_bytes_is_refused_even_when_its_size_and_time_match(tmp_path):
    existing = tmp_path / "t.png"
    existing.write_bytes(b"theirs")
    when = existing.stat().st_mtime_ns

    def write(staged: Path) -> None:
        staged.write_text("mesh")
        companion = staged.parent / "t.png"
        companion.write_bytes(b"mine!!")  # the same size
        os.utime(companion, ns=(when, when))
    with pytest.raises(ValueError) as refused:
        output.write_atomically(tmp_path / "out.obj", write)
    assert str(refused.value) == (f"{existing}: exists with other content; refusing to replace "
                                  "it (another file may use it)")
    assert existing.read_bytes() == b"theirs" and not (tmp_path / "out.obj").exists()


def test_a_companion_already_there_with_the_same_bytes_does_not_stop_the_others(tmp_path):
    (tmp_path / "a.mtl").write_text("same")

    def write(staged: Path) -> None:
        staged.write_text("mesh")
        (staged.parent / "a.mtl").write_text("same")
        (staged.parent / "b.png").write_text("new")
    placed = output.write_atomically(tmp_path / "out.obj", write)
    assert placed == [tmp_path / "b.png", tmp_path / "out.obj"]
    assert (tmp_path / "b.png").read_text() == "new"


def test_a_stale_staging_folder_another_run_removes_first_is_no_error(tmp_path, monkeypatch):
    """Two runs starting in one folder may both clean the same stale folder."""
    stale = tmp_path / f".vbao-{output.staging_host()}-{dead_pid()}-abcd1234"
    stale.mkdir()

    def dead_and_cleaned_by_another_run(pid: int) -> bool:
        stale.rmdir()
        return False
    monkeypatch.setattr(output, "_alive", dead_and_cleaned_by_another_run)
    output.write_atomically(tmp_path / "out.ply", lambda s: write_text(s, "x"))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.ply"]


def test_the_staging_folder_of_another_users_run_is_left_alone(tmp_path, monkeypatch):
    """A process that may not be signalled (another user's) is alive."""
    def not_ours(pid: int, signal_number: int) -> None:
        raise PermissionError(errno.EPERM, os.strerror(errno.EPERM))
    monkeypatch.setattr(output.os, "kill", not_ours)
    theirs = tmp_path / f".vbao-{output.staging_host()}-1-abcd1234"
    theirs.mkdir()
    output.remove_stale_staging(tmp_path)
    assert theirs.is_dir()


def coloured_tetrahedron() -> pymeshlab.MeshSet:
    meshset = pymeshlab.MeshSet()
    meshset.add_mesh(pymeshlab.Mesh(
        vertex_matrix=np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=float),
        face_matrix=np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]], dtype=np.int32),
        f_color_matrix=np.tile([1.0, 0.0, 0.0, 1.0], (4, 1))))
    return meshset


def test_by_default_a_save_keeps_face_colour_and_never_replaces_a_file(tmp_path):
    target = tmp_path / "out.ply"
    assert output.save_mesh(coloured_tetrahedron(), target) == [target]
    written = pymeshlab.MeshSet()
    written.load_new_mesh(str(target))
    assert written.current_mesh().has_face_color()
    with pytest.raises(ValueError, match="exists; use --force"):
        output.save_mesh(coloured_tetrahedron(), target)


@pytest.mark.parametrize("suffix", [".wrl", ".dae", ".stl"])
def test_formats_with_and_without_face_colour_are_saved_whole(tmp_path, suffix):
    """pymeshlab's VRML and Collada writers take no save_face_color: saved without it."""
    target = tmp_path / f"out{suffix}"
    output.save_mesh(coloured_tetrahedron(), target)
    assert target.stat().st_size > 0


def test_a_textured_mesh_saved_without_its_source_carries_no_texture(tmp_path):
    meshset = load_meshset(textured_obj(tmp_path / "in", "t.png", tmp_path / "in" / "t.png"))
    assert output.carried_textures(meshset, None) == ([], [])
    (tmp_path / "out").mkdir()
    output.save_mesh(meshset, tmp_path / "out" / "x.ply")
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["x.ply"]


class RefusingMeshSet:
    """A MeshSet stand-in whose writer fails with pymeshlab's `message`."""

    def __init__(self, message: str):
        self.message, self.meshset = message, coloured_tetrahedron()

    def current_mesh(self):
        return self.meshset.current_mesh()

    def save_current_mesh(self, *args, **kwargs):
        raise pymeshlab.PyMeshLabException(self.message)


@pytest.mark.parametrize("message, reason", [("Unknown format\nmore detail", "Unknown format"),
                                             ("  ", "failed")])
def test_a_pymeshlab_write_failure_is_its_first_line(tmp_path, message, reason):
    with pytest.raises(ValueError) as refused:
        output.save_mesh(RefusingMeshSet(message), tmp_path / "out.ply")
    assert str(refused.value) == f"{tmp_path / 'out.ply'}: cannot write ({reason})"
    assert list(tmp_path.iterdir()) == []


def test_a_long_host_name_is_cut_to_a_dns_label_and_a_missing_one_reads_host(monkeypatch):
    monkeypatch.setattr(output.socket, "gethostname", lambda: "n" * 100)
    assert output.staging_host() == "n" * 63
    monkeypatch.setattr(output.socket, "gethostname", lambda: "")
    assert output.staging_host() == "host"
