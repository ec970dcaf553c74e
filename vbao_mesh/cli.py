"""The `vbao` command line. Exit codes: 0 success, 2 usage or input error, 1 internal error."""
from __future__ import annotations

import argparse
import sys
import traceback

from . import bench
from .api import Result, compute
from .meshfile import default_mesh_path, read_arrays
from .sphere import COUNTS

EXIT_OK, EXIT_INTERNAL, EXIT_INPUT = 0, 1, 2


def parse_resolution(text: str) -> tuple[int, int]:
    """'WxH' in pixels, both positive."""
    try:
        width, height = (int(part) for part in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT in pixels, got {text!r}") from None
    if width < 1 or height < 1:
        raise argparse.ArgumentTypeError(f"resolution must be at least 1x1 pixels, got {text!r}")
    return width, height


def summary(result: Result, faces: int) -> str:
    """The few lines a person wants after a run."""
    return (f"faces {faces}, views {len(result.viewpoints)}, "
            f"{result.resolution[0]}x{result.resolution[1]} px, {result.seconds:.2f} s\n"
            f"I(V,O) = {result.mi:.4f} bits; best viewpoint {result.best_view} "
            f"(direction {', '.join(f'{x:+.3f}' for x in result.viewpoints[result.best_view])}); "
            f"unseen faces {result.unseen_faces}")


def add_channel_options(parser: argparse.ArgumentParser) -> None:
    """Options every computing subcommand shares, with units and defaults."""
    parser.add_argument("--viewpoints", type=int, default=162, metavar="N",
                        help="viewpoint sphere: a level 0-5 or a count "
                             f"({', '.join(map(str, COUNTS))}); default 162")
    parser.add_argument("--resolution", type=parse_resolution, default=(1280, 960),
                        metavar="WxH", help="image size per view in pixels; default 1280x960")
    parser.add_argument("--distance", type=float, default=3.0, metavar="K",
                        help="camera distance in bounding-sphere radii, > 1; default 3")
    parser.add_argument("--ortho", action="store_true",
                        help="orthographic views instead of perspective")
    parser.add_argument("--device", default=None, metavar="NAME",
                        help="OpenCL device whose 'platform: device' name contains NAME; "
                             "default PoCL on the CPU")


def run_demo(args: argparse.Namespace) -> int:
    vertices, faces = read_arrays(default_mesh_path())
    result = compute(vertices, faces, viewpoints=args.viewpoints, resolution=args.resolution,
                     distance=args.distance, orthographic=args.ortho, device=args.device)
    print(f"bundled mesh {default_mesh_path().name}")
    print(summary(result, len(faces)))
    return EXIT_OK


def run_bench(args: argparse.Namespace) -> int:
    path = args.mesh or default_mesh_path()
    vertices, faces = read_arrays(path)
    print(f"mesh {path}")
    bench.run_table(vertices, faces, resolutions=args.resolutions, viewpoints=args.viewpoints,
                    repeats=args.repeats, device=args.device)
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="vbao", description="Viewpoint-based ambient occlusion (González, Sbert, Feixas 2008).")
    parser.add_argument("--debug", action="store_true", help="show a traceback on errors")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    demo = commands.add_parser("demo", help="run on the bundled dragon and print a summary",
                               description="Compute the occlusion map of the bundled mesh.")
    add_channel_options(demo)
    demo.set_defaults(run=run_demo)

    timing = commands.add_parser(
        "bench", help="time the paper's Table 1 grid",
        description="Time compute() over resolutions x viewpoint counts, beside the paper's "
                    "Table 1; the first run of each cell is reported apart from the warm ones.")
    timing.add_argument("mesh", nargs="?", help="mesh file; default the bundled dragon")
    timing.add_argument("--resolutions", type=parse_resolution, nargs="+",
                        default=list(bench.RESOLUTIONS), metavar="WxH",
                        help="image sizes in pixels; default 640x480 1280x960 2560x1920")
    timing.add_argument("--viewpoints", type=int, nargs="+", default=list(bench.VIEWPOINTS),
                        metavar="N", help="viewpoint counts; default 12 42 162 642")
    timing.add_argument("--repeats", type=int, default=2, metavar="N",
                        help="warm runs per cell, best reported; default 2")
    timing.add_argument("--device", default=None, metavar="NAME", help="OpenCL device name part")
    timing.set_defaults(run=run_bench)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.run(args)
    except ValueError as error:
        if args.debug:
            traceback.print_exc()
        print(f"vbao: error: {error}", file=sys.stderr)
        return EXIT_INPUT
    except KeyboardInterrupt:
        print("vbao: interrupted", file=sys.stderr)
        return EXIT_INTERNAL
    except Exception as error:  # noqa: BLE001 - one line for the user, traceback with --debug
        if args.debug:
            traceback.print_exc()
        print(f"vbao: internal error: {type(error).__name__}: {error}", file=sys.stderr)
        return EXIT_INTERNAL


if __name__ == "__main__":
    sys.exit(main())
