"""Same-run comparison of source trees: `compute` of one mesh timed for each tree in turn, each
run in a fresh process, the trees interleaved, so that the machine's swings touch them alike.

    .venv/bin/python benchmarks/same_run.py MESH TREE [TREE ...] [--subdivide L] [--rounds N]
                                            [--device NAME] [--viewpoints 162] [--resolution WxH]
                                            [--counts] [--keep-counts {none,true,false}]
                                            [--view-measures]

Each TREE is a checkout (a `git worktree add` of another commit, say); its package and its
kernels/*.cl are used, whatever this venv has installed. Prints, per tree, each round's warm
seconds (the best of a second and third compute in that process; the first builds the kernels)
with its CPU seconds (and of those, the system's: page faults, threads) and the machine's load
(1-minute average) as it ended. `--counts` times the rasteriser alone instead: the kept counts
of the views (`--viewpoints 32` is one batch of views, one launch of the kernel), no channel.
`--keep-counts` is compute's (none: its default; true: the stacked counts, `Result.counts()`,
asked for too); a compute's time is that of its map (`ao_face`), or with `--view-measures` of
its map and `vmi` (a streamed run's second pass, where the result makes it when first read).
Each row ends with the process's peak resident memory (ru_maxrss).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

RUN_ONE = r"""
import json, resource, sys, time
from pathlib import Path
tree, mesh, level, device, views, width, height, counts_only, keep, measures = sys.argv[1:11]
keep_counts = {"none": None, "true": True, "false": False}[keep]
sys.path.insert(0, tree)
import vbao_mesh.engine.opencl as opencl
opencl.shipped_file = lambda folder, name: Path(tree) / folder / name
from vbao_mesh import compute
from vbao_mesh.engine.cameras import Cameras, bounding_sphere
from vbao_mesh.engine.mesh import subdivided
from vbao_mesh.engine.raster import Rasteriser
from vbao_mesh.engine.sphere import COUNTS, viewpoint_directions
from vbao_mesh.meshlab.meshfile import read_arrays
vertices, faces = read_arrays(mesh)
vertices, faces = subdivided(vertices, faces, int(level))
resolution = (int(width), int(height))
if counts_only == "1":
    centre, radius = bounding_sphere(vertices, faces)
    level = next(n for n in COUNTS if n >= int(views))
    directions = viewpoint_directions(level)[:int(views)]     # nested: the first views of all
    cameras = Cameras.around(centre, radius, directions, 3.0, resolution)
    rasteriser = Rasteriser(vertices, faces, cameras, device or None)
best = None
for run in range(3):
    wall, cpu = time.perf_counter(), time.process_time()
    system = resource.getrusage(resource.RUSAGE_SELF).ru_stime
    if counts_only == "1":
        rasteriser.counts()
        used = rasteriser.rt.device_name
    else:
        result = compute(vertices, faces, viewpoints=int(views), resolution=resolution,
                         device=device or None, keep_counts=keep_counts)
        result.ao_face if measures == "0" else result.vmi
        if keep_counts:
            result.counts()
        used = result.device
        del result
    took = (time.perf_counter() - wall, time.process_time() - cpu,
            resource.getrusage(resource.RUSAGE_SELF).ru_stime - system)
    if run and (best is None or took[0] < best[0]):
        best = took
print(json.dumps(dict(faces=len(faces), wall=best[0], cpu=best[1], system=best[2], device=used,
                      rss=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)))
"""


def trees_parser(description: str, rounds: int) -> argparse.ArgumentParser:
    """The arguments of a comparison of source trees: MESH TREE [TREE ...] [--subdivide L]
    [--rounds N] [--viewpoints V] [--resolution WxH]."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("mesh")
    parser.add_argument("trees", nargs="+")
    parser.add_argument("--subdivide", type=int, default=0)
    parser.add_argument("--rounds", type=int, default=rounds)
    parser.add_argument("--viewpoints", type=int, default=162)
    parser.add_argument("--resolution", default="1280x960")
    return parser


def main() -> int:
    parser = trees_parser(__doc__.splitlines()[0], rounds=2)
    parser.add_argument("--device", default="")
    parser.add_argument("--counts", action="store_true",
                        help="time the rasteriser's counts of the views alone, not compute")
    parser.add_argument("--keep-counts", choices=("none", "true", "false"), default="none",
                        help="compute's keep_counts (none: its default)")
    parser.add_argument("--view-measures", action="store_true",
                        help="time compute and the first read of its view measures (vmi)")
    args = parser.parse_args()
    width, height = args.resolution.split("x")
    for round_number in range(args.rounds):
        for tree in args.trees:
            done = subprocess.run([sys.executable, "-c", RUN_ONE, tree, args.mesh,
                                   str(args.subdivide), args.device, str(args.viewpoints),
                                   width, height, str(int(args.counts)), args.keep_counts,
                                   str(int(args.view_measures))],
                                  capture_output=True, text=True)
            if done.returncode:
                print(f"round {round_number + 1} {tree}: failed: {done.stderr.strip()}")
                continue
            row = json.loads(done.stdout.splitlines()[-1])
            print(f"round {round_number + 1} {tree}: {row['faces']} faces, {row['wall']:.3f} s "
                  f"wall ({row['cpu']:.2f} s CPU, {row['system']:.2f} in the system) on "
                  f"{row['device']}, load "
                  f"{os.getloadavg()[0]:.1f}, peak RSS {row['rss']:,.0f} MiB", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
