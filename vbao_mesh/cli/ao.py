"""`vbao ao`: the converter, from meshes to meshes carrying the occlusion map."""
from __future__ import annotations

import argparse
import contextlib
import json
from pathlib import Path

from .. import meshlab
from ..meshlab.meshfile import load_meshset
from ..meshlab.output import (MESH_FORMATS, carried_textures, check_mesh_format,
                              check_target, save_mesh)
from .options import (EXIT_OK, add_channel_options, add_map_options, add_output_options,
                      add_scheduler_option, filter_options)
from .progress import describe, progress_bar, wants_bar


def add_parser(commands: argparse._SubParsersAction) -> None:
    convert = commands.add_parser(
        "ao", help="compute the occlusion map of meshes and write them",
        description="Read meshes (any format pymeshlab reads), compute viewpoint-based AO and "
                    "write them by the output's extension, one of those that keep the map: "
                    + "; ".join(f"{suffix} ({kept})" for suffix, kept in MESH_FORMATS.items())
                    + ". Textures are copied beside the output byte for byte.")
    convert.add_argument("paths", nargs="+", metavar="PATH",
                         help="INPUT OUTPUT, or several INPUTs with -o DIR")
    convert.add_argument("-o", "--output-dir", metavar="DIR",
                         help="write each INPUT to DIR/<input name>.<format>")
    convert.add_argument("--format", default="ply", metavar="EXT",
                         help="output extension with -o DIR; default ply")
    add_channel_options(convert)
    add_map_options(convert)
    add_output_options(convert)
    add_scheduler_option(convert, "rasterise spans of the views (the same result)")
    convert.set_defaults(run=run)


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
        check_mesh_format(target)
        check_target(target, [p for p, _ in pairs], args.force)
    return pairs


def convert_one(source: Path, target: Path, args: argparse.Namespace,
                inputs: list[Path]) -> dict:
    """Read `source`, compute its map with the options in `args` (its views split over the
    Dask client args.client, if not None), write `target` through the output rules (never over
    any of `inputs`); the record of the run: input, output and the filter's report."""
    meshset = load_meshset(source)
    carried_textures(meshset, source)  # a texture it cannot carry is refused before the work
    had_face_colour = meshset.current_mesh().has_face_color()
    with progress_bar(wants_bar(args)) as progress:
        report = meshlab.apply(meshset, **filter_options(args), client=args.client,
                               progress=progress)
    save_mesh(meshset, target, inputs=inputs, force=args.force, face_colour=had_face_colour,
              textures_from=source)
    return {"input": str(source), "output": str(target), **report}


def run(args: argparse.Namespace) -> int:
    meshlab.check_options(args.viewpoints, args.smooth, args.importance, args.colour)
    pairs = planned_outputs(args)
    inputs = [source for source, _ in pairs]
    records = []
    with contextlib.ExitStack() as cluster:
        args.client = None
        if args.scheduler is not None:
            from ..cluster.client import cluster_client  # dask loads only where it is used
            args.client = cluster.enter_context(cluster_client(args.scheduler))
        for source, target in pairs:
            record = convert_one(source, target, args, inputs)
            records.append(record)
            if not args.json and not args.quiet:
                print(f"{source} -> {target}\n{describe(record)}")
    if args.json:
        print(json.dumps(records if args.output_dir is not None else records[0], indent=2))
    return EXIT_OK
