"""Option groups the subcommands share, with units and defaults, and parsers of their values."""
from __future__ import annotations

import argparse
import re
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from .. import meshlab
from ..engine.api import PAPER, checked_distance
from ..engine.levels import DEFAULT_VIEWPOINTS, P99_FACTOR, QUALITY_VIEWPOINTS, checked_quality
from ..engine.occlusion import (DEFAULT_CLIP, DEFAULT_TONE, EQUALISED_WIDTH, TONES,
                                checked_clip)
from ..engine.sphere import COUNTS
from ..engine.visibility import DEFAULT_MEASURE, MEASURES
from ..meshlab import DEFAULT_SMOOTHING
from ..meshlab.filter_options import (DEFAULT_UNSEEN_COLOUR, FACE_QUALITIES, MAX_SMOOTHING,
                                      VERTEX_COLOURS, check_smoothing)
# the subcommands take these from here with their options; they live where `vbao` finds them
# before any subcommand (and so this module and what it imports) is loaded
from .errors import EXIT_INPUT, EXIT_INTERNAL, EXIT_OK, one_line  # noqa: F401


def named(source: str | Path, message: str) -> str:
    """The message, beginning with the input's name unless it already does."""
    return message if message.startswith(str(source)) else f"{source}: {message}"


@contextmanager
def errors_named(source: str | Path) -> Iterator[None]:
    """Re-raise a ValueError from reading or computing `source` beginning with its name."""
    try:
        yield
    except ValueError as error:
        raise ValueError(named(source, str(error))) from error


def parse_resolution(text: str) -> tuple[int, int]:
    """'WxH' in pixels, both positive."""
    try:
        width, height = (int(part) for part in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT in pixels, got {text!r}") from None
    if width < 1 or height < 1:
        raise argparse.ArgumentTypeError(f"resolution must be at least 1x1 pixels, got {text!r}")
    return width, height


PROJECTIONS = ("orthographic", "perspective")  # --projection's choices, the default first
GIVEN = "options_given"  # the namespace's set of the dests given on the command line (Given)


class Given(argparse.Action):
    """An option that a preset (--paper) never overrides: it stores its value (its const where
    it takes no value, as store_const and store_false do) and notes its dest as given, wherever
    it stands on the command line, before or after the preset."""

    def __call__(self, parser, namespace, values, option_string=None):
        setattr(namespace, self.dest, self.const if self.nargs == 0 else values)
        vars(namespace).setdefault(GIVEN, set()).add(self.dest)


class Preset(argparse.Action):
    """A flag that sets several options at once (`settings`, dest -> value), but not those
    given on the command line (Given): they win, before or after it."""

    def __init__(self, option_strings, dest, settings: Mapping[str, Any], **kwargs):
        super().__init__(option_strings, dest, nargs=0, default=False, **kwargs)
        self.settings = dict(settings)

    def __call__(self, parser, namespace, values, option_string=None):
        setattr(namespace, self.dest, True)
        given = vars(namespace).get(GIVEN, set())
        for dest, value in self.settings.items():
            if dest not in given and hasattr(namespace, dest):
                setattr(namespace, dest, value)


def paper_settings() -> dict[str, Any]:
    """`PAPER` (compute's keywords) as the shared options' dests hold it."""
    settings = dict(PAPER)
    settings["projection"] = PROJECTIONS[0] if settings.pop("orthographic") else PROJECTIONS[1]
    return settings


def paper_method() -> str:
    """What --paper sets besides the views and the resolution, as the options spell it."""
    clip = ",".join(f"{bound:g}" for bound in PAPER["clip"])
    return (f"perspective eyes at --distance {PAPER['distance']:g}, pixel-centre counts "
            f"(--no-subpixel) and its literal map (--tone {PAPER['tone']} --clip {clip}, "
            f"--measure {PAPER['measure']})")


def add_paper_option(parser: argparse.ArgumentParser, settings: Mapping[str, Any] | None = None,
                     views: str | None = None) -> None:
    """--paper: the paper's settings (`settings`, default `paper_settings()`) for the options
    the subcommand has; `views` says which views and resolutions they are (default PAPER's);
    the options given beside it win."""
    width, height = PAPER["resolution"]
    views = views or f"{PAPER['viewpoints']} views at {width}x{height}"
    parser.add_argument("--paper", action=Preset, settings=settings or paper_settings(),
                        help=f"the paper's method: {views}, {paper_method()}; the options "
                             "given beside it win, before or after it")


MAX_PICTURE_PIXELS = 1 << 24  # 4096 x 4096: the item buffer and its shading stay under 1 GB


def picture_size(text: str) -> tuple[int, int]:
    """'WxH' in pixels like `parse_resolution`, at most MAX_PICTURE_PIXELS in all."""
    width, height = parse_resolution(text)
    if width * height > MAX_PICTURE_PIXELS:
        raise argparse.ArgumentTypeError(f"{width}x{height} is {width * height:,} pixels, more "
                                         f"than a picture may have ({MAX_PICTURE_PIXELS:,}, "
                                         "4096x4096)")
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


def parse_clip(text: str) -> tuple[float, float]:
    """'LOW,HIGH' percentiles, 0 <= LOW < HIGH <= 100."""
    try:
        low, high = (float(part) for part in text.split(","))
        return checked_clip((low, high))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LOW,HIGH percentiles with 0 <= LOW < HIGH "
                                         f"<= 100, got {text!r}") from None


