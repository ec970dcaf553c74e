"""OpenCL devices and kernel programs: which devices there are, the one a run uses (the newest
PoCL that passes the known-answer self-test, unless another device is named), and its kernels."""
from __future__ import annotations

import concurrent.futures
import os
import re
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import lru_cache

import pyopencl as cl

from ..settings import seconds_from_environment
from ..shipped import shipped_file
from .kernelcache import remove_damaged_entries, remove_entries_used_since

KEPT_BYTES = 512 << 20  # device scratch memory a runtime keeps between runs
POCL_PLATFORM = "Portable Computing Language"
TILE = 8  # edge in pixels of the screen tiles that coarse rasterisation marks
KERNEL_FILES = ("coverage.cl", "channel.cl", "visibility.cl", "texels.cl")
SELF_TEST_SECONDS = 30.0  # default bound of the self-test's run (about 4 ms warm)
SELF_TEST_VARIABLE = "VBAO_SELF_TEST_SECONDS"  # the environment's bound, seconds
ADVICE = ("install Debian's or your distribution's PoCL (pocl-opencl-icd, PoCL 3.1 or newer), "
          "or name another device with --device or VBAO_DEVICE (`vbao devices` lists them)")


class DeviceError(ValueError):
    """No OpenCL device can be used: none matches, or every match fails to build the kernels
    or computes wrong counts in the self-test. Its message is one line for the user."""


def kernel_sources() -> dict[str, str]:
    """The OpenCL C source of each file in kernels/, by file name."""
    return {name: shipped_file("kernels", name).read_text() for name in KERNEL_FILES}


def device_name(device: cl.Device) -> str:
    """'platform (version): device', as a device is named and matched: "Portable Computing
    Language (PoCL 3.1+debian): pthread-skylake-avx512-AMD EPYC"."""
    return f"{device.platform.name} ({platform_version(device.platform)}): {device.name}"


def platform_version(platform: cl.Platform) -> str:
    """The implementation and its version from the platform's version string, "PoCL 3.0-rc2"
    of "OpenCL 3.0 PoCL 3.0-rc2  Linux, Release, ...", or the whole string where it has no
    such words."""
    words = platform.version.split()
    return " ".join(words[2:4]).rstrip(",") if len(words) > 2 else platform.version


def pocl_version(platform: cl.Platform) -> tuple[int, ...] | None:
    """PoCL's version numbers (3, 1) of a PoCL platform, None for any other platform."""
    found = re.search(r"PoCL (\d+(?:\.\d+)*)", platform.version)
    if platform.name != POCL_PLATFORM or found is None:
        return None
    return tuple(int(number) for number in found.group(1).split("."))


def all_devices() -> list[cl.Device]:
    """Every OpenCL device of every platform, in the order the ICD loader lists them."""
    try:
        platforms = cl.get_platforms()
    except cl.Error:
        return []
    return [device for platform in platforms for device in platform.get_devices()]


def candidates(wanted: str) -> list[cl.Device]:
    """The devices whose name (`device_name`) contains `wanted`, case apart: PoCL's newest
    first, then the others as listed."""
    matching = [d for d in all_devices() if wanted.lower() in device_name(d).lower()]
    return sorted(matching, key=lambda d: tuple(-n for n in pocl_version(d.platform) or (-1,)))


@dataclass
class Runtime:
    """A context, an in-order queue and the kernels of kernels/*.cl, by name, for one device,
    a second queue for the channel's sums (they run while the first queue rasterises), and the
    scratch buffers the last batch left (fresh memory costs page faults on first touch)."""

    context: cl.Context
    queue: cl.CommandQueue
    sums_queue: cl.CommandQueue
    kernels: dict[str, cl.Kernel]
    _scratch: dict[str, cl.Buffer] = field(default_factory=dict, repr=False)

    def borrow_scratch(self) -> dict[str, cl.Buffer]:
        """The kept scratch buffers, by name; a concurrent borrower gets none."""
        buffers, self._scratch = self._scratch, {}
        return buffers

    def return_scratch(self, buffers: dict[str, cl.Buffer]) -> None:
        """Keep `buffers` for the next borrower, unless they exceed KEPT_BYTES in all."""
        if sum(buffer.size for buffer in buffers.values()) <= KEPT_BYTES:
            self._scratch = buffers

    @property
    def device(self) -> cl.Device:
        return self.context.devices[0]

    @property
    def compute_units(self) -> int:
        """The device's parallel compute units (cores, for PoCL)."""
        return self.device.max_compute_units

    @property
    def device_name(self) -> str:
        """'platform (version): device' (`device_name`)."""
        return device_name(self.device)


