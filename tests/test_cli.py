"""The `vbao` command line: the front door prints a summary, bad input is one line and exit 2."""
import subprocess
import sys

import pytest

import vbao_mesh
import vbao_mesh.cli.demo
from vbao_mesh.cli import main


def test_demo_prints_a_summary_of_the_bundled_mesh(capsys):
    assert main(["demo", "--viewpoints", "42", "--resolution", "160x120"]) == 0
    out = capsys.readouterr().out
    assert "faces 10000, views 42" in out and "I(V,O) =" in out and "unseen faces" in out


def test_an_invalid_viewpoint_count_is_one_line_and_exit_2():
    run = subprocess.run([sys.executable, "-m", "vbao_mesh", "demo", "--viewpoints", "100"],
                         capture_output=True, text=True)
    assert run.returncode == 2
    assert run.stderr.count("\n") == 1 and "12, 42, 162" in run.stderr
    assert "Traceback" not in run.stderr


def test_the_installed_package_finds_its_kernels_and_scripts_from_any_folder(tmp_path):
    code = ("import vbao_mesh, numpy as np\n"
            "from vbao_mesh.shipped import shipped_file\n"
            "v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]])\n"
            "f = np.array([[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]])\n"
            "r = vbao_mesh.compute(v, f, viewpoints=12, resolution=(32, 24))\n"
            "assert r.seen.all() and shipped_file('filters', 'vbao.mlx').is_file()\n"
            "print(vbao_mesh.__file__)\n")
    run = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                         text=True)
    assert run.returncode == 0, run.stderr


def test_version_module_entry_and_bare_vbao_prints_usage(capsys):
    run = subprocess.run([sys.executable, "-m", "vbao_mesh", "--version"], capture_output=True,
                         text=True)
    assert run.returncode == 0 and run.stdout.strip() == f"vbao {vbao_mesh.__version__}"
    assert main([]) == 2
    bare = capsys.readouterr()
    assert bare.out.startswith("usage: vbao") and "COMMAND" in bare.out and bare.err == ""


def test_ctrl_c_exits_130_with_one_line(monkeypatch, capsys):
    def interrupted(args):
        raise KeyboardInterrupt
    monkeypatch.setattr(vbao_mesh.cli.demo, "run", interrupted)
    assert main(["demo"]) == 130
    assert capsys.readouterr().err == "vbao: interrupted\n"


def test_a_bad_clip_is_one_line_and_exit_2(capsys):
    with pytest.raises(SystemExit) as exit:
        main(["demo", "--clip", "98,2"])
    error = capsys.readouterr().err
    assert exit.value.code == 2 and error.count("\n") == 1 and "LOW,HIGH" in error


def test_bench_prints_a_scale_series_of_subdivided_meshes(tmp_path):
    """`vbao bench --subdivide` prints faces, seconds and peak memory per level (Embree's cast
    beside ours only where Open3D is installed)."""
    import pymeshlab
    import shapes
    mesh = tmp_path / "cube.ply"
    meshes = pymeshlab.MeshSet()
    meshes.add_mesh(pymeshlab.Mesh(*shapes.cube()))
    meshes.save_current_mesh(str(mesh))
    done = subprocess.run([sys.executable, "-m", "vbao_mesh", "bench", str(mesh), "--subdivide",
                           "0", "1", "--viewpoints", "12", "--resolutions", "64x48",
                           "--repeats", "1"], capture_output=True, text=True, check=True)
    rows = [line.split() for line in done.stdout.splitlines() if line.split()[:1] in (["0"],
                                                                                     ["1"])]
    assert [(row[0], row[1]) for row in rows] == [("0", "12"), ("1", "48")], done.stdout
    assert all(float(row[2]) > 0 and float(row[3]) > 0 for row in rows)