def parse_rgb(text: str) -> tuple[int, int, int, int]:
    """'R,G,B' in 0..255 or '#rrggbb', as RGBA with alpha 255."""
    try:
        if text.startswith("#") and len(text) == 7:
            red, green, blue = (int(text[i:i + 2], 16) for i in (1, 3, 5))
        else:
            red, green, blue = (int(part) for part in text.split(","))
        if not all(0 <= c <= 255 for c in (red, green, blue)):
            raise ValueError
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected R,G,B in 0..255 or #rrggbb, got {text!r}") \
            from None
    return red, green, blue, 255


def add_clip_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--clip", action=Given, type=parse_clip, default=DEFAULT_CLIP,
                        metavar="LOW,HIGH",
                        help="percentiles of PMI over the seen faces where the map saturates "
                             "(black above HIGH, white below LOW); 0,100 is the paper's min-max; "
                             f"default {DEFAULT_CLIP[0]:g},{DEFAULT_CLIP[1]:g}")
    parser.add_argument("--tone", action=Given, choices=TONES, default=DEFAULT_TONE,
                        help="how the clipped PMI becomes AO: linear (with --clip 0,100 the "
                             "paper's literal map) or equalised (faces ranked, the middle of "
                             "the distribution spread over the grey range, but AO never moves "
                             f"more than 0.4 per {EQUALISED_WIDTH:g} bits of PMI, and a face "
                             f"less than {EQUALISED_WIDTH:g} bits above the open ones is at "
                             "most 0.2 dark; docs/tone.md); "
                             f"default {DEFAULT_TONE}")
    parser.add_argument("--measure", action=Given, choices=MEASURES, default=DEFAULT_MEASURE,
                        help="what AO is: pmi (the paper's PMI map, through --clip and --tone) "
                             "or visibility (the paper's classic AO, formula 8, estimated from "
                             "the same pixel counts: each face's visible fraction, "
                             "cosine-weighted over the views, on its open side; already in "
                             f"[0, 1], no clip, no tone); default {DEFAULT_MEASURE}")
    counts = parser.add_mutually_exclusive_group()
    counts.add_argument("--no-subpixel", dest="subpixel", action=Given, nargs=0, const=False,
                        default=True,
                        help="count only pixel centres: a visible face smaller than a pixel "
                             "then counts as unseen (the paper's literal counts); default: a "
                             "face under 4 pixels counts its visible projected area")
    counts.add_argument("--subpixel", action=Given, nargs=0, const=True,
                        help="a face under 4 pixels counts its visible projected area (the "
                             "default; beside --paper, which counts pixel centres)")


def refuse_clip(parser: argparse.ArgumentParser, why: str) -> None:
    """Say in the help, and in the error for a --clip, --tone or --measure given anyway, that
    `why` needs no map."""
    parser.description = (f"{parser.description} No --clip, no --tone, no --measure: {why}, "
                          "never the map.")

    class Refused(argparse.Action):
        def __call__(self, parser, namespace, values, option_string=None):
            parser.error(f"{option_string} does not apply to {parser.prog.split()[-1]}: {why}, "
                         "never the occlusion map")

    for option in ("--clip", "--tone", "--measure"):  # no args.clip: computing's defaults
        parser.add_argument(option, action=Refused, default=argparse.SUPPRESS,
                            help=argparse.SUPPRESS)


MAX_SUBDIVISION = 5  # 4^5 = 1024 times the faces


