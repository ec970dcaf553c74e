"""Right on every CPU: no kernel vector that can cross an ABI boundary, a known-answer self-test
that a device passes before any count of it is used, the newest PoCL that passes by default,
a kernel cache that cannot turn a good build into a broken one, and `vbao devices`. (The
probe's child process: tests/test_probe.py; the cache's folders: tests/test_kernelcache.py.)"""
from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from conftest import PLATFORMS, USABLE, compiler_refusal, on_ci
from vbao_mesh import cli
from vbao_mesh.engine import kernelcache, opencl, probe, selftest
from vbao_mesh.meshlab.meshfile import default_mesh_path
from vbao_mesh.shipped import shipped_file

KERNELS = sorted(Path(shipped_file("kernels", "coverage.cl")).parent.glob("*.cl"))
ELEMENT_BITS = {"char": 8, "uchar": 8, "short": 16, "ushort": 16, "half": 16, "int": 32,
                "uint": 32, "float": 32, "long": 64, "ulong": 64, "double": 64}


@pytest.mark.parametrize("kernel", KERNELS, ids=lambda path: path.name)
def test_no_vector_in_the_kernels_is_wider_than_256_bits(kernel):
    """PoCL 3.0 compiles for CPUs that LLVM 14 does not know (AMD Zen 4) without AVX-512 but
    links an AVX-512 kernel library: a 512-bit vector crossing that boundary changes the calling
    convention. No vector type may exceed 256 bits, and no macro may paste a width of 8 or 16
    lanes onto an element type the scan cannot see."""
    source = re.sub(r"//[^\n]*|/\*.*?\*/", "", kernel.read_text(), flags=re.S)
    widths = re.findall(r"\b(u?char|u?short|half|u?int|float|u?long|double)(2|3|4|8|16)\b",
                        source)
    wide = sorted({f"{t}{n}" for t, n in widths if ELEMENT_BITS[t] * max(int(n), 4) > 256})
    assert wide == [], f"{kernel.name} uses vectors wider than 256 bits: {wide}"
    assert not re.search(r"##\s*(8|16)\b", source), f"{kernel.name} pastes 8 or 16 lanes"


@pytest.mark.parametrize("device", PLATFORMS)
def test_every_platform_passes_the_known_answer_self_test(device):
    found = probe.checked(opencl.candidates(device)[0])
    assert found.failure is None and found.runtime is not None


def test_the_scene_counts_follow_from_the_rules_alone():
    """The expected counts of the self-test are not the kernel's: a rectangle's two halves
    hold all its pixel centres and the front face's are taken from the hidden one's."""
    expected = selftest.expected_counts(subpixel=True)
    by_what = {face.what: count for face, count in zip(selftest.SCENE, expected)}
    assert by_what["large faces, upper half"] + by_what["large faces, lower half"] == 12 * 8
    assert by_what["shared edge, upper half"] + by_what["shared edge, lower half"] == 8 * 8
    hidden = by_what["hidden face, upper half"] + by_what["hidden face, lower half"]
    front = by_what["face in front, upper half"] + by_what["face in front, lower half"]
    assert (hidden, front) == (8 * 8 - 4 * 4, 4 * 4)
    assert by_what["sub-pixel face"] == 0.5 * 0.25 * 0.25
    assert selftest.expected_counts(subpixel=False)[list(by_what).index("sub-pixel face")] == 0


# one planted fault per path: a sign flipped, a comparison turned
PLANTED = {
    "small-face top-left rule": ("coverage.cl", "return ((dy < 0) | ((dy == 0) & (dx > 0))) + 1;",
                                 "return ((dy > 0) | ((dy == 0) & (dx > 0))) + 1;"),
    "channel sums": ("channel.cl", "sums[1] += log_weight * a;", "sums[1] -= log_weight * a;"),
}


