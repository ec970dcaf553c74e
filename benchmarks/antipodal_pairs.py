"""Prototype A/B (not kept): antipodal orthographic views rasterised in one pass against one
view at a time, in one process, interleaved, counts compared bit for bit every round.

    .venv/bin/python benchmarks/antipodal_pairs.py MESH [--viewpoints 642] [--subdivide L]
                                                   [--resolution 1280x960] [--rounds 5]
    .venv/bin/python benchmarks/antipodal_pairs.py --ties

The views are the sphere's, reordered so that each view's antipode follows it: every view is
paired within its batch (the best case; compute's batches of consecutive views hold fewer
pairs). Prints per round the load and the CPU and wall seconds of `Rasteriser.counts` each way,
then the means. `--ties` checks a pair's counts against its two views alone on grids whose
edges pass through pixel centres (the mirror's top-left rule).
"""
from __future__ import annotations

import argparse
import os
import time

import numpy as np

import vbao_mesh.engine.raster as raster
from vbao_mesh.engine.cameras import Cameras, bounding_sphere
from vbao_mesh.engine.mesh import subdivided
from vbao_mesh.engine.raster import Rasteriser
from vbao_mesh.engine.sphere import viewpoint_directions
from vbao_mesh.meshlab.meshfile import read_arrays


def paired_directions(viewpoints: int) -> np.ndarray:
    """The sphere's directions, each antipodal pair adjacent."""
    directions = viewpoint_directions(viewpoints)
    antipode = np.argmin(directions @ directions.T, axis=1)
    first = np.nonzero(antipode > np.arange(len(directions)))[0]
    return directions[np.stack([first, antipode[first]], axis=1).ravel()]


def ab(mesh: str, viewpoints: int, subdivide: int, resolution: tuple[int, int], rounds: int):
    vertices, faces = subdivided(*read_arrays(mesh), subdivide)
    centre, radius = bounding_sphere(vertices, faces)
    cameras = Cameras.around(centre, radius, paired_directions(viewpoints), 3.0, resolution,
                             True)
    rasteriser = Rasteriser(vertices, faces, cameras)
    taken = {False: [], True: []}
    reference = None
    for round_number in range(rounds):
        for paired in (False, True):
            raster.PAIR_VIEWS = paired
            if round_number == 0:
                rasteriser.counts()          # warm: kernels built, scratch buffers made
            cpu, wall = time.process_time(), time.perf_counter()
            counts = rasteriser.counts()
            taken[paired].append((time.process_time() - cpu, time.perf_counter() - wall))
            reference = counts if reference is None else reference
            assert (counts != reference).nnz == 0, "a pair's counts differ from its views'"
        print(f"round {round_number + 1}, load {os.getloadavg()[0]:.1f}: one view at a time "
              f"{taken[False][-1][0]:.3f} s CPU, pairs {taken[True][-1][0]:.3f} s CPU",
              flush=True)
    for paired, seconds in taken.items():
        cpu, wall = np.array(seconds).T
        print(f"{'pairs' if paired else 'one view at a time'}: CPU mean {cpu.mean():.3f} "
              f"min {cpu.min():.3f}, wall mean {wall.mean():.3f} s")


def ties() -> None:
    for cell, offset in ((1, 0.0), (1, 0.5), (2, 0.0), (2, 0.5), (8, 0.5), (3, 0.25)):
        u = (np.arange(6) * cell + offset - 32) / 8.0          # 8 px per unit, 5 x 5 cells
        x, y = np.meshgrid(u, -u)
        vertices = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], axis=1)
        index = np.arange(36).reshape(6, 6)
        a, b, c, d = index[:-1, :-1], index[:-1, 1:], index[1:, 1:], index[1:, :-1]
        faces = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3),
                                np.stack([a, c, d], -1).reshape(-1, 3)])
        cameras = Cameras(np.array([[0, 0, 8.0], [0, 0, -8.0]]), np.zeros(3),
                          2 * np.arcsin(4.0 / 8.0), (64, 64), True)
        for subpixel in (False, True):
            counts = {}
            for paired in (False, True):
                raster.PAIR_VIEWS = paired
                counts[paired] = Rasteriser(vertices, faces, cameras,
                                            subpixel=subpixel).counts().toarray()
            same = np.array_equal(counts[False], counts[True])
            print(f"cell {cell} px, offset {offset}, subpixel {subpixel}: "
                  f"{'same' if same else 'DIFFERENT'}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("mesh", nargs="?")
    parser.add_argument("--viewpoints", type=int, default=642)
    parser.add_argument("--subdivide", type=int, default=0)
    parser.add_argument("--resolution", default="1280x960")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--ties", action="store_true")
    args = parser.parse_args()
    if args.ties:
        ties()
        return
    width, height = (int(side) for side in args.resolution.split("x"))
    ab(args.mesh, args.viewpoints, args.subdivide, (width, height), args.rounds)


if __name__ == "__main__":
    main()
