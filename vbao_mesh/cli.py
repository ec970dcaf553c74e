"""The `vbao` command line. Exit codes: 0 success, 2 usage or input error, 1 internal error."""
from __future__ import annotations

import argparse
import contextlib
import json
import sys
import traceback
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image
from tqdm import tqdm

from . import bench, clean, meshlab, mlx
from .api import Result, compute
from .classic_ao import DEFAULT_RAYS, meshlab_ambient_occlusion
from .meshfile import default_mesh_path, load_meshset, mesh_arrays, read_arrays, vertex_colours
from .npr import PALETTES, parse_palette
from .output import check_target, save_mesh, write_atomically
from .pictures import SHADES, compare_picture, grid_picture, mesh_picture, sphere_picture
from .render import grey, rasterise
from .resultfile import load_result
from .saliency import viewpoint_saliency
from .sphere import COUNTS, viewpoint_directions
from .views import (RANKINGS, best_views, needs_channel, parse_view, picture_camera, view_camera,
                    view_direction)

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


def argument(parse: Callable[[str], Any]) -> Callable[[str], Any]:
    """An argparse type from a parser that raises ValueError, keeping the parser's message."""
    def parsed(text: str) -> Any:
        try:
            return parse(text)
        except ValueError as error:
            raise argparse.ArgumentTypeError(str(error)) from None
    parsed.__name__ = parse.__name__
    return parsed


def at_least_one(text: str) -> int:
    """A whole number >= 1."""
    if not text.isdigit() or int(text) < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {text!r}")
    return int(text)


def add_channel_options(parser: argparse.ArgumentParser, viewpoints: int = 162,
                        resolution: tuple[int, int] = (1280, 960)) -> None:
    """Options every computing subcommand shares, with units and defaults."""
    parser.add_argument("--viewpoints", type=int, default=viewpoints, metavar="N",
                        help="viewpoint sphere: a level 0-5 or a count "
                             f"({', '.join(map(str, COUNTS))}); default {viewpoints}")
    parser.add_argument("--resolution", type=parse_resolution, default=resolution,
                        metavar="WxH", help="image size per view in pixels; default "
                                            f"{resolution[0]}x{resolution[1]}")
    add_camera_options(parser)


def add_camera_options(parser: argparse.ArgumentParser) -> None:
    """The shared computing options other than the viewpoint count and the resolution."""
    parser.add_argument("--distance", type=float, default=3.0, metavar="K",
                        help="camera distance in bounding-sphere radii, > 1; default 3")
    parser.add_argument("--ortho", action="store_true",
                        help="orthographic views instead of perspective")
    parser.add_argument("--device", default=None, metavar="NAME",
                        help="OpenCL device whose 'platform: device' name contains NAME; "
                             "default PoCL on the CPU")


def add_smoothing_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--smooth", type=int, default=meshlab.DEFAULT_SMOOTHING, metavar="N",
                        help="vertex quality smoothing passes after the face-to-vertex transfer; "
                             f"default {meshlab.DEFAULT_SMOOTHING}")


def add_map_options(parser: argparse.ArgumentParser) -> None:
    """Options of the subcommands that write the occlusion map into a mesh."""
    add_smoothing_option(parser)
    parser.add_argument("--importance", metavar="SPEC",
                        help="viewpoint importance p(V): all, best:N (the N most representative "
                             "views), saliency:N (the N most salient) or a FILE of one weight per "
                             "viewpoint; the other views keep 1%% in all; default: projected areas")
    parser.add_argument("--colour", metavar="IMAGE",
                        help="colour AO: light colours from an equirectangular IMAGE warped onto "
                             "the viewpoint sphere; default grey AO")
    parser.add_argument("--quiet", action="store_true",
                        help="no progress bar and no summary (errors still go to stderr)")


