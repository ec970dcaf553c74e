"""`vbao demo`: the filter on the bundled mesh, and a summary."""
from __future__ import annotations

import argparse

from .. import meshlab
from ..meshlab.meshfile import default_mesh_path, load_meshset
from .options import EXIT_OK, add_channel_options, add_map_options, filter_options
from .progress import describe, progress_bar, wants_bar


def add_parsers(commands: argparse._SubParsersAction) -> None:
    demo = commands.add_parser("demo",
                               description="Compute the occlusion map of the bundled mesh "
                                           "(the Stanford dragon, 10,000 faces).")
    add_channel_options(demo, viewpoints=None)
    add_map_options(demo)
    demo.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    meshset = load_meshset(default_mesh_path())
    with progress_bar(wants_bar(args)) as progress:
        report = meshlab.apply(meshset, **filter_options(args), progress=progress)
    print(f"bundled mesh {default_mesh_path().name}")
    print(describe(report))
    return EXIT_OK
