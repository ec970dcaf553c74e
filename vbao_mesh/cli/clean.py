"""`vbao clean`: a mesh without the faces no viewpoint sees."""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from ..meshlab import clean
from ..files import existing_file
from ..meshlab.meshfile import load_meshset
from ..meshlab.output import check_target, check_writable_format, save_mesh
from .options import (EXIT_OK, add_channel_options, add_mesh_in_and_out, at_least_one,
                      compute_options, errors_named, refuse_clip)
from .progress import progress_bar, wants_bar


def add_parsers(commands: argparse._SubParsersAction) -> None:
    cleaner = commands.add_parser(
        "clean",
        description="Write INPUT without the faces seen in fewer than K pixels over all views "
                    "(K = 1: only faces no view sees), nor at twice the resolution, and without "
                    "the vertices only they used; the faces that stay keep every attribute. "
                    "Faces too small to win a pixel look unseen: the report counts the removed "
                    "faces smaller than one pixel in every view; a higher --resolution keeps "
                    "more of them, --keep-subpixel keeps them all.")
    add_mesh_in_and_out(cleaner)
    add_channel_options(cleaner)
    cleaner.add_argument("--min-pixels", type=at_least_one, default=1, metavar="K",
                         help="remove faces seen in fewer than K pixels over all views; "
                              "default 1 (only faces never seen)")
    cleaner.add_argument("--keep-subpixel", action="store_true",
                         help="keep hidden faces smaller than one pixel in every view")
    cleaner.add_argument("--no-verify", action="store_true",
                         help="skip the second run at twice the resolution (4x faster, "
                              "removes more faces that are merely small)")
    refuse_clip(cleaner, "it removes faces by their pixel counts")
    cleaner.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    source, target = existing_file(args.input), Path(args.output)
    check_writable_format(target)
    check_target(target, [source], args.force)
    meshset = load_meshset(source)
    had_face_colour = meshset.current_mesh().has_face_color()
    with progress_bar(wants_bar(args)) as progress, errors_named(source):
        report = clean.remove_hidden_faces(
            meshset, **compute_options(args), min_pixels=args.min_pixels,
            keep_subpixel=args.keep_subpixel, verify=not args.no_verify, progress=progress)
    save_mesh(meshset, target, inputs=[source], force=args.force, face_colour=had_face_colour,
              textures_from=source)
    if args.json:
        print(json.dumps({"input": str(source), "output": str(target), **report}, indent=2))
    elif not args.quiet:
        print(f"{source} -> {target}: removed {report['faces_removed']} faces and "
              f"{report['vertices_removed']} vertices, kept {report['faces_kept']} faces; "
              f"{report['subpixel_removed']} removed faces are smaller than one pixel in every "
              f"view (raise --resolution, or --keep-subpixel, to keep such faces)")
    return EXIT_OK
