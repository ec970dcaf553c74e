"""Where the time of a run goes, stage by stage (run from the repository root, Linux only):

    .venv/bin/python benchmarks/stages.py MESH [--subdivide L] [--viewpoints 162]
        [--resolution 1280x960] [--runs 2] [--inlined] [--counts]

Runs `compute` of MESH `--runs` times (warm: a first small run builds the kernels) in a child
process under `perf record` (Linux perf, CPU-clock samples of that process's threads alone, so
the other jobs on the machine do not enter the shares), with kernels/coverage.cl rebuilt so that
each stage named in STAGES is a function of its own (noinline; the shipped kernels inline
everything into one function, where perf cannot tell the stages apart). Prints each stage's
share of the samples of the computing runs and its CPU time in ns per pixel (views x W x H) and
per face-view, grouped as the kernel's stages (setup, coarse and fine rasterisation, counting),
the channel's sums (kernels/channel.cl and numpy), copies, and the rest (Python, scipy, the
driver). The counts are the same either way (the stages compute what they did), and the child
prints its wall and CPU seconds per run; `--inlined` runs the shipped kernels instead, to see
what the calls cost. `--counts` profiles the rasteriser's kept counts of the views alone (as
`same_run.py --counts`: the first views of the sphere's smallest level that has as many), no
channel.
"""
from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import tempfile
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# kernel functions made noinline, and the stage each stands for
STAGES = {
    "project_vertices": "setup: vertex projection",
    "setup_faces": "setup: faces (corners, boxes, depth planes, small faces' samples)",
    "rasterise_lanes": "rasterise: small faces' keys, sub-pixel candidates kept",
    "mark_tiles": "rasterise: coarse (tiles a box touches)",
    "fine_rasterise": "rasterise: fine (4x4 blocks of large faces)",
    "test_candidates": "rasterise: sub-pixel faces' visibility",
    "resolve_tiles": "count: keys to per-face counts",
    "compact_counts": "count: non-zeros in face order",
    "weighted_sums": "count: view sums (second pass)",
}
WALK = "rasterise_views"        # what is left in the kernel's own function: the walk loop
CHILD = r"""
import json, sys, time
from pathlib import Path
variant, mesh, level, views, width, height, runs, counts_only = sys.argv[1:9]
import vbao_mesh.engine.opencl as opencl
if variant:
    shipped = opencl.kernel_sources
    opencl.kernel_sources = lambda: {**shipped(), "coverage.cl": Path(variant).read_text()}
from vbao_mesh import compute
from vbao_mesh.engine.mesh import subdivided
from vbao_mesh.engine.cameras import Cameras, bounding_sphere
from vbao_mesh.engine.raster import Rasteriser
from vbao_mesh.engine.sphere import COUNTS, viewpoint_directions
from vbao_mesh.meshlab.meshfile import read_arrays
vertices, faces = subdivided(*read_arrays(mesh), int(level))
if counts_only == "1":
    centre, radius = bounding_sphere(vertices, faces)
    level = next(n for n in COUNTS if n >= int(views))
    cameras = Cameras.around(centre, radius, viewpoint_directions(level)[:int(views)], 3.0,
                             (int(width), int(height)))
    rasteriser = Rasteriser(vertices, faces, cameras)
    rasteriser.counts()
    run = lambda: (rasteriser.counts(), rasteriser.rt.device_name)[1]
else:
    compute(vertices, faces, viewpoints=12, resolution=(64, 48))
    run = lambda: compute(vertices, faces, viewpoints=int(views),
                          resolution=(int(width), int(height))).device
print(json.dumps(dict(began=time.monotonic())), flush=True)
for _ in range(int(runs)):
    wall, cpu = time.perf_counter(), time.process_time()
    device = run()
    print(json.dumps(dict(faces=len(faces), wall=time.perf_counter() - wall,
                          cpu=time.process_time() - cpu, device=device)), flush=True)
"""


def noinline_variant(source: str) -> str:
    """coverage.cl with each function of STAGES defined noinline instead of INLINE."""
    for name in STAGES:
        pattern = rf"^INLINE(\s+\w+\s+{name}\()"
        if not re.search(pattern, source, flags=re.MULTILINE):
            print(f"(no INLINE function {name} in coverage.cl: left out)", file=sys.stderr)
        source = re.sub(pattern, r"static __attribute__((noinline))\1", source,
                        flags=re.MULTILINE)
    return source


