"""`vbao bench`: the paper's Table 1 grid, timed."""
from __future__ import annotations

import argparse

from ..engine import bench
from ..engine.api import PAPER
from ..meshlab.meshfile import default_mesh_path, read_arrays
from .options import EXIT_OK, at_least_one, subdivision_level, parse_resolution


def add_parsers(commands: argparse._SubParsersAction) -> None:
    timing = commands.add_parser(
        "bench",
        description="Time compute() over resolutions x viewpoint counts, beside the paper's "
                    "Table 1; the first run of each cell is reported apart from the warm ones.")
    timing.add_argument("mesh", nargs="?", help="mesh file; default the bundled dragon")
    timing.add_argument("--resolutions", type=parse_resolution, nargs="+", metavar="WxH",
                        help="image sizes in pixels; default 640x480 1280x960 2560x1920 "
                             "(with --subdivide: the first, default 1280x960)")
    timing.add_argument("--viewpoints", type=int, nargs="+", metavar="N",
                        help="viewpoint counts; default 12 42 162 642 (with --subdivide: the "
                             "first, default 162)")
    timing.add_argument("--subdivide", type=subdivision_level, nargs="+", metavar="LEVEL",
                        help="a scale series instead: the mesh after LEVEL midpoint "
                             "subdivisions (4^LEVEL times the faces), each in a fresh process: "
                             "faces, warm seconds, peak memory, and Open3D's Embree casting one "
                             "ray per pixel of the same cameras where it is installed "
                             "(bash .ci/bench-setup)")
    timing.add_argument("--repeats", type=at_least_one, default=2, metavar="N",
                        help="warm runs per cell, best reported; default 2")
    timing.add_argument("--device", default=None, metavar="NAME", help="OpenCL device name part")
    timing.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    path = args.mesh or default_mesh_path()
    vertices, faces = read_arrays(path)
    print(f"mesh {path}")
    if args.subdivide:
        bench.run_scale_series(vertices, faces, args.subdivide,
                               viewpoints=(args.viewpoints or [PAPER["viewpoints"]])[0],
                               resolution=(args.resolutions or [PAPER["resolution"]])[0],
                               repeats=args.repeats, device=args.device)
        return EXIT_OK
    bench.run_table(vertices, faces, resolutions=args.resolutions or list(bench.RESOLUTIONS),
                    viewpoints=args.viewpoints or list(bench.VIEWPOINTS),
                    repeats=args.repeats, device=args.device)
    return EXIT_OK