@pytest.fixture
def planted(monkeypatch, request, usable_device):
    """The kernels with one fault planted, and the first platform the default (one build of
    them); every device checked afresh, and again after."""
    name, genuine, faulty = PLANTED[request.param]
    sources = opencl.kernel_sources()
    assert genuine in sources[name]
    sources[name] = sources[name].replace(genuine, faulty)
    monkeypatch.setattr(opencl, "kernel_sources", lambda: sources)
    monkeypatch.setenv("VBAO_DEVICE", usable_device)
    probe.checked.cache_clear()
    yield request.param
    probe.checked.cache_clear()


@pytest.mark.parametrize("planted", PLANTED, indirect=True)
def test_a_device_with_a_planted_fault_is_refused_in_one_line_and_writes_nothing(planted,
                                                                                  tmp_path,
                                                                                  capsys):
    with pytest.raises(opencl.DeviceError, match="known-answer self-test"):
        probe.runtime()
    out = tmp_path / "out.ply"
    assert cli.main(["ao", str(default_mesh_path()), str(out), "--viewpoints", "12",
                     "--resolution", "64x48", "--quiet"]) == 2
    error = capsys.readouterr().err
    assert len(error.splitlines()) == 1 and "self-test" in error and "PoCL" in error
    assert not out.exists() and list(tmp_path.iterdir()) == []


def fake_device(name: str, version: str, device: str = "cpu") -> SimpleNamespace:
    return SimpleNamespace(platform=SimpleNamespace(name=name, version=version), name=device)


def test_the_newest_pocl_that_passes_is_the_default(monkeypatch):
    old = fake_device(opencl.POCL_PLATFORM, "OpenCL 3.0 PoCL 3.0-rc2  Linux, LLVM 14.0.6")
    new = fake_device(opencl.POCL_PLATFORM, "OpenCL 3.0 PoCL 3.1+debian  Linux, LLVM 15.0.6")
    gpu = fake_device("NVIDIA CUDA", "OpenCL 3.0 CUDA 12.4.131", "NVIDIA H100")
    monkeypatch.setattr(opencl, "all_devices", lambda: [old, gpu, new])
    assert opencl.candidates(opencl.POCL_PLATFORM) == [new, old]
    assert opencl.candidates("h100") == [gpu]
    assert opencl.candidates("pocl 3.0") == [old]
    runtimes = {id(old): "old runtime", id(new): "new runtime"}
    passing = {id(old), id(new)}
    monkeypatch.setattr(probe, "checked", lambda d: probe.Checked(
        runtimes[id(d)] if id(d) in passing else None,
        None if id(d) in passing else f"{d.platform.version} fails"))
    assert probe.runtime() == "new runtime"
    passing.discard(id(new))
    assert probe.runtime() == "old runtime"
    passing.clear()
    with pytest.raises(opencl.DeviceError, match="3.1.*fails.*3.0-rc2 .*fails"):
        probe.runtime()


def test_a_device_no_name_matches_is_a_clear_error():
    with pytest.raises(opencl.DeviceError, match="no OpenCL device matches 'no such device'"):
        probe.runtime("no such device")


def test_ci_has_both_pocls():
    """CI runs the exactness tests on pip's PoCL (LLVM 14) and on Debian's (LLVM 15)."""
    if not on_ci():
        pytest.skip("CI=true only: .ci/setup installs Debian's PoCL as root")
    versions = {opencl.platform_version(d.platform) for d in opencl.all_devices()}
    assert "PoCL 3.0-rc2" in versions and any(v.startswith("PoCL 3.1") for v in versions)


COUNT_CUBE = """
import sys
import numpy as np
sys.path.insert(0, sys.argv[1])
import shapes
from vbao_mesh import compute
vertices, faces = shapes.cube()
print(compute(vertices, faces, viewpoints=12, resolution=(64, 48)).counts().toarray().tolist())
"""


def count_cube(caches: Path, device: str, owner: str) -> subprocess.CompletedProcess:
    """A fresh process's counts of a cube on `device`, with vbao's caches in caches/xdg and
    PoCL's builds there (`owner` "vbao's") or in caches/pocl, named as POCL_CACHE_DIR
    ("the user's")."""
    env = {name: value for name, value in os.environ.items() if name != "POCL_CACHE_DIR"}
    env.update(XDG_CACHE_HOME=str(caches / "xdg"), VBAO_DEVICE=device)
    if owner == "the user's":
        env["POCL_CACHE_DIR"] = str(caches / "pocl")
    return subprocess.run([sys.executable, "-c", COUNT_CUBE, str(Path(__file__).parent)],
                          capture_output=True, text=True, env=env)


