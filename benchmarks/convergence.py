"""Time to a converged map, ours against MeshLab's Embree AO (run from the repository root):

    .venv/bin/python benchmarks/convergence.py [--grid full|quick] [--meshes beast lucy ...]
        [--subdivide 2 3] [--repeats 1] [--quality 0.04 0.02 0.01] [--reference-views 642]
        [--json FILE]
    .venv/bin/python benchmarks/convergence.py --summarise FILE [FILE ...]

For each mesh (beast, lucy, nefertiti and the bunny of ../shared/models, then beast subdivided
`--subdivide` times: 2 gives 1,033,888 faces, 3 gives 4,135,552), moved to its bounding sphere's
centre (MeshLab's float32 rays hit their own faces on a mesh far from the origin, and our map does
not move), in one process, warm (the kernels built and Embree loaded before any timer):

- ours: `compute` for a grid of views x resolutions, the vertex map `Result.ao_vertex` with the
  filter's DEFAULT_SMOOTHING passes (what `vbao ao` writes), against the converged map of
  `--reference-views` (default REFERENCE_VIEWS) views at REFERENCE_RESOLUTION. The sphere's
  levels are nested, so a setting's views are the reference's first ones, and a setting of as
  many views as the reference differs from it by the resolution alone: 2562 reference views
  leave the 642-view settings a quarter of the reference's views, not all;
- ours with `quality=` each of `--quality` at each resolution of the grid from 640x480 up:
  the nested levels, which stop where the map moved less than the target (the level reached and
  the move it estimated are in the setting);
- MeshLab's `compute_scalar_ambient_occlusion` at a grid of ray counts, its vertex quality
  through its own percentile clip (DEFAULT_CLIP, as `vbao compare` shows it), against the same
  at REFERENCE_RAYS rays.

Per cell: wall and CPU seconds (best of `--repeats`), mean and 99th percentile of |dAO| over the
vertices faces use. Then per mesh the cheapest cell (in CPU seconds) of each method that reaches mean <= TARGET_MEAN
and p99 <= TARGET_P99 and the ratio of their seconds, and the cheapest of ours that reaches
MeshLab's own default (DEFAULT_RAYS rays) error on that mesh, with its share of MeshLab's time
(issue 34's goal: at most a third); `--summarise` prints those again from the cells `--json`
wrote. The machine's load (1-minute average) is printed at the start
and with every cell: only ratios within one run compare. `--grid quick` is a small grid for a
first look; the full grid with `--subdivide 3` takes about an hour on two cores.
"""
from __future__ import annotations

import argparse
import json
import os
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from vbao_mesh import compute
from vbao_mesh.engine.cameras import bounding_sphere
from vbao_mesh.engine.mesh import subdivided, used_vertices
from vbao_mesh.engine.occlusion import DEFAULT_CLIP
from vbao_mesh.meshlab.filter_options import DEFAULT_SMOOTHING
from vbao_mesh.meshlab.meshfile import read_arrays
from vbao_mesh.pictures.classic_ao import (DEFAULT_RAYS, clipped_like_ours,
                                           meshlab_ambient_occlusion)

MODELS = Path(__file__).resolve().parents[2] / "shared" / "models"
MESHES = {"beast": "beast.ply", "lucy": "lucy.ply", "nefertiti": "nefertiti.ply",
          "bunny": "bunny.obj"}
REFERENCE_VIEWS, REFERENCE_RESOLUTION, REFERENCE_RAYS = 642, (2560, 1920), 2048
TARGET_MEAN, TARGET_P99 = 0.02, 0.08
GRIDS = {  # views, resolutions, MeshLab's rays
    "full": ((12, 42, 162, 642), ((320, 240), (640, 480), (1280, 960), (2560, 1920)),
             (16, 32, 64, 128, 256, 512)),
    "quick": ((42, 162), ((640, 480), (1280, 960)), (32, 64, 128)),
}


@dataclass
class Cell:
    """One setting of one method on one mesh: seconds (wall, CPU) and |dAO| against the
    method's converged map (mean, 99th percentile), with the load when it ran."""

    mesh: str
    faces: int
    method: str     # "vbao" or "meshlab"
    setting: str    # "162 views 1280x960", "quality 0.02 1280x960" or "64 rays"
    seconds: float
    cpu_seconds: float
    mean: float
    p99: float
    load: float
    reached: str = field(default="")  # with quality: the views reached and the move estimated

    def reaches(self, mean: float, p99: float) -> bool:
        return self.mean <= mean and self.p99 <= p99


