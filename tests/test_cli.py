"""The `vbao` command line: the front door prints a summary, bad input is one line and exit 2."""
import signal
import subprocess
import sys
import time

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
    assert run.returncode == 0
    assert run.stdout.startswith(f"vbao {vbao_mesh.__version__}; OpenCL device: "), run.stdout
    assert main([]) == 2
    bare = capsys.readouterr()
    assert bare.out.startswith("usage: vbao") and "COMMAND" in bare.out and bare.err == ""


def test_ctrl_c_exits_130_with_one_line(monkeypatch, capsys):
    def interrupted(args):
        raise KeyboardInterrupt
    monkeypatch.setattr(vbao_mesh.cli.demo, "run", interrupted)
    assert main(["demo"]) == 130
    assert capsys.readouterr().err == "vbao: interrupted\n"


def test_a_second_ctrl_c_while_the_first_is_answered_leaves_its_one_line(monkeypatch, capsys):
    """A second Ctrl-C that comes while vbao answers the first (giving up its waits, writing
    "vbao: interrupted") does not break that answer with a traceback: it exits 130 with the
    one line. (`vbao batch`'s shutdown met it: a second Ctrl-C 0.05 s after the first landed
    in the line's print, in one of two fresh-clone runs.)"""
    class Waits:   # the OpenCL module as the interrupt finds it; a Ctrl-C as it gives up
        @staticmethod
        def stop_waiting():
            signal.raise_signal(signal.SIGINT)

        @staticmethod
        def kernels_left_running():
            return False

    def interrupted(args):
        raise KeyboardInterrupt
    monkeypatch.setattr(vbao_mesh.cli.demo, "run", interrupted)
    monkeypatch.setattr(sys.modules["vbao_mesh.cli.main"], "opencl_module", lambda: Waits)
    try:
        code = main(["demo"])
    except KeyboardInterrupt:
        pytest.fail("the second Ctrl-C broke the answer to the first with a traceback")
    finally:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    assert code == 130 and capsys.readouterr().err == "vbao: interrupted\n"


# `vbao` whose command is over but for a thread the interpreter joins as it ends (a library's
# worker, say): it prints "ended", and Ctrl-C comes while the interpreter waits on that thread
ENDING = """
import sys, threading, time
import vbao_mesh.cli.main
cli = sys.modules["vbao_mesh.cli.main"]
def finished(argv):
    threading.Thread(target=time.sleep, args=(30,)).start()
    print("ended", flush=True)
    return 0
cli.main = finished
sys.exit(cli.run(["demo"]))
"""