def add_mesh_in_and_out(parser: argparse.ArgumentParser) -> None:
    """INPUT OUTPUT positionals, --quiet and the output options of a mesh-to-mesh subcommand."""
    parser.add_argument("input", metavar="INPUT", help="mesh to read")
    parser.add_argument("output", metavar="OUTPUT", help="mesh to write")
    parser.add_argument("--quiet", action="store_true", help="no progress bar and no summary")
    add_output_options(parser)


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
            f"unseen faces {report['unseen_faces']}"
            + (f"; views that see nothing {len(report['blind_views'])}"
               if report["blind_views"] else ""))


@contextlib.contextmanager
def progress_bar(enabled: bool) -> Iterator[Callable[[int, int], None] | None]:
    """A progress(views_done, views_total) callback drawing a bar on stderr, or None. Every
    batch of views redraws it (batches are few): a run may be over in a tenth of a second."""
    if not enabled:
        yield None
        return
    with tqdm(unit="view", file=sys.stderr, leave=False, dynamic_ncols=True,
              mininterval=0) as bar:
        def update(done: int, total: int) -> None:
            bar.total = total
            bar.update(done - bar.n)
        yield update


def compute_options(args: argparse.Namespace) -> dict[str, Any]:
    """Keyword arguments of `compute` from the options of `add_channel_options`."""
    return dict(viewpoints=args.viewpoints, resolution=args.resolution, distance=args.distance,
                orthographic=args.ortho, device=args.device)


def filter_options(args: argparse.Namespace) -> dict:
    """Keyword arguments of meshlab.apply from the shared command-line options."""
    return dict(compute_options(args), smoothing=args.smooth, importance=args.importance,
                colour=args.colour)


def wants_bar(args: argparse.Namespace) -> bool:
    return not args.quiet and sys.stderr.isatty()


def computed(vertices: np.ndarray, faces: np.ndarray, args: argparse.Namespace) -> Result:
    """`compute` with the shared options, drawing a progress bar unless --quiet."""
    with progress_bar(wants_bar(args)) as progress:
        return compute(vertices, faces, **compute_options(args), progress=progress)


def add_picture_options(parser: argparse.ArgumentParser, size: tuple[int, int],
                        what: str) -> None:
    """The output PNG, its size, --force and --quiet."""
    parser.add_argument("output", metavar="OUTPUT.png", help="PNG file to write")
    parser.add_argument("--size", type=parse_resolution, default=size, metavar="WxH",
                        help=f"pixels of {what}; default {size[0]}x{size[1]}")
    parser.add_argument("--force", action="store_true",
                        help="replace OUTPUT.png if it exists (an input is never replaced)")
    parser.add_argument("--quiet", action="store_true",
                        help="no progress bar and no line naming the picture written")


def add_mesh_picture_parser(commands: argparse._SubParsersAction, name: str, summary: str,
                            description: str, size: tuple[int, int],
                            what: str) -> argparse.ArgumentParser:
    """A subcommand that draws a mesh: MESH, the picture options, --view and --smooth."""
    parser = commands.add_parser(name, help=summary, description=description)
    parser.add_argument("mesh", help="mesh file (any format pymeshlab reads)")
    add_picture_options(parser, size, what)
    parser.add_argument("--view", type=argument(parse_view), default="best",
                        metavar="best|worst|INDEX|AZ,EL",
                        help="camera: the viewpoint of highest (best) or lowest (worst) PMI(v), "
                             "a viewpoint index, or azimuth,elevation in degrees (azimuth about "
                             "+Y from +Z towards +X, elevation from the XZ plane towards +Y); "
                             "3 bounding radii away; default best")
    add_smoothing_option(parser)
    return parser


def checked_png(output: str, inputs: list[str], force: bool) -> Path:
    """The output path if it is a .png that may be written, else ValueError."""
    if Path(output).suffix.lower() != ".png":
        raise ValueError(f"{output}: the output must be a .png file")
    return check_target(Path(output), [Path(p) for p in inputs], force)


