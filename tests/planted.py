"""`vbao` in a process of its own, in an environment of the test's making, and with a statement
planted into one kernel: an endless loop, a crash. The kernels' source is what vbao hands its
device probe, so the self-test meets the plant as a run does."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest


def environment(**changes: str | None) -> dict[str, str]:
    """This process's environment without any cache setting or VBAO_* variable of its own,
    with `changes` (None removes a variable)."""
    env = {name: value for name, value in os.environ.items()
           if name not in ("POCL_CACHE_DIR", "XDG_CACHE_HOME", "POCL_KERNEL_CACHE")
           and not name.startswith("VBAO_")}
    for name, value in changes.items():
        if value is None:
            env.pop(name, None)
        else:
            env[name] = value
    return env


def vbao(args: list[str], env: dict[str, str], cwd: Path,
         timeout: float = 180) -> subprocess.CompletedProcess:
    """`vbao ARGS` in a process of its own; a run that does not end in `timeout` s fails."""
    try:
        return subprocess.run([sys.executable, "-m", "vbao_mesh", *args], capture_output=True,
                              text=True, env=env, cwd=cwd, timeout=timeout)
    except subprocess.TimeoutExpired:
        pytest.fail(f"vbao {' '.join(args)} hung for {timeout} s", pytrace=False)


PLANTED = '''
import resource
import sys
from pathlib import Path
from vbao_mesh.cli import run
from vbao_mesh.engine import opencl
file, genuine, planted, kernel, marker = sys.argv[1:6]
if planted:
    sources = opencl.kernel_sources()
    assert sources[file].count(genuine) == 1, genuine
    sources[file] = sources[file].replace(genuine, planted + " " + genuine)
    opencl.kernel_sources = lambda: sources


def seen(what, state):
    if what == kernel and state == "running" and marker:
        Path(marker).touch()


opencl.observe_waits(seen)
hard = resource.getrlimit(resource.RLIMIT_CORE)[1]
resource.setrlimit(resource.RLIMIT_CORE, (hard, hard))   # core files as large as may be
sys.exit(run(sys.argv[6:]))
'''

# a statement to plant before the first of each kernel: (kernel file, the statement)
KERNEL_STARTS = {"rasterise_views": ("coverage.cl", "const size_t worker = get_global_id(0);"),
                 "add_block_sums": ("channel.cl", "const uint r = get_global_id(0);"),
                 "weighted_view_sums": ("channel.cl", "const uint v = get_global_id(0);"),
                 "visibility_sums": ("visibility.cl", "const uint o = get_global_id(0);"),
                 "add_texel_views": ("texels.cl", "const size_t t = get_global_id(0);")}


def start_planted(kernel: str, planted: str, args: list[str], env: dict[str, str], cwd: Path,
                  marker: Path | None = None, before: str | None = None) -> subprocess.Popen:
    """`vbao ARGS` with `planted` (if any) put before the first statement of `kernel` (or
    before the statement `before` of its file); `marker` is touched when a wait first sees
    `kernel` run. It allows core files as large as the hard limit lets, into `cwd`."""
    file, genuine = KERNEL_STARTS[kernel]
    return subprocess.Popen([sys.executable, "-c", PLANTED, file, before or genuine, planted,
                             kernel, str(marker or ""), *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                            cwd=cwd)


def cores(folder: Path) -> list[str]:
    """Core files in `folder` (core, core.PID)."""
    return sorted(name for name in os.listdir(folder) if name.split(".")[0] == "core")

