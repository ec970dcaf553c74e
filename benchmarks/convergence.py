"""Time to a converged map, ours against MeshLab's Embree AO (run from the repository root):

    .venv/bin/python benchmarks/convergence.py [--grid full|large|defaults|quick ...]
        [--meshes beast lucy ...] [--subdivide 2 3] [--repeats 1] [--quality 0.04 0.02 0.01]
        [--reference-views 642 ...] [--reference-rays 2048 ...] [--reference-resolution WxH]
        [--extra-rays 1024] [--embree | --embree-only] [--json FILE]
    .venv/bin/python benchmarks/convergence.py --summarise FILE [FILE ...]
    .venv/bin/python benchmarks/convergence.py --levels 1280x960 [--levels-top 4] [--meshes ...]
        [--quality 0.04 0.03 0.02 0.01]

For each mesh (beast, lucy, nefertiti, the bunny and the dragon of ../shared/models, then beast
subdivided `--subdivide` times: 2 gives 1,033,888 faces, 3 gives 4,135,552), moved to its
bounding sphere's centre (MeshLab's float32 rays hit their own faces on a mesh far from the
origin, and our map does not move), in one process, warm (the kernels built and Embree loaded
before any timer):

- with `--embree` (Open3D: .venv-bench), first `compute`'s defaults timed against Embree casting
  a ray through every pixel centre of the same cameras (`--embree-only`: that alone);
- ours: `compute` for a grid of views x resolutions, the vertex map `Result.ao_vertex` with the
  filter's DEFAULT_SMOOTHING passes (what `vbao ao` writes), against the converged map of
  `--reference-views` (default REFERENCE_VIEWS) views at `--reference-resolution` (default
  REFERENCE_RESOLUTION). The sphere's levels are nested, so a setting's views are the
  reference's first ones, and a setting of as many views as the reference differs from it by
  the resolution alone: 2562 reference views leave the 642-view settings a quarter of the
  reference's views, not all;
- ours with `quality=` each of `--quality` at each resolution of the grid from 640x480 up:
  the nested levels, which stop where the error they estimate reaches the target (the level
  reached and that estimate are in the setting);
- MeshLab's `compute_scalar_ambient_occlusion` at a grid of ray counts (and `--extra-rays`),
  its vertex quality through its own percentile clip (DEFAULT_CLIP, as `vbao compare` shows
  it), against the same at `--reference-rays` (default REFERENCE_RAYS) rays.

`--grid`, `--reference-views` and `--reference-rays` take one value for every mesh or one for
each. Per cell: wall and CPU seconds (best of `--repeats`), mean and 99th percentile of |dAO|
over the vertices faces use. Then per mesh the cheapest cell (in CPU seconds) of each method
that reaches mean <= TARGET_MEAN and p99 <= TARGET_P99 and the ratio of their seconds, and the
cheapest of ours that reaches MeshLab's own default (DEFAULT_RAYS rays) error on that mesh, with
its share of MeshLab's time (issue 34's goal: at most a third); `--summarise` prints those again
from the cells `--json` wrote. The machine's load (1-minute average) is printed at the start and
with every cell: only ratios within one run compare. `--grid quick` is a small grid for a first
look; the full grid with `--subdivide 3` takes about an hour on two quiet cores.

`--levels` measures the stopping rule instead (`level_errors`): each level of each mesh at each
resolution given, how far its map moved from the level below's, the error the rule estimates
from that and its error against level `--levels-top`; then for each of `--quality` the views a
quality run stops at and the fewest whose error reaches the target.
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
from vbao_mesh.engine.bench import embree_cast_seconds
from vbao_mesh.engine.cameras import bounding_sphere
from vbao_mesh.engine.levels import (QUALITY_VIEWPOINTS, estimated_error, map_change,
                                     settled)
from vbao_mesh.engine.mesh import subdivided, used_vertices
from vbao_mesh.engine.occlusion import DEFAULT_CLIP
from vbao_mesh.engine.sphere import COUNTS
from vbao_mesh.meshlab.filter_options import DEFAULT_SMOOTHING
from vbao_mesh.meshlab.meshfile import read_arrays
from vbao_mesh.pictures.classic_ao import (DEFAULT_RAYS, clipped_like_ours,
                                           meshlab_ambient_occlusion)

MODELS = Path(__file__).resolve().parents[2] / "shared" / "models"
MESHES = {"beast": "beast.ply", "lucy": "lucy.ply", "nefertiti": "nefertiti.ply",
          "bunny": "bunny.obj", "dragon": "dragon.ply"}
REFERENCE_VIEWS, REFERENCE_RESOLUTION, REFERENCE_RAYS = 642, (2560, 1920), 2048
TARGET_MEAN, TARGET_P99 = 0.02, 0.08
DEFAULTS = "defaults"  # the setting of `compute`'s defaults timed beside Embree's cast
CENTRES = "defaults, pixel centres only"  # the same with subpixel=False
GRIDS = {  # views, resolutions, MeshLab's rays
    "full": ((12, 42, 162, 642), ((320, 240), (640, 480), (1280, 960), (2560, 1920)),
             (16, 32, 64, 128, 256, 512)),
    "large": ((42, 162, 642), ((640, 480), (1280, 960)), (16, 32, 64, 128)),
    "defaults": ((162, 642), ((1280, 960),), (64, 128)),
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


def ours(vertices: np.ndarray, faces: np.ndarray, used: np.ndarray, views: int | None,
         resolution: tuple[int, int], quality: float | None = None,
         reached: list[str] | None = None) -> Callable[[], np.ndarray]:
    """Our vertex map as `vbao ao` writes it, over the used vertices; with quality, what the
    run reached is appended to `reached`."""
    def run() -> np.ndarray:
        result = compute(vertices, faces, viewpoints=views, resolution=resolution,
                         quality=quality)
        if reached is not None:
            reached.append(f"{len(result.viewpoints)} views, estimated error "
                           f"{result.estimated_error[0]:.4f}/{result.estimated_error[1]:.3f}")
        return result.ao_vertex(DEFAULT_SMOOTHING)[used]
    return run


def meshlab(vertices: np.ndarray, faces: np.ndarray, used: np.ndarray,
            rays: int) -> Callable[[], np.ndarray]:
    """MeshLab's vertex AO through its own percentile clip, over the used vertices."""
    return lambda: clipped_like_ours(meshlab_ambient_occlusion(vertices, faces, rays), faces,
                                     DEFAULT_CLIP)[used]


