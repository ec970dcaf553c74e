"""Devices are probed in a child process: the known-answer self-test runs in a spawned child
with hard bounds, one for building (PoCL compiles a kernel at its first launch) and one for
the kernels' running time; a device that hangs or crashes kills only the child, which writes
no core file, and the parent names the device and the cause in one line. The outcome is
cached per device, PoCL libraries, kernels and self-test, and read defensively."""
from __future__ import annotations

import json
import os
import re
import resource
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import PLATFORMS, USABLE
from planted import cores, environment, start_planted, vbao
from vbao_mesh.engine import kernelcache, opencl, probe, selftest

AO = ["--viewpoints", "12", "--resolution", "64x48", "--quiet"]




def finished(process, seconds: float = 180) -> tuple[int, str, str, float]:
    """(exit status, stdout, stderr, seconds taken) of a started process."""
    began = time.monotonic()
    out, err = process.communicate(timeout=seconds)
    return process.returncode, out, err, time.monotonic() - began


@pytest.mark.parametrize("device", PLATFORMS)
def test_a_device_whose_kernels_never_end_is_refused_in_bounded_time_without_a_core(
        device, work, tmp_path, warm):
    """A kernel that never returns (a broken compiler) fails the self-test once its kernels
    have run $VBAO_SELF_TEST_SECONDS: `vbao ao` says so in one line, exits 2 and writes
    nothing; the child that ran it is killed, and neither writes a core file."""
    env = environment(VBAO_DEVICE=device, VBAO_SELF_TEST_SECONDS="3",
                      XDG_CACHE_HOME=str(tmp_path / "cache"), POCL_CACHE_DIR=warm.get(device))
    code, out, err, seconds = finished(start_planted(
        "add_block_sums", "while (1) { }", ["ao", "dragon.ply", "out.ply", *AO], env, work,
        before="sums[1] += log_weight * a;"))
    assert code == 2, err
    assert len(err.splitlines()) == 1 and "did not finish in 3 s (VBAO_SELF_TEST_SECONDS)" in err
    assert device in err
    assert sorted(os.listdir(work)) == ["dragon.ply"] and cores(work) == []


@pytest.mark.parametrize("device", PLATFORMS)
def test_a_self_test_bound_reached_as_its_kernel_ends_is_one_line_and_exit_2(device, work,
                                                                              tmp_path, warm):
    """VBAO_SELF_TEST_SECONDS=0.001 printed its line and then aborted ("terminate called
    without an active exception", exit 134, and a core file of 244 MB) in 4 runs of 5: the
    thread still waiting on the self-test's kernel was torn down at exit as the kernel ended.
    Here a kernel of the self-test runs a tenth of a second or so, past a bound of 0.02 s."""
    env = environment(VBAO_DEVICE=device, XDG_CACHE_HOME=str(tmp_path / "cache"),
                      VBAO_SELF_TEST_SECONDS="0.02", POCL_CACHE_DIR=warm.get(device))
    code, out, err, _ = finished(start_planted(
        "weighted_view_sums", "for (volatile uint spin = 0; spin < 100000000u; ++spin) { }",
        ["ao", "dragon.ply", "out.ply", *AO], env, work))
    assert code == 2, err
    assert len(err.splitlines()) == 1 and "did not finish in 0.02 s" in err, err
    assert sorted(os.listdir(work)) == ["dragon.ply"] and cores(work) == []


@pytest.mark.parametrize("device", PLATFORMS)
def test_a_device_that_crashes_is_named_with_its_signal_and_leaves_no_core(device, work,
                                                                           tmp_path, warm):
    env = environment(VBAO_DEVICE=device, XDG_CACHE_HOME=str(tmp_path / "cache"),
                      POCL_CACHE_DIR=warm.get(device))
    code, out, err, _ = finished(start_planted(
        "weighted_view_sums",
        "if (get_global_id(0) == 0) *(__global volatile ulong *)(ulong)16 = 1;",
        ["ao", "dragon.ply", "out.ply", *AO], env, work))
    assert code == 2, err
    assert len(err.splitlines()) == 1, err
    assert re.search(r"crashed with signal \d+ \(SIG[A-Z]+\) while running the self-test", err)
    assert device in err
    assert sorted(os.listdir(work)) == ["dragon.ply"] and cores(work) == []


ABORTING = """
import sys
from vbao_mesh.engine import opencl, probe
probe.PACKAGE = sys.argv[1]
outcome, lasting = probe.probed(opencl.candidates(sys.argv[2])[0], opencl.kernel_sources())
print(outcome.passed, lasting)
print(outcome.failure)
"""