def pocl_folder(caches: Path, owner: str) -> Path:
    return caches / "xdg" / "vbao-mesh" / "pocl" if owner == "vbao's" else caches / "pocl"


def read_since(folder: Path, nanoseconds: int) -> set[Path]:
    """The entries of PoCL's cache `folder` whose last_accessed (touched as PoCL reads or
    writes the entry) changed at or after `nanoseconds` (time.time_ns())."""
    return {entry for entry in kernelcache.entries(folder)
            if (entry / "last_accessed").is_file()
            and (entry / "last_accessed").stat().st_mtime_ns >= nanoseconds}


@pytest.fixture(scope="module")
def filled_caches(tmp_path_factory, warm):
    """Per device, caches that one run filled (its builds in vbao's folder, and a copy in the
    folder POCL_CACHE_DIR names), and the counts it printed. The run starts from a copy of the
    session's warm cache (no cold build), whose entries it did not read are then removed: the
    folder holds the run's own entries only, as a cold run leaves it."""
    def filled(device: str) -> tuple[Path, str]:
        if device not in made:
            caches = tmp_path_factory.mktemp("caches")
            own = pocl_folder(caches, "vbao's")
            if device in warm:
                shutil.copytree(warm[device], own)
            began = time.time_ns()
            first = count_cube(caches, device, "vbao's")
            assert first.returncode == 0, first.stderr
            used = read_since(own, began)
            assert used, "the run read no entry of its cache"
            for entry in set(kernelcache.entries(own)) - used:
                shutil.rmtree(entry)
            shutil.copytree(pocl_folder(caches, "vbao's"), pocl_folder(caches, "the user's"))
            made[device] = caches, first.stdout
        return made[device]
    made: dict[str, tuple[Path, str]] = {}
    return filled


