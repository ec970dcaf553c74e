"""OpenCL devices and the kernels' runtime: which devices there are, their names, a device's
kernels built into a `Runtime`, and every wait on them, polled so that signals end it.
Which device a run uses, and whether it can be trusted, is the device probe's (`probe`)."""
from __future__ import annotations

import contextlib
import ctypes
import os
import re
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import pyopencl as cl

from .. import settings
from ..shipped import shipped_file
from . import kernelcache

KEPT_BYTES = 512 << 20  # device scratch memory a runtime keeps between runs
POCL_PLATFORM = "Portable Computing Language"
TILE = 8  # edge in pixels of the screen tiles that coarse rasterisation marks
KERNEL_FILES = ("coverage.cl", "channel.cl", "visibility.cl", "texels.cl")
KERNEL_VARIABLE = "VBAO_KERNEL_SECONDS"   # the bound of one kernel's running time, seconds
FIRST_PAUSE, LONGEST_PAUSE = 50e-6, 5e-3  # seconds between a wait's looks at its kernel
COMPLETE = cl.command_execution_status.COMPLETE  # an event's status: 0 done, 1 running,
RUNNING = cl.command_execution_status.RUNNING    # 2 submitted (PoCL compiles then), 3 queued
ADVICE = ("install Debian's or your distribution's PoCL (pocl-opencl-icd, PoCL 3.1 or newer), "
          "or name another device with --device or VBAO_DEVICE (`vbao devices` lists them)")


class DeviceError(ValueError):
    """No OpenCL device can be used: none matches, or every match fails to build the kernels
    or computes wrong counts in the self-test, or a kernel failed. Its message is one line for
    the user."""


class KernelTimeout(DeviceError):
    """A kernel ran past $VBAO_KERNEL_SECONDS; it is left running, and never waited on."""


class WaitStopped(RuntimeError):
    """A wait on a device given up because the process is ending (`stop_waiting`)."""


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
    """Every OpenCL device of every platform, in the order the ICD loader lists them; the
    kernel cache is settled first (`kernelcache.prepare`: PoCL reads its folder as it starts),
    CacheFolderError where its folder cannot be used."""
    kernelcache.prepare()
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

    def wait(self, event: cl.Event, what: str, holding: object = None) -> None:
        """Wait for `event`, of the kernel or transfer `what`, to end: its status is polled
        between short sleeps, so that signal handlers run (Ctrl-C and SIGTERM end the wait at
        once, where clWaitForEvents held the thread in C). KernelTimeout once it has run
        $VBAO_KERNEL_SECONDS (PoCL's compile at a kernel's first launch, while it is only
        submitted, does not count), DeviceError where it failed. A wait given up leaves the
        kernel running: `holding` (the host arrays and buffers it uses) is then never freed.
        """
        bound = settings.seconds(KERNEL_VARIABLE)
        pause, running_since = FIRST_PAUSE, None
        with _waiting() as ticket:
            try:
                while (status := event.command_execution_status) > COMPLETE:
                    if ticket < _stop_below:
                        raise WaitStopped(f"the wait for {what} was given up: the process ends")
                    now = time.monotonic()
                    if status == RUNNING and running_since is None:
                        running_since = now
                        _notify(what, "running")
                    if running_since is not None and now - running_since > bound:
                        raise KernelTimeout(f"OpenCL device {self.device_name!r}: {what} ran "
                                            f"past {bound:g} s ({KERNEL_VARIABLE}) and is left "
                                            f"running; set {KERNEL_VARIABLE} higher for work "
                                            f"this large, or name another device")
                    time.sleep(pause)
                    pause = min(2 * pause, LONGEST_PAUSE)
            except BaseException:
                _abandoned(holding)
                raise
            if running_since is not None:
                _notify(what, "done")
        if status < COMPLETE:
            raise DeviceError(f"OpenCL device {self.device_name!r}: {what} failed (OpenCL "
                              f"status {status}); {ADVICE}")


_opencl_pid: int | None = None  # the process that built a runtime (and so started PoCL)


