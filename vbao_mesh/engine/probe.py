"""Which OpenCL device a run uses, and whether it can be trusted: the newest PoCL that passes
the known-answer self-test, unless another device is named.

A device is probed in a child process of its own, started afresh (not forked: PoCL's threads
do not survive a fork): it builds the kernels and runs the self-test (`selftest.serve_probe`),
reporting as it goes. A device that hangs, crashes or aborts ends only the child, which
writes no core file; the parent names the device and the cause in one line. Two bounds hold
the child: $VBAO_BUILD_SECONDS for everything but the kernels' running (starting, building,
and PoCL's compile of each kernel at its first launch, seconds on a cold cache), and
$VBAO_SELF_TEST_SECONDS for the time the self-test's kernels run. The outcome is kept in
vbao's own cache folder, per device, PoCL libraries, kernels and self-test, so that a warm
run starts no child; the parent then builds the kernels for itself and runs no self-test.
"""
from __future__ import annotations

import hashlib
import json
import os
import re
import secrets
import selectors
import signal
import stat
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import pyopencl as cl

from .. import settings
from . import kernelcache, opencl
from .opencl import ADVICE, POCL_PLATFORM, DeviceError, Runtime, device_name

BUILD_VARIABLE = "VBAO_BUILD_SECONDS"          # bound of everything but the kernels' running
SELF_TEST_VARIABLE = "VBAO_SELF_TEST_SECONDS"  # bound of the self-test kernels' running
MAX_OUTCOME_BYTES = 1 << 16
PACKAGE = Path(__file__).resolve().parents[1]
LIBRARIES = re.compile(r"pocl|llvm|clang|opencl", re.IGNORECASE)  # what builds and runs kernels
# The child: no core file whatever the core pattern, gone with its parent, and the engine
# alone imported (the package's __init__ would import MeshLab and Dask, seconds of start).
CHILD = """
import os, resource, sys, types
resource.setrlimit(resource.RLIMIT_CORE, (0, 0))
if sys.platform.startswith("linux"):
    import ctypes, signal
    libc = ctypes.CDLL(None, use_errno=True)
    libc.prctl(4, 0, 0, 0, 0)                 # PR_SET_DUMPABLE: not dumpable
    libc.prctl(1, signal.SIGKILL, 0, 0, 0)    # PR_SET_PDEATHSIG: killed with its parent
if os.getppid() != int(sys.argv[2]):
    sys.exit(1)
package = types.ModuleType("vbao_mesh")
package.__path__ = [sys.argv[1]]
sys.modules["vbao_mesh"] = package
from vbao_mesh.engine.selftest import serve_probe
serve_probe()
"""


@dataclass(frozen=True)
class Outcome:
    """A device's probe: passed, or why not (one line)."""

    passed: bool
    failure: str | None


@dataclass(frozen=True)
class Checked:
    """What a device's check found: its runtime where it passed, else why it failed; and
    whether the probe's outcome came from the cache."""

    runtime: Runtime | None
    failure: str | None
    cached: bool = False


def default_device_spec() -> str:
    """What names the device a run uses by default: $VBAO_DEVICE, else PoCL."""
    return settings.text("VBAO_DEVICE") or POCL_PLATFORM


def runtime(device: str | None = None) -> Runtime:
    """The runtime of the first device whose name (`device_name`) contains `device` (default
    `default_device_spec()`) that builds the kernels and passes the self-test, PoCL's newest
    first: one per device, whatever names it. DeviceError, one line naming the device and
    what to do, where none does.

    RuntimeError in a process forked after its parent built one: PoCL's worker threads do not
    survive a fork, and any queue the child makes, even on a new context, would wait forever.
    """
    if opencl.forked_after_use():
        raise RuntimeError("OpenCL cannot run in a process forked after its parent used it "
                           "(PoCL's threads stay in the parent); start workers with the "
                           "'spawn' or 'forkserver' method instead")
    wanted = device or default_device_spec()
    found = opencl.candidates(wanted)
    if not found:
        listed = "; ".join(device_name(d) for d in opencl.all_devices())
        raise DeviceError(f"no OpenCL device matches {wanted!r}; available: "
                          + (listed or "none; install pyopencl[pocl]"))
    failures = []
    for candidate in found:
        result = checked(candidate)
        if result.runtime is not None:
            return result.runtime
        failures.append(result.failure)
    raise DeviceError(failures[0] if len(failures) == 1 else
                      f"no OpenCL device matching {wanted!r} can be used: " + " | ".join(failures))


@lru_cache(maxsize=None)
def checked(device: cl.Device) -> Checked:
    """The device's probe, its outcome cached or measured, once per process and device, and
    where it passed, its kernels built in this process."""
    sources = opencl.kernel_sources()
    key = outcome_key(device, sources)
    outcome = read_outcome(key)
    cached = outcome is not None
    if outcome is None:
        outcome, lasting = probed(device, sources)
        if lasting:
            write_outcome(key, outcome)
    if not outcome.passed:
        return Checked(None, outcome.failure, cached)
    try:
        return Checked(opencl.built_runtime(device, sources), None, cached)
    except DeviceError as error:
        return Checked(None, str(error), cached)


