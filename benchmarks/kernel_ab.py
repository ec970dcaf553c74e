"""Kernels against each other in one process: each tree's kernels/coverage.cl built into one
Rasteriser of this checkout, their counts of the views interleaved run by run, and the counts
checked equal, bit for bit.

    .venv/bin/python benchmarks/kernel_ab.py MESH TREE [TREE ...] [--subdivide L]
        [--viewpoints 162] [--resolution 1280x960] [--rounds 20] [--perspective]

A TREE is a checkout (a `git worktree add` of another commit); only its coverage.cl is used, so
the trees must agree with this checkout's host code (arguments, buffers, key layout). The views
are the first `--viewpoints` of the sphere's smallest level that has as many, orthographic
unless `--perspective` (as `compute`; `same_run.py --counts` looks through perspective cameras).
Each round runs every tree once, the order rotated round by round, so that the machine's swings
(a shared machine moves by a third from one second to the next) touch the trees alike and each
round is a pair. Prints, per tree, its CPU seconds summed over the rounds and the median of its
per-round ratios to the first tree, with their quartiles, and the load.
"""
from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np

from vbao_mesh.engine import opencl
from vbao_mesh.engine.cameras import Cameras, bounding_sphere
from vbao_mesh.engine.mesh import subdivided
from vbao_mesh.engine.raster import Rasteriser
from vbao_mesh.engine.sphere import COUNTS, viewpoint_directions
from vbao_mesh.meshlab.meshfile import read_arrays

from same_run import trees_parser   # benchmarks/ is the script's folder, first on sys.path


def main() -> int:
    parser = trees_parser(__doc__.splitlines()[0], rounds=20)
    parser.add_argument("--perspective", action="store_true")
    args = parser.parse_args()
    width, height = (int(side) for side in args.resolution.lower().split("x"))
    vertices, faces = subdivided(*read_arrays(args.mesh), args.subdivide)
    centre, radius = bounding_sphere(vertices, faces)
    level = next(n for n in COUNTS if n >= args.viewpoints)
    cameras = Cameras.around(centre, radius, viewpoint_directions(level)[:args.viewpoints], 3.0,
                             (width, height), orthographic=not args.perspective)
    rasteriser = Rasteriser(vertices, faces, cameras)
    kernels = {tree: opencl._kernels(rasteriser.rt.context,
                                     (Path(tree) / "kernels" / "coverage.cl").read_text(),
                                     [f"-DTILE={opencl.TILE}"])["rasterise_views"]
               for tree in args.trees}

    def counts(tree: str):
        rasteriser.rt.kernels["rasterise_views"] = kernels[tree]
        began = time.process_time()
        return rasteriser.counts(), time.process_time() - began

    first = counts(args.trees[0])[0]          # warm, and the counts every tree must give
    for tree in args.trees[1:]:
        differ = (counts(tree)[0] != first).nnz
        if differ:
            print(f"{tree}: counts differ from {args.trees[0]}'s in {differ} entries")
            return 1
    seconds = {tree: [] for tree in args.trees}
    loads = []
    for round_number in range(args.rounds):
        shift = round_number % len(args.trees)
        for tree in args.trees[shift:] + args.trees[:shift]:
            seconds[tree].append(counts(tree)[1])
        loads.append(os.getloadavg()[0])
    print(f"{Path(args.mesh).name} x{args.subdivide}: {len(faces):,} faces, {args.viewpoints} "
          f"{'perspective' if args.perspective else 'orthographic'} views at {width}x{height}, "
          f"{args.rounds} rounds, load {min(loads):.1f}-{max(loads):.1f}; counts equal")
    base = np.array(seconds[args.trees[0]])
    for tree in args.trees:
        ratios = np.array(seconds[tree]) / base
        low, median, high = np.percentile(ratios, [25, 50, 75])
        total = sum(seconds[tree])
        print(f"  {tree}: {total:.2f} CPU s in all ({total / base.sum():.3f} of the first), "
              f"per round {median:.3f} (quartiles {low:.2f}-{high:.2f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