def built_runtime(device: cl.Device, sources: dict[str, str]) -> Runtime:
    """A runtime of `sources`' kernels on `device`; DeviceError where it lacks double precision
    or the kernels do not build. A program that comes back from a kernel cache without its
    kernels is built once more past the caches (and its cache entry removed), then refused."""
    if "cl_khr_fp64" not in device.extensions:
        raise DeviceError(f"OpenCL device {device_name(device)!r} lacks cl_khr_fp64 (double "
                          f"precision); {ADVICE}")
    context = cl.Context([device])
    kernels: dict[str, cl.Kernel] = {}
    for name, source in sources.items():
        expected = set(re.findall(r"__kernel\s+void\s+(\w+)", source))
        began = time.time()
        found = _kernels(context, source, [f"-DTILE={TILE}"])
        if set(found) != expected:
            remove_entries_used_since(began)   # so that the next run finds no broken entry
            found = _kernels(context, source, [f"-DTILE={TILE}",
                                               f"-DVBAO_UNCACHED={os.getpid()}_{time.time_ns()}"])
        if set(found) != expected:
            missing = ", ".join(sorted(expected - set(found)))
            raise DeviceError(f"OpenCL device {device_name(device)!r} built {name} without its "
                              f"kernels {missing}, even past its kernel cache; {ADVICE}")
        kernels.update(found)
    return Runtime(context, cl.CommandQueue(context), cl.CommandQueue(context), kernels)


def _kernels(context: cl.Context, source: str, options: list[str]) -> dict[str, cl.Kernel]:
    device = context.devices[0]
    program = cl.Program(context, source)
    try:
        program.build(options=options)
    except cl.Error as error:
        raise DeviceError(f"OpenCL device {device_name(device)!r} cannot build vbao's kernels "
                          f"({build_error(program, device) or str(error).splitlines()[0]}); "
                          f"{ADVICE}") from None
    return {kernel.function_name: kernel for kernel in program.all_kernels()}


def build_error(program: cl.Program, device: cl.Device) -> str | None:
    """The first error line of the program's build log on `device` ("error: unknown target
    CPU 'generic'": a PoCL whose LLVM does not know this CPU), or None where it has none."""
    try:
        log = program.get_build_info(device, cl.program_build_info.LOG)
    except cl.Error:
        return None
    return next((line.strip() for line in log.splitlines() if "error" in line.lower()), None)


@dataclass(frozen=True)
class Checked:
    """What a device's check found: its runtime where it passed, else why it failed."""

    runtime: Runtime | None
    failure: str | None


_opencl_pid: int | None = None  # the process that built a runtime (and so started PoCL)


@lru_cache(maxsize=None)
def checked(device: cl.Device) -> Checked:
    """The device's kernels built and its self-test run, once per process and device."""
    from .selftest import self_test_failures   # it rasterises, and the rasteriser imports this
    global _opencl_pid
    if _opencl_pid is None:
        remove_damaged_entries()   # before PoCL reads its cache: a damaged entry aborts it
    _opencl_pid = os.getpid()
    try:
        built = built_runtime(device, kernel_sources())
    except DeviceError as error:
        return Checked(None, str(error))
    try:
        failures = bounded(self_test_failures, built)
    except cl.Error as error:   # a device that cannot even run the scene
        failures = [f"it failed to run: {str(error).splitlines()[0]}"]
    if failures:
        return Checked(None, f"OpenCL device {device_name(device)!r} fails vbao's "
                                     f"known-answer self-test ({'; '.join(failures)}), so its "
                                     f"counts cannot be trusted and it is not used; {ADVICE}")
    return Checked(built, None)


def bounded(self_test: Callable[[Runtime], list[str]], built: Runtime) -> list[str]:
    """self_test(built), run in a thread of its own for at most $VBAO_SELF_TEST_SECONDS
    (default SELF_TEST_SECONDS): a kernel that never ends (a broken compiler) is a failure,
    not a hang. Such a kernel spins on in its device's threads; the process still exits, as
    the thread is a daemon (an executor's thread would be joined at exit, and hang it)."""
    seconds = seconds_from_environment(SELF_TEST_VARIABLE, SELF_TEST_SECONDS)
    outcome: concurrent.futures.Future = concurrent.futures.Future()

    def run() -> None:
        try:
            outcome.set_result(self_test(built))
        except BaseException as error:  # noqa: BLE001 - raised again in the waiting thread
            outcome.set_exception(error)
    threading.Thread(target=run, name="vbao self-test", daemon=True).start()
    try:
        return outcome.result(timeout=seconds)
    except concurrent.futures.TimeoutError:
        return [f"its kernels did not finish in {seconds:g} s"]


def default_device_spec() -> str:
    """What names the device a run uses by default: $VBAO_DEVICE, else PoCL."""
    return os.environ.get("VBAO_DEVICE") or POCL_PLATFORM


def runtime(device: str | None = None) -> Runtime:
    """The runtime of the first device whose name (`device_name`) contains `device` (default
    `default_device_spec()`) that builds the kernels and passes the self-test, PoCL's newest
    first: one per device, whatever names it. DeviceError, one line naming the device and
    what to do, where none does.

    RuntimeError in a process forked after its parent built one: PoCL's worker threads do not
    survive a fork, and any queue the child makes, even on a new context, would wait forever.
    """
    if _opencl_pid is not None and _opencl_pid != os.getpid():
        raise RuntimeError("OpenCL cannot run in a process forked after its parent used it "
                           "(PoCL's threads stay in the parent); start workers with the "
                           "'spawn' or 'forkserver' method instead")
    wanted = device or default_device_spec()
    found = candidates(wanted)
    if not found:
        listed = "; ".join(device_name(d) for d in all_devices())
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