def group(dso: str, symbol: str) -> str:
    """The stage or part of the run that one sample's DSO and symbol stand for."""
    if dso == "rasterise_views.so":
        name = symbol.removeprefix("_pocl_kernel_").removesuffix("_workgroup")
        return STAGES.get(name, f"rasterise: the walk over the faces ({WALK})")
    if dso in ("add_block_sums.so", "weighted_view_sums.so"):
        return "sums: channel.cl kernels"
    if dso.startswith("_multiarray_umath") or "openblas" in dso:
        return "sums and maps: numpy"
    if "memmove" in symbol or "memcpy" in symbol or "memset" in symbol:
        return "copies and fills (libc)"
    if dso == "[kernel.kallsyms]":
        return "operating system (page faults, threads)"
    if dso.startswith("libpython") or dso.startswith("python"):
        return "Python"
    return f"other: {dso}"


def samples(data: Path, after: float) -> dict[str, int]:
    """Samples per group, from `perf script` of data, those taken after `after` (CLOCK_MONOTONIC
    seconds: the end of the warm-up)."""
    script = subprocess.run(["perf", "script", "-i", str(data), "-F", "time,ip,sym,dso", "--ns"],
                            capture_output=True, text=True, check=True).stdout
    counted: dict[str, int] = defaultdict(int)
    for line in script.splitlines():
        found = re.match(r"\s*(\d+\.\d+):\s+(.*?)\s+\((.*)\)\s*$", line)
        if found and float(found.group(1)) >= after:
            symbol = re.sub(r"\+0x[0-9a-f]+$", "", found.group(2).split(maxsplit=1)[-1])
            counted[group(Path(found.group(3)).name, symbol)] += 1
    return counted


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("mesh")
    parser.add_argument("--subdivide", type=int, default=0)
    parser.add_argument("--viewpoints", type=int, default=162)
    parser.add_argument("--resolution", default="1280x960")
    parser.add_argument("--runs", type=int, default=2)
    parser.add_argument("--inlined", action="store_true")
    parser.add_argument("--counts", action="store_true",
                        help="profile the rasteriser's counts of the views alone, not compute")
    args = parser.parse_args()
    width, height = (int(side) for side in args.resolution.lower().split("x"))
    with tempfile.TemporaryDirectory(prefix="vbao-stages-") as folder:
        variant = ""
        if not args.inlined:
            variant = str(Path(folder) / "coverage.cl")
            Path(variant).write_text(noinline_variant((ROOT / "kernels" / "coverage.cl")
                                                      .read_text()))
        data = Path(folder) / "perf.data"
        child = subprocess.run(
            ["perf", "record", "-q", "-k", "CLOCK_MONOTONIC", "-F", "4000", "-o", str(data),
             "--", sys.executable, "-c",
             CHILD, variant, args.mesh, str(args.subdivide), str(args.viewpoints), str(width),
             str(height), str(args.runs), str(int(args.counts))],
            capture_output=True, text=True, check=True)
        lines = [json.loads(line) for line in child.stdout.splitlines() if line.startswith("{")]
        counted, runs = samples(data, after=lines[0]["began"]), lines[1:]
    print(f"{Path(args.mesh).name} x{args.subdivide}: {runs[0]['faces']:,} faces, "
          f"{args.viewpoints} views at {width}x{height}; {runs[0]['device']}")
    for run in runs:
        print(f"  run: {run['wall']:.3f} s wall, {run['cpu']:.3f} s CPU")
    total = sum(counted.values())
    cpu = sum(run["cpu"] for run in runs) / len(runs)
    pixels, face_views = args.viewpoints * width * height, args.viewpoints * runs[0]["faces"]
    print(f"  {'share':>6} {'CPU ms':>8} {'ns/pixel':>9} {'ns/face-view':>13}  stage "
          f"(CPU per run, from {total} samples of {len(runs)} runs)")
    rest = 0
    for name, count in sorted(counted.items(), key=lambda item: -item[1]):
        if count / total < 0.005 and name.startswith("other"):
            rest += count
            continue
        seconds = count / total * cpu
        print(f"  {count / total:6.1%} {seconds * 1e3:8.1f} {seconds / pixels * 1e9:9.3f} "
              f"{seconds / face_views * 1e9:13.2f}  {name}")
    print(f"  {rest / total:6.1%} {'':>8} {'':>9} {'':>13}  other libraries, each under 0.5 %")


if __name__ == "__main__":
    main()