def subdivision_level(text: str) -> int:
    """A whole number 0..MAX_SUBDIVISION."""
    if not text.isdigit() or int(text) > MAX_SUBDIVISION:
        raise argparse.ArgumentTypeError(f"expected a subdivision level 0-{MAX_SUBDIVISION}, "
                                         f"got {text!r}")
    return int(text)


def _checked_text(text: str, read: Callable[[str], Any], check: Callable[[Any], Any],
                  expected: str) -> Any:
    """check(read(text)), or one ValueError that says what was `expected` and what came."""
    try:
        return check(read(text))
    except ValueError:
        raise ValueError(f"{expected}, got {text!r}") from None


def smoothing_passes(text: str) -> int:
    """A whole number of smoothing passes, 0 to MAX_SMOOTHING."""
    return _checked_text(text, int, check_smoothing,
                         f"--smooth must be a whole number 0 to {MAX_SMOOTHING}")


def plain_extension(text: str) -> str:
    """An output extension, letters and digits with an optional leading dot, as 'ext': never a
    path, so that DIR/<name>.<ext> stays in DIR."""
    if not re.fullmatch(r"\.?[A-Za-z0-9]+", text):
        raise argparse.ArgumentTypeError(f"expected a plain extension such as ply (letters and "
                                         f"digits), got {text!r}")
    return text.lstrip(".")


def at_least_one(text: str) -> int:
    """A whole number >= 1."""
    if not text.isdigit() or int(text) < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {text!r}")
    return int(text)


def parse_quality(text: str) -> float:
    """A target mean |dAO| strictly between 0 and 1."""
    return _checked_text(text, float, checked_quality,
                         "--quality must be a number strictly between 0 and 1 (a mean |dAO|)")


def add_channel_options(parser: argparse.ArgumentParser,
                        viewpoints: int | None = DEFAULT_VIEWPOINTS,
                        resolution: tuple[int, int] = (1280, 960)) -> None:
    """Options every computing subcommand shares, with units and defaults; viewpoints None
    for the subcommands with --quality (add_map_options)."""
    default = (f"{viewpoints}" if viewpoints is not None else
               f"{DEFAULT_VIEWPOINTS}, or with --quality the most views it may go up to, "
               f"{QUALITY_VIEWPOINTS}")
    parser.add_argument("--viewpoints", action=Given, type=int, default=viewpoints,
                        metavar="N",
                        help="viewpoint sphere: a level 0-5 or a count "
                             f"({', '.join(map(str, COUNTS))}); default {default}")
    parser.add_argument("--resolution", action=Given, type=parse_resolution,
                        default=resolution,
                        metavar="WxH", help="image size per view in pixels; default "
                                            f"{resolution[0]}x{resolution[1]}")
    add_camera_options(parser)


def add_camera_options(parser: argparse.ArgumentParser) -> None:
    """The shared computing options other than the viewpoint count and the resolution."""
    parser.add_argument("--distance", action=Given, type=float, default=3.0, metavar="K",
                        help="camera distance in bounding-sphere radii, > 1, of perspective "
                             "views (orthographic ones count the same from any distance); "
                             "default 3")
    projection = parser.add_mutually_exclusive_group()
    projection.add_argument("--projection", action=Given, choices=PROJECTIONS,
                            default=PROJECTIONS[0],
                            help="orthographic (parallel rays: the directions ambient occlusion "
                                 "integrates over, so a face counts the same near or far; "
                                 "docs/conventions.md §2) or perspective (the paper's pinhole "
                                 "eyes at --distance); default orthographic")
    projection.add_argument("--ortho", action=Given, nargs=0, const=PROJECTIONS[0],
                            dest="projection",
                            help="the same as --projection orthographic (an old spelling)")
    parser.add_argument("--device", default=None, metavar="NAME",
                        help="OpenCL device whose name (as `vbao devices` prints it) contains "
                             "NAME; default the newest PoCL that passes the self-test")


def add_smoothing_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--smooth", type=argument(smoothing_passes), default=DEFAULT_SMOOTHING,
                        metavar="N", help="vertex quality smoothing passes after the "
                        f"face-to-vertex transfer, 0 to {MAX_SMOOTHING}; default "
                        f"{DEFAULT_SMOOTHING}")