def probed(device: cl.Device, sources: dict[str, str]) -> tuple[Outcome, bool]:
    """The device's probe in a child process, and whether its outcome lasts (a build that
    fails, counts right or wrong) or may not (a bound reached, a crash: the machine's load,
    its memory)."""
    name = device_name(device)
    request = json.dumps({"device": opencl.all_devices().index(device), "name": name,
                          "sources": sources}).encode()
    with tempfile.TemporaryFile() as asked, tempfile.TemporaryFile() as errors:
        asked.write(request)
        asked.seek(0)
        child = subprocess.Popen([sys.executable, "-c", CHILD, str(PACKAGE), str(os.getpid())],
                                 stdin=asked, stdout=subprocess.PIPE, stderr=errors)
        try:
            report = _followed(child)
        finally:
            if child.poll() is None:
                child.kill()
            child.wait()
        errors.seek(0)
        said = [line for line in errors.read().decode(errors="replace").splitlines() if line]
    return _outcome(name, report, child.returncode, said[-1][:300] if said else "")


@dataclass
class _Report:
    """What a probe's child said: how far it got, its result, or the bound that ran out."""

    built: bool = False
    result: dict | None = None
    ran_out: str | None = None


def _followed(child: subprocess.Popen) -> _Report:
    """The child's report, read until it ends or a bound runs out. Time the child's kernels
    run (between its "running" and "done" lines, stamped with the monotonic clock, which all
    processes share) counts against the self-test's bound, all other time against the
    build's."""
    build, test = settings.seconds(BUILD_VARIABLE), settings.seconds(SELF_TEST_VARIABLE)
    report, pending = _Report(), b""
    began, ran, running_since = time.monotonic(), 0.0, None
    with selectors.DefaultSelector() as selector:
        selector.register(child.stdout, selectors.EVENT_READ)
        while True:
            now = time.monotonic()
            if running_since is None:
                left, bound = build - (now - began - ran), BUILD_VARIABLE
            else:
                left, bound = test - ran - (now - running_since), SELF_TEST_VARIABLE
            if left <= 0:
                report.ran_out = bound
                return report
            if not selector.select(min(left, 1.0)):
                continue
            chunk = os.read(child.stdout.fileno(), 1 << 16)
            if not chunk:
                return report
            *lines, pending = (pending + chunk).split(b"\n")
            for line in lines:
                word, _, rest = line.decode(errors="replace").partition(" ")
                if word == "built":
                    report.built = True
                elif word == "running":
                    running_since = float(rest)
                elif word == "done" and running_since is not None:
                    ran += float(rest) - running_since
                    running_since = None
                elif word == "result":
                    report.result = json.loads(rest)
                    return report


def _outcome(name: str, report: _Report, status: int, said: str) -> tuple[Outcome, bool]:
    """The outcome of a probe of the device `name` from what its child reported, its exit
    status and the last line it wrote on stderr."""
    def failed(why: str, lasting: bool) -> tuple[Outcome, bool]:
        return Outcome(False, why), lasting
    if report.ran_out == BUILD_VARIABLE:
        return failed(f"OpenCL device {name!r} did not build its kernels in "
                      f"{settings.seconds(BUILD_VARIABLE):g} s ({BUILD_VARIABLE}); set "
                      f"{BUILD_VARIABLE} higher on a slow or busy machine, or {ADVICE}", False)
    if report.ran_out == SELF_TEST_VARIABLE:
        return failed(_untrusted(name, f"its kernels did not finish in "
                                       f"{settings.seconds(SELF_TEST_VARIABLE):g} s "
                                       f"({SELF_TEST_VARIABLE})"), False)
    result = report.result
    if isinstance(result, dict) and isinstance(result.get("refused"), str):
        return failed(result["refused"], True)
    if isinstance(result, dict) and isinstance(result.get("error"), str):
        return failed(result["error"], False)
    if isinstance(result, dict) and isinstance(result.get("failures"), list):
        failures = [str(failure) for failure in result["failures"]]
        return (Outcome(True, None), True) if not failures else \
            failed(_untrusted(name, "; ".join(failures)), True)
    doing = "running the self-test" if report.built else "building its kernels"
    if status < 0:
        number = -status
        try:
            signame = signal.Signals(number).name
        except ValueError:
            signame = "a real-time signal"
        return failed(f"OpenCL device {name!r} crashed with signal {number} ({signame}) while "
                      f"{doing}; {ADVICE}", False)
    return failed(f"OpenCL device {name!r} could not be probed: its probe exited with status "
                  f"{status} while {doing}" + (f" ({said})" if said else ""), False)