def load() -> float:
    """The machine's 1-minute load average."""
    return os.getloadavg()[0]


def timed(run: Callable[[], np.ndarray], repeats: int) -> tuple[np.ndarray, float, float]:
    """The vertex map of `run` and its best wall and CPU seconds over `repeats` runs."""
    best = (np.inf, np.inf)
    for _ in range(repeats):
        wall, cpu = time.perf_counter(), time.process_time()
        values = run()
        best = min(best, (time.perf_counter() - wall, time.process_time() - cpu))
    return values, *best


def errors(values: np.ndarray, converged: np.ndarray) -> tuple[float, float]:
    """Mean and 99th percentile of |values - converged|."""
    difference = np.abs(values - converged)
    return float(difference.mean()), float(np.percentile(difference, 99))


def ours(vertices: np.ndarray, faces: np.ndarray, used: np.ndarray, views: int | None,
         resolution: tuple[int, int], quality: float | None = None,
         reached: list[str] | None = None) -> Callable[[], np.ndarray]:
    """Our vertex map as `vbao ao` writes it, over the used vertices; with quality, what the
    run reached is appended to `reached`."""
    def run() -> np.ndarray:
        result = compute(vertices, faces, viewpoints=views, resolution=resolution,
                         quality=quality)
        if reached is not None:
            reached.append(f"{len(result.viewpoints)} views, moved "
                           f"{result.estimated_error[0]:.4f}/{result.estimated_error[1]:.3f}")
        return result.ao_vertex(DEFAULT_SMOOTHING)[used]
    return run


def meshlab(vertices: np.ndarray, faces: np.ndarray, used: np.ndarray,
            rays: int) -> Callable[[], np.ndarray]:
    """MeshLab's vertex AO through its own percentile clip, over the used vertices."""
    return lambda: clipped_like_ours(meshlab_ambient_occlusion(vertices, faces, rays), faces,
                                     DEFAULT_CLIP)[used]


def measure_mesh(name: str, vertices: np.ndarray, faces: np.ndarray, grid: str,
                 repeats: int, qualities: list[float],
                 reference_views: int = REFERENCE_VIEWS) -> list[Cell]:
    """Every cell of `grid` for one (centred) mesh, printed as it is measured."""
    views, resolutions, rays = GRIDS[grid]
    used = used_vertices(faces, len(vertices))
    print(f"\n{name}: {len(faces):,} faces; converging "
          f"({reference_views} views at {REFERENCE_RESOLUTION[0]}x{REFERENCE_RESOLUTION[1]}, "
          f"{REFERENCE_RAYS} rays), load {load():.1f}", flush=True)
    began = time.perf_counter()
    converged = {"vbao": ours(vertices, faces, used, reference_views, REFERENCE_RESOLUTION)(),
                 "meshlab": meshlab(vertices, faces, used, REFERENCE_RAYS)()}
    print(f"  (converged maps: {time.perf_counter() - began:.0f} s)")
    print(f"  {'method':<8} {'setting':<22} {'wall s':>8} {'CPU s':>8} {'mean':>7} "
          f"{'p99':>7} {'load':>5}")
    settings = [("vbao", f"{count} views {width}x{height}",
                 ours(vertices, faces, used, count, (width, height)))
                for count in views for width, height in resolutions]
    reached: list[str] = []
    settings += [("vbao", f"quality {quality:g} {width}x{height}",
                  ours(vertices, faces, used, None, (width, height), quality, reached))
                 for quality in qualities for width, height in resolutions if width >= 640]
    settings += [("meshlab", f"{count} rays", meshlab(vertices, faces, used, count))
                 for count in rays]
    cells = []
    for method, setting, run in settings:
        values, wall, cpu = timed(run, repeats)
        cell = Cell(name, len(faces), method, setting, wall, cpu,
                    *errors(values, converged[method]), load(),
                    reached[-1] if setting.startswith("quality") else "")
        cells.append(cell)
        mark = " *" if cell.reaches(TARGET_MEAN, TARGET_P99) else ""
        print(f"  {method:<8} {setting:<22} {wall:8.2f} {cpu:8.2f} {cell.mean:7.4f} "
              f"{cell.p99:7.4f} {cell.load:5.1f}{mark:<2} {cell.reached}", flush=True)
    summarise(cells)
    return cells


