"""`vbao bench`: the paper's Table 1 grid, our seconds beside the paper's (a 2008 GPU), and a
scale series of subdivided meshes beside Embree ray casting where Open3D is installed."""
from __future__ import annotations

import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import TextIO

import numpy as np

from .api import PAPER, compute
from .cameras import Cameras
from .mesh import subdivided
from .probe import runtime

RESOLUTIONS = ((640, 480), (1280, 960), (2560, 1920))
VIEWPOINTS = (12, 42, 162, 642)
PAPER_VIEWS = {name: PAPER[name] for name in ("orthographic", "distance")}  # Table 1's eyes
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
                compute(vertices, faces, viewpoints=count, resolution=resolution, device=device,
                        **PAPER_VIEWS)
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


def run_scale_series(vertices: np.ndarray, faces: np.ndarray, levels: list[int], *,
                     viewpoints: int = PAPER["viewpoints"],
                     resolution: tuple[int, int] = PAPER["resolution"],
                     repeats: int = 1, device: str | None = None,
                     out: TextIO = sys.stdout) -> list[dict]:
    """Per midpoint-subdivision level: faces, our warm seconds (best of `repeats` after a first
    run) and the computing process's peak resident memory, each level in a fresh process (its
    ru_maxrss, which counts OpenCL's buffers too); and, where Open3D is importable, the seconds
    its Embree scene takes to cast one ray per pixel of the same cameras (rays built untimed).
    The device is checked here first: a level's process that cannot use it would hide
    DeviceError's line behind its exit status."""
    runtime(device)
    print(f"{viewpoints} views at {resolution[0]}x{resolution[1]}, warm = best of {repeats}; "
          f"each level in a fresh process", file=out)
    print(f"{'level':>5} {'faces':>10} {'ours s':>8} {'peak MiB':>9} {'Embree s':>9} "
          f"{'ahead by':>9}", file=out, flush=True)
    rows = []
    with tempfile.TemporaryDirectory(prefix="vbao-bench-") as folder:
        mesh = Path(folder) / "mesh.npz"
        np.savez(mesh, vertices=vertices, faces=faces)
        for level in levels:
            options = dict(mesh=str(mesh), level=level, viewpoints=viewpoints,
                           resolution=list(resolution), repeats=repeats, device=device)
            done = subprocess.run([sys.executable, "-c", "import sys, json; from vbao_mesh.engine"
                                   ".bench import measure_level; print(json.dumps(measure_level("
                                   "**json.loads(sys.argv[1]))))", json.dumps(options)],
                                  capture_output=True, text=True, check=True)
            row = json.loads(done.stdout.splitlines()[-1])
            rows.append(row)
            embree = row["embree_s"]
            cast = (f"{embree:9.3f} {embree / row['ours_s']:8.1f}x" if embree is not None
                    else f"{'-':>9} {'-':>9}")
            print(f"{level:>5} {row['faces']:>10} {row['ours_s']:8.3f} {row['peak_mib']:9.0f} "
                  f"{cast}", file=out, flush=True)
    return rows


def measure_level(mesh: str, level: int, viewpoints: int, resolution: list[int], repeats: int,
                  device: str | None) -> dict:
    """One row of `run_scale_series`, measured in this (fresh) process."""
    with np.load(mesh) as arrays:
        vertices, faces = subdivided(arrays["vertices"], arrays["faces"], level)
    options = dict(viewpoints=viewpoints, resolution=tuple(resolution), device=device,
                   **PAPER_VIEWS)
    times = []
    for _ in range(1 + repeats):
        result = None      # the peak is one run's: the last result goes before the next run
        began = time.perf_counter()
        result = compute(vertices, faces, **options)
        times.append(time.perf_counter() - began)
    peak = peak_memory_mib()
    return dict(level=level, faces=len(faces), first_s=times[0], ours_s=min(times[1:]),
                peak_mib=peak, embree_s=embree_cast_seconds(vertices, faces, result.cameras())[0])


def embree_cast_seconds(vertices: np.ndarray, faces: np.ndarray,
                        cameras: Cameras) -> tuple[float, float] | tuple[None, None]:
    """Wall and CPU seconds Open3D's Embree scene takes to cast one ray through every pixel
    centre of every camera, perspective or orthographic as the cameras are (each view's rays
    built before its timers start), or (None, None) without Open3D."""
    try:
        import open3d
    except ImportError:
        return None, None
    scene = open3d.t.geometry.RaycastingScene()
    scene.add_triangles(open3d.core.Tensor(vertices.astype(np.float32)),
                        open3d.core.Tensor(faces.astype(np.uint32)))
    width, height = cameras.resolution
    right, up, forward = cameras.frames()
    scale = cameras.scales()
    x = (np.arange(width) + 0.5 - width / 2.0)[None, :, None]
    y = (np.arange(height) + 0.5 - height / 2.0)[:, None, None]
    wall = cpu = 0.0
    for view, eye in enumerate(cameras.eyes):
        offsets = (x / scale[view] * right[view] - y / scale[view] * up[view]).reshape(-1, 3)
        if cameras.orthographic:   # parallel rays from the image plane through the eye
            origins, directions = eye + offsets, np.broadcast_to(forward[view], offsets.shape)
        else:
            origins, directions = np.broadcast_to(eye, offsets.shape), forward[view] + offsets
        rays = open3d.core.Tensor(np.hstack([origins, directions]).astype(np.float32))
        began, began_cpu = time.perf_counter(), time.process_time()
        scene.cast_rays(rays)["primitive_ids"].numpy()
        wall += time.perf_counter() - began
        cpu += time.process_time() - began_cpu
    return wall, cpu