def embree_cells(name: str, vertices: np.ndarray, faces: np.ndarray,
                 repeats: int) -> list[Cell]:
    """`compute`'s defaults timed (best of `repeats`), then Embree casting one ray through every
    pixel centre of the same cameras (benchmarks.md's "Millions of faces"), both printed; where
    the defaults streamed the counts (and so rasterised the views twice), also with the counts
    kept (one pass); then the defaults with `subpixel=False`, the pixel-centre counts that
    Embree's cast finds, without SPEC §3's areas of small faces. Their cells carry no error
    (NaN)."""
    result, wall, cpu = timed(lambda: compute(vertices, faces), repeats)
    width, height = result.cameras().resolution
    streamed = result.pixel_counts is None
    print(f"  vbao defaults ({len(result.viewpoints)} views {width}x{height}"
          f"{', counts streamed' if streamed else ''}): {wall:.2f} s ({cpu:.2f} s CPU), "
          f"load {load():.1f}", flush=True)
    cast = min(embree_cast_seconds(vertices, faces, result.cameras()) for _ in range(repeats))
    if cast[0] is None:
        raise SystemExit("--embree needs Open3D: bash .ci/bench-setup, then "
                         ".venv-bench/bin/python")
    print(f"  Embree, a ray per pixel of those cameras: {cast[0]:.2f} s ({cast[1]:.2f} s CPU), "
          f"load {load():.1f}", flush=True)
    timings = [("vbao", DEFAULTS, (wall, cpu)), ("embree", "a ray per pixel", cast)]
    if streamed:
        kept = timed(lambda: compute(vertices, faces, keep_counts=True), repeats)[1:]
        print(f"  vbao defaults, counts kept (one pass): {kept[0]:.2f} s ({kept[1]:.2f} s CPU), "
              f"load {load():.1f}", flush=True)
        timings.append(("vbao", "defaults, counts kept", kept))
    centres = timed(lambda: compute(vertices, faces, subpixel=False), repeats)[1:]
    print(f"  vbao defaults, pixel centres only (subpixel=False, what Embree's cast finds): "
          f"{centres[0]:.2f} s ({centres[1]:.2f} s CPU), load {load():.1f}", flush=True)
    timings.append(("vbao", CENTRES, centres))
    return [Cell(name, len(faces), method, setting, *seconds, float("nan"), float("nan"), load())
            for method, setting, seconds in timings]