def test_ctrl_c_while_the_interpreter_ends_ends_it_at_once_and_silently():
    """Once the command is over (its last line written, everything cleaned up), a Ctrl-C while
    the interpreter ends stops it at once as interrupted (SIGINT, 130 to a shell), with no
    "Exception ignored ... KeyboardInterrupt" traceback from the interpreter's shutdown (a
    second Ctrl-C during a batch's shutdown met it)."""
    child = subprocess.Popen([sys.executable, "-c", ENDING], stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
    try:
        assert child.stdout.readline() == "ended\n"
        time.sleep(0.5)   # main has returned: the interpreter is joining the thread
        child.send_signal(signal.SIGINT)
        _, err = child.communicate(timeout=10)
    finally:
        child.kill()
    assert child.returncode == -signal.SIGINT and err == "", (child.returncode, err)


def test_a_bad_clip_is_one_line_and_exit_2(capsys):
    with pytest.raises(SystemExit) as exit:
        main(["demo", "--clip", "98,2"])
    error = capsys.readouterr().err
    assert exit.value.code == 2 and error.count("\n") == 1 and "LOW,HIGH" in error


def test_bench_times_the_papers_perspective_views_not_the_default_ones(tmp_path, monkeypatch):
    """Table 1 and the scale series (whose Embree rays leave the eyes) time the paper's
    setting: perspective views at k = 3, asked for explicitly, whatever compute's default."""
    import io
    import numpy as np
    import shapes
    from vbao_mesh.engine import bench
    asked = []

    def recorded(*mesh, **options):
        asked.append(options)
        return vbao_mesh.compute(*mesh, **options)
    monkeypatch.setattr(bench, "compute", recorded)
    vertices, faces = shapes.cube()
    bench.run_table(vertices, faces, resolutions=[(32, 24)], viewpoints=[12], repeats=1,
                    out=io.StringIO())
    np.savez(tmp_path / "cube.npz", vertices=vertices, faces=faces)
    bench.measure_level(str(tmp_path / "cube.npz"), 0, 12, [32, 24], 1, None)
    assert len(asked) == 4 and all(options["orthographic"] is False for options in asked)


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
                           "--repeats", "1"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    rows = [line.split() for line in done.stdout.splitlines() if line.split()[:1] in (["0"],
                                                                                     ["1"])]
    assert [(row[0], row[1]) for row in rows] == [("0", "12"), ("1", "48")], done.stdout
    assert all(float(row[2]) > 0 and float(row[3]) > 0 for row in rows)


@pytest.mark.parametrize("series", [[], ["--subdivide", "0"]])
def test_bench_on_a_device_it_cannot_use_is_one_line_and_exit_2(tmp_path, capsys, series):
    """The grid and the scale series alike (whose levels run in processes of their own):
    DeviceError's one line on stderr, exit 2, never an internal error without the reason."""
    import pymeshlab
    import shapes
    mesh = tmp_path / "cube.ply"
    meshes = pymeshlab.MeshSet()
    meshes.add_mesh(pymeshlab.Mesh(*shapes.cube()))
    meshes.save_current_mesh(str(mesh))
    assert main(["bench", str(mesh), *series, "--device", "no such device", "--viewpoints", "12",
                 "--resolutions", "32x24", "--repeats", "1"]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and error.startswith(
        "vbao: error: no OpenCL device matches 'no such device'"), error


@pytest.mark.parametrize("command", [["views"], ["clean", "out.ply"], ["render", "out.png"],
                                     ["sphere", "out.png"], ["compare", "out.png"],
                                     ["grid", "out.png"]])
def test_every_command_names_the_input_a_zero_area_error_comes_from(tmp_path, monkeypatch,
                                                                     capsys, command):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "flat.obj").write_text("v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n")
    name, *output = command
    small = ["--viewpoints", "12", "--resolution" + ("s" if name == "grid" else ""), "32x24"]
    assert main([name, "flat.obj", *output, *small]) == 2
    error = capsys.readouterr().err
    assert error == "vbao: error: flat.obj: no face covers any pixel in any view: the mesh has " \
                    "zero area\n"
    assert sorted(path.name for path in tmp_path.iterdir()) == ["flat.obj"]


def test_script_errors_name_the_script_or_the_input_they_come_from(tmp_path, monkeypatch,
                                                                    capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "flat.obj").write_text("v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n")
    (tmp_path / "empty.mlx").write_text("")
    assert main(["script", "empty.mlx", "flat.obj", "out.ply"]) == 2
    assert capsys.readouterr().err.startswith("vbao: error: empty.mlx: not a well-formed")
    (tmp_path / "ours.mlx").write_text(
        '<!DOCTYPE FilterScript>\n<FilterScript>\n <filter name="Viewpoint-Based Ambient '
        'Occlusion">\n  <Param type="RichInt" name="viewpoints" value="12"/>\n </filter>\n'
        '</FilterScript>\n')
    assert main(["script", "ours.mlx", "flat.obj", "out.ply"]) == 2
    error = capsys.readouterr().err
    assert error.startswith("vbao: error: ours.mlx: step 1 (") and error.endswith("zero area\n"), \
        error
    assert not (tmp_path / "out.ply").exists()


@pytest.mark.parametrize("command", [["views", "in.ply"], ["clean", "in.ply", "out.ply"],
                                     ["sphere", "in.ply", "out.png"]])
def test_commands_that_never_use_the_map_say_so_for_clip(capsys, command):
    with pytest.raises(SystemExit) as exit:
        main([command[0], "--help"])
    assert exit.value.code == 0 and "No --clip" in " ".join(capsys.readouterr().out.split())
    with pytest.raises(SystemExit) as exit:
        main([*command, "--clip", "1,99"])
    error = capsys.readouterr().err
    assert exit.value.code == 2 and error.count("\n") == 1
    assert f"--clip does not apply to {command[0]}" in error


def test_script_help_gives_each_parameter_a_default_of_its_type(capsys):
    with pytest.raises(SystemExit):
        main(["script", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "colorize (RichBool, default unset)" in text
    assert "importance (RichString, default empty)" in text
    assert "RichBool, default empty" not in text


def test_compare_refuses_zero_rays_before_reading_or_computing_anything(capsys):
    with pytest.raises(SystemExit) as exit:
        main(["compare", "no-such-mesh.ply", "out.png", "--rays", "0"])
    error = capsys.readouterr().err
    assert exit.value.code == 2 and error.count("\n") == 1 and "--rays" in error


def test_clean_refuses_zero_min_pixels_before_reading_anything(capsys):
    with pytest.raises(SystemExit) as exit:
        main(["clean", "no-such-mesh.ply", "out.ply", "--min-pixels", "0"])
    error = capsys.readouterr().err
    assert exit.value.code == 2 and error.count("\n") == 1 and "--min-pixels" in error