def add_map_options(parser: argparse.ArgumentParser) -> None:
    """Options of the subcommands that write the occlusion map into a mesh (their
    add_channel_options with viewpoints None)."""
    parser.add_argument("--quality", type=argument(parse_quality), metavar="Q",
                        help="target mean |dAO|: go up the viewpoint sphere's levels from 12 "
                             "views, rendering only each level's new views, and stop at the "
                             "first whose error, estimated from how far its vertex map moved "
                             f"between levels, is at most Q on average and {P99_FACTOR:g}Q at "
                             "the 99th percentile (or at --viewpoints); default: the views are "
                             "fixed")
    add_smoothing_option(parser)
    add_clip_option(parser)
    add_paper_option(parser)
    parser.add_argument("--face-quality", choices=FACE_QUALITIES, default="pmi",
                        help="face quality: pmi (bits, high = occluded) or ao (0-1, high = "
                             "open, as MeshLab's own AO filter writes it); default pmi")
    parser.add_argument("--vertex-colour", choices=VERTEX_COLOURS, default="grey",
                        help="grey: AO as grey (or colour AO with --colour); keep: the input's "
                             "colours untouched; multiply: the input's colours times AO; "
                             "default grey")
    parser.add_argument("--mark-unseen", action="store_true",
                        help="give the faces no view sees the face colour --unseen-colour "
                             "(written to PLY, OBJ and OFF; other faces keep theirs or white)")
    parser.add_argument("--unseen-colour", type=parse_rgb, default=DEFAULT_UNSEEN_COLOUR,
                        metavar="R,G,B", help="face colour of unseen faces with --mark-unseen, "
                                              "R,G,B or #rrggbb; default 255,0,255")
    parser.add_argument("--importance", metavar="SPEC",
                        help="viewpoint importance p(V): all, best:N (the N most representative "
                             "views), saliency:N (the N most salient) or a FILE of one weight per "
                             "viewpoint; the other views keep 1%% in all; default: projected areas")
    parser.add_argument("--colour", metavar="IMAGE",
                        help="colour AO: light colours from an equirectangular IMAGE warped onto "
                             "the viewpoint sphere; default grey AO")
    parser.add_argument("--quiet", action="store_true",
                        help="no progress bar and no summary (errors still go to stderr)")


def add_ao_options(parser: argparse.ArgumentParser, scheduler_purpose: str) -> None:
    """The options of `vbao ao` that `vbao batch` shares: channel, map and output options and
    --scheduler, whose workers do `scheduler_purpose`."""
    add_channel_options(parser, viewpoints=None)
    add_map_options(parser)
    add_output_options(parser)
    add_scheduler_option(parser, scheduler_purpose)


def add_scheduler_option(parser: argparse.ArgumentParser, purpose: str) -> None:
    """--scheduler: the Dask cluster that does the subcommand's work."""
    parser.add_argument("--scheduler", metavar="ADDRESS",
                        help="Dask scheduler (tcp://host:8786, or the JSON file of dask "
                             f"scheduler --scheduler-file) whose workers {purpose}")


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


def check_ao_options(args: argparse.Namespace) -> None:
    """What `vbao ao` and `vbao batch` check before any mesh is read or cluster started: the
    distance, the smoothing, the importance, the colour image and the measure
    (meshlab.check_options)."""
    checked_distance(args.distance)
    meshlab.check_options(args.viewpoints, args.smooth, args.importance, args.colour,
                          args.measure, args.quality)


def compute_options(args: argparse.Namespace) -> dict[str, Any]:
    """Keyword arguments of `compute` from the options of `add_channel_options`."""
    return dict(viewpoints=args.viewpoints, resolution=args.resolution, distance=args.distance,
                orthographic=orthographic_views(args), device=args.device)


def orthographic_views(args: argparse.Namespace) -> bool:
    """Whether --projection (or --ortho) asks for orthographic views."""
    return args.projection == "orthographic"


def map_options(args: argparse.Namespace) -> dict[str, Any]:
    """`compute_options`, --clip, --tone, --measure and --no-subpixel, for the subcommands that
    compute the map."""
    return dict(compute_options(args), clip=args.clip, tone=args.tone, measure=args.measure,
                subpixel=args.subpixel)


def filter_options(args: argparse.Namespace) -> dict:
    """Keyword arguments of meshlab.apply from the shared command-line options."""
    return dict(map_options(args), quality=args.quality, smoothing=args.smooth,
                importance=args.importance, colour=args.colour, face_quality=args.face_quality,
                vertex_colour=args.vertex_colour, mark_unseen=args.mark_unseen,
                unseen_colour=args.unseen_colour)
