"""`vbao bake`: the occlusion map baked into a texture, written as a .glb, an .obj with its
texture beside it, or the .png alone (docs/bake.md)."""
from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from ..engine.api import checked_distance
from ..applications.bake.unwrap import StepProgress
from ..meshlab.aotexture import BITS
from ..meshlab.baked import BAKE_FORMATS, check_bake_format
from ..meshlab.output import check_target
from ..meshlab.gltf import DEFAULT_INTO, INTO
from .options import (EXIT_INPUT, EXIT_OK, add_channel_options, add_clip_option,
                      add_output_options, add_paper_option, add_smoothing_option, map_options,
                      named, one_line)
from .progress import steps_bar, wants_bar

DEFAULT_SIZE = 1024
MAX_SIZE = 16384        # texels a side: a 16-bit 16384^2 texture is 512 MiB
DEFAULT_PADDING = 8
MAX_PADDING = 1024
UV_CHOICES = ("keep", "new")
BAKE_DEFAULTS = dict(size=(DEFAULT_SIZE, DEFAULT_SIZE), padding=DEFAULT_PADDING, uv=None,
                     into=None, bits=8, strict=False)   # the defaults of add_bake_options


def texture_size(text: str) -> tuple[int, int]:
    """'N' (N x N) or 'WxH' texels, each side 1 to MAX_SIZE."""
    parts = text.lower().split("x")
    if len(parts) not in (1, 2) or not all(part.isdigit() for part in parts):
        raise argparse.ArgumentTypeError(f"expected N or WIDTHxHEIGHT in texels, got {text!r}")
    width, height = (int(part) for part in (parts * 2)[:2])
    if not (1 <= width <= MAX_SIZE and 1 <= height <= MAX_SIZE):
        raise argparse.ArgumentTypeError(f"a texture has 1 to {MAX_SIZE} texels a side, got "
                                         f"{text!r}")
    return width, height


def padding_texels(text: str) -> int:
    """A whole number of gutter texels, 0 to MAX_PADDING."""
    if not text.isdigit() or int(text) > MAX_PADDING:
        raise argparse.ArgumentTypeError(f"expected a padding of 0 to {MAX_PADDING} texels, "
                                         f"got {text!r}")
    return int(text)


def add_bake_options(parser: argparse.ArgumentParser) -> None:
    """The options of a bake that `vbao ao` has not: the texture, its UVs, where AO goes."""
    parser.add_argument("--size", type=texture_size, default=BAKE_DEFAULTS["size"],
                        metavar="N", help=f"texels a side (or WxH), 1 to {MAX_SIZE}; default "
                                          f"{DEFAULT_SIZE}")
    parser.add_argument("--padding", type=padding_texels, default=BAKE_DEFAULTS["padding"],
                        metavar="N",
                        help="gutter texels around each chart that take its nearest value "
                             f"(and, with --uv new, at least 2 between charts); default "
                             f"{DEFAULT_PADDING}")
    parser.add_argument("--uv", choices=UV_CHOICES, default=None,
                        help="keep: the input's UVs exactly; new: unwrap with xatlas; default "
                             "keep where the mesh has UVs, new where it has none")
    parser.add_argument("--into", choices=INTO, default=None,
                        help="where AO goes in a .glb: occlusion (the material's "
                             "occlusionTexture, which darkens only ambient and image-based "
                             "light), base-colour (the vertex AO in COLOR_0, which viewers "
                             f"multiply into the base colour) or both; default {DEFAULT_INTO}")
    parser.add_argument("--bits", type=int, choices=BITS, default=BAKE_DEFAULTS["bits"],
                        help="bits per texel of the PNG: 8 or 16; default 8")
    parser.add_argument("--strict", action="store_true",
                        help="refuse overlapping or mirrored UVs (two surface points on one "
                             "texel) instead of warning with their share")


