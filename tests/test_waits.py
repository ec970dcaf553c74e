"""Every wait on a device can be interrupted: with a kernel that never ends, Ctrl-C, SIGTERM and
SIGHUP end `vbao ao` (`vbao bake` for the texels' kernel) within a second or two, with their
usual exit status and one line, and nothing written; a kernel that runs past
$VBAO_KERNEL_SECONDS is one line and exit 2. Each endless loop is planted where the self-test's
tiny scene does not reach, so that the device passes and the run meets it."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import PLATFORMS
from planted import KERNEL_STARTS, cores, environment, start_planted
from test_bake_files import charted_cube

# an endless loop per kernel, behind a condition the self-test's scene does not meet (it has
# 21 faces and two views of its sums, and runs neither the visibility's nor the texels'
# kernel; the dragon has 10,000 faces, and every run here 12 views)
LOOPS = {"rasterise_views": "if (n_faces > 1000) while (1) { }",
         "add_block_sums": "if (n_faces > 1000) while (1) { }",
         "weighted_view_sums": "if (views > 2) while (1) { }",
         "visibility_sums": "if (n_faces > 1000) while (1) { }",
         "add_texel_views": "if (views > 2) while (1) { }"}
VIEWS = ["--viewpoints", "12", "--resolution", "64x48", "--quiet"]
AO = ["ao", "dragon.ply", "out.ply", *VIEWS]
RUNS = {"visibility_sums": [*AO, "--measure", "visibility"],   # the run that reaches a kernel
        "add_texel_views": ["bake", "cube.obj", "out.png", "--size", "32", *VIEWS]}


@pytest.fixture(scope="module")
def caches(tmp_path_factory) -> Path:
    """One cache folder for the module's runs: each planted kernel is built once."""
    return tmp_path_factory.mktemp("caches")


@pytest.fixture
def inputs(work) -> list[str]:
    """The files in `work` before a run: dragon.ply, and cube.obj, a cube with UVs to bake."""
    vertices, faces, uvs = charted_cube()
    (work / "cube.obj").write_text("\n".join(
        [*(f"v {x} {y} {z}" for x, y, z in vertices),
         *(f"vt {u} {v}" for u, v in uvs.reshape(-1, 2)),
         *(f"f {a + 1}/{3 * i + 1} {b + 1}/{3 * i + 2} {c + 1}/{3 * i + 3}"
           for i, (a, b, c) in enumerate(faces))]) + "\n")
    return sorted(os.listdir(work))


def stuck(kernel: str, env: dict[str, str], work: Path):
    """`vbao ao` started with `kernel`'s endless loop planted, once a wait has seen the kernel
    running for half a second."""
    marker = work.parent / "running"
    process = start_planted(kernel, LOOPS[kernel], RUNS.get(kernel, AO), env, work, marker)
    deadline = time.monotonic() + 240
    while not marker.exists():
        if process.poll() is not None:
            pytest.fail(f"vbao ended before {kernel} ran: {process.communicate()}")
        if time.monotonic() > deadline:
            process.kill()
            pytest.fail(f"{kernel} never ran: {process.communicate()}")
        time.sleep(0.05)
    time.sleep(0.5)
    return process


INTERRUPTS = [(kernel, "SIGTERM") for kernel in LOOPS] + [("rasterise_views", "SIGINT"),
                                                         ("rasterise_views", "SIGHUP")]


@pytest.mark.parametrize("device", PLATFORMS)
@pytest.mark.parametrize("kernel, name", INTERRUPTS)
def test_a_signal_ends_a_run_whose_kernel_never_ends(kernel, name, device, caches, warm, work,
                                                     inputs):
    """The main thread waited in clWaitForEvents and a blocking read while the kernel spun, so
    SIGTERM was never acted on; only SIGKILL ended it."""
    process = stuck(kernel, environment(VBAO_DEVICE=device, XDG_CACHE_HOME=str(caches),
                                        POCL_CACHE_DIR=warm.get(device)), work)
    number = signal.Signals[name]
    sent = time.monotonic()
    process.send_signal(number)
    try:
        out, err = process.communicate(timeout=30)
    finally:
        process.kill()
    took = time.monotonic() - sent
    assert (process.returncode, out, err) == (128 + number, "", "vbao: interrupted\n")
    assert took < 2.0, f"{name} took {took:.2f} s to end the run"
    assert sorted(os.listdir(work)) == inputs and cores(work) == []


@pytest.mark.parametrize("device", PLATFORMS)
@pytest.mark.parametrize("kernel", ["rasterise_views", "add_block_sums", "visibility_sums",
                                    "add_texel_views"])
def test_a_kernel_past_its_bound_is_one_line_and_exit_2(kernel, device, caches, warm, work,
                                                        inputs):
    """The bound counts the kernel's running time alone (not PoCL's compile at its first
    launch); the sums' kernel runs on the channel's thread, and its error reaches the run."""
    env = environment(VBAO_DEVICE=device, XDG_CACHE_HOME=str(caches), VBAO_KERNEL_SECONDS="1",
                      POCL_CACHE_DIR=warm.get(device))
    process = stuck(kernel, env, work)
    try:
        out, err = process.communicate(timeout=30)
    finally:
        process.kill()
    assert process.returncode == 2 and out == "" and len(err.splitlines()) == 1, err
    assert f"{kernel} ran past 1 s (VBAO_KERNEL_SECONDS)" in err and device in err
    assert sorted(os.listdir(work)) == inputs and cores(work) == []


LIBRARY = """
import sys
from pathlib import Path
from vbao_mesh import compute
from vbao_mesh.engine import opencl
from vbao_mesh.meshlab.meshfile import default_mesh_path, read_arrays
file, genuine, planted, kernel, marker = sys.argv[1:]
sources = opencl.kernel_sources()
sources[file] = sources[file].replace(genuine, planted + " " + genuine)
opencl.kernel_sources = lambda: sources
opencl.observe_waits(lambda what, state: what == kernel and Path(marker).touch())
try:
    compute(*read_arrays(default_mesh_path()), viewpoints=12, resolution=(64, 48))
except KeyboardInterrupt:
    print("interrupted")
"""


@pytest.mark.parametrize("device", PLATFORMS)
def test_ctrl_c_in_compute_raises_at_once_and_the_process_can_end(device, caches, warm, work):
    """In Python, `compute` interrupted raises KeyboardInterrupt at once, and the process ends
    as usual: the channel's thread, waiting on its sums' kernel, gives up its wait too (it
    held the process's end for VBAO_KERNEL_SECONDS)."""
    kernel = "add_block_sums"
    marker = work.parent / "running"
    env = environment(VBAO_DEVICE=device, XDG_CACHE_HOME=str(caches),
                      POCL_CACHE_DIR=warm.get(device))
    process = subprocess.Popen([sys.executable, "-c", LIBRARY, *KERNEL_STARTS[kernel],
                                LOOPS[kernel], kernel, str(marker)], stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True, env=env, cwd=work)
    deadline = time.monotonic() + 240
    while not marker.exists() and process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(0.5)
    sent = time.monotonic()
    process.send_signal(signal.SIGINT)
    try:
        out, err = process.communicate(timeout=30)
    finally:
        process.kill()
    assert (process.returncode, out) == (0, "interrupted\n"), err
    assert time.monotonic() - sent < 3.0
