"""The texel pass's cost, in one run: `compute` alone beside `bake` at each size, on the same
mesh, UVs and options, rounds interleaved so that the machine's swings touch them alike.

    .venv/bin/python benchmarks/texel_speed.py MESH [--sizes 1024 2048] [--rounds 2]
                                               [--viewpoints 162] [--resolution WxH]
                                               [--measures pmi visibility]

The mesh is unwrapped once with xatlas first (its time is printed, apart), and every bake
keeps those UVs, so the numbers are the bake's own work: the views with their keys, the texel
kernel, the texel map and the gutters. With more than one measure, each is run as `compute`
and as a bake (the first measure's `compute` is the baseline). Prints per round the wall
seconds of each and, in brackets, the process's CPU seconds (its OpenCL threads included: on a
shared machine they swing less than wall time), then the best of each and its ratio to the
baseline's best.
"""
from __future__ import annotations

import argparse
import time

import vbao_mesh
from vbao_mesh.applications.bake import CHART_GAP
from vbao_mesh.applications.bake.unwrap import new_uvs
from vbao_mesh.engine.visibility import DEFAULT_MEASURE, MEASURES
from vbao_mesh.meshlab.meshfile import read_arrays


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("mesh")
    parser.add_argument("--sizes", type=int, nargs="+", default=[1024, 2048])
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--viewpoints", type=int, default=162)
    parser.add_argument("--resolution", default="1280x960")
    parser.add_argument("--measures", nargs="+", choices=MEASURES, default=[DEFAULT_MEASURE])
    args = parser.parse_args()
    resolution = tuple(int(side) for side in args.resolution.split("x"))
    vertices, faces = read_arrays(args.mesh)
    options = dict(viewpoints=args.viewpoints, resolution=resolution)
    start = time.perf_counter()
    uvs, _ = new_uvs(vertices, faces, (max(args.sizes),) * 2, CHART_GAP)
    print(f"{args.mesh}: {len(faces)} faces, {args.viewpoints} views at {args.resolution}; "
          f"xatlas {time.perf_counter() - start:.1f} s (once, apart)")
    vbao_mesh.compute(vertices, faces, viewpoints=12, resolution=(64, 48))  # kernels built
    best: dict[str, tuple[float, float]] = {}
    named = len(args.measures) > 1
    for round_ in range(args.rounds):
        timings = {}
        for measure in args.measures:
            suffix = f" {measure}" if named else ""
            timings["compute" + suffix] = timed(lambda: vbao_mesh.compute(
                vertices, faces, **options, measure=measure))
            for size in args.sizes:
                timings[f"bake {size}^2{suffix}"] = timed(lambda: vbao_mesh.bake(
                    vertices, faces, uvs=uvs, size=size, **options, measure=measure))
        print(f"round {round_ + 1}: " + ", ".join(
            f"{name} {wall:.2f} s ({cpu:.2f} CPU s)" for name, (wall, cpu) in timings.items()))
        for name, (wall, cpu) in timings.items():
            kept = best.get(name, (wall, cpu))
            best[name] = (min(kept[0], wall), min(kept[1], cpu))
    baseline = next(iter(best))
    wall_0, cpu_0 = best[baseline]
    for name, (wall, cpu) in best.items():
        print(f"best {name}: {wall:.2f} s ({wall / wall_0:.2f} x {baseline}), "
              f"{cpu:.2f} CPU s ({cpu / cpu_0:.2f} x {baseline})")


def timed(run) -> tuple[float, float]:
    """Wall and process CPU seconds of run()."""
    wall, cpu = time.perf_counter(), time.process_time()
    run()
    return time.perf_counter() - wall, time.process_time() - cpu


if __name__ == "__main__":
    main()
