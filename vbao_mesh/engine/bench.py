"""`vbao bench`: the paper's Table 1 grid, our seconds beside the paper's (a 2008 GPU)."""
from __future__ import annotations

import resource
import sys
import time
from typing import TextIO

import numpy as np

from .api import compute
from .opencl import runtime

RESOLUTIONS = ((640, 480), (1280, 960), (2560, 1920))
VIEWPOINTS = (12, 42, 162, 642)
PAPER_SECONDS = {  # Table 1 of the paper, Lady of Elche, 51,980 polygons
    (640, 480): (6, 8, 16, 53),
    (1280, 960): (7, 15, 39, 166),
    (2560, 1920): (15, 41, 138, 496),
}


def peak_memory_mib() -> float:
    """Peak resident memory of this process so far, in MiB."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def run_table(vertices: np.ndarray, faces: np.ndarray, *, resolutions=RESOLUTIONS,
              viewpoints=VIEWPOINTS, repeats: int = 2, device: str | None = None,
              out: TextIO = sys.stdout) -> list[dict]:
    """Time `compute` per cell (the first run apart, best of `repeats` warm runs); print a table."""
    start = time.perf_counter()
    name = runtime(device).device_name
    print(f"device: {name}", file=out)
    print(f"kernel build (PoCL caches it on disk): {time.perf_counter() - start:.2f} s", file=out)
    print(f"mesh: {len(vertices)} vertices, {len(faces)} faces; warm = best of {repeats}", file=out)
    print(f"{'resolution':>11} {'views':>6} {'first s':>8} {'warm s':>8} {'paper s':>8} "
          f"{'speed-up':>9} {'peak MiB':>9}", file=out)
    rows = []
    for resolution in resolutions:
        for count in viewpoints:
            times = []
            for _ in range(1 + repeats):
                began = time.perf_counter()
                compute(vertices, faces, viewpoints=count, resolution=resolution, device=device)
                times.append(time.perf_counter() - began)
            paper = PAPER_SECONDS.get(tuple(resolution))
            paper_s = paper[VIEWPOINTS.index(count)] if paper and count in VIEWPOINTS else None
            warm = min(times[1:]) if repeats else times[0]
            row = dict(resolution=f"{resolution[0]}x{resolution[1]}", viewpoints=count,
                       first_s=times[0], warm_s=warm, paper_s=paper_s,
                       peak_mib=peak_memory_mib())
            rows.append(row)
            speedup = f"{paper_s / warm:8.0f}x" if paper_s else f"{'-':>9}"
            paper_text = f"{paper_s:8d}" if paper_s else f"{'-':>8}"
            print(f"{row['resolution']:>11} {count:>6} {times[0]:8.3f} {warm:8.3f} {paper_text} "
                  f"{speedup} {row['peak_mib']:9.0f}", file=out, flush=True)
    return rows