def save_png(image: Image.Image, output: Path, args: argparse.Namespace) -> int:
    """Write the picture atomically, say where unless --quiet; the exit code."""
    write_atomically(output, lambda staged: image.save(staged, format="PNG"), force=args.force)
    if not args.quiet:
        print(f"{output} ({image.width}x{image.height} px)")
    return EXIT_OK


def run_render(args: argparse.Namespace) -> int:
    output = checked_png(args.output, [args.mesh], args.force)
    meshset = load_meshset(args.mesh)  # the mesh lives only as long as its MeshSet
    mesh = meshset.current_mesh()
    vertices, faces = mesh_arrays(mesh)
    colours = vertex_colours(mesh)
    result = None
    if colours is None or needs_channel(args.view):
        result = computed(vertices, faces, args)
    face_colours = None
    if colours is None:
        colours, face_colours = grey(result.ao_vertex(args.smooth)), grey(result.ao_face)
    viewpoints = viewpoint_directions(args.viewpoints) if result is None else result.viewpoints
    direction = view_direction(args.view, viewpoints, result)
    fragments = rasterise(vertices, faces, picture_camera(vertices, faces, direction, args.size),
                          device=args.device)[0]
    image = mesh_picture(fragments, faces, colours, args.shade, args.npr, face_colours)
    return save_png(image, output, args)


def run_sphere(args: argparse.Namespace) -> int:
    output = checked_png(args.output, [args.source], args.force)
    if Path(args.source).suffix.lower() == ".npz":
        source = load_result(args.source)
    else:
        source = computed(*read_arrays(args.source), args)
    return save_png(sphere_picture(source.viewpoints, source.pmi_v, args.size), output, args)


def run_compare(args: argparse.Namespace) -> int:
    output = checked_png(args.output, [args.mesh], args.force)
    vertices, faces = read_arrays(args.mesh)
    result = computed(vertices, faces, args)
    classic = meshlab_ambient_occlusion(vertices, faces, args.rays)
    direction = view_direction(args.view, result.viewpoints, result)
    captions = (f"viewpoint-based, {len(result.viewpoints)} views",
                f"MeshLab classic, {args.rays} rays")
    image = compare_picture(vertices, faces, (result.ao_vertex(args.smooth), classic), captions,
                            direction, args.size)
    return save_png(image, output, args)


def run_grid(args: argparse.Namespace) -> int:
    output = checked_png(args.output, [args.mesh], args.force)
    resolutions, counts = ((bench.RESOLUTIONS, bench.VIEWPOINTS) if args.paper
                           else (args.resolutions, args.viewpoints))
    vertices, faces = read_arrays(args.mesh)
    image = grid_picture(vertices, faces, resolutions, counts, args.view, args.size,
                         smooth=args.smooth, distance=args.distance, orthographic=args.ortho,
                         device=args.device)
    return save_png(image, output, args)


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
            meshset, **compute_options(args), min_pixels=args.min_pixels,
            keep_subpixel=args.keep_subpixel, verify=not args.no_verify, progress=progress)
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
    result = compute(vertices, faces, **compute_options(args))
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
    add_mesh_in_and_out(script)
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
    add_mesh_in_and_out(cleaner)
    add_channel_options(cleaner)
    cleaner.add_argument("--min-pixels", type=int, default=1, metavar="K",
                         help="remove faces seen in fewer than K pixels over all views; "
                              "default 1 (only faces never seen)")
    cleaner.add_argument("--keep-subpixel", action="store_true",
                         help="keep hidden faces smaller than one pixel in every view")
    cleaner.add_argument("--no-verify", action="store_true",
                         help="skip the second run at twice the resolution (4x faster, "
                              "removes more faces that are merely small)")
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
    timing.add_argument("--repeats", type=at_least_one, default=2, metavar="N",
                        help="warm runs per cell, best reported; default 2")
    timing.add_argument("--device", default=None, metavar="NAME", help="OpenCL device name part")
    timing.set_defaults(run=run_bench)
    add_picture_commands(commands)
    return parser


