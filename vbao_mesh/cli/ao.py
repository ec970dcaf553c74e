"""`vbao ao`: the converter, from meshes to meshes carrying the occlusion map."""
from __future__ import annotations

import argparse
import contextlib
import json
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from .. import meshlab
from ..engine.raster import Progress
from ..meshlab.meshfile import load_meshset
from ..meshlab.output import (MESH_FORMATS, carried_textures, check_mesh_format,
                               check_target, save_mesh)
from .options import (EXIT_INPUT, EXIT_OK, add_ao_options, check_ao_options, filter_options,
                      named, one_line, plain_extension)
from .progress import Steps, describe, steps_bar, wants_bar


def add_parsers(commands: argparse._SubParsersAction) -> None:
    convert = commands.add_parser(
        "ao",
        description="Read meshes (any format pymeshlab reads), compute viewpoint-based AO and "
                    "write them by the output's extension, one of those that keep the map: "
                    + "; ".join(f"{suffix} ({kept})" for suffix, kept in MESH_FORMATS.items())
                    + ". Textures are copied beside the output byte for byte.")
    convert.add_argument("paths", nargs="+", metavar="PATH",
                         help="INPUT OUTPUT (OUTPUT - writes the mesh to standard output in "
                              "--format), or several INPUTs with -o DIR")
    convert.add_argument("-o", "--output-dir", metavar="DIR",
                         help="write each INPUT to DIR/<input name>.<format>")
    convert.add_argument("--format", default="ply", metavar="EXT", type=plain_extension,
                         help="output extension with -o DIR or OUTPUT -; default ply")
    add_ao_options(convert, "rasterise spans of the views (the same result)")
    convert.set_defaults(run=run)


def planned_outputs(args: argparse.Namespace) -> list[tuple[Path, Path]]:
    """(input, output) pairs from `INPUT OUTPUT` or `INPUT... -o DIR` (the folder is created).
    What concerns the whole command (the output format, clashing names) is checked here; each
    input is checked when it runs."""
    paths = [Path(p) for p in args.paths]
    if args.output_dir is None:
        if len(paths) != 2:
            raise ValueError("give INPUT OUTPUT, or several inputs with -o DIR")
        check_mesh_format(paths[1] if str(paths[1]) != "-" else Path(f"-.{args.format}"))
        return [(paths[0], paths[1])]
    folder = Path(args.output_dir)
    pairs = [(p, folder / f"{p.stem}.{args.format}") for p in paths]
    names = [out.name for _, out in pairs]
    if len(set(names)) != len(names):
        raise ValueError("two inputs would write the same output name in " + str(folder))
    check_mesh_format(pairs[0][1])
    if folder.exists() and not folder.is_dir():
        raise ValueError(f"{folder}: exists and is not a folder")
    folder.mkdir(parents=True, exist_ok=True)
    return pairs


class NotAlone(ValueError):
    """A mesh for standard output that would come with other files: `companions_refused`."""


def companions_refused(suffix: str, others: int) -> str:
    """The error of a .`suffix` mesh for standard output that comes with `others` files."""
    return (f"-: a .{suffix} mesh comes with {others} other file{'s' if others > 1 else ''} "
            "(.mtl, textures); write it to a file instead")