def add_parsers(commands: argparse._SubParsersAction) -> None:
    bake = commands.add_parser(
        "bake",
        description="Compute viewpoint-based AO at every texel of the mesh's UV map (the "
                    "input's own UVs, or new ones from xatlas) from the same views as the "
                    "faces, and write by OUTPUT's extension: "
                    + "; ".join(f"{suffix} ({what})" for suffix, what in BAKE_FORMATS.items())
                    + ". The texture is grey, linear (byte = round(255 AO)). docs/bake.md.")
    bake.add_argument("mesh", metavar="MESH", help="mesh to read (any format pymeshlab reads)")
    bake.add_argument("output", metavar="OUTPUT", help="file to write: .glb, .obj or .png")
    add_bake_options(bake)
    add_channel_options(bake)
    add_smoothing_option(bake)
    add_clip_option(bake)
    add_paper_option(bake)
    add_output_options(bake)
    bake.add_argument("--quiet", action="store_true",
                      help="no progress bar and no summary (errors still go to stderr)")
    bake.set_defaults(run=run)


def check_bake_options(args: argparse.Namespace, output: Path) -> None:
    """What `vbao bake` and `vbao batch --bake` check before any mesh is read: the distance,
    the output's format (`output`, a name of that format) and that --into is for a .glb."""
    checked_distance(args.distance)
    suffix = check_bake_format(output)
    if args.into is not None and suffix != ".glb":
        raise ValueError(f"{output}: --into chooses where AO goes in a .glb; a {suffix} "
                         "has one place for it")


def bake_options(args: argparse.Namespace) -> dict[str, Any]:
    """What `bake_one` takes from the command line."""
    return dict(map_options(args), size=args.size, padding=args.padding, uv=args.uv,
                strict=args.strict, smoothing=args.smooth, bits=args.bits, into=args.into)


def bake_one(source: Path, target: Path, options: dict, *, inputs: Sequence[Path],
             force: bool = False, progress: StepProgress | None = None,
             step: Callable[[str], None] | None = None) -> dict:
    """Read `source`, bake its map with `options` (bake_options) and write `target`, never
    over any of `inputs` (nor the source's materials and textures) and over an existing file
    only with `force`. Never raises for a bad input: the record says what happened (input, output,
    files, status "ok" or "failed", error, seconds, faces, texels, unseen_texels,
    overlap_share)."""
    from ..meshlab.bakefile import bake_file   # loads the bake only where one is run
    start = time.perf_counter()
    record: dict[str, Any] = dict(input=str(source), output=str(target), files=[],
                                  status="failed", error=None, faces=None)
    try:
        inputs = [Path(path) for path in inputs]
        check_target(target, inputs, force)   # its companions once the input's are known
        record.update(bake_file(source, target, options, inputs=inputs, force=force,
                                progress=progress, step=step))
        record["status"] = "ok"
    except ValueError as error:
        record["error"] = named(source, str(error))
    record["seconds"] = time.perf_counter() - start
    return record


def run(args: argparse.Namespace) -> int:
    check_bake_options(args, Path(args.output))
    source, target = Path(args.mesh), Path(args.output)
    check_target(target, [source], args.force)
    options = bake_options(args)
    with steps_bar(wants_bar(args)) as shown:
        record = bake_one(source, target, options, inputs=[source], force=args.force,
                          progress=shown and shown.baking, step=shown and shown.step)
    if record["status"] != "ok":
        print(f"vbao: error: {one_line(record['error'])}", file=sys.stderr)
        return EXIT_INPUT
    if record["overlap_share"] > 0:   # the bake's warning, which main() silences
        lie_on = ("overlapping charts of xatlas's unwrap" if record["uv"] == "new" else
                  "overlapping or mirrored UVs")
        print(f"vbao: warning: {100 * record['overlap_share']:.3g} % of the covered texels lie on "
              f"{lie_on}, each baked at its lowest face (--strict refuses them)",
              file=sys.stderr)
    if args.json:
        print(json.dumps(record, indent=2))
    elif not args.quiet:
        width, height = args.size
        print(f"{source} -> {', '.join(Path(p).name for p in record['files'])}\n"
              f"faces {record['faces']}, {width}x{height} texels, unseen texels "
              f"{record['unseen_texels']}, overlapping UVs {100 * record['overlap_share']:.3g} %, "
              f"{record['seconds']:.2f} s")
    return EXIT_OK