def built_runtime(device: cl.Device, sources: dict[str, str]) -> Runtime:
    """A runtime of `sources`' kernels on `device`; DeviceError where it lacks double precision
    or the kernels do not build. A program that comes back from the kernel cache without its
    kernels is built once more, past its entry (`kernelcache.past_stale_entries`), then
    refused."""
    global _opencl_pid
    if "cl_khr_fp64" not in device.extensions:
        raise DeviceError(f"OpenCL device {device_name(device)!r} lacks cl_khr_fp64 (double "
                          f"precision); {ADVICE}")
    cache = kernelcache.prepare()
    _opencl_pid = os.getpid()
    context = cl.Context([device])
    kernels: dict[str, cl.Kernel] = {}
    stale: list[Path] = []
    try:
        for name, source in sources.items():
            expected = set(re.findall(r"__kernel\s+void\s+(\w+)", source))
            began = time.time_ns()
            found = _kernels(context, source, [f"-DTILE={TILE}", *cache.build_options()])
            if set(found) != expected:
                past, used = kernelcache.past_stale_entries(cache, began)
                stale += used
                found = _kernels(context, source, [f"-DTILE={TILE}", *past])
            if set(found) != expected:
                missing = ", ".join(sorted(expected - set(found)))
                raise DeviceError(f"OpenCL device {device_name(device)!r} built {name} without "
                                  f"its kernels {missing}, even past its kernel cache; {ADVICE}")
            kernels.update(found)
    finally:
        if stale:
            kernelcache.warn(stale, cache.folder, "stale")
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


def forked_after_use() -> bool:
    """Whether this process was forked after its parent built a runtime: PoCL's worker threads
    do not survive a fork, and any queue the child makes, even on a new context, would wait
    forever."""
    return _opencl_pid is not None and _opencl_pid != os.getpid()


_lock = threading.Lock()
_in_flight = 0          # waits under way, in any thread
_left_running = False   # a wait was given up with its kernel still on the device
_tickets = 0            # waits begun: each has the number of those before it
_stop_below = 0         # the waits with a smaller number are to give up
_observer: Callable[[str, str], None] | None = None


def observe_waits(observer: Callable[[str, str], None] | None) -> None:
    """Have observer(what, "running") called when a wait first sees its kernel run, and
    observer(what, "done") when that wait ends (the device probe's child reports them)."""
    global _observer
    _observer = observer


def _notify(what: str, state: str) -> None:
    if _observer is not None:
        _observer(what, state)


@contextlib.contextmanager
def _waiting() -> Iterator[int]:
    """A wait under way, and its number."""
    global _in_flight, _tickets
    with _lock:
        _in_flight += 1
        ticket, _tickets = _tickets, _tickets + 1
    try:
        yield ticket
    finally:
        with _lock:
            _in_flight -= 1


def _abandoned(holding: object) -> None:
    """A wait given up: its kernel may still read and write what it holds, so that is never
    freed (its reference count raised for good: the interpreter's exit frees it neither)."""
    global _left_running
    _left_running = True
    if holding is not None:
        ctypes.pythonapi.Py_IncRef(ctypes.py_object(holding))


def keep_while_running(event: cl.Event, holding: object) -> None:
    """A kernel left behind unwaited (its caller stopped: an interrupt, an error): where it has
    not ended, `holding` (the host arrays and buffers it uses) is never freed, as for a wait
    given up."""
    if event.command_execution_status > COMPLETE:
        _abandoned(holding)


def kernels_left_running() -> bool:
    """Whether a kernel may still run on a device: a wait was given up, or one is under way
    in another thread. A process then ends with os._exit (the `vbao` command does), as
    PoCL's threads and pyopencl's objects cannot be torn down around a running kernel."""
    with _lock:
        return _left_running or _in_flight > 0


def stop_waiting() -> None:
    """Give up every wait on a device under way, in every thread (WaitStopped): the process
    is ending, and a thread that waits on a kernel that never ends would hold its exit.
    Waits begun later are not affected."""
    global _stop_below
    with _lock:
        _stop_below = _tickets