def measure_mesh(name: str, vertices: np.ndarray, faces: np.ndarray, grid: str,
                 repeats: int, qualities: list[float], reference_views: int = REFERENCE_VIEWS,
                 reference_rays: int = REFERENCE_RAYS, extra_rays: tuple[int, ...] = (),
                 embree: bool = False,
                 reference_resolution: tuple[int, int] = REFERENCE_RESOLUTION) -> list[Cell]:
    """Every cell of `grid` (and MeshLab at `extra_rays` fewer than `reference_rays`) for one
    (centred) mesh, printed as it is measured; with `embree`, first `embree_cell`."""
    views, resolutions, rays = GRIDS[grid]
    rays += tuple(count for count in extra_rays
                  if count < reference_rays and count not in rays)
    used = used_vertices(faces, len(vertices))
    print(f"\n{name}: {len(faces):,} faces, grid {grid}; load {load():.1f}", flush=True)
    cells = embree_cells(name, vertices, faces, repeats) if embree else []
    print(f"  converging ({reference_views} views at "
          f"{reference_resolution[0]}x{reference_resolution[1]}, {reference_rays} rays), "
          f"load {load():.1f}", flush=True)
    began = time.perf_counter()
    converged = {"vbao": ours(vertices, faces, used, reference_views, reference_resolution)(),
                 "meshlab": meshlab(vertices, faces, used, reference_rays)()}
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
    for method, setting, run in settings:
        values, wall, cpu = timed(run, repeats)
        cell = Cell(name, len(faces), method, setting, wall, cpu,
                    *map_change(values, converged[method]), load(),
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


def against_embree(cells: list[Cell]) -> None:
    """Our defaults' seconds (and with the counts kept, and with pixel centres only, where
    measured) over Embree's ray per pixel, where `embree_cells` measured them (cells of one
    mesh)."""
    cast = {c.setting: c for c in cells if c.method in ("vbao", "embree")
            and c.setting in (DEFAULTS, "defaults, counts kept", CENTRES, "a ray per pixel")}
    embree = cast.pop("a ray per pixel", None)
    for setting, cell in cast.items() if embree else ():
        print(f"  our {setting} / Embree's ray per pixel of their cameras: "
              f"{cell.seconds / embree.seconds:.2f} wall, "
              f"{cell.cpu_seconds / embree.cpu_seconds:.2f} CPU")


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
    against_embree(cells)
    default = next((c for c in cells if c.setting == f"{DEFAULT_RAYS} rays"), None)
    if default is None:
        return
    match = cheapest(cells, "vbao", default.mean, default.p99)
    print(f"  MeshLab's default ({default.setting}): mean {default.mean:.4f}, p99 "
          f"{default.p99:.4f}, {default.seconds:.2f} s; cheapest vbao as good: "
          + (f"{match.setting}, {match.seconds:.2f} s, {match.seconds / default.seconds:.2f} "
             f"of MeshLab's time ({match.cpu_seconds / default.cpu_seconds:.2f} CPU; goal "
             "<= 0.33)" if match else "none in the grid"))


def level_errors(name: str, vertices: np.ndarray, faces: np.ndarray,
                 resolution: tuple[int, int], top: int, qualities: list[float]) -> list[dict]:
    """The sphere's levels 0 to `top` at one resolution, each rendered at once: per level below
    `top`, how far its vertex map moved from the level below's and to the level above's (what
    `quality=` sees), the error the stopping rule estimates from those moves
    (`levels.estimated_error`) and its error against level `top`, mean and p99, unsmoothed
    (what the stopping rule compares) and with DEFAULT_SMOOTHING passes; then for each of
    `qualities` the views a quality run stops at (`level_stops`). Printed and returned. The
    levels are nested, so level `top` holds the views of those below: the error of the level
    just below it (a quarter of its views) reads low (on the dragon at 64x48, level 3 against
    level 4 by a quarter of its error against level 5)."""
    used = used_vertices(faces, len(vertices))
    results = [compute(vertices, faces, viewpoints=count, resolution=resolution)
               for count in COUNTS[:top + 1]]
    maps = {smooth: [result.ao_vertex(smooth)[used] for result in results]
            for smooth in (0, DEFAULT_SMOOTHING)}
    print(f"\n{name}: {len(faces):,} faces, {resolution[0]}x{resolution[1]}, load {load():.1f}"
          f"\n  level views  moved from below   moved to above    estimated (x error)         "
          f"  error (vs level {top})  error smoothed", flush=True)
    rows, moves, unsmoothed = [], [], maps[0]
    for level, count in enumerate(COUNTS[:top]):
        if level:
            moves.append(map_change(unsmoothed[level], unsmoothed[level - 1]))
        row = dict(mesh=name, faces=len(faces), resolution=list(resolution), level=level,
                   views=count, below=moves[-1] if level else None,
                   above=map_change(unsmoothed[level], unsmoothed[level + 1]),
                   estimate=estimated_error(moves) if level else None,
                   error=map_change(unsmoothed[level], unsmoothed[-1]),
                   smoothed=map_change(maps[DEFAULT_SMOOTHING][level],
                                       maps[DEFAULT_SMOOTHING][-1]))
        rows.append(row)
        times = "" if not level else "({:.2f}/{:.2f})".format(
            *np.divide(row["estimate"], row["error"]))
        print(f"  {level:5} {count:5}  {pair(row['below'])}   {pair(row['above'])}   "
              f"{pair(row['estimate'])} {times:<11}   {pair(row['error'])}   "
              f"{pair(row['smoothed'])}", flush=True)
    for quality in qualities:
        stop, enough = level_stops(rows, quality)
        print(f"  quality {quality:g}: stops at " + (
            "more views than these" if stop is None else
            f"{COUNTS[stop]} views (error {pair(rows[stop]['error'])}, "
            f"{'reached' if settled(rows[stop]['error'], quality) else 'MISSED'})")
            + "; the fewest whose error reaches it: "
            + ("more than these" if enough is None else f"{COUNTS[enough]}"), flush=True)
    return rows


def level_stops(rows: list[dict], quality: float) -> tuple[int | None, int | None]:
    """For rows of `level_errors` (levels 0 up, one mesh and resolution): the level a run with
    `quality` stops at, the first from 1 whose estimate has settled (else QUALITY_VIEWPOINTS'
    level, the cap, where the rows reach it; None where they do not), and the first from 1
    whose true error has settled (None where none has)."""
    def first(key: str) -> int | None:
        return next((row["level"] for row in rows[1:] if settled(row[key], quality)), None)
    stop = first("estimate")
    if stop is None and rows[-1]["views"] == QUALITY_VIEWPOINTS:
        stop = rows[-1]["level"]
    return stop, first("error")


def pair(value: tuple[float, float] | None) -> str:
    """A (mean, p99) pair as the tables print it, or a dash."""
    return "        -      " if value is None else f"{value[0]:.4f} / {value[1]:.3f}"


def centred(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """The vertices moved so that the bounding sphere's centre is the origin."""
    return vertices - bounding_sphere(vertices, faces)[0]


def each_mesh(values: list, meshes: int, option: str) -> list:
    """An option's values, one per mesh: one value for all, or exactly one for each."""
    if len(values) == 1:
        return values * meshes
    if len(values) != meshes:
        raise SystemExit(f"--{option.replace('_', '-')}: one value, or one for each of the "
                         f"{meshes} meshes")
    return values


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--grid", nargs="+", choices=GRIDS, default=["full"],
                        help="one for every mesh, or one for each (in the order measured)")
    parser.add_argument("--meshes", nargs="*", choices=MESHES, default=list(MESHES))
    parser.add_argument("--subdivide", nargs="*", type=int, default=[2, 3], metavar="LEVEL",
                        help="beast subdivided LEVEL times (2: 1 M faces, 3: 4 M)")
    parser.add_argument("--repeats", type=int, default=1, help="best of this many runs a cell")
    parser.add_argument("--quality", nargs="*", type=float, default=[0.04, 0.02, 0.01],
                        help="targets of the nested-levels rows")
    parser.add_argument("--reference-views", nargs="+", type=int, default=[REFERENCE_VIEWS],
                        metavar="N", help="views of our converged map (at "
                        "REFERENCE_RESOLUTION): one for every mesh, or one for each")
    parser.add_argument("--reference-rays", nargs="+", type=int, default=[REFERENCE_RAYS],
                        metavar="N", help="rays of MeshLab's converged map: one for every "
                        "mesh, or one for each")
    parser.add_argument("--reference-resolution", metavar="WxH",
                        default="x".join(map(str, REFERENCE_RESOLUTION)),
                        help="resolution of our converged map")
    parser.add_argument("--extra-rays", nargs="*", type=int, default=[], metavar="N",
                        help="MeshLab also at these rays where fewer than the reference's "
                        "(1024 against 2048 bounds a 1024-ray reference's own error)")
    parser.add_argument("--embree", action="store_true",
                        help="per mesh, time the defaults against Embree casting a ray per "
                        "pixel of their cameras (needs Open3D: .venv-bench)")
    parser.add_argument("--embree-only", action="store_true",
                        help="only that, no converged maps and no grid")
    parser.add_argument("--levels", nargs="*", metavar="WxH",
                        help="only the stopping rule's numbers: the levels of each mesh at "
                        "these resolutions against --levels-top (`level_errors`)")
    parser.add_argument("--levels-top", type=int, default=4, metavar="LEVEL",
                        help="the reference level of --levels (4: 2562 views)")
    parser.add_argument("--json", metavar="FILE", help="write every cell (or level) here")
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
          f"{os.cpu_count()} CPUs; {DEFAULT_SMOOTHING} smoothing passes "
          f"(ours), * = mean <= {TARGET_MEAN} and p99 <= {TARGET_P99}")
    meshes = [(name, MODELS / MESHES[name], 0) for name in args.meshes]
    meshes += [(f"beast x{level}", MODELS / MESHES["beast"], level) for level in args.subdivide]
    if args.levels is not None:
        rows = []
        for name, path, level in meshes:
            vertices, faces = subdivided(*read_arrays(path), level)
            rows += [row for size in args.levels for row in level_errors(
                name, centred(vertices, faces), faces,
                tuple(int(x) for x in size.split("x")), args.levels_top, args.quality)]
        if args.json:
            Path(args.json).write_text(json.dumps(rows, indent=1))
        return
    warm = read_arrays(MODELS / MESHES["beast"])
    compute(*warm, viewpoints=12, resolution=(64, 48))       # the kernels built
    meshlab_ambient_occlusion(*warm, rays=1)                  # Embree loaded
    per_mesh = {option: each_mesh(getattr(args, option), len(meshes), option)
                for option in ("grid", "reference_views", "reference_rays")}
    cells = []
    for index, (name, path, level) in enumerate(meshes):
        vertices, faces = subdivided(*read_arrays(path), level)
        if args.embree_only:
            print(f"\n{name}: {len(faces):,} faces; load {load():.1f}", flush=True)
            measured = embree_cells(name, centred(vertices, faces), faces, args.repeats)
            against_embree(measured)
            cells += measured
            continue
        cells += measure_mesh(name, centred(vertices, faces), faces, per_mesh["grid"][index],
                              args.repeats, args.quality, per_mesh["reference_views"][index],
                              per_mesh["reference_rays"][index], tuple(args.extra_rays),
                              args.embree,
                              tuple(int(x) for x in args.reference_resolution.split("x")))
    print(f"\nload at the end {load():.1f}")
    if args.json:
        Path(args.json).write_text(json.dumps([asdict(cell) for cell in cells], indent=1))


if __name__ == "__main__":
    main()