def cheapest(cells: list[Cell], method: str, mean: float, p99: float) -> Cell | None:
    """The cell of `method` of fewest CPU seconds that reaches both errors, or None. CPU
    seconds, not wall: on a shared machine the wall clock of a cell swings with the other jobs
    by several times, its CPU seconds by a few tens of percent (both methods use every core)."""
    reaching = [c for c in cells if c.method == method and c.reaches(mean, p99)]
    return min(reaching, key=lambda c: c.cpu_seconds, default=None)


def summarise(cells: list[Cell]) -> None:
    """The cheapest settings that reach the target, and MeshLab's default error, and ratios."""
    target = (TARGET_MEAN, TARGET_P99)
    found = {method: cheapest(cells, method, *target) for method in ("vbao", "meshlab")}
    for method, cell in found.items():
        print(f"  cheapest {method} with mean <= {TARGET_MEAN} and p99 <= {TARGET_P99}: "
              + (f"{cell.setting}, {cell.seconds:.2f} s ({cell.cpu_seconds:.2f} s CPU)" if cell
                 else "none in the grid"))
    if all(found.values()):
        print(f"  ours / MeshLab's time at that error: "
              f"{found['vbao'].seconds / found['meshlab'].seconds:.2f} wall, "
              f"{found['vbao'].cpu_seconds / found['meshlab'].cpu_seconds:.2f} CPU")
    default = next((c for c in cells if c.setting == f"{DEFAULT_RAYS} rays"), None)
    if default is None:
        return
    match = cheapest(cells, "vbao", default.mean, default.p99)
    print(f"  MeshLab's default ({default.setting}): mean {default.mean:.4f}, p99 "
          f"{default.p99:.4f}, {default.seconds:.2f} s; cheapest vbao as good: "
          + (f"{match.setting}, {match.seconds:.2f} s, {match.seconds / default.seconds:.2f} "
             f"of MeshLab's time ({match.cpu_seconds / default.cpu_seconds:.2f} CPU; goal "
             "<= 0.33)" if match else "none in the grid"))


def centred(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """The vertices moved so that the bounding sphere's centre is the origin."""
    return vertices - bounding_sphere(vertices, faces)[0]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--grid", choices=GRIDS, default="full")
    parser.add_argument("--meshes", nargs="*", choices=MESHES, default=list(MESHES))
    parser.add_argument("--subdivide", nargs="*", type=int, default=[2, 3], metavar="LEVEL",
                        help="beast subdivided LEVEL times (2: 1 M faces, 3: 4 M)")
    parser.add_argument("--repeats", type=int, default=1, help="best of this many runs a cell")
    parser.add_argument("--quality", nargs="*", type=float, default=[0.04, 0.02, 0.01],
                        help="targets of the nested-levels rows")
    parser.add_argument("--reference-views", type=int, default=REFERENCE_VIEWS, metavar="N",
                        help="views of our converged map (at REFERENCE_RESOLUTION)")
    parser.add_argument("--json", metavar="FILE", help="write every cell here")
    parser.add_argument("--summarise", nargs="+", metavar="FILE",
                        help="only summarise the cells of these --json files, mesh by mesh")
    args = parser.parse_args()
    if args.summarise:
        saved = [Cell(**cell) for path in args.summarise for cell in json.loads(
            Path(path).read_text())]
        for name in dict.fromkeys(cell.mesh for cell in saved):
            print(f"{name}:")
            summarise([cell for cell in saved if cell.mesh == name])
        return
    print(f"load {' '.join(f'{x:.1f}' for x in os.getloadavg())} (1, 5, 15 min), "
          f"{os.cpu_count()} CPUs; grid {args.grid}; {DEFAULT_SMOOTHING} smoothing passes "
          f"(ours), * = mean <= {TARGET_MEAN} and p99 <= {TARGET_P99}")
    meshes = [(name, MODELS / MESHES[name], 0) for name in args.meshes]
    meshes += [(f"beast x{level}", MODELS / MESHES["beast"], level) for level in args.subdivide]
    warm = read_arrays(MODELS / MESHES["beast"])
    compute(*warm, viewpoints=12, resolution=(64, 48))       # the kernels built
    meshlab_ambient_occlusion(*warm, rays=1)                  # Embree loaded
    cells = []
    for name, path, level in meshes:
        vertices, faces = subdivided(*read_arrays(path), level)
        cells += measure_mesh(name, centred(vertices, faces), faces, args.grid, args.repeats,
                              args.quality, args.reference_views)
    print(f"\nload at the end {load():.1f}")
    if args.json:
        Path(args.json).write_text(json.dumps([asdict(cell) for cell in cells], indent=1))


if __name__ == "__main__":
    main()