def add_picture_commands(commands: argparse._SubParsersAction) -> None:
    """render, sphere, compare and grid: PNG pictures drawn from the item buffer, headless."""
    render = add_mesh_picture_parser(
        commands, "render", "draw one view of a mesh's AO as a PNG",
        "Draw the mesh's vertex colours, interpolated across faces, on a neutral grey "
        "background, headless. A mesh file without vertex colours gets viewpoint-based AO "
        "computed on the fly, by default with 162 views at 640x480 (compute's 1280x960 scaled "
        "down to keep one picture quick); --view best or worst also computes it, to rank the "
        "views.", (480, 360), "the picture")
    looks = render.add_mutually_exclusive_group()
    looks.add_argument("--shade", choices=SHADES, default="ao",
                       help="ao: vertex colours (grey AO) interpolated; ao+lambert: times a "
                            "two-sided headlight Lambert term with a 0.25 ambient floor; faces: "
                            "per-face AO, flat (the mean of each face's vertex colours when the "
                            "file has them); default ao")
    looks.add_argument("--npr", type=argument(parse_palette), default=None, metavar="PALETTE",
                       help="non-photorealistic relighting (Figure 9): AO levels through a "
                            f"palette ({', '.join(PALETTES)}, or '#rrggbb,...' from most "
                            "occluded to most open), cel shading and silhouette lines")
    add_channel_options(render, viewpoints=162, resolution=(640, 480))
    render.set_defaults(run=run_render)

    sphere = commands.add_parser(
        "sphere", help="draw the viewpoint sphere coloured by PMI(v)",
        description="Draw the viewpoint sphere coloured by PMI(v) (warm high, cold low) from "
                    "+Z and from -Z, with a colour bar in bits, as in the paper's Figure 6.")
    sphere.add_argument("source", metavar="RESULT-or-MESH",
                        help="a result file (.npz, vbao_mesh.resultfile.save_result) or a mesh "
                             "to compute")
    add_picture_options(sphere, (240, 240), "each of the two projections")
    add_channel_options(sphere)
    sphere.set_defaults(run=run_sphere)

    compare = add_mesh_picture_parser(
        commands, "compare", "viewpoint-based AO beside MeshLab's classic AO",
        "Viewpoint-based AO beside MeshLab's ray-counted ambient occlusion "
        "(compute_scalar_ambient_occlusion, Embree), from the same camera, each min-max "
        "normalised over the mesh to grey, as in the paper's Figure 3.",
        (320, 240), "each of the two panels")
    compare.add_argument("--rays", type=int, default=DEFAULT_RAYS, metavar="N",
                         help=f"rays per face for MeshLab's AO; default {DEFAULT_RAYS}")
    add_channel_options(compare)
    compare.set_defaults(run=run_compare)

    grid = add_mesh_picture_parser(
        commands, "grid", "AO maps over resolutions x viewpoint counts (Figure 5)",
        "Viewpoint-based AO for each resolution (rows) and viewpoint count (columns), every "
        "tile labelled with the seconds compute() took, as in the paper's Figure 5. The view "
        "is chosen on the last (finest) cell; the times make this the one picture whose bytes "
        "change from run to run.", (200, 150), "each tile")
    grid.add_argument("--resolutions", type=parse_resolution, nargs="+",
                      default=[(320, 240), (640, 480), (1280, 960)], metavar="WxH",
                      help="image sizes per view in pixels; default 320x240 640x480 1280x960")
    grid.add_argument("--viewpoints", type=int, nargs="+", default=[12, 42, 162], metavar="N",
                      help="viewpoint counts; default 12 42 162")
    grid.add_argument("--paper", action="store_true",
                      help="the paper's full set instead: 640x480 1280x960 2560x1920 by "
                           "12 42 162 642 views")
    add_camera_options(grid)
    grid.set_defaults(run=run_grid)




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
