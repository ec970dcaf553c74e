"""Settings read from the environment: every VBAO_* variable vbao reads is one of `SETTINGS`,
read and checked the same way wherever it is used, and `check_environment` checks them all
(every command does so first, `vbao --version` included)."""
from __future__ import annotations

import math
import os
import threading
from dataclasses import dataclass

# The largest bound in seconds, about 11.6 days: below threading.TIMEOUT_MAX, below what
# poll() takes as whole milliseconds in a C int (24.8 days), and a 32-bit time_t counts past
# now plus this for years yet.
MAX_SECONDS = min(1e6, threading.TIMEOUT_MAX)


@dataclass(frozen=True)
class Setting:
    """A variable of the environment: what it sets, and, for a bound in seconds, its default
    (unset or empty: the default; a text setting, unset or empty: None)."""

    what: str
    seconds: bool = False
    default: float | None = None


SETTINGS = {
    "VBAO_DEVICE": Setting("part of the name of the OpenCL device a run uses, as `vbao devices` "
                           "prints it"),
    "VBAO_BUILD_SECONDS": Setting("how long a device's probe may take to build its kernels "
                                  "(PoCL compiles each at its first launch) and run the "
                                  "self-test's host side", True, 300.0),
    "VBAO_SELF_TEST_SECONDS": Setting("how long the self-test's kernels may run in all",
                                      True, 30.0),
    "VBAO_KERNEL_SECONDS": Setting("how long one kernel of a run may run", True, 600.0),
    "VBAO_SCHEDULER_TIMEOUT": Setting("how long each contact with an existing Dask scheduler "
                                      "may take", True, 10.0),
    "VBAO_UNWRAP_SECONDS": Setting("how long xatlas may take to unwrap a mesh for a bake "
                                   "(beast, 64,618 faces: about 35 s)", True, 600.0),
}


def seconds(variable: str) -> float:
    """The bound in seconds that $`variable` holds, greater than 0 and at most MAX_SECONDS;
    its default where it is unset or empty; ValueError naming it and the range otherwise."""
    setting = SETTINGS[variable]
    assert setting.seconds and setting.default is not None
    text = os.environ.get(variable, "")
    if not text:
        return setting.default
    try:
        number = float(text)
    except ValueError:
        number = math.nan
    if not 0 < number <= MAX_SECONDS:   # NaN fails too
        raise ValueError(f"{variable}={text!r}: expected a number of seconds greater than 0 "
                         f"and at most {MAX_SECONDS:.0f}")
    return number


def text(variable: str) -> str | None:
    """The text $`variable` holds, None where it is unset or empty."""
    assert not SETTINGS[variable].seconds
    return os.environ.get(variable) or None


def check_environment() -> None:
    """ValueError, one line naming the variable and what it accepts, for the first setting
    whose value cannot be used."""
    for variable, setting in SETTINGS.items():
        if setting.seconds:
            seconds(variable)
