"""`vbao render`, `sphere`, `compare` and `grid`: PNG pictures drawn headless from the item
buffer."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from PIL import Image

from ..applications.resultfile import load_result
from ..applications.views import (check_index, needs_channel, parse_view, picture_camera,
                                  view_direction)
from ..engine import bench
from ..engine.levels import DEFAULT_VIEWPOINTS
from ..engine.sphere import viewpoint_directions
from ..meshlab.assettextures import drawn_texture
from ..meshlab.meshfile import load_meshset, mesh_arrays, read_arrays, vertex_colours
from ..meshlab.output import check_target, write_atomically
from ..pictures.classic_ao import DEFAULT_RAYS, clipped_like_ours, meshlab_ambient_occlusion
from ..pictures.figures import SHADES, compare_picture, grid_picture, mesh_picture, sphere_picture
from ..pictures.npr import PALETTES, parse_palette
from ..pictures.render import grey, rasterise
from ..pictures.textured import textured_picture
from .options import (EXIT_OK, Given, add_camera_options, add_channel_options, add_clip_option,
                      add_paper_option, add_smoothing_option, argument, at_least_one,
                      errors_named, orthographic_views, paper_settings, parse_resolution,
                      picture_size, refuse_clip)
from .progress import computed

# render's map of a mesh without colours, computed on the fly: a preview, not compute's default
# (DEFAULT_VIEWPOINTS at 1280x960). On beast (docs/benchmarks.md, "Time to a converged map")
# 162 views at 640x480 are 0.032 / 0.099 (mean / p99 |dAO|) from converged in 0.62 s of CPU;
# 642 views there take 3.4 times as long for 0.025 / 0.102 (more views pay at 1280x960 only:
# 0.013 / 0.038 in 3.51 s), which a picture of a few hundred pixels does not show.
PREVIEW_VIEWPOINTS, PREVIEW_RESOLUTION = 162, (640, 480)


def add_picture_options(parser: argparse.ArgumentParser, size: tuple[int, int],
                        what: str) -> None:
    """The output PNG, its size, --force and --quiet."""
    parser.add_argument("output", metavar="OUTPUT.png", help="PNG file to write; - for "
                                                             "standard output")
    parser.add_argument("--size", type=picture_size, default=size, metavar="WxH",
                        help=f"pixels of {what}; default {size[0]}x{size[1]}")
    parser.add_argument("--force", action="store_true",
                        help="replace OUTPUT.png if it exists (an input is never replaced)")
    parser.add_argument("--quiet", action="store_true",
                        help="no progress bar and no line naming the picture written")


def add_mesh_picture_parser(commands: argparse._SubParsersAction, name: str, description: str,
                            size: tuple[int, int],
                            what: str) -> argparse.ArgumentParser:
    """A subcommand that draws a mesh: MESH, the picture options, --view and --smooth."""
    parser = commands.add_parser(name, description=description)
    parser.add_argument("mesh", help="mesh file (any format pymeshlab reads)")
    add_picture_options(parser, size, what)
    parser.add_argument("--view", type=argument(parse_view), default="best",
                        metavar="best|worst|INDEX|AZ,EL",
                        help="camera: the viewpoint of highest (best) or lowest (worst) PMI(v), "
                             "a viewpoint index, or azimuth,elevation in degrees (azimuth about "
                             "+Y from +Z towards +X, elevation from the XZ plane towards +Y); "
                             "3 bounding radii away; default best")
    add_smoothing_option(parser)
    add_clip_option(parser)
    return parser


def checked_png(output: str, inputs: list[str], force: bool) -> Path | None:
    """The output path if it is a .png that may be written, None for '-' (standard output),
    else ValueError."""
    if output == "-":
        return None
    if Path(output).suffix.lower() != ".png":
        raise ValueError(f"{output}: the output must be a .png file")
    return check_target(Path(output), [Path(p) for p in inputs], force)


def save_png(image: Image.Image, output: Path | None, args: argparse.Namespace) -> int:
    """Write the picture atomically (to standard output when `output` is None), say where
    unless --quiet (on stderr when stdout carries the picture); the exit code."""
    if output is None:
        image.save(sys.stdout.buffer, format="PNG")
        sys.stdout.flush()
    else:
        write_atomically(output, lambda staged: image.save(staged, format="PNG"),
                         force=args.force)
    if not args.quiet:
        print(f"{output or '-'} ({image.width}x{image.height} px)",
              file=sys.stdout if output else sys.stderr)
    return EXIT_OK


def run_render(args: argparse.Namespace) -> int:
    output = checked_png(args.output, [args.mesh], args.force)
    meshset = load_meshset(args.mesh)  # the mesh lives only as long as its MeshSet
    mesh = meshset.current_mesh()
    vertices, faces = mesh_arrays(mesh)
    with errors_named(args.mesh):
        texture = drawn_texture(Path(args.mesh), mesh)
    colours = vertex_colours(mesh)
    if colours is not None and (colours == 1).all():
        colours = None   # all white: what pymeshlab and MeshLab save for a mesh never coloured
    result = None
    if (colours is None and texture is None) or needs_channel(args.view):
        check_index(args.view, args.viewpoints)
        with errors_named(args.mesh):
            result = computed(vertices, faces, args, view_measures=needs_channel(args.view))
    face_colours = None
    if colours is None and texture is None:
        colours, face_colours = grey(result.ao_vertex(args.smooth)), grey(result.ao_face)
    viewpoints = viewpoint_directions(args.viewpoints) if result is None else result.viewpoints
    direction = view_direction(args.view, viewpoints, result)
    fragments = rasterise(vertices, faces, picture_camera(vertices, faces, direction, args.size),
                          device=args.device)[0]
    if texture is not None:
        image = textured_picture(fragments, faces, *texture, args.shade, args.npr)
    else:
        image = mesh_picture(fragments, faces, colours, args.shade, args.npr, face_colours)
    return save_png(image, output, args)


def run_sphere(args: argparse.Namespace) -> int:
    output = checked_png(args.output, [args.source], args.force)
    if Path(args.source).suffix.lower() == ".npz":
        source = load_result(args.source)
    else:
        with errors_named(args.source):
            source = computed(*read_arrays(args.source), args, view_measures=True)
    return save_png(sphere_picture(source.viewpoints, source.pmi_v, args.size), output, args)


def run_compare(args: argparse.Namespace) -> int:
    output = checked_png(args.output, [args.mesh], args.force)
    with errors_named(args.mesh):
        vertices, faces = read_arrays(args.mesh)
    check_index(args.view, args.viewpoints)
    with errors_named(args.mesh):
        result = computed(vertices, faces, args, view_measures=needs_channel(args.view))
    # the classic panel goes through our map's clip: none under the visibility measure
    clip = args.clip if result.measure == "pmi" else (0.0, 100.0)
    classic = clipped_like_ours(meshlab_ambient_occlusion(vertices, faces, args.rays), faces,
                                clip)
    direction = view_direction(args.view, result.viewpoints, result)
    ours = result.tone if result.measure == "pmi" else "visibility"
    captions = (f"viewpoint-based, {ours}, {len(result.viewpoints)} views",
                f"MeshLab classic, {args.rays} rays")
    image = compare_picture(vertices, faces, (result.ao_vertex(args.smooth), classic), captions,
                            direction, args.size)
    return save_png(image, output, args)


def run_grid(args: argparse.Namespace) -> int:
    output = checked_png(args.output, [args.mesh], args.force)
    with errors_named(args.mesh):
        vertices, faces = read_arrays(args.mesh)
        image = grid_picture(vertices, faces, args.resolutions, args.viewpoints, args.view,
                             args.size, smooth=args.smooth, distance=args.distance,
                             orthographic=orthographic_views(args), clip=args.clip,
                             tone=args.tone,
                             measure=args.measure, subpixel=args.subpixel,
                             device=args.device)
    return save_png(image, output, args)


def add_parsers(commands: argparse._SubParsersAction) -> None:
    """render, sphere, compare and grid: PNG pictures drawn from the item buffer, headless."""
    render = add_mesh_picture_parser(
        commands, "render",
        "Draw the mesh's vertex colours, interpolated across faces, on a neutral grey "
        "background, headless. A mesh with UVs and one texture (a baked asset: vbao bake) is "
        "drawn through its texture instead, a .glb's occlusion texture first, sampled "
        "bilinearly. A mesh file without either (or whose vertices are all white, as MeshLab "
        "saves a mesh it never coloured) gets viewpoint-based AO "
        f"computed on the fly, by default a preview of {PREVIEW_VIEWPOINTS} views at "
        f"{PREVIEW_RESOLUTION[0]}x{PREVIEW_RESOLUTION[1]} (about a sixth of the time of vbao ao's "
        f"{DEFAULT_VIEWPOINTS} views at 1280x960, which --viewpoints {DEFAULT_VIEWPOINTS} "
        "--resolution 1280x960 draws); --view best or worst also computes it, to rank the "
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
    add_channel_options(render, viewpoints=PREVIEW_VIEWPOINTS, resolution=PREVIEW_RESOLUTION)
    add_paper_option(render)
    render.set_defaults(run=run_render)

    sphere = commands.add_parser(
        "sphere",
        description="Draw the viewpoint sphere coloured by PMI(v) (warm high, cold low) from "
                    "+Z and from -Z, with a colour bar in bits, as in the paper's Figure 6.")
    sphere.add_argument("source", metavar="RESULT-or-MESH",
                        help="a result file (.npz, vbao_mesh.applications.resultfile."
                             "save_result) or a mesh to compute")
    add_picture_options(sphere, (240, 240), "each of the two projections")
    add_channel_options(sphere)
    refuse_clip(sphere, "it draws PMI(v)")
    sphere.set_defaults(run=run_sphere)

    compare = add_mesh_picture_parser(
        commands, "compare",
        "Viewpoint-based AO beside MeshLab's ray-counted ambient occlusion "
        "(compute_scalar_ambient_occlusion, Embree, run on the mesh moved to its bounding "
        "sphere's centre and scaled to a unit radius, where its float32 rays keep their "
        "precision), from the same camera, "
        "as in the paper's Figure 3: MeshLab's vertex AO goes through the same --clip "
        "percentiles over the vertices as our map over the faces, mapped linearly (with "
        "--measure visibility, neither is clipped); our panel takes --tone (linear or "
        "equalised, the default); then each panel is stretched to the grey range.",
        (320, 240), "each of the two panels")
    compare.add_argument("--rays", type=at_least_one, default=DEFAULT_RAYS, metavar="N",
                         help=f"rays per face for MeshLab's AO; default {DEFAULT_RAYS}")
    add_channel_options(compare)
    add_paper_option(compare)
    compare.set_defaults(run=run_compare)

    grid = add_mesh_picture_parser(
        commands, "grid",
        "Viewpoint-based AO for each resolution (rows) and viewpoint count (columns), every "
        "tile labelled with the seconds compute() took, as in the paper's Figure 5. The view "
        "is chosen on the last (finest) cell; the times make this the one picture whose bytes "
        "change from run to run.", (200, 150), "each tile")
    grid.add_argument("--resolutions", action=Given, type=parse_resolution, nargs="+",
                      default=[(320, 240), (640, 480), (1280, 960)], metavar="WxH",
                      help="image sizes per view in pixels; default 320x240 640x480 1280x960")
    grid.add_argument("--viewpoints", action=Given, type=int, nargs="+", default=[12, 42, 162],
                      metavar="N", help="viewpoint counts; default 12 42 162")
    add_camera_options(grid)
    add_paper_option(grid, dict(paper_settings(), resolutions=list(bench.RESOLUTIONS),
                                viewpoints=list(bench.VIEWPOINTS)),
                     "its Table 1 grid, " + " ".join(f"{w}x{h}" for w, h in bench.RESOLUTIONS)
                     + " by " + " ".join(map(str, bench.VIEWPOINTS)) + " views")
    grid.set_defaults(run=run_grid)