def core_dumps_on() -> None:
    """In a child before it runs: core files as large as the hard limit lets."""
    hard = resource.getrlimit(resource.RLIMIT_CORE)[1]
    resource.setrlimit(resource.RLIMIT_CORE, (hard, hard))


@pytest.mark.parametrize("device", USABLE)
def test_a_probe_that_aborts_is_named_with_its_signal_and_leaves_no_core(device, tmp_path,
                                                                        warm):
    """A device whose runtime aborts (SIGABRT, as C++'s terminate does) once the kernels are
    built (from the session's warm cache): one line naming the device and the signal, the
    outcome not kept, and no core file in the working folder of a process that allows them."""
    package = tmp_path / "vbao_mesh"
    shutil.copytree(Path(probe.__file__).parents[1], package,
                    ignore=shutil.ignore_patterns("__pycache__"))
    selftest_py = package / "engine" / "selftest.py"
    genuine = '        say("built")\n'
    assert selftest_py.read_text().count(genuine) == 1
    selftest_py.write_text(selftest_py.read_text().replace(genuine,
                                                           genuine + "        os.abort()\n"))
    work = tmp_path / "work"
    work.mkdir()
    run = subprocess.run([sys.executable, "-c", ABORTING, str(package), device],
                         capture_output=True, text=True, cwd=work, timeout=300,
                         env=environment(XDG_CACHE_HOME=str(tmp_path / "cache"),
                                         POCL_CACHE_DIR=warm[device]),
                         preexec_fn=core_dumps_on)
    assert run.returncode == 0, run.stderr
    passed_and_lasting, failure = run.stdout.splitlines()
    assert passed_and_lasting == "False False"
    assert "crashed with signal 6 (SIGABRT) while running the self-test" in failure
    assert device in failure and cores(work) == []


@pytest.mark.parametrize("device", USABLE)
def test_a_cold_build_does_not_count_against_the_self_tests_bound(device, work, tmp_path):
    """On a cold kernel cache a bound of 0.5 s refused both devices ("install Debian's PoCL"):
    PoCL compiles each kernel at its first launch, seconds here, and that counted as the
    self-test's time. Building has its own bound now."""
    env = environment(VBAO_DEVICE=device, VBAO_SELF_TEST_SECONDS="0.5",
                      XDG_CACHE_HOME=str(tmp_path / "cache"))
    run = vbao(["--version"], env, work)
    assert run.returncode == 0 and run.stdout.strip().endswith(f"OpenCL device: {device}"), \
        run.stdout + run.stderr


@pytest.mark.parametrize("device", USABLE)
def test_a_build_past_its_own_bound_says_which_bound(device, work, tmp_path):
    env = environment(VBAO_DEVICE=device, VBAO_BUILD_SECONDS="0.001",
                      XDG_CACHE_HOME=str(tmp_path / "cache"))
    run = vbao(["ao", "dragon.ply", "out.ply", *AO], env, work)
    assert run.returncode == 2 and len(run.stderr.splitlines()) == 1, run.stderr
    assert "did not build its kernels in 0.001 s (VBAO_BUILD_SECONDS)" in run.stderr
    assert device in run.stderr and "self-test" not in run.stderr
    assert sorted(os.listdir(work)) == ["dragon.ply"]


def test_vbao_devices_says_whether_each_outcome_was_measured_or_cached(work, tmp_path):
    """Outcomes first measured, then cached (the kernels built already: this process's
    builds, in a folder named as POCL_CACHE_DIR). A build the device refuses lasts too: with
    no device that builds kernels here (pip's PoCL alone on AMD Zen 5) the listing is the
    same, and exit 2 with the default's one-line refusal."""
    env = environment(XDG_CACHE_HOME=str(tmp_path / "cache"),
                      POCL_CACHE_DIR=str(kernelcache.prepare().folder))
    for when in ("measured", "cached"):
        run = vbao(["devices"], env, work)
        assert run.returncode == (0 if USABLE else 2), run.stderr
        assert USABLE or len(run.stderr.splitlines()) == 1, run.stderr
        lines = [line for line in run.stdout.splitlines() if line.startswith("  device ")]
        assert lines and all(f"({when})" in line for line in lines), run.stdout


