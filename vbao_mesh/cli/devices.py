"""`vbao devices`: every OpenCL platform and device, its double precision, the self-test's
outcome (cached, or measured in this run) and which one a run uses; and the default device
that `vbao --version` names."""
from __future__ import annotations

import argparse
import sys

from ..engine.opencl import all_devices, device_name
from ..engine.probe import checked, runtime
from .errors import EXIT_INPUT, EXIT_OK


def add_parsers(commands: argparse._SubParsersAction) -> None:
    listing = commands.add_parser(
        "devices",
        description="List every OpenCL platform and device: its version, double precision, "
                    "the outcome of vbao's known-answer self-test (cached, or measured now), "
                    "and the default device (the newest PoCL that passes, or the first match "
                    "of VBAO_DEVICE). Exit 2 where no device can be used.")
    listing.set_defaults(run=run)


def default_device() -> tuple[str | None, str | None]:
    """The name of the device a run uses and None, or None and why there is none (no device
    passes, or the kernel cache folder cannot be used)."""
    try:
        return runtime().device_name, None
    except ValueError as error:
        return None, str(error)


def default_device_line() -> str:
    """'OpenCL device: NAME' of the device a run uses, or why there is none."""
    default, problem = default_device()
    return f"OpenCL device: {default}" if default else f"no usable OpenCL device: {problem}"


def run(args: argparse.Namespace) -> int:
    default, problem = default_device()
    platform = None
    for device in all_devices():
        if device.platform != platform:
            platform = device.platform
            print(f"platform {platform.name}: {platform.version}")
        found = checked(device)
        fp64 = "yes" if "cl_khr_fp64" in device.extensions else "no"
        outcome = "passed" if found.runtime is not None else f"failed: {found.failure}"
        outcome += " (cached)" if found.cached else " (measured)"
        mark = "  [default]" if device_name(device) == default else ""
        print(f"  device {device.name}: {device.version}, driver {device.driver_version}; "
              f"double precision {fp64}; self-test {outcome}{mark}")
    if default is None:
        print(f"vbao: error: {problem}", file=sys.stderr)
        return EXIT_INPUT
    print(f"default: {default}")
    return EXIT_OK
