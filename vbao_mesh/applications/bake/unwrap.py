"""New UVs for a mesh that has none (or asks for new ones), from xatlas in a child process of
its own (`new_uvs`), with a time bound: xatlas has no progress callback and can run for hours on
fragmented or non-manifold meshes, and nothing stops it from the outside but its process's end.

xatlas can fold a chart over itself (on the bundled dragon decimated to 1,000 faces at 256 x 256,
two faces of one chart hold 2 of 28,000 texel centres): the faces whose UV triangles share a
texel centre at the bake's size are then cut out, each into a chart of its own (a triangle
alone cannot fold), and xatlas packs the charts of that run again, their shapes kept, in one
atlas; up to UNWRAP_ROUNDS runs in all, the cut faces gathered from run to run.

The child is the script xatlas_child.py, run by path with this Python (it imports numpy and
xatlas only, not the caller's main module, as multiprocessing's spawn would). While it runs,
`progress("unwrapping", seconds so far, the bound)` is called about every UNWRAP_TICK seconds;
past the bound (all runs together) it is killed, and one ValueError says so where no run has
finished; an interrupt (Ctrl-C, or SIGTERM and SIGHUP where the caller turns them into
KeyboardInterrupt, as `vbao` does) kills it at once, and on Linux the kernel ends it when its
parent dies in any other way (PR_SET_PDEATHSIG).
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
from .uv import TexelMap

UNWRAP_VARIABLE = "VBAO_UNWRAP_SECONDS"  # the environment's bound, seconds
UNWRAP_TICK = 0.25                 # seconds between progress calls
UNWRAP_ROUNDS = 4                  # xatlas runs at most: the first and the repacks
CHILD = Path(__file__).with_name("xatlas_child.py")

StepProgress = Callable[[str, float, float], None]


class _PastBound(Exception):
    """xatlas's process ran past the time bound and was killed."""


def new_uvs(vertices: np.ndarray, faces: np.ndarray, size: tuple[int, int], gap: int,
            progress: StepProgress | None = None) -> tuple[np.ndarray, TexelMap]:
    """Wedge UVs (F, 3, 2) float64 in [0, 1] (u right, v up) from xatlas for vertices (N, 3)
    and faces (F, 3), packed so that charts lie at least `gap` texels apart in a texture of
    size (W, H), and their TexelMap at that size. Faces that share a texel centre at that size
    are cut into charts of their own and the charts packed again, up to UNWRAP_ROUNDS runs;
    the UVs of the last run that ended within $VBAO_UNWRAP_SECONDS (`settings.SETTINGS` holds
    its default) and did not fail are returned, with any overlap that remains (their TexelMap
    reports it). ValueError where xatlas's first run fails or does not end within the bound."""
    bound = settings.seconds(UNWRAP_VARIABLE)
    start = time.monotonic()
    cut = np.zeros(len(faces), bool)
    uvs = np.zeros((len(faces), 3, 2))
    for _ in range(UNWRAP_ROUNDS):
        try:
            uvs = _unwrapped(vertices, faces, cut, uvs, size, gap, start, bound, progress)
        except (_PastBound, ValueError) as error:
            if cut.any():
                break              # a repack past the bound or failed: the last run's UVs stand
            if isinstance(error, _PastBound):
                raise ValueError(f"xatlas did not unwrap the mesh's {len(faces)} faces within "
                                 f"{bound:g} s ({UNWRAP_VARIABLE}); give the mesh UVs, clean "
                                 f"or simplify it, or raise {UNWRAP_VARIABLE}") from None
            raise
        texels = TexelMap.of(uvs, size)
        shared = sharing_faces(texels, uvs, size)
        if not (shared & ~cut).any():  # none, or only faces alone in their charts already
            break
        cut |= shared
    if progress is not None:
        progress("unwrapping", min(time.monotonic() - start, bound), bound)
    return uvs, texels


def sharing_faces(texels: TexelMap, uvs: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """(F,) bool: the faces that hold a texel centre some other face holds too, of wedge UVs
    (F, 3, 2) whose map at `size` is `texels`: the lowest and the highest face index of each
    such texel (a third face of one texel shows in the next map)."""
    shared = np.zeros(len(uvs), bool)
    twice = texels.claims > 1
    if twice.any():
        shared[texels.owner[twice]] = True
        shared[len(uvs) - 1 - TexelMap.of(uvs[::-1], size).owner[twice]] = True
    return shared


def _unwrapped(vertices: np.ndarray, faces: np.ndarray, cut: np.ndarray, uvs: np.ndarray,
               size: tuple[int, int], gap: int, start: float, bound: float,
               progress: StepProgress | None) -> np.ndarray:
    """One run of the child: wedge UVs (F, 3, 2), where some face is `cut` (F,) bool the
    charts of the last run's `uvs` (F, 3, 2) packed again with those faces in charts of their
    own; _PastBound once `start` + `bound` (time.monotonic seconds) has passed."""
    payload = b"".join(np.ascontiguousarray(array, dtype).tobytes() for array, dtype in (
        ([len(vertices), len(faces), *size, gap, os.getpid()], "<i8"), (vertices, "<f4"),
        (faces, "<u4"), (cut, "u1"), (uvs if cut.any() else [], "<f8")))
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
    try:
        while child.poll() is None:
            elapsed = time.monotonic() - start
            if elapsed > bound:
                raise _PastBound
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
    return np.frombuffer(outputs["out"][:len(faces) * 48], "<f8").reshape(len(faces), 3, 2)


def _fed(stream, data: bytes) -> None:
    """Write `data` to the child's stdin, and close it."""
    try:
        stream.write(data)
        stream.close()
    except (BrokenPipeError, ValueError, OSError):  # the child ended (or was killed) first
        pass


def _drained(stream, outputs: dict[str, bytes], name: str) -> None:
    outputs[name] = stream.read()
