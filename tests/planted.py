"""`vbao` in a process of its own, in an environment of the test's making."""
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