def convert_one(source: Path, target: Path, options: dict, *, inputs: Sequence[Path],
                force: bool = False, progress: Progress | None = None,
                step: Callable[[str], None] | None = None, alone: bool = False) -> dict:
    """Read `source`, compute its map with meshlab.apply's `options`, write `target` through
    the output rules (never over any of `inputs`, over an existing file only with `force`).
    progress(views_done, views_total) follows the views; step(text) is told each step begun.
    With `alone` (the mesh goes to standard output) a mesh that would come with other files,
    an OBJ's .mtl (face colour, textures) and the textures, is refused before the work.

    Never raises for a bad input: the record says what happened. Its keys: input, output,
    files (every file written: the mesh, an OBJ's .mtl and textures), status ("ok" or
    "failed"), error (one line naming the input, or None), seconds (wall clock), faces,
    mutual_information (I(V,O) in bits), unseen_faces, and the rest of the filter's report.
    """
    start = time.perf_counter()
    announce = step or (lambda text: None)
    record: dict[str, Any] = dict(input=str(source), output=str(target), files=[],
                                  status="failed", error=None, faces=None,
                                  mutual_information=None, unseen_faces=None)
    try:
        check_target(target, inputs, force)
        announce(f"reading {source.name}")
        meshset = load_meshset(source)
        names, images = carried_textures(meshset, source)  # one it cannot carry is refused
        had_face_colour = meshset.current_mesh().has_face_color() or options.get("mark_unseen")
        others = len(images) + (target.suffix.lower() == ".obj" and bool(had_face_colour or names))
        if alone and others:
            raise NotAlone(companions_refused(target.suffix[1:], others))
        announce("rasterising the views")
        record.update(meshlab.apply(meshset, **options, progress=progress))
        announce(f"writing {target.name}")
        written = save_mesh(meshset, target, inputs=inputs, force=force,
                            face_colour=bool(had_face_colour), textures_from=source)
        record.update(files=[str(target.with_name(path.name)) for path in written], status="ok")
    except NotAlone as error:
        record["error"] = str(error)
    except ValueError as error:
        record["error"] = named(source, str(error))
    record["seconds"] = time.perf_counter() - start
    return record


def convert_to_stdout(source: Path, suffix: str, options: dict,
                      shown: Steps | None) -> dict:
    """`convert_one` into a private folder, then the mesh's bytes to standard output; refused
    for a format that needs companion files (an OBJ's .mtl and textures)."""
    with tempfile.TemporaryDirectory(prefix="vbao-") as folder:
        record = convert_one(source, Path(folder) / f"{source.stem}.{suffix}", options,
                             inputs=[source], progress=shown and shown.views,
                             step=shown and shown.step, alone=True)
        others = len(record["files"]) - 1
        if record["status"] == "ok" and others:   # what pymeshlab wrote, past the forecast
            record.update(status="failed", files=[], error=companions_refused(suffix, others))
        if record["status"] == "ok":
            sys.stdout.buffer.write(Path(record["files"][0]).read_bytes())
            sys.stdout.flush()
            record["files"] = ["-"]
    record["output"] = "-"
    return record


def run(args: argparse.Namespace) -> int:
    check_ao_options(args)
    pairs = planned_outputs(args)
    to_stdout = args.output_dir is None and str(pairs[0][1]) == "-"
    if to_stdout and args.json:
        raise ValueError("-: standard output carries the mesh; --json cannot share it")
    inputs = [source for source, _ in pairs]
    report = sys.stderr if to_stdout else sys.stdout
    records = []
    with contextlib.ExitStack() as cluster:
        options = filter_options(args)
        if args.scheduler is not None:  # the views of each input split over its workers
            from ..cluster.client import cluster_client  # dask loads only where it is used
            options["client"] = cluster.enter_context(cluster_client(args.scheduler))
        for source, target in pairs:
            with steps_bar(wants_bar(args)) as shown:
                if to_stdout:
                    record = convert_to_stdout(source, args.format, options, shown)
                else:
                    record = convert_one(source, target, options, inputs=inputs,
                                         force=args.force, progress=shown and shown.views,
                                         step=shown and shown.step)
            records.append(record)
            if record["status"] != "ok":
                print(f"vbao: error: {one_line(record['error'])}", file=sys.stderr)
            elif not args.json and not args.quiet:
                print(f"{source} -> {target}\n{describe(record)}", file=report)
    if args.json:
        print(json.dumps(records if args.output_dir is not None else records[0], indent=2))
    return EXIT_OK if all(r["status"] == "ok" for r in records) else EXIT_INPUT