def _untrusted(name: str, why: str) -> str:
    return (f"OpenCL device {name!r} fails vbao's known-answer self-test ({why}), so its counts "
            f"cannot be trusted and it is not used; {ADVICE}")


def outcome_key(device: cl.Device, sources: dict[str, str]) -> dict:
    """What a device's outcome holds for: the device (its platform's and driver's versions,
    its compute units), the PoCL, LLVM and OpenCL libraries this process has loaded (path,
    size, modification time), PoCL's settings in the environment, the kernels' sources and
    build options, and the engine's code, which the self-test runs."""
    engine = hashlib.sha256()
    for path in sorted(Path(__file__).parent.glob("*.py")):
        engine.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    kernels = hashlib.sha256(json.dumps([sources, opencl.TILE], sort_keys=True).encode())
    return {"device": device_name(device), "platform": device.platform.version,
            "driver": device.driver_version, "version": device.version,
            "compute_units": device.max_compute_units, "libraries": _libraries(),
            "environment": {name: value for name, value in sorted(os.environ.items())
                            if name.startswith("POCL_") and name != "POCL_CACHE_DIR"},
            "kernels": kernels.hexdigest(), "engine": engine.hexdigest()}


def _libraries() -> list[list]:
    """[path, size, mtime_ns] of each PoCL, LLVM, clang and OpenCL library mapped into this
    process (Linux; none elsewhere)."""
    try:
        with open("/proc/self/maps") as maps:
            paths = {line.split(maxsplit=5)[5].strip() for line in maps
                     if len(line.split(maxsplit=5)) == 6}
    except OSError:
        return []
    found = []
    for path in sorted(p for p in paths if p.startswith("/") and LIBRARIES.search(Path(p).name)):
        try:
            status = os.stat(path)
        except OSError:
            continue
        found.append([path, status.st_size, status.st_mtime_ns])
    return found


def outcome_path(key: dict) -> Path:
    """Where the outcome of `key` is kept: vbao's cache folder, devices/HASH.json."""
    digest = hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()
    return kernelcache.vbao_folder() / "devices" / f"{digest[:40]}.json"


def encoded(key: dict, outcome: Outcome) -> bytes:
    """The bytes of the file that keeps `outcome` for `key`."""
    return json.dumps({"key": key, "passed": outcome.passed, "failure": outcome.failure},
                      sort_keys=True).encode()


def read_outcome(key: dict) -> Outcome | None:
    """The outcome kept for `key`, or None. Only a regular file of this user's that no one
    else may write, in a folder of this user's that no one else may write, of at most
    MAX_OUTCOME_BYTES, naming exactly `key`, is read as one; anything else (absent, damaged,
    forged, a link, a FIFO) is None, and the device is probed again."""
    try:
        path = outcome_path(key)
        folder = os.open(path.parent, os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW)
    except (OSError, kernelcache.CacheFolderError):
        return None
    try:
        if not _private(os.fstat(folder)):
            return None
        file = os.open(path.name, kernelcache.SAFE_OPEN, dir_fd=folder)
        try:
            status = os.fstat(file)
            if not (stat.S_ISREG(status.st_mode) and _private(status)
                    and status.st_size <= MAX_OUTCOME_BYTES):
                return None
            record = json.loads(os.read(file, MAX_OUTCOME_BYTES + 1))
        finally:
            os.close(file)
    except (OSError, ValueError, RecursionError):
        return None
    finally:
        os.close(folder)
    if not isinstance(record, dict) or record.get("key") != key:
        return None
    passed, failure = record.get("passed"), record.get("failure")
    if passed is True and failure is None:
        return Outcome(True, None)
    if passed is False and isinstance(failure, str) and failure.isprintable() and failure:
        return Outcome(False, failure)
    return None


def _private(status: os.stat_result) -> bool:
    """Whether a file or folder is this user's, and no one else may write it."""
    return status.st_uid == os.getuid() and not status.st_mode & (stat.S_IWGRP | stat.S_IWOTH)


def write_outcome(key: dict, outcome: Outcome) -> None:
    """Keep `outcome` for `key`, written whole or not at all (a file of its own renamed into
    place), readable and writable by this user alone; where vbao's cache folder cannot be
    written, it is not kept."""
    try:
        path = outcome_path(key)
        os.makedirs(path.parent, mode=0o700, exist_ok=True)
        folder = os.open(path.parent, os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW)
    except (OSError, kernelcache.CacheFolderError):
        return
    staged = f".{path.name}.{secrets.token_hex(8)}"
    try:
        if not _private(os.fstat(folder)):
            return
        file = os.open(staged, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW, 0o600,
                       dir_fd=folder)
        try:
            os.write(file, encoded(key, outcome))
        finally:
            os.close(file)
        os.replace(staged, path.name, src_dir_fd=folder, dst_dir_fd=folder)
    except OSError:
        try:
            os.unlink(staged, dir_fd=folder)
        except OSError:
            pass
    finally:
        os.close(folder)
