"""New UVs for a mesh that has none (or asks for new ones), from xatlas in a child process of
its own (`new_uvs`), with a time bound: xatlas has no progress callback and can run for hours on
fragmented or non-manifold meshes, and nothing stops it from the outside but its process's end.

The child is the script xatlas_child.py, run by path with this Python (it imports numpy and
xatlas only, not the caller's main module, as multiprocessing's spawn would). While it runs,
`progress("unwrapping", seconds so far, the bound)` is called about every UNWRAP_TICK seconds;
past the bound it is killed and one ValueError says so; an interrupt (Ctrl-C, or SIGTERM and
SIGHUP where the caller turns them into KeyboardInterrupt, as `vbao` does) kills it at once,
and on Linux the kernel ends it when its parent dies in any other way (PR_SET_PDEATHSIG).
"""
from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from ... import settings

UNWRAP_VARIABLE = "VBAO_UNWRAP_SECONDS"  # the environment's bound, seconds
UNWRAP_TICK = 0.25                 # seconds between progress calls
CHILD = Path(__file__).with_name("xatlas_child.py")

StepProgress = Callable[[str, float, float], None]


def new_uvs(vertices: np.ndarray, faces: np.ndarray, size: tuple[int, int], gap: int,
           progress: StepProgress | None = None) -> np.ndarray:
    """Wedge UVs (F, 3, 2) float64 in [0, 1] (u right, v up) from xatlas for vertices (N, 3)
    and faces (F, 3), packed so that charts lie at least `gap` texels apart in a texture of
    size (W, H). ValueError where xatlas fails or runs past $VBAO_UNWRAP_SECONDS
    (`settings.SETTINGS` holds its default)."""
    bound = settings.seconds(UNWRAP_VARIABLE)
    payload = b"".join(np.ascontiguousarray(array, dtype).tobytes() for array, dtype in (
        ([len(vertices), len(faces), *size, gap, os.getpid()], "<i8"), (vertices, "<f4"),
        (faces, "<u4")))
    child = subprocess.Popen([sys.executable, str(CHILD)], stdin=subprocess.PIPE,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    outputs: dict[str, bytes] = {}
    threads = [threading.Thread(target=_fed, args=(child.stdin, payload),
                                daemon=True),
               threading.Thread(target=_drained, args=(child.stdout, outputs, "out"),
                                daemon=True),
               threading.Thread(target=_drained, args=(child.stderr, outputs, "err"),
                                daemon=True)]
    for thread in threads:
        thread.start()
    start = time.monotonic()
    try:
        while child.poll() is None:
            elapsed = time.monotonic() - start
            if elapsed > bound:
                raise ValueError(f"xatlas did not unwrap the mesh's {len(faces)} faces within "
                                 f"{bound:g} s ({UNWRAP_VARIABLE}); give the mesh UVs, clean "
                                 f"or simplify it, or raise {UNWRAP_VARIABLE}")
            if progress is not None:
                progress("unwrapping", elapsed, bound)
            threads[1].join(UNWRAP_TICK)
    finally:
        if child.poll() is None:
            child.kill()
        child.wait()
        for thread in threads[1:]:
            thread.join()          # the pipes reach their end once the child is gone
        for stream in (child.stdin, child.stdout, child.stderr):
            try:
                stream.close()
            except OSError:        # the writer's pipe broke when the child ended
                pass
    if child.returncode != 0:
        lines = outputs.get("err", b"").decode(errors="replace").strip().splitlines()
        raise ValueError(f"xatlas could not unwrap the mesh (exit {child.returncode}"
                         + (f": {lines[-1]}" if lines else "") + ")")
    expected = len(faces) * 6 * 8 + 4 * 8
    if len(outputs.get("out", b"")) != expected:
        raise ValueError(f"xatlas's process gave {len(outputs.get('out', b''))} bytes of UVs "
                         f"where {expected} were due")
    uvs = np.frombuffer(outputs["out"][:len(faces) * 48], "<f8").reshape(len(faces), 3, 2)
    if progress is not None:
        progress("unwrapping", time.monotonic() - start, bound)
    return uvs


def _fed(stream, data: bytes) -> None:
    """Write `data` to the child's stdin, and close it."""
    try:
        stream.write(data)
        stream.close()
    except (BrokenPipeError, ValueError, OSError):  # the child ended (or was killed) first
        pass


def _drained(stream, outputs: dict[str, bytes], name: str) -> None:
    outputs[name] = stream.read()
