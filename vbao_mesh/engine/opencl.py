"""OpenCL device selection and kernel programs (PoCL on the CPU unless another device is named)."""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from functools import lru_cache

import pyopencl as cl

from ..shipped import shipped_file

KEPT_BYTES = 512 << 20  # device scratch memory a runtime keeps between runs
POCL_PLATFORM = "Portable Computing Language"
TILE = 8  # edge in pixels of the screen tiles that coarse rasterisation marks


def available_devices() -> list[str]:
    """'platform: device' names of every OpenCL device this machine offers."""
    try:
        platforms = cl.get_platforms()
    except cl.Error:
        return []
    return [f"{p.name}: {d.name}" for p in platforms for d in p.get_devices()]


@lru_cache(maxsize=None)
def _find_device(wanted: str) -> cl.Device:
    """The first device whose 'platform: device' name contains `wanted` (lower case)."""
    try:
        platforms = cl.get_platforms()
    except cl.Error as error:
        raise RuntimeError(f"no OpenCL platform found ({error}); install pyopencl[pocl]") from None
    devices = [(p, d) for p in platforms for d in p.get_devices()]
    for platform, device in devices:
        if wanted in f"{platform.name}: {device.name}".lower():
            return device
    listed = "; ".join(available_devices()) or "none"
    raise ValueError(f"no OpenCL device matches {wanted!r}; available: {listed}")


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
    def compute_units(self) -> int:
        """The device's parallel compute units (cores, for PoCL)."""
        return self.context.devices[0].max_compute_units

    @property
    def device_name(self) -> str:
        device = self.context.devices[0]
        return f"{device.platform.name}: {device.name}"


_opencl_pid: int | None = None  # the process that built a runtime (and so started PoCL)


def runtime(device: str | None = None) -> Runtime:
    """The cached runtime for the device whose 'platform: device' name contains `device` (by
    default $VBAO_DEVICE, else PoCL's): one per device, whatever names it.

    RuntimeError in a process forked after its parent built one: PoCL's worker threads do not
    survive a fork, and any queue the child makes, even on a new context, would wait forever.
    """
    if _opencl_pid is not None and _opencl_pid != os.getpid():
        raise RuntimeError("OpenCL cannot run in a process forked after its parent used it "
                           "(PoCL's threads stay in the parent); start workers with the "
                           "'spawn' or 'forkserver' method instead")
    return _device_runtime(_find_device((device or os.environ.get("VBAO_DEVICE")
                                         or POCL_PLATFORM).lower()))


@lru_cache(maxsize=None)
def _device_runtime(found: cl.Device) -> Runtime:
    global _opencl_pid
    _opencl_pid = os.getpid()
    if "cl_khr_fp64" not in found.extensions:
        raise ValueError(f"OpenCL device {found.name!r} lacks cl_khr_fp64 (double precision)")
    context = cl.Context([found])
    kernels = {kernel.function_name: kernel
               for name in ("coverage.cl", "channel.cl")
               for kernel in cl.Program(context, shipped_file("kernels", name).read_text())
               .build(options=[f"-DTILE={TILE}"]).all_kernels()}
    return Runtime(context, cl.CommandQueue(context), cl.CommandQueue(context), kernels)
