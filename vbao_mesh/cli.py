"""The `vbao` command line. Exit codes: 0 success, 2 usage or input error, 1 internal error."""
from __future__ import annotations

import argparse
import contextlib
import json
import sys
import traceback
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
from tqdm import tqdm

from . import bench, clean, meshlab, mlx
from .api import Result, compute
from .meshfile import default_mesh_path, load_meshset, read_arrays
from .output import check_target, save_mesh
from .saliency import viewpoint_saliency
from .sphere import COUNTS
from .views import RANKINGS, best_views, view_camera

EXIT_OK, EXIT_INTERNAL, EXIT_INPUT = 0, 1, 2
RANKING_ORDER = dict(pmi="most PMI seen first", vmi="least VMI, the most representative, first",
                     saliency="most saliency seen first")


def parse_resolution(text: str) -> tuple[int, int]:
    """'WxH' in pixels, both positive."""
    try:
        width, height = (int(part) for part in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT in pixels, got {text!r}") from None
    if width < 1 or height < 1:
        raise argparse.ArgumentTypeError(f"resolution must be at least 1x1 pixels, got {text!r}")
    return width, height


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


def add_map_options(parser: argparse.ArgumentParser) -> None:
    """Options of the subcommands that write the occlusion map into a mesh."""
    parser.add_argument("--smooth", type=int, default=meshlab.DEFAULT_SMOOTHING, metavar="N",
                        help="vertex quality smoothing passes after the face-to-vertex transfer; "
                             f"default {meshlab.DEFAULT_SMOOTHING}")
    parser.add_argument("--importance", metavar="SPEC",
                        help="viewpoint importance p(V): all, best:N (the N most representative "
                             "views), saliency:N (the N most salient) or a FILE of one weight per "
                             "viewpoint; the other views keep 1%% in all; default: projected areas")
    parser.add_argument("--colour", metavar="IMAGE",
                        help="colour AO: light colours from an equirectangular IMAGE warped onto "
                             "the viewpoint sphere; default grey AO")
    parser.add_argument("--quiet", action="store_true",
                        help="no progress bar and no summary (errors still go to stderr)")


def add_output_options(parser: argparse.ArgumentParser) -> None:
    """Options of the subcommands that write meshes."""
    parser.add_argument("--force", action="store_true",
                        help="replace existing output files (an input is never replaced)")
    parser.add_argument("--json", action="store_true",
                        help="print a machine-readable summary on stdout")


def describe(report: dict) -> str:
    """The few lines a person wants after a run, from the filter's report."""
    direction = ", ".join(f"{x:+.3f}" for x in report["best_viewpoint_direction"])
    width, height = report["resolution"]
    return (f"faces {report['faces']}, views {report['viewpoints']}, {width}x{height} px, "
            f"{report['seconds']:.2f} s\n"
            f"I(V,O) = {report['mutual_information']:.4f} bits; best viewpoint "
            f"{report['best_viewpoint']} (direction {direction}); "
            f"unseen faces {report['unseen_faces']}")


@contextlib.contextmanager
def progress_bar(enabled: bool) -> Iterator[Callable[[int, int], None] | None]:
    """A progress(views_done, views_total) callback drawing a bar on stderr, or None."""
    if not enabled:
        yield None
        return
    with tqdm(unit="view", file=sys.stderr, leave=False, dynamic_ncols=True) as bar:
        def update(done: int, total: int) -> None:
            bar.total = total
            bar.update(done - bar.n)
        yield update


def filter_options(args: argparse.Namespace) -> dict:
    """Keyword arguments of meshlab.apply from the shared command-line options."""
    return dict(viewpoints=args.viewpoints, resolution=args.resolution, distance=args.distance,
                orthographic=args.ortho, smoothing=args.smooth, importance=args.importance,
                colour=args.colour, device=args.device)


def wants_bar(args: argparse.Namespace) -> bool:
    return not args.quiet and sys.stderr.isatty()


def run_demo(args: argparse.Namespace) -> int:
    meshset = load_meshset(default_mesh_path())
    with progress_bar(wants_bar(args)) as progress:
        report = meshlab.apply(meshset, **filter_options(args), progress=progress)
    print(f"bundled mesh {default_mesh_path().name}")
    print(describe(report))
    return EXIT_OK


def planned_outputs(args: argparse.Namespace) -> list[tuple[Path, Path]]:
    """(input, output) pairs from `INPUT OUTPUT` or `INPUT... -o DIR`, all checked up front."""
    paths = [Path(p) for p in args.paths]
    if args.output_dir is None:
        if len(paths) != 2:
            raise ValueError("give INPUT OUTPUT, or several inputs with -o DIR")
        pairs = [(paths[0], paths[1])]
    else:
        folder = Path(args.output_dir)
        pairs = [(p, folder / f"{p.stem}.{args.format.lstrip('.')}") for p in paths]
        names = [out.name for _, out in pairs]
        if len(set(names)) != len(names):
            raise ValueError("two inputs would write the same output name in " + str(folder))
    for source, target in pairs:
        if not source.is_file():
            raise ValueError(f"{source}: no such file")
        check_target(target, [p for p, _ in pairs], args.force)
    return pairs


def run_ao(args: argparse.Namespace) -> int:
    pairs = planned_outputs(args)
    reports = []
    for source, target in pairs:
        meshset = load_meshset(source)
        had_face_colour = meshset.current_mesh().has_face_color()
        with progress_bar(wants_bar(args)) as progress:
            report = meshlab.apply(meshset, **filter_options(args), progress=progress)
        save_mesh(meshset, target, inputs=[p for p, _ in pairs], force=args.force,
                  face_colour=had_face_colour)
        reports.append({"input": str(source), "output": str(target), **report})
        if not args.json and not args.quiet:
            print(f"{source} -> {target}\n{describe(report)}")
    if args.json:
        print(json.dumps(reports if args.output_dir is not None else reports[0], indent=2))
    return EXIT_OK


def run_clean(args: argparse.Namespace) -> int:
    source, target = Path(args.input), Path(args.output)
    if not source.is_file():
        raise ValueError(f"{source}: no such file")
    check_target(target, [source], args.force)
    meshset = load_meshset(source)
    had_face_colour = meshset.current_mesh().has_face_color()
    with progress_bar(wants_bar(args)) as progress:
        report = clean.remove_hidden_faces(
            meshset, viewpoints=args.viewpoints, resolution=args.resolution,
            distance=args.distance, min_pixels=args.min_pixels,
            keep_subpixel=args.keep_subpixel, verify=not args.no_verify, device=args.device,
            progress=progress)
    save_mesh(meshset, target, inputs=[source], force=args.force, face_colour=had_face_colour)
    if args.json:
        print(json.dumps({"input": str(source), "output": str(target), **report}, indent=2))
    elif not args.quiet:
        print(f"{source} -> {target}: removed {report['faces_removed']} faces and "
              f"{report['vertices_removed']} vertices, kept {report['faces_kept']} faces; "
              f"{report['subpixel_removed']} removed faces are smaller than one pixel in every "
              f"view (raise --resolution, or --keep-subpixel, to keep such faces)")
    return EXIT_OK


def run_script(args: argparse.Namespace) -> int:
    script = Path(args.script)
    if not script.is_file():
        raise ValueError(f"{script}: no such file")
    try:
        steps = mlx.parse_script(script.read_text())
    except UnicodeDecodeError:
        raise ValueError(f"{script}: not a text file") from None
    source, target = Path(args.input), Path(args.output)
    check_target(target, [source, script], args.force)
    meshset = load_meshset(source)
    had_face_colour = meshset.current_mesh().has_face_color()
    with progress_bar(wants_bar(args)) as progress:
        reports = mlx.run_script(meshset, steps, progress=progress)
    save_mesh(meshset, target, inputs=[source, script], force=args.force,
              face_colour=had_face_colour)
    if args.json:
        print(json.dumps({"input": str(source), "output": str(target), "steps": len(steps),
                          "reports": reports}, indent=2))
    elif not args.quiet:
        print(f"{source} -> {target}: {len(steps)} steps")
        for report in reports:
            print(describe(report))
    return EXIT_OK


def run_bench(args: argparse.Namespace) -> int:
    path = args.mesh or default_mesh_path()
    vertices, faces = read_arrays(path)
    print(f"mesh {path}")
    bench.run_table(vertices, faces, resolutions=args.resolutions, viewpoints=args.viewpoints,
                    repeats=args.repeats, device=args.device)
    return EXIT_OK


def view_records(result: Result, views: np.ndarray) -> list[dict]:
    """Rank, index, direction, scores (bits; None where undefined) and camera of each view."""
    saliency = viewpoint_saliency(result)

    def number(value: float) -> float | None:
        return float(value) if np.isfinite(value) else None

    return [dict(rank=rank, view=int(v), direction=result.viewpoints[v].tolist(),
                 pmi=number(result.pmi_v[v]), vmi=number(result.vmi[v]),
                 saliency=number(saliency[v]), camera=view_camera(result, int(v)))
            for rank, v in enumerate(views, start=1)]


def views_table(records: list[dict], by: str) -> str:
    """The ranked views as a table a person reads; the cameras' shared settings once, below."""
    def triple(values: list[float]) -> str:
        return " ".join(f"{x:+10.4f}" for x in values)

    def score(value: float | None) -> str:
        return f"{value:9.4f}" if value is not None else f"{'-':>9}"

    lines = [f"views ranked by {by} ({RANKING_ORDER[by]}); PMI(v), VMI and saliency in bits",
             f"{'rank':>4} {'view':>5} {'PMI(v)':>9} {'VMI':>9} {'saliency':>9}  "
             f"{'eye x, y, z':>32}  {'up x, y, z':>32}"]
    lines += [f"{r['rank']:4d} {r['view']:5d} {score(r['pmi'])} {score(r['vmi'])} "
              f"{score(r['saliency'])}  {triple(r['camera']['eye'])}  {triple(r['camera']['up'])}"
              for r in records]
    camera = records[0]["camera"]
    projection = (f"orthographic, half-height {camera['half_height']:.4f}" if camera["orthographic"]
                  else f"vertical fov {camera['fovy_deg']:.4f} deg ({camera['fovy_rad']:.6f} rad)")
    lines.append(f"every camera: target {triple(camera['target']).strip()}, {projection}, "
                 f"image {camera['width']}x{camera['height']} px")
    return "\n".join(lines)


def run_views(args: argparse.Namespace) -> int:
    vertices, faces = read_arrays(args.input)
    result = compute(vertices, faces, viewpoints=args.viewpoints, resolution=args.resolution,
                     distance=args.distance, orthographic=args.ortho, device=args.device)
    records = view_records(result, best_views(result, args.n, args.by))
    if args.json:
        print(json.dumps(dict(input=str(args.input), faces=len(faces),
                              viewpoints=len(result.viewpoints), unseen_faces=result.unseen_faces,
                              mi=result.mi, by=args.by, views=records), indent=2))
    else:
        print(describe(meshlab.summary(result)))
        print(views_table(records, args.by))
    return EXIT_OK


class Parser(argparse.ArgumentParser):
    """argparse with errors as one line on stderr and exit code 2."""

    def error(self, message: str):
        print(f"{self.prog}: error: {message}", file=sys.stderr)
        sys.exit(EXIT_INPUT)


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(
        prog="vbao", description="Viewpoint-based ambient occlusion (González, Sbert, Feixas "
        "2008): PMI per face in face quality, AO in vertex quality and grey vertex colour.")
    parser.add_argument("--debug", action="store_true", help="show a traceback on errors")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    demo = commands.add_parser("demo", help="run on the bundled dragon and print a summary",
                               description="Compute the occlusion map of the bundled mesh "
                                           "(the Stanford dragon, 10,000 faces).")
    add_channel_options(demo)
    add_map_options(demo)
    demo.set_defaults(run=run_demo)

    convert = commands.add_parser(
        "ao", help="compute the occlusion map of meshes and write them",
        description="Read meshes (any format pymeshlab reads), compute viewpoint-based AO and "
                    "write them by the output's extension; PLY keeps face quality (PMI, bits), "
                    "vertex quality (AO, 0-1) and vertex colour (grey AO).")
    convert.add_argument("paths", nargs="+", metavar="PATH",
                         help="INPUT OUTPUT, or several INPUTs with -o DIR")
    convert.add_argument("-o", "--output-dir", metavar="DIR",
                         help="write each INPUT to DIR/<input name>.<format>")
    convert.add_argument("--format", default="ply", metavar="EXT",
                         help="output extension with -o DIR; default ply")
    add_channel_options(convert)
    add_map_options(convert)
    add_output_options(convert)
    convert.set_defaults(run=run_ao)

    script = commands.add_parser(
        "script", help="run a MeshLab .mlx filter script that may use our filter",
        description=f"Run SCRIPT.mlx on INPUT and write OUTPUT. Steps named "
                    f"{mlx.FILTER_NAME!r} run our filter; every other step is a stock MeshLab "
                    f"filter run by pymeshlab. Our filter's parameters: "
                    + "; ".join(f"{name} ({kind}, default {default or 'empty'}): {text}"
                                for name, (kind, default, text) in mlx.PARAMETERS.items()))
    script.add_argument("script", metavar="SCRIPT.mlx", help="MeshLab filter script")
    script.add_argument("input", metavar="INPUT", help="mesh to read")
    script.add_argument("output", metavar="OUTPUT", help="mesh to write")
    script.add_argument("--quiet", action="store_true", help="no progress bar and no summary")
    add_output_options(script)
    script.set_defaults(run=run_script)

    ranking = commands.add_parser(
        "views", help="rank the viewpoints and print cameras for the best ones",
        description="Compute the viewpoint channel of a mesh and print its best views, each with "
                    "a camera ready to render it and its scores in bits.")
    ranking.add_argument("input", help="mesh file (any format pymeshlab reads)")
    ranking.add_argument("--n", type=int, default=4, metavar="N",
                         help="how many views to print, 1 to the number of viewpoints; default 4")
    ranking.add_argument("--by", choices=RANKINGS, default="pmi",
                         help="ranking: pmi = most PMI seen (formula 11), vmi = least viewpoint "
                              "mutual information (the most representative), saliency = most "
                              "viewpoint saliency; default pmi")
    ranking.add_argument("--json", action="store_true",
                         help="print JSON (one object, the views in rank order) instead of a table")
    add_channel_options(ranking)
    ranking.set_defaults(run=run_views)

    cleaner = commands.add_parser(
        "clean", help="remove the faces no viewpoint sees",
        description="Write INPUT without the faces seen in fewer than K pixels over all views "
                    "(K = 1: only faces no view sees), nor at twice the resolution, and without "
                    "the vertices only they used; the faces that stay keep every attribute. "
                    "Faces too small to win a pixel look unseen: the report counts the removed "
                    "faces smaller than one pixel in every view; a higher --resolution keeps "
                    "more of them, --keep-subpixel keeps them all.")
    cleaner.add_argument("input", metavar="INPUT", help="mesh to read")
    cleaner.add_argument("output", metavar="OUTPUT", help="mesh to write")
    add_channel_options(cleaner)
    cleaner.add_argument("--min-pixels", type=int, default=1, metavar="K",
                         help="remove faces seen in fewer than K pixels over all views; "
                              "default 1 (only faces never seen)")
    cleaner.add_argument("--keep-subpixel", action="store_true",
                         help="keep hidden faces smaller than one pixel in every view")
    cleaner.add_argument("--no-verify", action="store_true",
                         help="skip the second run at twice the resolution (4x faster, "
                              "removes more faces that are merely small)")
    cleaner.add_argument("--quiet", action="store_true", help="no progress bar and no summary")
    add_output_options(cleaner)
    cleaner.set_defaults(run=run_clean)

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