def planted_fault() -> dict[str, str]:
    """The kernels with one sum's sign flipped, which the self-test refuses."""
    sources = opencl.kernel_sources()
    genuine = "sums[1] += log_weight * a;"
    sources["channel.cl"] = sources["channel.cl"].replace(genuine, genuine.replace("+=", "-="))
    return sources


@pytest.fixture
def outcomes(tmp_path, monkeypatch) -> Path:
    """A fresh folder of outcomes (vbao's own cache under $XDG_CACHE_HOME)."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    probe.checked.cache_clear()
    yield tmp_path / "vbao-mesh" / "devices"
    probe.checked.cache_clear()


def forge(path: Path, how: str, key: dict, genuine_key: dict) -> None:
    """Put a forged or damaged outcome claiming a pass at `path`, the outcome of `key`."""
    passed = probe.Outcome(passed=True, failure=None)
    record = probe.encoded(key, passed)
    contents = {"garbage": b"\x00\xff" * 64, "cut short": record[:len(record) // 2],
                "another kernels' outcome": probe.encoded(genuine_key, passed),
                "another device": probe.encoded({**key, "device": key["device"] + " 2"}, passed),
                "another PoCL library": probe.encoded({**key, "libraries": []}, passed),
                "too large": record + b" " * (1 << 20),
                "not an object": json.dumps([True]).encode()}
    path.parent.mkdir(parents=True, exist_ok=True, mode=0o700)
    if how == "a FIFO":
        os.mkfifo(path, 0o600)
    elif how == "a link":
        (path.parent / "elsewhere").write_bytes(record)
        path.symlink_to(path.parent / "elsewhere")
    else:
        path.write_bytes(contents.get(how, record))
        path.chmod(0o666 if how == "writable by others" else 0o600)
    if how == "in a folder writable by others":
        path.parent.chmod(0o777)


FORGERIES = ["garbage", "cut short", "another kernels' outcome", "another device",
             "another PoCL library", "a FIFO", "a link", "writable by others",
             "in a folder writable by others", "too large", "not an object"]


@pytest.mark.parametrize("how", FORGERIES)
def test_a_forged_or_damaged_outcome_is_never_trusted(how, outcomes, usable_device):
    """Only a regular file of this user's that no one else may write, in a folder no one else
    may write, that names the same device, PoCL libraries, kernels and self-test, is read as
    an outcome; anything else is measured again."""
    device = opencl.candidates(usable_device)[0]
    key = probe.outcome_key(device, planted_fault())
    forge(probe.outcome_path(key), how, key, probe.outcome_key(device, opencl.kernel_sources()))
    assert probe.read_outcome(key) is None


def test_an_outcome_vbao_wrote_is_read_back_and_kept_from_other_users(outcomes, usable_device):
    device = opencl.candidates(usable_device)[0]
    key = probe.outcome_key(device, planted_fault())
    outcome = probe.Outcome(passed=False, failure="its counts are wrong")
    probe.write_outcome(key, outcome)
    assert probe.read_outcome(key) == outcome
    path = probe.outcome_path(key)
    assert path.stat().st_mode & 0o777 == 0o600 and path.parent.stat().st_mode & 0o777 == 0o700
    assert probe.outcome_key(device, opencl.kernel_sources()) != key


def test_a_forged_pass_never_makes_a_faulty_device_pass(outcomes, monkeypatch, usable_device):
    device = opencl.candidates(usable_device)[0]
    sources = planted_fault()
    monkeypatch.setattr(opencl, "kernel_sources", lambda: sources)
    key = probe.outcome_key(device, sources)
    forge(probe.outcome_path(key), "writable by others", key, key)
    found = probe.checked(device)
    assert found.runtime is None and not found.cached
    assert "known-answer self-test" in found.failure


def test_the_parent_runs_no_self_test_and_a_warm_run_starts_no_child(outcomes, monkeypatch,
                                                                     usable_device):
    """The self-test runs in the child alone; its outcome, cached, lets the next process use
    the device without a child at all."""
    def no_self_test(rt):
        raise AssertionError("the self-test ran in the parent")
    monkeypatch.setattr(selftest, "self_test_failures", no_self_test)
    device = opencl.candidates(usable_device)[0]
    measured = probe.checked(device)
    assert measured.failure is None and measured.runtime is not None and not measured.cached

    def no_child(*args, **kwargs):
        raise AssertionError("a child was started")
    monkeypatch.setattr(probe, "probed", no_child)
    probe.checked.cache_clear()
    cached = probe.checked(device)
    assert cached.failure is None and cached.runtime is not None and cached.cached