def cut_in_half(path: Path) -> None:
    data = path.read_bytes()
    path.write_bytes(data[:len(data) // 2])


DAMAGES = [pytest.param("truncated", device.values[0], owner, marks=device.marks,
                        id=f"truncated-{device.id}-{owner.split()[-1]}")
           for device in PLATFORMS for owner in ("vbao's", "the user's")]
DAMAGES += [pytest.param("stale", device.values[0], owner,
                         id=f"stale-{device.id}-{owner.split()[-1]}")
            for device in USABLE[:1] for owner in ("vbao's", "the user's")]


@pytest.mark.parametrize("damage, device, owner", DAMAGES)
def test_a_damaged_kernel_cache_entry_never_breaks_a_build(filled_caches, tmp_path, device,
                                                           damage, owner):
    """Entries cut in half (every platform: PoCL 3.0 then reads them without kernels, 3.1
    aborts), or each program's bitcode swapped for another's (a stale entry: whole, but without
    the kernels asked for), give the same counts and a clean exit. In vbao's own folder they
    are replaced, silently; in the user's they are left byte for byte, and named in one
    warning line."""
    filled, counts = filled_caches(device)
    shutil.copytree(filled, tmp_path, dirs_exist_ok=True, symlinks=True)
    folder = pocl_folder(tmp_path, owner)
    programs = sorted(folder.glob("*/*/program.bc"))
    assert len(programs) >= 2
    if damage == "truncated":
        damaged = [*programs, *folder.glob("*/*/*/*/*.so")]
        for path in damaged:
            cut_in_half(path)
    else:
        damaged = programs
        codes = [path.read_bytes() for path in programs]
        for path, code in zip(programs, codes[1:] + codes[:1]):
            path.write_bytes(code)
    before = {path: path.read_bytes() for path in damaged}
    again = count_cube(tmp_path, device, owner)
    assert (again.returncode, again.stdout) == (0, counts), again.stderr
    if owner == "vbao's":
        assert again.stderr == ""
        assert all(not path.exists() or path.read_bytes() != data
                   for path, data in before.items())
    else:
        assert len(again.stderr.splitlines()) == 1, again.stderr
        assert again.stderr.startswith("vbao: warning: ") and str(folder) in again.stderr
        assert {path: path.read_bytes() for path in damaged} == before


def test_the_cache_checks_tell_whole_files_from_cut_ones(filled_caches, usable_device):
    caches, _ = filled_caches(usable_device)
    codes = list((caches / "pocl").glob("*/*/program.bc"))
    objects = list((caches / "pocl").glob("*/*/*/*/*.so"))
    assert codes and objects
    for path in codes:
        data = path.read_bytes()
        assert kernelcache.bitcode_is_whole(data)
        assert not any(kernelcache.bitcode_is_whole(data[:n])
                       for n in (0, 8, len(data) // 2, len(data) - 4))
    for path in objects:
        data = path.read_bytes()
        assert kernelcache.elf_is_whole(data[:64], len(data))
        assert not any(kernelcache.elf_is_whole(data[:64], n) for n in (64, len(data) - 1))
        assert not kernelcache.elf_is_whole(data[:8], len(data))


def test_vbao_devices_lists_every_device_and_marks_the_default(capsys, usable_device):
    assert cli.main(["devices"]) == 0
    out = capsys.readouterr().out
    default = probe.runtime().device_name
    assert out.count("[default]") == 1 and out.splitlines()[-1] == f"default: {default}"
    for device in opencl.all_devices():
        line = next(line for line in out.splitlines() if f"device {device.name}:" in line)
        assert "double precision yes" in line
        refusal = compiler_refusal(device)
        if refusal is None:
            assert "self-test passed" in line
        else:   # its compiler's own words, not the OpenCL error code
            assert f"self-test failed: OpenCL device {opencl.device_name(device)!r} cannot " \
                   f"build vbao's kernels ({refusal}); install Debian's" in line
    assert out.count("\nplatform ") + out.startswith("platform ") == len(
        {d.platform.int_ptr for d in opencl.all_devices()})


def test_the_version_names_the_default_device(capsys, usable_device):
    with pytest.raises(SystemExit) as exited:
        cli.main(["--version"])
    assert exited.value.code == 0
    assert capsys.readouterr().out.strip().endswith(
        f"OpenCL device: {probe.runtime().device_name}")


def test_the_kernels_and_the_host_agree_on_the_lanes():
    from vbao_mesh.engine import raster
    source = shipped_file("kernels", "coverage.cl").read_text()
    assert re.search(rf"#define LANES {raster.LANES}\b", source)
    assert np.dtype(np.uint32).itemsize * 8 * raster.LANES <= 256


def test_pips_pocl_alone_is_found_and_used(tmp_path):
    """A plain `pip install` has pip's PoCL 3.0 alone (no system ICD): it is the default, and
    it passes the self-test; on a CPU its LLVM 14 does not know, where its compiler builds no
    kernel at all, `vbao --version` says so in one line with the compiler's words."""
    env = dict(os.environ, OCL_ICD_VENDORS=str(tmp_path))
    env.pop("VBAO_DEVICE", None)
    run = subprocess.run([sys.executable, "-m", "vbao_mesh", "--version"], capture_output=True,
                         text=True, env=env)
    assert run.returncode == 0, run.stderr
    pips = next(device for device in opencl.all_devices()
                if opencl.platform_version(device.platform) == "PoCL 3.0-rc2")
    refusal = compiler_refusal(pips)
    if refusal is None:
        assert "OpenCL device: Portable Computing Language (PoCL 3.0" in run.stdout
    else:   # a CPU its LLVM 14 does not know (AMD Zen 5): refused, with the compiler's words
        assert run.stdout.startswith("vbao ") and len(run.stdout.splitlines()) == 1
        assert (f"no usable OpenCL device: OpenCL device {opencl.device_name(pips)!r} cannot "
                f"build vbao's kernels ({refusal}); install Debian's") in run.stdout
